"""The library of candidate missing effects: physical augmentations of a nominal LTI model.

Each effect is one physical mechanism with its own parameters, inserted at its place in the
signal chain of the augmented model (see :mod:`labkit.discrepancy.simulate`)::

    u -> rate_limit -> saturation -> backlash -> (u - u0) -> dead_zone -> transport_delay
      -> g * G(a s) * 1/(tau_2 s + 1) [extra_pole] -> + y0 + offset -> quantization -> y

``g`` (gain) and ``a`` (time scale) are the re-calibration of the nominal model, fitted jointly
with every candidate within a tolerance; ``gain_error`` is the candidate that lets ``g`` leave
that tolerance. Parameters are searched in *normalised* units (input widths relative to the
input amplitude, times relative to the model's dominant time constant) so one optimiser
setting serves every plant; :meth:`Effect.physical` converts them to the units the report
prints (input units, seconds, output units).

The input nonlinearities are the ones the motor handout (seed 001, experiments 4.1-4.2: the
linear region and its dead zone) and the amplifier (gain -5 saturating at +/-15 V) describe;
the transport delay is the dead time of the thermal plant (seed 003 eq 3, 5 s); the extra pole
is the pole the 2nd-order equivalent of seed 000 (eq 12) leaves out of the 3rd-order product of
the blocks (eq 13); quantisation is the ADC's (seed 002: 10/12/16 bits).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Every name ``diagnose`` can answer, in the contract's order.
EFFECT_NAMES = ("none", "dead_zone", "saturation", "backlash", "rate_limit",
                "transport_delay", "extra_pole", "quantization", "offset", "gain_error")

#: Order in which input-side effects are applied (command -> actuator -> mechanism).
INPUT_ORDER = ("rate_limit", "saturation", "backlash", "dead_zone", "transport_delay")


@dataclass(frozen=True)
class Scales:
    """Scales of one record and model used to normalise the effect parameters."""

    u0: float
    u_min: float
    u_max: float
    u_amp: float      # max |u - u0| (> 0)
    u_range: float    # max u - min u (> 0)
    dt: float
    tau: float        # dominant time constant of the nominal model [s]
    duration: float   # record length [s]
    y_range: float

    @classmethod
    def of(cls, u: np.ndarray, y: np.ndarray, u0: float, dt: float, tau: float) -> "Scales":
        u_min, u_max = float(np.min(u)), float(np.max(u))
        amp = float(np.max(np.abs(u - u0)))
        rng = u_max - u_min
        tiny = 1e-12 * max(1.0, abs(u0))
        yr = float(np.ptp(y))
        return cls(u0=u0, u_min=u_min, u_max=u_max, u_amp=max(amp, tiny),
                   u_range=max(rng, tiny), dt=dt, tau=tau, duration=dt * (u.size - 1),
                   y_range=yr if yr > 0 else 1.0)


# --------------------------------------------------------------------------- transforms
def dead_zone(v: np.ndarray, width: float) -> np.ndarray:
    """Symmetric dead zone of half-width ``width`` on the input deviation ``v = u - u0``:
    nothing passes for |v| <= width, the rest passes shifted by ``width`` (Coulomb friction
    of the motor, seed 001 exp. 4.1)."""
    return np.sign(v) * np.maximum(np.abs(v) - width, 0.0)


def saturation(u: np.ndarray, lower: float, upper: float) -> np.ndarray:
    """Clip the absolute input to [lower, upper] (asymmetric limits allowed)."""
    return np.clip(u, lower, upper)


def _runs(u: np.ndarray):
    """Start indices and values of the runs of equal consecutive samples."""
    change = np.flatnonzero(np.diff(u) != 0.0) + 1
    starts = np.concatenate(([0], change))
    return starts, u[starts]


def backlash(u: np.ndarray, width: float) -> np.ndarray:
    """Backlash (play) of total width ``width``: the output follows the input only after the
    input has crossed the play; it starts centred on ``u[0]``. The output changes only when
    the input does, so the loop runs over the runs of constant input (few for steps/PRBS)."""
    starts, vals = _runs(u)
    half = 0.5 * width
    out = []
    pos = float(vals[0])
    for x in vals.tolist():
        if x - pos > half:
            pos = x - half
        elif pos - x > half:
            pos = x + half
        out.append(pos)
    lengths = np.diff(np.concatenate((starts, [u.size])))
    return np.repeat(np.asarray(out), lengths)


def rate_limit(u: np.ndarray, rate: float, dt: float, h: np.ndarray | None = None) -> np.ndarray:
    """Slew-rate limit: the applied input moves towards the command at most ``rate`` units/s
    (a per-sample step of ``rate*dt``, or ``rate*h[k]`` over a record's actual intervals
    ``h``); it starts at ``u[0]``."""
    step = rate * dt
    starts, vals = _runs(u)
    if h is not None:                    # irregular time base: rate * elapsed time
        tk = np.cumsum(h) - h                                   # time of sample k
        edges = np.concatenate(([-float(h[0])], tk[:-1]))       # time of sample k - 1
        lengths = np.diff(np.concatenate((starts, [u.size])))
        pieces = []
        pos = float(u[0])
        for s0, x, n in zip(starts.tolist(), vals.tolist(), lengths.tolist()):
            d = x - pos
            if d == 0.0:
                pieces.append(np.full(n, pos))
                continue
            el = rate * (tk[s0:s0 + n] - edges[s0])
            seg = pos + np.sign(d) * np.minimum(el, abs(d))
            pieces.append(seg)
            pos = float(seg[-1])
        return np.concatenate(pieces)
    if vals.size > u.size // 8:          # ramps, noise: one tight scalar loop
        out = np.empty(u.size)
        pos = float(u[0])
        for i, x in enumerate(u.tolist()):
            d = x - pos
            pos = x if -step <= d <= step else (pos + step if d > 0 else pos - step)
            out[i] = pos
        return out
    # steps/PRBS: within a run of constant command the output ramps linearly, then holds
    lengths = np.diff(np.concatenate((starts, [u.size])))
    pieces = []
    pos = float(u[0])
    for x, n in zip(vals.tolist(), lengths.tolist()):
        d = x - pos
        k = np.arange(1, n + 1) * step if d != 0.0 else None
        if k is None:
            pieces.append(np.full(n, pos))
            continue
        seg = pos + np.sign(d) * np.minimum(k, abs(d))
        pieces.append(seg)
        pos = float(seg[-1])
    return np.concatenate(pieces)


def transport_delay(v: np.ndarray, delay: float, dt: float,
                    h: np.ndarray | None = None) -> np.ndarray:
    """Delay the input deviation by ``delay`` seconds; before the record starts the input sat
    at the operating point (zero deviation). Each sample becomes the mean of the delayed held
    input over its interval (on a uniform grid: linear interpolation between two samples,
    which keeps the delay a smooth fit parameter); ``h``: the record's actual intervals."""
    if delay <= 0.0:
        return v
    if h is not None:                   # irregular: the mean of v_held(t - delay) over [t_k, t_k+1)
        edges = np.concatenate(([0.0], np.cumsum(h)))
        area = np.concatenate(([0.0], np.cumsum(v * h)))
        lo = np.interp(edges[:-1] - delay, edges, area, left=0.0)
        hi = np.interp(edges[1:] - delay, edges, area, left=0.0)
        return (hi - lo) / h
    q = delay / dt
    if abs(q - round(q)) < 1e-9:      # a whole number of samples (up to round-off)
        q = float(round(q))
    n = int(math.floor(q))
    f = q - n
    if n >= v.size:
        return np.zeros_like(v)
    pad = np.concatenate((np.zeros(n + 1), v))
    a = pad[1:v.size + 1]          # v[k - n]
    b = pad[0:v.size]              # v[k - n - 1]
    return (1.0 - f) * a + f * b


def quantize(y: np.ndarray, step: float, origin: float, noise: float = 0.0) -> np.ndarray:
    """Round the output to the grid ``origin + k*step`` (an ADC or a digital sensor).

    ``noise``: the RMS of the white noise *before* the quantiser; then the result is the
    expected reading ``E[Q(y + n)]`` (the noise dithers the quantiser: with noise of a fifth
    of a step or more, rounding the prediction would be a worse guess than the mean)."""
    if noise <= 0.05 * step:
        return origin + step * np.round((y - origin) / step)
    from scipy.special import ndtr

    x = (np.asarray(y, float) - origin) / step
    m = np.round(x)
    s = noise / step
    width = int(math.ceil(4.0 * s)) + 1
    out = np.zeros_like(x)
    for k in range(-width, width + 1):
        lvl = m + k
        p = ndtr((lvl + 0.5 - x) / s) - ndtr((lvl - 0.5 - x) / s)
        out += p * lvl
    return origin + step * out


def estimate_quantization(y: np.ndarray) -> tuple[float, float] | None:
    """The (step, origin) of the grid the measured output sits on, or None when the output
    does not repeat a small set of levels (no visible quantisation)."""
    y = np.asarray(y, float)
    levels = np.unique(y)
    if levels.size < 3 or levels.size > 0.5 * y.size:
        return None
    d = np.diff(levels)
    dmin = float(d.min())
    if dmin <= 0.0:
        return None
    q = float(np.median(d[d < 1.5 * dmin]))
    k = np.round(d / q)
    if np.any(k < 1) or float(np.max(np.abs(d - k * q))) > 0.15 * q:
        return None
    q = float(np.sum(d) / np.sum(k))
    origin = float(levels[0])
    resid = (y - origin) - q * np.round((y - origin) / q)
    if float(np.sqrt(np.mean(resid ** 2))) > 0.05 * q:
        return None
    origin += float(np.mean(resid))
    return q, origin


# --------------------------------------------------------------------------- the library
@dataclass(frozen=True)
class Effect:
    """One candidate: its parameters (normalised search bounds and start grid) and how they
    map to physical values."""

    name: str
    params: tuple[str, ...]          # physical parameter names (what the report prints)
    lower: tuple[float, ...]         # normalised bounds
    upper: tuple[float, ...]
    grid: tuple[tuple[float, ...], ...]  # normalised starting points
    what: str                        # one line of physics

    @property
    def n_params(self) -> int:
        return len(self.params)

    def physical(self, x, sc: Scales) -> dict[str, float]:
        """Normalised search vector -> named physical parameters."""
        x = [float(v) for v in x]
        n = self.name
        if n == "dead_zone":
            return {"width": x[0] * sc.u_amp}
        if n == "saturation":       # a limit the input never reaches is reported as +/-inf
            du, dl = sc.u_max - sc.u0, sc.u0 - sc.u_min
            up = sc.u0 + x[0] * du if (du > 0 and x[0] < 0.999) else math.inf
            lo = sc.u0 - x[1] * dl if (dl > 0 and x[1] < 0.999) else -math.inf
            return {"lower": lo, "upper": up}
        if n == "backlash":
            return {"width": x[0] * sc.u_range}
        if n == "rate_limit":
            return {"rate": sc.u_range / (math.exp(x[0]) * sc.tau)}
        if n == "transport_delay":
            return {"delay": x[0] * sc.tau}
        if n == "extra_pole":
            return {"tau": x[0] * sc.tau}
        return {}

    def normalised(self, p: dict[str, float], sc: Scales) -> list[float]:
        """Inverse of :meth:`physical` (to start a fit from known physical values)."""
        n = self.name
        if n == "dead_zone":
            return [p["width"] / sc.u_amp]
        if n == "saturation":
            du, dl = sc.u_max - sc.u0, sc.u0 - sc.u_min
            return [min((p["upper"] - sc.u0) / du, 1.0) if du > 0 else 1.0,
                    min((sc.u0 - p["lower"]) / dl, 1.0) if dl > 0 else 1.0]
        if n == "backlash":
            return [p["width"] / sc.u_range]
        if n == "rate_limit":
            return [math.log(sc.u_range / (p["rate"] * sc.tau))]
        if n == "transport_delay":
            return [p["delay"] / sc.tau]
        if n == "extra_pole":
            return [p["tau"] / sc.tau]
        return []

    def bounds(self, sc: Scales) -> tuple[list[float], list[float]]:
        lo, hi = list(self.lower), list(self.upper)
        if self.name in ("transport_delay", "extra_pole"):   # at most a quarter of the record
            hi[0] = min(hi[0], 0.25 * sc.duration / sc.tau)
        return lo, hi


_SAT_GRID = tuple((h, l) for h in (0.35, 0.55, 0.75, 0.9, 1.0) for l in (0.35, 0.55, 0.75, 0.9, 1.0))

LIBRARY: dict[str, Effect] = {e.name: e for e in (
    Effect("dead_zone", ("width",), (0.0,), (0.9,),
           ((0.03,), (0.08,), (0.15,), (0.25,), (0.4,), (0.6,)),
           "no output for small inputs (static friction, amplifier threshold)"),
    Effect("saturation", ("lower", "upper"), (0.05, 0.05), (1.0, 1.0), _SAT_GRID,
           "the actuator cannot deliver more than its limits"),
    Effect("backlash", ("width",), (0.0,), (0.6,),
           ((0.02,), (0.05,), (0.1,), (0.2,), (0.35,)),
           "play in a gear or linkage: after a reversal the input must cross the play"),
    Effect("rate_limit", ("rate",), (math.log(0.002),), (math.log(50.0),),
           tuple((math.log(v),) for v in (0.02, 0.05, 0.12, 0.3, 0.7, 1.5, 3.0, 7.0, 15.0)),
           "the actuator slews at a limited rate"),
    Effect("transport_delay", ("delay",), (0.0,), (1.5,),
           ((0.01,), (0.03,), (0.07,), (0.15,), (0.3,), (0.5,), (0.8,)),
           "a dead time between input and output"),
    Effect("extra_pole", ("tau",), (0.0,), (1.5,),
           ((0.01,), (0.03,), (0.07,), (0.15,), (0.3,), (0.5,), (0.8,)),
           "a first-order lag in series (an unmodelled pole: sensor, filter, second block)"),
    Effect("quantization", ("step", "origin"), (), (), (),
           "the output is read through a quantiser (ADC or digital sensor)"),
    Effect("offset", ("offset",), (), (), (),
           "a constant output offset (sensor calibration, operating point)"),
    Effect("gain_error", ("gain_factor",), (), (), (),
           "the static gain is off by more than the re-calibration tolerance"),
)}


def apply_input_effects(u: np.ndarray, u0: float, dt: float,
                        effects: dict[str, dict[str, float]],
                        h: np.ndarray | None = None) -> np.ndarray:
    """Apply the input-side effects present in ``effects`` (in :data:`INPUT_ORDER`) to the
    absolute input ``u``; return the input *deviation* the linear part sees. ``h``: the
    record's actual sample intervals when they are not uniform (``dt`` otherwise)."""
    x = u
    if "rate_limit" in effects:
        x = rate_limit(x, effects["rate_limit"]["rate"], dt, h)
    if "saturation" in effects:
        p = effects["saturation"]
        x = saturation(x, p["lower"], p["upper"])
    if "backlash" in effects:
        x = backlash(x, effects["backlash"]["width"])
    v = x - u0
    if "dead_zone" in effects:
        v = dead_zone(v, effects["dead_zone"]["width"])
    if "transport_delay" in effects:
        v = transport_delay(v, effects["transport_delay"]["delay"], dt, h)
    return v
