"""The library of candidate missing effects: physical augmentations of a nominal LTI model.

Each effect is one physical mechanism with its own parameters, inserted at its place in the
signal chain of the augmented model (see :mod:`labkit.discrepancy.simulate`)::

    u -> rate_limit -> saturation -> backlash -> (u - u0) -> dead_zone -> gain_curve
      -> transport_delay -> g * G(a s) * 1/(tau_2 s + 1) [extra_pole]
      -> + y0 + offset + drift + periodic + commutator_ripple -> quantization -> y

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
the blocks (eq 13); quantisation is the ADC's (seed 002: 10/12/16 bits). What real benches
add besides: an operating-point-dependent gain (``gain_curve``: a heater whose losses rise
with temperature, an amplifier that compresses), a periodic disturbance (``periodic``: mains
hum at 50/60 Hz and its harmonics on a scope capture), a slow output drift (``drift``: the
ambient temperature or an amplifier's offset moving over the record) and a tachometer's
commutator ripple (``commutator_ripple``: k segments per revolution give a ripple at
``f = k w / (2 pi)``, its amplitude a fraction of the output; with ``vt = Kt w`` the ripple's
phase is ``2 pi c int (y - y0) dt``, ``c = k / (2 pi Kt)`` cycles per volt-second of the
tachometer's output; seed 001 eq 4.17 and the motor bench's ``tach_ripple``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from labkit.i18n import _

#: Every name ``diagnose`` can answer, in the contract's order.
EFFECT_NAMES = ("none", "dead_zone", "saturation", "backlash", "rate_limit",
                "transport_delay", "extra_pole", "quantization", "offset", "gain_error",
                "gain_curve", "periodic", "drift", "commutator_ripple")

#: Effects that add to the output a term linear in their coefficients (solved in closed
#: form with the gain, like ``offset``): the regressor columns of :func:`output_columns`.
LINEAR_OUTPUT = ("offset", "drift", "periodic", "commutator_ripple")

#: Harmonics of a periodic disturbance that are fitted (mains hum: 50/60 Hz, 100/120, 150/180).
HARMONICS = 3

#: Fewest cycles of a commutator ripple over a record (a few revolutions of a commutator of
#: 8 or more segments): a slower modulation of the output is a gain that moves (``drift``,
#: ``gain_error``, or outside the library), not a ripple.
RIPPLE_MIN_CYCLES = 16.0

#: Order in which input-side effects are applied (command -> actuator -> mechanism).
INPUT_ORDER = ("rate_limit", "saturation", "backlash", "dead_zone", "gain_curve",
               "transport_delay")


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
    y_area: float = 1.0   # integral of |y - y0| over the record [output units x s] (> 0)
    y_peak: float = 1.0   # max |y - y0| (> 0)

    @classmethod
    def of(cls, u: np.ndarray, y: np.ndarray, u0: float, dt: float, tau: float,
           y0: float | None = None) -> "Scales":
        """``y0``: the output's operating point (the first sample when None)."""
        u_min, u_max = float(np.min(u)), float(np.max(u))
        amp = float(np.max(np.abs(u - u0)))
        rng = u_max - u_min
        tiny = 1e-12 * max(1.0, abs(u0))
        yr = float(np.ptp(y))
        dev = np.abs(np.asarray(y, float) - (float(y[0]) if y0 is None else float(y0)))
        area, peak = dt * float(np.sum(dev)), float(np.max(dev))
        return cls(u0=u0, u_min=u_min, u_max=u_max, u_amp=max(amp, tiny),
                   u_range=max(rng, tiny), dt=dt, tau=tau, duration=dt * (u.size - 1),
                   y_range=yr if yr > 0 else 1.0,
                   y_area=area if area > 0 else 1.0, y_peak=peak if peak > 0 else 1.0)


# --------------------------------------------------------------------------- transforms
def dead_zone(v: np.ndarray, width: float) -> np.ndarray:
    """Symmetric dead zone of half-width ``width`` on the input deviation ``v = u - u0``:
    nothing passes for |v| <= width, the rest passes shifted by ``width`` (Coulomb friction
    of the motor, seed 001 exp. 4.1)."""
    return np.sign(v) * np.maximum(np.abs(v) - width, 0.0)


def gain_curve(v: np.ndarray, k: float) -> np.ndarray:
    """A smooth monotone static curve on the input deviation: ``v / (1 + k |v|)``. The
    small-signal gain is 1; at a deviation ``|v|`` it is ``1/(1 + k|v|)^2`` (k > 0: the gain
    falls with amplitude, a heater's losses rising with temperature or an amplifier that
    compresses; k < 0: it rises). Monotone wherever ``1 + k|v| > 0``."""
    return v / (1.0 + k * np.abs(v))


def angle(y_dev: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The integral of the output deviation since the record started (trapezoids on the
    sample times): the shaft angle times ``Kt`` when the output is a tachometer's."""
    y_dev = np.asarray(y_dev, float)
    out = np.zeros(y_dev.size)
    if y_dev.size > 1:
        out[1:] = np.cumsum(0.5 * (y_dev[1:] + y_dev[:-1]) * np.diff(t))
    return out


def output_columns(names, t: np.ndarray, params: dict,
                   s: np.ndarray | None = None) -> tuple[list[str], np.ndarray]:
    """The regressors of the output-side linear effects in ``names`` on the sample times
    ``t``: ``offset`` a constant, ``drift`` the time since the record started (the output
    moves at a constant rate), ``periodic`` the sines and cosines of the first
    :data:`HARMONICS` harmonics of ``params["periodic"]["frequency"]``,
    ``commutator_ripple`` the model's output deviation ``s`` (unit gain) times the sine and
    cosine of ``2 pi c_s int s dt`` (``c_s = params["commutator_ripple"]["cycles_unit_gain"]``:
    the ripple's frequency follows the output, its amplitude is proportional to it).
    Returns (labels, matrix n x m)."""
    cols, labels = [], []
    if "offset" in names:
        cols.append(np.ones(t.size))
        labels.append("offset")
    if "drift" in names:
        cols.append(t - t[0])
        labels.append("drift")
    if "periodic" in names:
        f = params["periodic"]["frequency"]
        for k in range(1, HARMONICS + 1):
            w = 2.0 * math.pi * k * f * (t - t[0])
            cols += [np.sin(w), np.cos(w)]
            labels += [f"sin{k}", f"cos{k}"]
    if "commutator_ripple" in names:
        if s is None:
            raise ValueError(_("commutator_ripple needs the model's output deviation s"))
        w = 2.0 * math.pi * params["commutator_ripple"]["cycles_unit_gain"] * angle(s, t)
        cols += [s * np.sin(w), s * np.cos(w)]
        labels += ["rsin", "rcos"]
    if not cols:
        return [], np.zeros((t.size, 0))
    return labels, np.column_stack(cols)


def output_params(labels, coef, t: np.ndarray, params: dict,
                  gain: float = 1.0) -> dict[str, dict[str, float]]:
    """Physical parameters of the output-side linear effects from their fitted coefficients
    (``offset``: the offset; ``drift``: its rate per second and the total over the record;
    ``periodic``: the frequency, each harmonic's amplitude and the RMS of the disturbance;
    ``commutator_ripple``: the relative amplitude, the cycles per unit of output x second and
    the phase, on the output deviation ``gain x s``)."""
    c = dict(zip(labels, (float(v) for v in coef)))
    out = {}
    if "offset" in c:
        out["offset"] = {"offset": c["offset"]}
    if "drift" in c:
        out["drift"] = {"rate": c["drift"], "total": c["drift"] * float(t[-1] - t[0])}
    if "sin1" in c:
        p = {"frequency": params["periodic"]["frequency"]}
        ms = 0.0
        for k in range(1, HARMONICS + 1):
            a = math.hypot(c[f"sin{k}"], c[f"cos{k}"])
            p[f"amplitude{k}"] = a
            p[f"sin{k}"], p[f"cos{k}"] = c[f"sin{k}"], c[f"cos{k}"]
            ms += 0.5 * a * a
        p["rms"] = math.sqrt(ms)
        out["periodic"] = p
    if "rsin" in c:
        cs = float(params["commutator_ripple"]["cycles_unit_gain"])
        g = float(gain) if gain != 0 and math.isfinite(gain) else 1.0
        phase = math.atan2(c["rcos"], c["rsin"]) + (math.pi if g < 0 else 0.0)
        out["commutator_ripple"] = {
            "amplitude": math.hypot(c["rsin"], c["rcos"]) / abs(g),
            "cycles_per_unit": cs / g, "phase": math.remainder(phase, 2.0 * math.pi),
            "cycles_unit_gain": cs}
    return out


def output_disturbance(t: np.ndarray, effects: dict,
                       y_dev: np.ndarray | None = None) -> np.ndarray:
    """The drift, periodic and commutator-ripple terms of ``effects`` (physical parameters,
    as :func:`output_params` returns them) on the sample times ``t``; the ripple rides on
    the model's output deviation ``y_dev``: ``amplitude y_dev sin(2 pi c int y_dev dt + phase)``
    with ``c`` the ``cycles_per_unit``."""
    out = np.zeros(t.size)
    if "drift" in effects:
        out += effects["drift"]["rate"] * (t - t[0])
    if "periodic" in effects:
        p = effects["periodic"]
        for k in range(1, HARMONICS + 1):
            w = 2.0 * math.pi * k * p["frequency"] * (t - t[0])
            out += p[f"sin{k}"] * np.sin(w) + p[f"cos{k}"] * np.cos(w)
    if "commutator_ripple" in effects:
        if y_dev is None:
            raise ValueError(_("commutator_ripple needs the model's output deviation"))
        p = effects["commutator_ripple"]
        w = 2.0 * math.pi * p["cycles_per_unit"] * angle(y_dev, t) + p.get("phase", 0.0)
        out += p["amplitude"] * y_dev * np.sin(w)
    return out


def ripple_starts(r: np.ndarray, s: np.ndarray, t: np.ndarray, c_lo: float, c_hi: float,
                  k: int = 3) -> list[float]:
    """Candidate ripple rates ``c`` [cycles per unit of ``int s dt``] for a residual ``r``
    and the model's output deviation ``s`` (order analysis): the spectrum of ``r s`` over
    the angle ``int s dt`` instead of time (a line at ``c`` whatever the speed), by
    gridding the samples' angles on a fine uniform grid and an FFT; the ``k`` lines standing
    highest above their neighbourhood in [c_lo, c_hi], each refined on the exact sum."""
    theta = angle(s, t)
    w = np.asarray(r, float) * np.asarray(s, float)
    span = float(np.ptp(theta))
    if not (span > 0 and c_hi > c_lo > 0 and math.isfinite(c_hi)) or w.size < 64:
        return []
    delta = 1.0 / (8.0 * c_hi)
    nb = int(math.ceil(span / delta)) + 2
    if nb > 1 << 20:                        # (nb <= 3.84 n with the bounds of LIBRARY)
        delta = span / float((1 << 20) - 2)
        nb = 1 << 20
    pos = (theta - float(np.min(theta))) / delta
    i0 = np.floor(pos).astype(int)
    fr = pos - i0
    grid = np.bincount(i0, w * (1.0 - fr), minlength=nb + 1)
    grid += np.bincount(i0 + 1, w * fr, minlength=nb + 1)
    nfft = 1 << int(math.ceil(math.log2(2 * grid.size)))
    p = np.abs(np.fft.rfft(grid, nfft)) ** 2
    c = np.arange(p.size) / (nfft * delta)
    ok = (c >= c_lo) & (c <= c_hi)
    if ok.sum() < 8:
        return []
    from scipy.ndimage import median_filter

    base = median_filter(p, size=81, mode="nearest") + 1e-300
    ratio = np.where(ok, p / base, 0.0)
    out: list[float] = []
    dc = 1.0 / (nfft * delta)
    for i in np.argsort(ratio)[::-1]:
        if len(out) >= k or ratio[i] <= 0:
            break
        if any(abs(c[i] - o) < 4.0 * dc for o in out):
            continue
        # refine on the exact (non-uniform) sum around the line
        cc = c[i] + np.linspace(-dc, dc, 41)
        amp = np.abs(np.exp(-2j * math.pi * np.outer(cc, theta)) @ w)
        out.append(float(cc[int(np.argmax(amp))]))
    return out


def periodic_starts(r: np.ndarray, dt: float, duration: float, k: int = 3) -> list[float]:
    """Candidate frequencies [Hz] of a periodic disturbance in a residual ``r`` sampled every
    ``dt``: the ``k`` periodogram lines that stand highest above their neighbourhood (at least
    3 cycles over the record, below 0.45/dt), then mains (50 and 60 Hz) when they fit."""
    n = r.size
    lo_f, hi_f = 3.0 / max(duration, 1e-300), 0.45 / dt
    out = []
    if n >= 64:
        x = (r - np.mean(r)) * np.hanning(n)
        p = np.abs(np.fft.rfft(x)) ** 2
        f = np.fft.rfftfreq(n, dt)
        ok = (f >= lo_f) & (f <= hi_f)
        if ok.sum() > 8:
            from scipy.ndimage import median_filter

            base = median_filter(p, size=41, mode="nearest") + 1e-300
            ratio = np.where(ok, p / base, 0.0)
            for i in np.argsort(ratio)[::-1][:k]:
                if ratio[i] > 0:
                    # refine by the parabola through the line and its neighbours
                    if 0 < i < p.size - 1:
                        a, b, c = np.log(p[i - 1] + 1e-300), np.log(p[i]), np.log(p[i + 1] + 1e-300)
                        den = a - 2 * b + c
                        d = 0.5 * (a - c) / den if den < 0 else 0.0
                    else:
                        d = 0.0
                    out.append(float(f[i] + np.clip(d, -0.5, 0.5) * (f[1] - f[0])))
    for mains in (50.0, 60.0):
        if lo_f <= mains <= hi_f:
            out.append(mains)
    return out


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
        if n == "gain_curve":
            return {"k": x[0] / sc.u_amp, "gain_at_max": 1.0 / (1.0 + x[0]) ** 2}
        if n == "periodic":
            return {"frequency": math.exp(x[0]) / sc.duration}
        if n == "commutator_ripple":     # cycles over the record, at unit gain
            return {"cycles_unit_gain": x[0] / sc.y_area}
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
        if n == "gain_curve":
            return [p["k"] * sc.u_amp]
        if n == "periodic":
            return [math.log(p["frequency"] * sc.duration)]
        if n == "commutator_ripple":
            return [p["cycles_unit_gain"] * sc.y_area]
        return []

    def bounds(self, sc: Scales) -> tuple[list[float], list[float]]:
        lo, hi = list(self.lower), list(self.upper)
        if self.name in ("transport_delay", "extra_pole"):   # at most a quarter of the record
            hi[0] = min(hi[0], 0.25 * sc.duration / sc.tau)
        if self.name == "periodic":                         # 2 cycles .. 0.48 of the rate
            lo[0] = math.log(2.0)
            hi[0] = max(math.log(0.48 * sc.duration / sc.dt), lo[0] + 1e-6)
        if self.name == "commutator_ripple":    # RIPPLE_MIN_CYCLES .. 0.48 of the rate at
            lo[0] = RIPPLE_MIN_CYCLES               # the largest output
            hi[0] = max(0.48 * sc.y_area / (sc.dt * sc.y_peak), lo[0] + 1e-6)
        return lo, hi


_SAT_GRID = tuple((h, l) for h in (0.35, 0.55, 0.75, 0.9, 1.0) for l in (0.35, 0.55, 0.75, 0.9, 1.0))

LIBRARY: dict[str, Effect] = {e.name: e for e in (
    Effect("dead_zone", ("width",), (0.0,), (0.9,),
           ((0.03,), (0.08,), (0.15,), (0.25,), (0.4,), (0.6,)),
           _("no output for small inputs (static friction, amplifier threshold)")),
    Effect("saturation", ("lower", "upper"), (0.05, 0.05), (1.0, 1.0), _SAT_GRID,
           _("the actuator cannot deliver more than its limits")),
    Effect("backlash", ("width",), (0.0,), (0.6,),
           ((0.02,), (0.05,), (0.1,), (0.2,), (0.35,)),
           _("play in a gear or linkage: after a reversal the input must cross the play")),
    Effect("rate_limit", ("rate",), (math.log(0.002),), (math.log(50.0),),
           tuple((math.log(v),) for v in (0.02, 0.05, 0.12, 0.3, 0.7, 1.5, 3.0, 7.0, 15.0)),
           _("the actuator slews at a limited rate")),
    Effect("transport_delay", ("delay",), (0.0,), (1.5,),
           ((0.01,), (0.03,), (0.07,), (0.15,), (0.3,), (0.5,), (0.8,)),
           _("a dead time between input and output")),
    Effect("extra_pole", ("tau",), (0.0,), (1.5,),
           ((0.01,), (0.03,), (0.07,), (0.15,), (0.3,), (0.5,), (0.8,)),
           _("a first-order lag in series (an unmodelled pole: sensor, filter, second block)")),
    Effect("quantization", ("step", "origin"), (), (), (),
           _("the output is read through a quantiser (ADC or digital sensor)")),
    Effect("offset", ("offset",), (), (), (),
           _("a constant output offset (sensor calibration, operating point)")),
    Effect("gain_error", ("gain_factor",), (), (), (),
           _("the static gain is off by more than the re-calibration tolerance")),
    Effect("gain_curve", ("k",), (-0.5,), (4.0,),
           ((-0.3,), (-0.15,), (0.1,), (0.25,), (0.5,), (1.0,), (2.0,)),
           _(
                   "the gain depends on the operating point: a smooth static curve at the input "
                   "(a heater's losses rising with temperature, an amplifier's compression)")),
    # the frequency's starting points come from the residual's periodogram (periodic_starts)
    Effect("periodic", ("frequency",), (math.log(2.0),), (math.log(1e9),), (),
           _(
                   "a periodic disturbance added to the output (mains hum at 50/60 Hz and its "
                   "harmonics)")),
    Effect("drift", ("rate",), (), (), (),
           _(
                   "the output drifts at a constant rate over the record (ambient temperature, an "
                   "amplifier's offset moving)")),
    # the rate's starting points come from the residual's order spectrum (ripple_starts)
    Effect("commutator_ripple", ("amplitude", "cycles_per_unit", "phase"), (RIPPLE_MIN_CYCLES,),
           (1e12,), (),
           _(
                   "a ripple whose frequency and amplitude follow the output (a tachometer's "
                   "commutator: k segments per revolution, f = k w / (2 pi))")),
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
    if "gain_curve" in effects:
        v = gain_curve(v, effects["gain_curve"]["k"])
    if "transport_delay" in effects:
        v = transport_delay(v, effects["transport_delay"]["delay"], dt, h)
    return v
