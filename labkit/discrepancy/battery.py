"""The seeded battery of records with hidden effects (used by the tests and the benchmark).

Each case is a plant (1st, 2nd or 3rd order, random gain, damping and time constants), an
input (a staircase of steps of several amplitudes and both signs, a PRBS around four
levels -- two near u0, one clear of it on each side -- with several amplitudes, or ramps
between levels), one hidden effect from the library
(or ``none``) and white measurement noise of 0.2-0.8 % of the output range. The record is
5000 samples over about 62 dominant time constants.

Tier 1 gives ``diagnose`` the exact nominal model (the plant without the effect); tier 2 a
nominal model off by up to +/-7 % in gain and +/-10 % in time scale, which the workflow must
re-calibrate (there a gain error is not a separate answer, so tier 2 has no ``gain_error``
cases).

Effect sizes are physical and drawn from fixed ranges (relative to the input amplitude, the
dominant time constant tau or the output range): dead zone 10-25 % of max|u - u0|;
saturation at 45-80 % of the input excursion on one or both sides; backlash 6-15 % of the
input range; rate limit letting a typical step take 0.4-1.2 tau (ramps: 30-60 % of the
fastest ramp slope); transport delay and extra pole 10-30 % of tau; output offset 3-10 % of
the output range; gain error 15-35 %; quantisation steps of 20-40 noise standard deviations
(on those cases the noise before the quantiser is 0.2-0.4 % of the range: a staircase must be
visible to be a discrepancy). A hidden effect must change the noise-free output by at least
3 noise standard deviations RMS; a draw that does not is redrawn (an effect below the noise
is not a discrepancy anyone can see).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from labkit.discrepancy.effects import EFFECT_NAMES as _ALL_NAMES, quantize
from labkit.i18n import _

#: The effects of this battery (the library before issue 20; the new effects have their own
#: battery in :mod:`~labkit.discrepancy.independent`, ``kind="new"``).
EFFECT_NAMES = _ALL_NAMES[:10]
from labkit.discrepancy.simulate import AugmentedModel, NominalModel

N_SAMPLES = 5000
SAMPLES_PER_TAU = 80
INPUT_KINDS = ("steps", "prbs", "ramps")


@dataclass
class Case:
    """One battery record: what is hidden, the nominal model given, the data."""

    name: str
    tier: int
    effect: str
    params: dict
    order: int
    input_kind: str
    model: NominalModel          # what diagnose is given
    t: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    noise_std: float = 0.0
    noise_rel: float = 0.0       # noise_std / output range of the plant without the effect
    noise_floor: float = 0.0     # RMS of y minus the true noise-free output


def _plant(rng, order: int, tau: float):
    """(num, den) of a random stable plant whose dominant time constant is ``tau``."""
    k = rng.uniform(0.5, 5.0) * (-1.0 if rng.random() < 0.2 else 1.0)
    if order == 1:
        den = np.array([1.0, 1.0])
    elif order == 2:
        z = rng.uniform(0.35, 1.5)
        den = np.array([1.0, 2.0 * z, 1.0])
    else:
        z = rng.uniform(0.3, 1.0)
        p = rng.uniform(0.15, 3.0)
        den = np.polymul([1.0, 2.0 * z, 1.0], [1.0 / p, 1.0])
    slow = float(np.min(np.abs(np.roots(den).real)))
    # rescale time so the slowest pole is at -1/tau: s -> s*tau*slow
    a = tau * slow
    den = den * a ** np.arange(den.size - 1, -1, -1)
    den = den / den[-1]
    return np.array([k]), den


def _input(rng, kind: str, n: int, dt: float, tau: float, u0: float, amp: float):
    t = np.arange(n) * dt
    if kind == "steps":
        u = np.empty(n)
        i, last = 0, u0
        while i < n:
            seg = int(rng.uniform(3.0, 6.0) * tau / dt)
            while True:
                lvl = u0 + amp * rng.uniform(-1.0, 1.0)
                if abs(lvl - last) > 0.15 * amp:
                    break
            if i == 0:
                lvl = u0          # start at rest, as the model does
                seg = int(1.0 * tau / dt)
            u[i:i + seg] = lvl
            last = lvl
            i += seg
        return t, u
    if kind == "prbs":
        u = np.empty(n)
        hold = max(int(rng.uniform(0.5, 1.0) * tau / dt), 2)
        nseg = 4
        seglen = n // nseg
        sign = 1.0
        # segment means: two clear of u0 (one each side), two near it, in random order, so
        # the record tells a dead zone (around u0) from a backlash (at every reversal)
        means = rng.permutation([-0.5, -0.05, 0.05, 0.5]) * rng.uniform(0.8, 1.2, nseg)
        for j in range(nseg):
            m = u0 + amp * means[j]
            a = amp * rng.uniform(0.15, 0.35)
            for i in range(j * seglen, n if j == nseg - 1 else (j + 1) * seglen, hold):
                if rng.random() < 0.5:
                    sign = -sign
                u[i:i + hold] = m + sign * a
        u[: int(tau / dt)] = u0
        return t, u
    # ramps between random levels, with holds
    knots_t, knots_u = [0.0, tau], [u0, u0]
    last = u0
    while knots_t[-1] < t[-1]:
        while True:
            lvl = u0 + amp * rng.uniform(-1.0, 1.0)
            if abs(lvl - last) > 0.2 * amp:
                break
        tr = knots_t[-1] + rng.uniform(1.0, 3.0) * tau
        th = tr + rng.uniform(1.0, 3.0) * tau
        knots_t += [tr, th]
        knots_u += [lvl, lvl]
        last = lvl
    return t, np.interp(t, knots_t, knots_u)


def _draw_effect(rng, effect: str, u, u0, dt, tau, y_range, sigma, kind):
    if effect == "dead_zone":
        return {"width": rng.uniform(0.10, 0.25) * float(np.max(np.abs(u - u0)))}
    if effect == "saturation":
        up_room, lo_room = float(np.max(u) - u0), float(u0 - np.min(u))
        p = {"lower": -math.inf, "upper": math.inf}
        sides = rng.choice(["upper", "lower", "both"])
        if sides in ("upper", "both") and up_room > 0:
            p["upper"] = u0 + rng.uniform(0.45, 0.8) * up_room
        if (sides in ("lower", "both") or p["upper"] == math.inf) and lo_room > 0:
            p["lower"] = u0 - rng.uniform(0.45, 0.8) * lo_room
        return p
    if effect == "backlash":
        return {"width": rng.uniform(0.06, 0.15) * float(np.ptp(u))}
    if effect == "rate_limit":
        du = np.abs(np.diff(u))
        if kind == "ramps":
            return {"rate": rng.uniform(0.3, 0.6) * float(du.max()) / dt}
        typical = float(np.median(du[du > 1e-9 * np.ptp(u)]))
        return {"rate": typical / (rng.uniform(0.4, 1.2) * tau)}
    if effect == "transport_delay":
        return {"delay": rng.uniform(0.10, 0.30) * tau}
    if effect == "extra_pole":
        return {"tau": rng.uniform(0.10, 0.30) * tau}
    if effect == "quantization":
        return {"step": rng.uniform(20.0, 40.0) * sigma, "origin": rng.uniform(0.0, 1.0)}
    if effect == "offset":
        return {"offset": rng.choice([-1.0, 1.0]) * rng.uniform(0.03, 0.10) * y_range}
    if effect == "gain_error":
        return {"gain_factor": 1.0 + rng.choice([-1.0, 1.0]) * rng.uniform(0.15, 0.35)}
    return {}


def make_case(seed: int, tier: int, effect: str, index: int, n: int = N_SAMPLES) -> Case:
    """One seeded case (deterministic in ``seed``, ``tier``, ``effect`` and ``index``)."""
    if effect not in EFFECT_NAMES:
        raise ValueError(_("unknown effect {effect!r}").format(effect=effect))
    code = EFFECT_NAMES.index(effect)
    rng = np.random.default_rng([seed, tier, code, index])
    order = 1 + index % 3
    # every effect meets every input kind within its first 3 cases and every order with
    # every kind over its first 9 (6 cases: 6 distinct (order, kind) pairs, each kind twice)
    kind = INPUT_KINDS[(index + index // 3 + code) % 3]
    tau = float(rng.uniform(0.5, 2.0))
    dt = tau / SAMPLES_PER_TAU
    num, den = _plant(rng, order, tau)
    u0 = 0.0 if rng.random() < 0.6 else float(rng.uniform(-1.0, 1.0))
    y0 = float(rng.uniform(-2.0, 2.0))
    amp = float(rng.uniform(0.5, 5.0))
    t, u = _input(rng, kind, n, dt, tau, u0, amp)
    truth = NominalModel(num, den, u0, y0)
    y_plain = AugmentedModel(truth).simulate_dt(dt, u)
    y_range = float(np.ptp(y_plain))
    rel = rng.uniform(0.002, 0.004) if effect == "quantization" else rng.uniform(0.002, 0.008)
    sigma = rel * y_range
    params, y_clean = {}, y_plain
    for _unused in range(20):
        params = _draw_effect(rng, effect, u, u0, dt, tau, y_range, sigma, kind)
        if effect in ("none", "quantization"):
            break
        y_clean = AugmentedModel(truth, effects={effect: params}).simulate_dt(dt, u)
        if float(np.sqrt(np.mean((y_clean - y_plain) ** 2))) >= 3.0 * sigma:
            break
    noise = sigma * rng.standard_normal(n)
    if effect == "quantization":
        q, o = params["step"], params["origin"] * params["step"] + y0
        params = {"step": q, "origin": o}
        y = quantize(y_plain + noise, q, o)
        y_clean = quantize(y_plain, q, o)
    else:
        y = y_clean + noise
    given = truth
    if tier == 2:
        kg = 1.0 + rng.uniform(-0.07, 0.07)
        a = 1.0 + rng.uniform(-0.10, 0.10)
        given = NominalModel(num * kg, den * a ** np.arange(den.size - 1, -1, -1), u0, y0)
    return Case(name=f"t{tier}-{effect}-{index}", tier=tier, effect=effect, params=params,
                order=order, input_kind=kind, model=given, t=t, u=u, y=y, noise_std=sigma,
                noise_rel=float(rel),
                noise_floor=float(np.sqrt(np.mean((y - y_clean) ** 2))))


def battery(tier: int, seed: int = 7, per_effect: int | None = None, n_none: int = 12,
            n: int = N_SAMPLES) -> list[Case]:
    """The cases of one tier: ``per_effect`` cases of each effect (6 in tier 1, 7 in tier 2)
    and ``n_none`` cases of ``none``; tier 2 leaves out ``gain_error``."""
    if tier not in (1, 2):
        raise ValueError(_("tier must be 1 or 2"))
    per = per_effect or (6 if tier == 1 else 7)
    cases = []
    for effect in EFFECT_NAMES:
        if effect == "gain_error" and tier == 2:
            continue
        count = n_none if effect == "none" else per
        cases += [make_case(seed, tier, effect, i, n) for i in range(count)]
    return cases


def confusion(results: list[tuple[str, str]]) -> tuple[list[str], np.ndarray]:
    """Confusion matrix of (truth, answer) pairs: rows truth, columns answer."""
    names = list(EFFECT_NAMES)
    m = np.zeros((len(names), len(names)), int)
    for truth, got in results:
        m[names.index(truth), names.index(got)] += 1
    return names, m


def format_confusion(names, m) -> str:
    short = {n: n[:6] for n in names}
    head = "truth \\ answer".ljust(16) + " ".join(f"{short[n]:>6}" for n in names)
    rows = [head]
    for i, n in enumerate(names):
        if m[i].sum() == 0:
            continue
        rows.append(f"{n:<16}" + " ".join(f"{v:>6d}" for v in m[i]))
    return "\n".join(rows)
