"""Records that probe ``diagnose`` for internal errors (issue 20, item 1): every pair of
effects x quantised or not x a serial log's jittered time base or not x parameters at the
edges of their ranges x output offsets and gains, drawn by a seeded generator.

The hidden effects come from :mod:`labkit.discrepancy.independent`'s physics (the fitting code
never builds them). What is checked is not the answer but that there is one: ``diagnose``
returns a :class:`~labkit.discrepancy.workflow.Diagnosis` or refuses with a
:class:`~labkit.discrepancy.simulate.DiscrepancyError` (exit 2 on the command line), never
another exception (exit 1).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from labkit.discrepancy import independent as phys

#: The effects the stress records combine (the library's physics and the new ones).
EFFECTS = ("dead_zone", "saturation", "backlash", "rate_limit", "transport_delay",
           "extra_pole", "offset", "gain_error", "gain_curve", "periodic", "drift",
           "commutator_ripple")


@dataclass
class StressCase:
    name: str
    model: dict
    t: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)


def _edge(rng, name, u, u0, amp, tau, yr, dt, n):
    """A parameter at an edge of its range: a dead zone wider than the input, a saturation
    at the operating point, a delay of most of the record, a tiny rate, a huge offset..."""
    if name == "dead_zone":
        return float(rng.choice([0.0, 1.2])) * amp
    if name == "saturation":
        return (u0 - 1e-9, u0 + 1e-9) if rng.random() < 0.5 else (-math.inf, u0)
    if name == "backlash":
        return float(rng.choice([0.0, 2.5])) * float(np.ptp(u))
    if name == "rate_limit":
        return float(rng.choice([1e-6, 1e6])) * amp / tau
    if name == "transport_delay":
        return float(rng.choice([0.0, 0.9 * n * dt]))
    if name == "extra_pole":
        return float(rng.choice([1e-6, 50.0])) * tau
    if name == "offset":
        return float(rng.choice([-1.0, 1.0])) * 1e3 * yr
    if name == "gain_error":
        return float(rng.choice([1e-3, 1e3]))
    if name == "gain_curve":
        return (0.49, amp)
    if name == "periodic":
        return (0.5 / dt, 0.5 * yr, (0.0, 0.0, 0.0))
    if name == "drift":
        return (10.0 * yr, 0.1 * n * dt)
    if name == "commutator_ripple":      # as large as the output, at the sampling rate
        return (float(rng.choice([0.0, 1.0])), 0.5 / (dt * yr), 0.0)
    raise ValueError(name)


def stress_case(seed: int, pair: tuple[str, str], quantised: bool, jitter: bool, edge: bool,
                n: int = 800) -> StressCase:
    """One record: the plant of :func:`independent.physics_case`'s kind, the two effects of
    ``pair`` (drawn as the battery draws them, or at an edge of their range), an output offset
    and gain the model does not know, optionally read through a coarse quantiser and on a
    jittered time base with missing samples."""
    rng = np.random.default_rng([seed, phys.ALL.index(pair[0]), phys.ALL.index(pair[1]),
                                 int(quantised), int(jitter), int(edge)])
    order = 1 + int(rng.integers(0, 3))
    tau = float(rng.uniform(0.5, 2.0))
    dt = tau / 40.0
    num, den = phys._plant(rng, order, tau)
    u0 = 0.0 if rng.random() < 0.5 else float(rng.uniform(-1.0, 1.0))
    y0 = float(rng.uniform(-2.0, 2.0))
    amp = float(rng.uniform(0.5, 5.0))
    u = (phys._staircase if rng.random() < 0.5 else phys._prbs)(rng, n, dt, tau, u0, amp)
    t = phys._time_base(rng, n, dt, jitter)
    plain = phys._simulate(num, den, t, u, u0, y0, dt, {}, rng, 0.0)
    yr = float(np.ptp(plain)) or 1.0
    eff = {}
    for name in pair:
        draw = _edge if edge and rng.random() < 0.5 else None
        eff[name] = (draw(rng, name, u, u0, amp, tau, yr, dt, n) if draw else
                     phys._draw(rng, name, u, u0, amp, tau, yr, dt))
    sigma = float(rng.uniform(0.001, 0.01)) * yr
    if quantised:
        eff["quantization"] = (float(rng.uniform(5.0, 40.0)) * sigma, y0)
    y = phys._simulate(num, den, t, u, u0, y0, dt, eff, rng, sigma)
    y = y0 + float(rng.uniform(0.5, 2.0)) * (y - y0) + float(rng.uniform(-0.2, 0.2)) * yr
    if jitter:
        keep = rng.random(n) > 0.02
        keep[:3] = True
        t, u, y = t[keep], u[keep], y[keep]
    tag = f"{'+'.join(pair)}{'-q' if quantised else ''}{'-jit' if jitter else ''}" \
          f"{'-edge' if edge else ''}"
    return StressCase(f"stress-{tag}-{seed}", {"num": list(map(float, num)),
                                              "den": list(map(float, den)), "u0": u0,
                                              "y0": y0}, t, u, y)


def stress_cases(seed: int, count: int | None = None, n: int = 800) -> list[StressCase]:
    """``count`` records (all combinations when None: 66 pairs x 2 x 2 x 2 = 528) in a
    seeded random order, so any prefix samples the whole space."""
    combos = [(p, q, j, e) for p in itertools.combinations(EFFECTS, 2)
              for q in (False, True) for j in (False, True) for e in (False, True)]
    order = np.random.default_rng(seed).permutation(len(combos))
    if count is not None:
        order = order[:count]
    return [stress_case(seed, *combos[i], n=n) for i in order]


def run_case(case: StressCase, **kw) -> str:
    """"answered", "refused: <message>" or "internal: <exception>" for one record."""
    from labkit.discrepancy import DiscrepancyError, diagnose

    try:
        with np.errstate(all="ignore"):
            diagnose(case.model, case.t, case.u, case.y, **kw)
    except DiscrepancyError as exc:
        return f"refused: {exc}"
    except Exception as exc:  # noqa: BLE001 - what the property counts
        return f"internal: {type(exc).__name__}: {exc}"
    return "answered"
