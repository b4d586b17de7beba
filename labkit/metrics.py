"""Figures of merit of a step response, computed from the data (seed 000 eqs 4-5).

``step_metrics(t, y, t0)`` works on measured records: noisy, 8-bit quantised, with a
pre-trigger segment. ``model_step_metrics(sys)`` does the same for a python-control model on
a fine grid (initial and final values from the DC gain, not from the record).

Baseline convention
-------------------
All levels are measured, not assumed:

- ``y0`` is the mean of the pre-step segment ``t < t0`` (at least ``MIN_PRE`` samples); when
  the record has no pre-step segment, the first sample is used and ``y0_source`` says so,
  provided it is taken at the step (within two samples of t0): a record that starts later
  (a zoomed window) is refused unless ``y0`` is given.
- ``yinf`` is the mean of the settled tail (the last ``tail`` fraction of the record, 10 % by
  default): averaging hundreds of samples makes it robust to 8-bit quantisation and noise.

The seed's hand-read values (seed 000 sections 2.2-2.3, table 1) take the *input* level
``v0 = 1.00 V`` as the initial value (and ``V0 = 0`` for eq 13's simulation, i.e. a unit
step from zero). A real plant settles a few mV away from its input (op-amp offsets), so the
two conventions differ by a few percent in overshoot. Pass ``y0=1.0`` (and/or ``yinf=``) to
reproduce the seed's convention.

Definitions (times in seconds from t0; r = (y - y0) / (yinf - y0), so falling steps work):

- ``rise_time``: 10-90 % (eq 4). t90 is the first sample with r >= 0.9; t10 is the last
  crossing of 0.1 *before* t90, so noise around the 10 % level before the transient does
  not count. Both interpolated linearly between samples.
- ``delay_time``: 50 % crossing (last crossing before t90), interpolated.
- ``peak``, ``peak_time``: the extreme of y after t0, refined by a least-squares cubic over
  +/- 20 % of the peak time around it (noise and quantisation flatten the raw maximum).
- ``overshoot``: ``100 (peak - yinf) / (yinf - y0)`` percent, 0 when the peak does not
  exceed yinf. A record whose peak is more than ``MAX_EXCURSION`` steps from y0 (it
  returns towards y0: a pulse) is refused.
- ``settling_time``: the last time ``|r - 1| > band`` (eq 5), interpolated to the band
  edge; ``nan`` when the record ends outside the band (``settled`` is False).

Only numpy is imported here, so ``python -m labkit metrics`` starts fast.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from labkit import LabkitError
from labkit.i18n import N_, _

#: Fewest pre-step samples used as the initial level.
MIN_PRE = 5


class MetricsError(LabkitError):
    """The record cannot give step metrics (no step, too short, bad arrays)."""


@dataclass
class StepMetrics:
    """Figures of merit of one step response (times in seconds from ``t0``)."""

    y0: float
    yinf: float
    rise_time: float
    delay_time: float
    peak_time: float
    peak: float
    overshoot: float
    settling_time: float
    band: float = 0.05
    t0: float = 0.0
    settled: bool = True
    y0_source: str = N_("pre-step mean")

    def as_dict(self) -> dict:
        """Plain dict; NaN becomes None (valid JSON)."""
        out = asdict(self)
        for k, v in out.items():
            if isinstance(v, float) and not math.isfinite(v):
                out[k] = None
        return out

    def summary(self, unit: str = "V") -> str:
        """One line per figure (fixed format, stable in notebooks); each time in the unit
        that suits it (:func:`format_time`: us below 1 ms, ms below 10 s, s above)."""
        ms = format_time
        lines = [
            f"y0            {self.y0:9.4f} {unit}  ({_(self.y0_source)})",
            _("yinf          {yinf:9.4f} {unit}").format(yinf=self.yinf, unit=unit),
            _("rise 10-90%   {ms_self_rise_time}").format(ms_self_rise_time=ms(self.rise_time)),
            _(
                    "delay 50%     {ms_self_delay_time}").format(
                    ms_self_delay_time=ms(self.delay_time)),
            _(
                    "peak          {peak:9.4f} {unit} at {ms_self_peak_time}").format(
                    peak=self.peak, unit=unit, ms_self_peak_time=ms(self.peak_time)),
            _("overshoot     {overshoot:9.3f} %").format(overshoot=self.overshoot),
            _(
                    "settling {value0:g}%   {ms_self_settling_time}").format(
                    value0=100 * self.band, ms_self_settling_time=ms(self.settling_time)),
        ]
        return "\n".join(lines)


def format_time(x: float) -> str:
    """A duration [s] with its unit chosen by magnitude: ``" 85.000 us"`` below 1 ms,
    ``"415.922 ms"`` below 10 s, ``"415.922 s"`` from 10 s on; ``"   n/a"`` for NaN."""
    if not math.isfinite(x):
        return "   n/a"
    mag = abs(x)
    if mag >= 10.0:
        return f"{x:7.3f} s"
    if mag >= 1e-3 or mag == 0.0:
        return f"{1e3 * x:7.3f} ms"
    return f"{1e6 * x:7.3f} us"


def _crossing_before(tt: np.ndarray, r: np.ndarray, level: float, k_end: int) -> float:
    """Time where r crosses ``level`` upwards for the last time before index k_end
    (r[k_end] >= level), interpolated."""
    below = np.flatnonzero(r[:k_end] < level)
    if below.size == 0:
        return float(tt[0])
    k = int(below[-1])
    r0, r1 = r[k], r[k + 1]
    frac = 0.0 if r1 == r0 else (level - r0) / (r1 - r0)
    return float(tt[k] + frac * (tt[k + 1] - tt[k]))


def _refine_peak(tt: np.ndarray, yy: np.ndarray, k: int, sign: float, half: float):
    """Extremum of a least-squares cubic over the samples within +/- ``half`` seconds of
    the raw extreme (at least 2 samples each side). A cubic follows the asymmetric top of a
    decaying oscillation, so a wide window (which averages the noise and the flat top of a
    quantised record) does not bias the peak time. Quantised records have flat tops, so the
    window is moved towards the extremum (up to four times) until it falls inside."""
    n = yy.size
    tc = float(tt[k])
    for _unused in range(4):
        kc = int(np.clip(np.searchsorted(tt, tc), 2, n - 3))
        lo = int(np.searchsorted(tt, tc - half, side="left"))
        hi = int(np.searchsorted(tt, tc + half, side="right"))
        lo, hi = max(min(lo, kc - 2), 0), min(max(hi, kc + 3), n)
        if hi - lo < 5:
            break
        x = tt[lo:hi] - tc
        scale = max(abs(x).max(), 1e-300)
        c = np.polyfit(x / scale, yy[lo:hi], 3)
        d1 = np.polyder(c)
        roots = [r.real for r in np.roots(d1) if abs(r.imag) < 1e-12]
        roots = [r for r in roots if sign * np.polyval(np.polyder(d1), r) < 0]
        if not roots:
            break
        xv = min(roots, key=abs)
        if x[0] / scale <= xv <= x[-1] / scale:
            return float(tc + xv * scale), float(np.polyval(c, xv))
        tc_new = float(tc + np.clip(xv, x[0] / scale, x[-1] / scale) * scale)
        if tc_new == tc:
            break
        tc = tc_new
    return float(tt[k]), float(yy[k])


#: Largest peak excursion of a step response, in steps (an overshoot of 900 %); a record
#: that goes further than this before it ends returns towards its initial level.
MAX_EXCURSION = 10.0


def _check_not_a_pulse(tt: np.ndarray, yy: np.ndarray, y0: float, yinf: float) -> None:
    """MetricsError when the response returns towards its initial level (a pulse: the input
    stepped back down), which would give an overshoot of thousands of percent."""
    k = int(np.argmax(np.abs(yy - y0)))
    ratio = abs(yy[k] - y0) / abs(yinf - y0)
    if ratio > MAX_EXCURSION:
        raise MetricsError(
            _(
                    "not a step response: the output moves {yy_k_y0:.6g} from its initial level "
                    "{y0:.6g} ({format_time_tt_k_strip} after t0) but ends only {yinf_y0:.6g} "
                    "from it, {ratio:.0f}x less: it returns towards the initial level (a pulse, "
                    "or the input stepped back); measure a record that ends on the step's plateau").format(
                    yy_k_y0=yy[k] - y0, y0=y0, format_time_tt_k_strip=format_time(tt[k]).strip(), yinf_y0=yinf - y0, ratio=ratio))


def step_metrics(t, y, t0: float = 0.0, band: float = 0.05, *, y0: float | None = None,
                 yinf: float | None = None, tail: float = 0.1,
                 peak_window: float = 0.2) -> StepMetrics:
    """Figures of merit of the step applied at ``t0`` (see the module docstring).

    ``t``, ``y``: sample times [s] (increasing) and the response. ``band``: settling band
    (0.05 for 5 %, 0.02 for 2 %). ``y0``/``yinf`` override the measured levels (the seed's
    convention is ``y0 = 1.00`` V). ``tail``: fraction of the record averaged for yinf.
    ``peak_window``: half-width of the cubic fitted around the raw peak, as a fraction of
    the raw peak time (0 uses the 5 samples around it: right for noise-free model grids).
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or y.shape != t.shape:
        raise MetricsError(_(
                "t and y must be 1-D arrays of the same length, got shapes {t_shape} and {y_shape}").format(
                t_shape=t.shape, y_shape=y.shape))
    for name, v in (("t0", t0), ("y0", y0), ("yinf", yinf)):
        if v is not None and not (isinstance(v, (int, float, np.floating))
                                  and math.isfinite(v)):
            raise MetricsError(_(
                    "{name} must be a finite number, got {v!r}").format(name=name, v=v))
    if not (0.0 < band < 1.0):
        raise MetricsError(_(
                "band must be in (0, 1) (0.05 for 5 %), got {band!r}").format(band=band))
    if not (0.0 < tail < 0.5):
        raise MetricsError(_("tail must be in (0, 0.5), got {tail!r}").format(tail=tail))
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise MetricsError(_("t and y must not contain NaN or Inf"))
    if t.size > 1 and not np.all(np.diff(t) > 0):
        raise MetricsError(_("t must be strictly increasing"))
    post = t >= t0
    if post.sum() < 10:
        raise MetricsError(
            _(
                    "fewer than 10 samples after the step time t0 = {t0:g} s (record spans "
                    "{t_0:.6g} .. {t_1:.6g} s)").format(t0=t0, t_0=t[0], t_1=t[-1]))
    pre = ~post
    y0_source = N_("given")
    if y0 is None:
        if pre.sum() >= MIN_PRE:
            y0 = float(np.mean(y[pre]))
            y0_source = N_("pre-step mean")
        else:
            dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
            if t[post][0] - t0 > 2.0 * dt:
                raise MetricsError(
                    _(
                            "the record starts at t = {t_post_0:.6g} s, {t_post_0_t0:.6g} s after "
                            "the step time t0 = {t0:g} s (a zoomed window?): its first sample is "
                            "not the initial level. Use a capture with a pre-trigger segment (for "
                            "figures of merit of a window, give the initial level: y0=..., --y0 "
                            "of labkit metrics)").format(
                            t_post_0=t[post][0], t_post_0_t0=t[post][0] - t0, t0=t0))
            y0 = float(y[post][0])
            y0_source = N_("first sample (no pre-step segment)")
    tt, yy = t[post] - t0, y[post]
    if yinf is None:
        ntail = max(3, int(round(tail * yy.size)))
        yinf = float(np.mean(yy[-ntail:]))
    step = yinf - y0
    resolution = max(float(np.std(y[pre])) if pre.sum() >= MIN_PRE else 0.0,
                     1e-12 * max(1.0, abs(yinf)))
    if abs(step) <= 3 * resolution:
        raise MetricsError(
            _(
                    "no step in the record: initial level {y0:.6g} and final level {yinf:.6g} "
                    "differ by less than 3x the pre-step noise ({resolution:.3g})").format(
                    y0=y0, yinf=yinf, resolution=resolution))
    sign = 1.0 if step > 0 else -1.0
    r = (yy - y0) / step

    above90 = np.flatnonzero(r >= 0.9)
    if above90.size == 0:
        raise MetricsError(_("the response never reaches 90 % of its final value"))
    k90 = int(above90[0])
    if k90 == 0:
        t90 = float(tt[0])
    else:
        r0, r1 = r[k90 - 1], r[k90]
        t90 = float(tt[k90 - 1] + (0.9 - r0) / (r1 - r0) * (tt[k90] - tt[k90 - 1]))
    t10 = _crossing_before(tt, r, 0.1, k90)
    t50 = _crossing_before(tt, r, 0.5, k90)

    kpk = int(np.argmax(sign * yy))
    tpk, ypk = _refine_peak(tt, yy, kpk, sign, peak_window * max(tt[kpk], 0.0))
    _check_not_a_pulse(tt, yy, y0, yinf)
    overshoot = max(0.0, 100.0 * (ypk - yinf) / step)

    outside = np.flatnonzero(np.abs(r - 1.0) > band)
    settled = True
    if outside.size == 0:
        ts = float(tt[0])
    elif outside[-1] == r.size - 1:
        ts, settled = float("nan"), False
    else:
        k = int(outside[-1])
        e0, e1 = abs(r[k] - 1.0), abs(r[k + 1] - 1.0)
        frac = 0.0 if e0 == e1 else (e0 - band) / (e0 - e1)
        ts = float(tt[k] + frac * (tt[k + 1] - tt[k]))

    return StepMetrics(y0=float(y0), yinf=float(yinf), rise_time=t90 - t10, delay_time=t50,
                       peak_time=tpk, peak=ypk, overshoot=overshoot, settling_time=ts,
                       band=float(band), t0=float(t0), settled=settled, y0_source=y0_source)


def _default_horizon(sys) -> float:
    import numpy as np

    poles = np.atleast_1d(sys.poles())
    re = -np.real(poles)
    if poles.size == 0 or np.any(re <= 0):
        raise MetricsError(_(
                "model {getattr_sys_name!r} is not stable (poles {np_round_poles_6}): it has no "
                "step figures of merit").format(
                getattr_sys_name=getattr(sys, 'name', ''), np_round_poles_6=np.round(poles, 6)))
    return float(12.0 / re.min())


def model_step_metrics(sys, band: float = 0.05, *, u0: float = 0.0, u1: float = 1.0,
                       T: float | None = None, n: int = 20001,
                       delay: float = 0.0) -> StepMetrics:
    """Figures of merit of a python-control model's step from ``u0`` to ``u1`` at t = 0.

    A fine uniform grid (``n`` points over ``T`` seconds; default T = 12 x the slowest time
    constant) and the exact levels ``y0 = G(0) u0``, ``yinf = G(0) u1`` (not the last
    sample, which is how the seed's 15.6 ms / 50.8 ms for eq 13 came out wrong).
    ``delay`` [s] adds a dead time (FOPDT models). Continuous-time SISO models.
    """
    import control as ct

    if not ct.isctime(sys, strict=True):
        raise MetricsError(_("model_step_metrics needs a continuous-time model"))
    T = _default_horizon(sys) if T is None else float(T)
    tgrid = np.linspace(0.0, T, int(n))
    resp = ct.step_response(sys, T=tgrid)
    ystep = np.squeeze(resp.outputs)
    dc = float(np.real(ct.dcgain(sys)))
    y = dc * u0 + (u1 - u0) * ystep
    t = tgrid + float(delay)
    return step_metrics(t, y, t0=0.0, band=band, y0=dc * u0, yinf=dc * u1, peak_window=0.0)
