"""Seed 003's thermal plant: FOPDT from a step, and its PI as written in C (and fixed).

- :func:`fopdt_63` - the graphical method of seed 003 section III.C: gain from the two
  steady levels (eq 2), dead time from the first visible change, time constant from the 63 %
  point (measured after the dead time).
- :func:`fopdt_lsq` - the least-squares FOPDT of ``labkit.identify.fit_step``.
- :class:`Seed003PI` - the C loop of seed 003 section V.A (eq 15, Euler): with
  ``Seed003PI.as_written()`` it keeps the two bugs the errata lists - ``u/k*(255/13)`` is an
  integer division (255/13 = 19, not 19.615: the PWM is scaled 3.1 % low) and the integrator
  is clamped at 0..255 although it is in degC-scaled units (u/k is volts), where the largest
  useful value is 13 V x k = 78; ``Seed003PI.fixed()`` scales by 255/13.0, clamps the
  integrator to the reachable range and adds conditional integration (anti-windup).
- :func:`run_pi_on_bench` - that loop closed on the thermal virtual bench, through its
  10-bit ADC and 8-bit PWM, sample by sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np

from labkit import LabkitError
from labkit.identify import fit_step
from labkit.io.capture import Capture
from labkit.loop import simulate
from labkit.virtual.thermal import ThermalPlant, adc_code, adc_to_degc_seed003, pwm_volts
from labkit.i18n import N_, _


class ThermalError(LabkitError):
    """Bad record or argument for the thermal tools."""


# --------------------------------------------------------------------------------------------
# FOPDT models
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class FOPDT:
    """``y = y0 + k (u - u0) / (tau s + 1) e^{-delay s}`` for a step u0 -> u1 at t0."""

    k: float
    tau: float
    delay: float
    y0: float
    u0: float
    u1: float
    t0: float
    method: str

    def predict(self, t) -> np.ndarray:
        """Step response of the model at times ``t``."""
        t = np.asarray(t, float)
        s = np.clip(t - self.t0 - self.delay, 0.0, None)
        return self.y0 + self.k * (self.u1 - self.u0) * (1.0 - np.exp(-s / self.tau))

    def rms(self, t, y) -> float:
        """RMS of ``y - predict(t)``."""
        e = np.asarray(y, float) - self.predict(t)
        return float(np.sqrt(np.mean(e * e)))

    def tf(self, pade: int = 0):
        """python-control TF (the dead time as a Pade approximant of order ``pade``, or
        left out when 0)."""

        g = control.tf([self.k], [self.tau, 1.0])
        if pade and self.delay > 0:
            g = g * control.tf(*control.pade(self.delay, pade))
        return control.tf(g, name="G_fopdt")

    def summary(self, unit: str = "degC", uunit: str = "V") -> str:
        return (_(
                "{method}: k = {k:.4f} {unit}/{uunit}, tau = {tau:.2f} s, delay = {delay:.2f} s, "
                "y0 = {y0:.2f} {unit}").format(
                method=_(self.method), k=self.k, unit=unit, uunit=uunit, tau=self.tau, delay=self.delay, y0=self.y0))


def _check_record(t, y):
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    if t.ndim != 1 or t.shape != y.shape or t.size < 10:
        raise ThermalError(_(
                "t and y must be 1-D of equal length >= 10, got {t_shape}, {y_shape}").format(
                t_shape=t.shape, y_shape=y.shape))
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise ThermalError(_("t and y must be finite"))
    if np.any(np.diff(t) <= 0):
        raise ThermalError(_("t must be strictly increasing"))
    return t, y


def _first_crossing(t, y, level, rising):
    above = y >= level if rising else y <= level
    idx = np.nonzero(above)[0]
    if len(idx) == 0:
        return None
    i = int(idx[0])
    if i == 0:
        return float(t[0])
    y0, y1 = y[i - 1], y[i]
    frac = (level - y0) / (y1 - y0) if y1 != y0 else 1.0
    return float(t[i - 1] + frac * (t[i] - t[i - 1]))


def fopdt_63(t, y, u0: float, u1: float, t0: float, tail: float = 0.05,
             threshold: float | None = None) -> FOPDT:
    """Seed 003's graphical FOPDT (section III.C) from a step u0 -> u1 applied at ``t0``.

    y0: mean of the samples before the step (the first sample if there are none); y_inf: mean
    of the last ``tail`` fraction of the record (the record must have settled); k = (y_inf -
    y0)/(u1 - u0) (eq 2). Dead time: from t0 to the first sample that leaves y0 by more than
    ``threshold`` (default: the larger of 3 x the pre-step noise and 2 % of the change) and
    stays out for the next 3 samples. tau: time of the 63.2 % level minus t0 and the dead time.
    """
    t, y = _check_record(t, y)
    if u1 == u0:
        raise ThermalError(_("u0 and u1 are equal ({u0}): no step").format(u0=u0))
    pre = y[t < t0]
    y0 = float(np.mean(pre)) if len(pre) else float(y[0])
    ntail = max(3, int(round(tail * len(y))))
    yinf = float(np.mean(y[-ntail:]))
    dy = yinf - y0
    noise = float(np.std(pre)) if len(pre) > 2 else 0.0
    thr = max(3.0 * noise, 0.02 * abs(dy)) if threshold is None else float(threshold)
    if abs(dy) <= thr:
        raise ThermalError(_(
                "the record does not move: change {dy:.4g} within threshold {thr:.4g}").format(
                dy=dy, thr=thr))
    rising = dy > 0
    after = t >= t0
    ta, ya = t[after], y[after]
    out = (ya - y0) * np.sign(dy) > thr
    start = None
    for i in range(len(out)):
        if out[i:i + 4].all():
            start = i
            break
    if start is None:
        raise ThermalError(_("the response never leaves its initial level for good"))
    delay = max(0.0, float(ta[start]) - t0)
    t63 = _first_crossing(ta, ya, y0 + (1 - math.exp(-1)) * dy, rising)
    if t63 is None:
        raise ThermalError(_("the response never reaches 63 % of its change"))
    tau = t63 - t0 - delay
    if tau <= 0:
        raise ThermalError(_("the 63 % point comes before the dead time ends; record too coarse"))
    return FOPDT(dy / (u1 - u0), tau, delay, y0, float(u0), float(u1), float(t0), N_("63 % method"))


def fopdt_lsq(t, y, u0: float, u1: float, t0: float) -> FOPDT:
    """Least-squares FOPDT (``labkit.identify.fit_step(model="fopdt")``) as an :class:`FOPDT`."""

    t, y = _check_record(t, y)
    rep = fit_step(t, y, model="fopdt", u0=u0, u1=u1, t0=t0)
    p = rep.params
    return FOPDT(float(p["K"]), float(p["tau"]), float(p["delay"]), float(p["b"]),
                 float(u0), float(u1), float(t0), N_("least squares"))


# --------------------------------------------------------------------------------------------
# The seed-003 PI in C, and fixed
# --------------------------------------------------------------------------------------------

@dataclass
class Seed003PI:
    """Seed 003's PI loop body (section V.A), one call per sample (Ts = 1 s).

    C code (kp = 26, ki = 0.003 for the unit-gain plant; u is in degC-scaled units, u/k in V)::

        t = (lm35*1.1/1023 + 0.02)*100;  e = r - t;
        ui = ui + kp*ki*Ts*e;  clamp ui to [ui_min, ui_max];
        u = ui + kp*e;  up = (int)(u/k*(255/13));  clamp up to [0, 255]

    ``integer_division``: 255/13 evaluates to 19 in C (both ints). ``anti_windup``:
    "none" (the clamp only, as written) or "conditional" (do not integrate while the PWM is
    saturated and the error pushes further). Float64 arithmetic (AVR floats are 32-bit; the
    difference is far below the ADC/PWM quanta).
    """

    r: float = 32.0
    kp: float = 26.0
    ki: float = 0.003
    k: float = 6.0
    Ts: float = 1.0
    ui_min: float = 0.0
    ui_max: float = 255.0
    integer_division: bool = True
    anti_windup: str = "none"
    ui: float = field(default=0.0, init=False)

    def __post_init__(self):
        if self.anti_windup not in ("none", "conditional"):
            raise ThermalError(_(
                    "anti_windup must be 'none' or 'conditional', got {anti_windup!r}").format(
                    anti_windup=self.anti_windup))
        if not (self.k > 0 and self.Ts > 0 and self.ui_min < self.ui_max):
            raise ThermalError(_("Seed003PI needs k > 0, Ts > 0 and ui_min < ui_max"))

    @classmethod
    def as_written(cls, **kw) -> "Seed003PI":
        """The C code of seed 003, bugs included."""
        return cls(**kw)

    @classmethod
    def fixed(cls, **kw) -> "Seed003PI":
        """255/13.0, the integrator clamped to what the PWM can reach (13 V x k), and
        conditional integration."""
        k = kw.get("k", cls.k)
        base = dict(integer_division=False, ui_max=13.0 * k, anti_windup="conditional")
        base.update(kw)
        return cls(**base)

    @property
    def pwm_scale(self) -> float:
        """PWM codes per volt: 19 (integer division) or 255/13 = 19.615."""
        return float(255 // 13) if self.integer_division else 255.0 / 13.0

    def reset(self) -> None:
        self.ui = 0.0

    def step(self, adc_code: int) -> int:
        """One sample: ADC code of the LM35 -> PWM duty code 0..255."""
        t_lm35 = (float(adc_code) * 1.1 / 1023 + 0.02) * 100
        e = self.r - t_lm35
        ui_new = self.ui + self.kp * self.ki * self.Ts * e
        ui_new = min(max(ui_new, self.ui_min), self.ui_max)
        u = ui_new + self.kp * e
        up = int(u / self.k * self.pwm_scale)       # C cast: truncation toward zero
        sat = up < 0 or up > 255
        up = min(max(up, 0), 255)
        if self.anti_windup == "conditional" and sat and (e > 0) == (up == 255):
            ui_new = self.ui                          # hold: saturated and pushing further
        self.ui = ui_new
        return up


def run_pi_on_bench(controller: Seed003PI, plant=None, duration: float = 1800.0, r=None):
    """Close ``controller`` on the thermal bench (default ``ThermalPlant()``), from ambient.

    Every Ts: read the ADC (the bench's pin voltage quantised by its 10-bit, 1.1 V board),
    run the controller, write the PWM code. ``r``: optional reference per sample (array) or
    function of time; default the controller's own ``r``. Returns a ``labkit.io.capture.Capture``
    with t, r, y [degC as the controller reads it], u [V applied], pwm, ui.
    """

    plant = ThermalPlant() if plant is None else plant
    board = plant.board
    t, rr = reference_samples(controller.r if r is None else r, duration, controller.Ts)

    class _Law:                       # the PI in codes, as the loop's controller (volts out)
        def reset(self):
            controller.reset()

        def step(self, ref, code):
            controller.r = float(ref)
            self.pwm = controller.step(int(code))
            self.ui = controller.ui
            return float(pwm_volts(self.pwm, board))

    run = simulate(_Law(), plant, rr, Ts=controller.Ts, board=board, pwm=False,
                   sensor=lambda v: adc_code(v, board), record=("pwm", "ui"))
    cols = {"y": adc_to_degc_seed003(run.ym.astype(int)), "u": run.u,
            "pwm": run.extra["pwm"], "ui": run.extra["ui"]}
    meta = {"bench": "thermal", "controller": "seed 003 PI", "kp": controller.kp,
            "ki": controller.ki, "k": controller.k, "integer_division": controller.integer_division,
            "ui_max": controller.ui_max, "anti_windup": controller.anti_windup}
    return Capture.from_arrays(t, {"r": rr, **cols},
                               units={"r": "degC", "y": "degC", "u": "V", "pwm": "code",
                                      "ui": "degC"}, meta=meta)


def reference_samples(ref, duration: float, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Sample times 0..duration every Ts and the reference on them; ``ref`` is a constant,
    an array with one value per sample, or a function of time."""
    if not (Ts > 0 and duration > 0):
        raise ThermalError(_(
                "duration and Ts must be positive, got {duration!r}, {Ts!r}").format(
                duration=duration, Ts=Ts))
    n = int(round(duration / Ts)) + 1
    t = np.arange(n) * float(Ts)
    if callable(ref):
        rr = np.array([float(ref(tk)) for tk in t])
    else:
        rr = np.asarray(ref, float)
        if rr.ndim == 0:
            rr = np.full(n, float(rr))
        elif rr.shape != (n,):
            raise ThermalError(_(
                    "the reference must have {n} samples (duration/Ts + 1), got {rr_shape}").format(
                    n=n, rr_shape=rr.shape))
    if not np.all(np.isfinite(rr)):
        raise ThermalError(_("the reference must be finite"))
    return t, rr


def overshoot(cap, y0: float | None = None) -> float:
    """Percent overshoot of ``cap['y']`` over the final reference, relative to the change
    from the initial temperature."""
    y = cap["y"]
    rf = float(cap["r"][-1])
    y0 = float(y[0]) if y0 is None else float(y0)
    if rf == y0:
        raise ThermalError(_("overshoot undefined: the reference equals the initial temperature"))
    return 100.0 * max(0.0, float(np.max((y - rf) * np.sign(rf - y0)))) / abs(rf - y0)


__all__ = ["FOPDT", "Seed003PI", "ThermalError", "fopdt_63", "fopdt_lsq", "overshoot",
           "reference_samples", "run_pi_on_bench"]
