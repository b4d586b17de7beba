"""Discrete PID of seed 001 (chapter 3) and the PI designs of seeds 001 and 003.

The continuous law is eq 3.7 of seed 001 (derivative on the measurement, filter N):

    U(s) = Kp (1 + 1/(Ti s)) E(s) - Kp Td s / (Td/N s + 1) Y(s)

and every discrete form here is its Tustin (bilinear, eq 3.16) discretisation, so each equals
``control.c2d(..., 'tustin')`` of the corresponding continuous transfer function (the tests check
it to 1e-12):

- :func:`pid_three_part` - eq 3.19 a-d: proportional, trapezoidal integral (3.11), filtered
  derivative (3.18); this is also the firmware's PID (firmware/PROTOCOL.md section 3), whose
  parameter vector :func:`pid_vector` builds.
- :func:`pid_tustin` - eq 3.21, one difference equation, with the two corrections of the errata
  (the e(t_k) coefficient is Kp(2Ti+h)/(2Ti); the y coefficient is -2KpTdN/(2Td+Nh)).

(The handout writes the sample period h; every signature here calls it ``Ts``.)
- :func:`pi_tustin` - eq 3.22.  :func:`pd_tustin` - eq 3.23 with the errata's sign (-) on y.

Designs: :func:`pi_matching` (seed 001 3.2.2 eqs 3.26-3.27; seed 003 eqs 4-8) reports the TRUE
closed-loop overshoot, which the textbook formula misses because (3.27) has no zero while (3.26)
has one at s = -1/Ti; :func:`pi_cancellation` (Ti = tau); :func:`zoh_first_order` (example 4.1).

:func:`simulate_pid` runs the float64 law :class:`PIDLaw` (for teaching; the float32
firmware-exact controller is ``labkit.controllers.PID``) in the kit's one sampled loop
(:func:`labkit.loop.simulate`) with actuator saturation, anti-windup by clamping (conditional
integration) or back-calculation, and a bumpless start.

For the firmware: :func:`pid_vector` (the PID parameter vector of firmware/PROTOCOL.md section 3)
and :func:`pid_controller`, the kit's one PID factory (also :meth:`PIDesign.controller`): the
``labkit.controllers.PID`` with its ``Ts`` that ``labkit.device`` uploads and ``labkit.export``
writes. :func:`pi_explore` is the callback of
the chapter-2 slider panel :func:`pi_explorer_widget`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np
from scipy.signal import cont2discrete, lfilter

from labkit import LabkitError, controllers
from labkit.boards import ARDUINO_UNO
from labkit.loop import DiscretePlant, simulate
from labkit.i18n import _


class DesignError(LabkitError):
    """A design argument is out of its domain (non-positive time, impossible spec...)."""


def _float(name: str, value) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        raise DesignError(_(
                "{name} must be a number, got {value!r}").format(name=name, value=value)) from None


def _positive(name: str, value: float) -> float:
    value = _float(name, value)
    if not math.isfinite(value) or value <= 0:
        raise DesignError(_(
                "{name} must be a positive finite number, got {value!r}").format(
                name=name, value=value))
    return value


def _finite(name: str, value: float) -> float:
    value = _float(name, value)
    if not math.isfinite(value):
        raise DesignError(_(
                "{name} must be finite, got {value!r}").format(name=name, value=value))
    return value


def _nonneg(name: str, value: float) -> float:
    value = _float(name, value)
    if not math.isfinite(value) or value < 0:
        raise DesignError(_(
                "{name} must be >= 0 and finite, got {value!r}").format(name=name, value=value))
    return value


# --------------------------------------------------------------------------------------------
# Continuous laws (eq 3.7) - python-control transfer functions
# --------------------------------------------------------------------------------------------

def pid_continuous(Kp: float, Ti: float, Td: float = 0.0, N: float = 10.0):
    """The two parts of eq 3.7 as python-control TFs: ``(C_e, C_y)``.

    ``C_e(s) = Kp (1 + 1/(Ti s))`` acts on the error (``Ti = inf``: proportional only);
    ``C_y(s) = -Kp Td s / (Td/N s + 1)`` (eq 3.6) acts on the measurement (zero when Td = 0).
    """
    Kp = _finite("Kp", Kp)
    Td = _nonneg("Td", Td)
    if math.isinf(_float("Ti", Ti)):
        ce = control.tf([Kp], [1.0], name="C_e")
    else:
        Ti = _positive("Ti", Ti)
        ce = control.tf([Kp * Ti, Kp], [Ti, 0.0], name="C_e")
    if Td == 0.0:
        cy = control.tf([0.0], [1.0], name="C_y")
    else:
        N = _positive("N", N)
        cy = control.tf([-Kp * Td, 0.0], [Td / N, 1.0], name="C_y")
    return ce, cy


# --------------------------------------------------------------------------------------------
# Tustin difference equations (eqs 3.19, 3.21, 3.22, 3.23)
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class PIDThreePart:
    """Coefficients of eq 3.19: ``u_p = kp e``; ``u_I += ki (e + e1)``;
    ``u_D = ad u_D - bd (y - y1)``; ``u = u_p + u_I + u_D``."""

    kp: float
    ki: float
    ad: float
    bd: float


def pid_three_part(Kp: float, Ti: float, Td: float, N: float, Ts: float) -> PIDThreePart:
    """Eq 3.19 (with 3.11 and 3.18; h = Ts): ki = Kp h/(2Ti), ad = (2Td-Nh)/(2Td+Nh),
    bd = 2 Kp Td N/(2Td+Nh).  ``Ti = inf`` gives ki = 0 (P or PD).

    With Td = 0 there is no derivative (bd = 0); ad is then reported as 0 instead of the
    formula's -1 (a filter pole at z = -1 that the firmware's stability check refuses and that
    has no effect, since u_D stays 0).
    """
    Kp = _finite("Kp", Kp)
    h = _positive("Ts", Ts)
    Td = _nonneg("Td", Td)
    ki = 0.0 if math.isinf(_float("Ti", Ti)) else Kp * h / (2.0 * _positive("Ti", Ti))
    if Td == 0.0:
        return PIDThreePart(Kp, ki, 0.0, 0.0)
    N = _positive("N", N)
    den = 2.0 * Td + N * h
    return PIDThreePart(Kp, ki, (2.0 * Td - N * h) / den, 2.0 * Kp * Td * N / den)


def pi_tustin(Kp: float, Ti: float, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq 3.22: U(z)/E(z) = (b0 + b1 z^-1)/(1 - z^-1), returned as ``(b, a)`` in powers of z^-1.

    ``b = [Kp(2Ti+Ts)/(2Ti), Kp(Ts-2Ti)/(2Ti)]``, ``a = [1, -1]``.
    """
    Kp = _finite("Kp", Kp)
    Ti = _positive("Ti", Ti)
    Ts = _positive("Ts", Ts)
    b = np.array([Kp * (2 * Ti + Ts) / (2 * Ti), Kp * (Ts - 2 * Ti) / (2 * Ti)])
    return b, np.array([1.0, -1.0])


@dataclass(frozen=True)
class TustinLaw:
    """A two-input difference equation in powers of z^-1:
    ``a(z^-1) u = b_e(z^-1) e + b_y(z^-1) y`` with ``a[0] = 1``."""

    b_e: np.ndarray
    b_y: np.ndarray
    a: np.ndarray

    def step(self, e: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Run the difference equation on sequences e, y from zero initial conditions."""
        e = np.asarray(e, float)
        y = np.asarray(y, float)
        if e.shape != y.shape:
            raise DesignError(_(
                    "e and y must have the same shape, got {e_shape} and {y_shape}").format(
                    e_shape=e.shape, y_shape=y.shape))
        return lfilter(self.b_e, self.a, e) + lfilter(self.b_y, self.a, y)


def pd_tustin(Kp: float, Td: float, N: float, Ts: float) -> TustinLaw:
    """Eq 3.23 corrected (errata: the y term has a minus sign, the derivative acts on -y):

    u(k) = ad u(k-1) + Kp [e(k) - ad e(k-1)] - bd [y(k) - y(k-1)],
    ad = (2Td - Nh)/(2Td + Nh), bd = 2 Kp Td N/(2Td + Nh).
    """
    c = pid_three_part(Kp, math.inf, _positive("Td", Td), N, Ts)
    return TustinLaw(
        b_e=np.array([c.kp, -c.kp * c.ad]),
        b_y=np.array([-c.bd, c.bd]),
        a=np.array([1.0, -c.ad]),
    )


def pid_tustin(Kp: float, Ti: float, Td: float, N: float, Ts: float) -> TustinLaw:
    """Eq 3.21 corrected per the errata (h = Ts): one difference equation for the whole PID,
    denominator (1 - z^-1)(1 - ad z^-1):

    u(k) = 4Td/(2Td+Nh) u(k-1) + (Nh-2Td)/(2Td+Nh) u(k-2)
         + Kp(2Ti+h)/(2Ti) e(k)                                     [errata]
         + Kp/Ti (Nh^2 - 4TdTi)/(2Td+Nh) e(k-1)
         + Kp/(2Ti) (Nh^2 - 2hTd - 2TiNh + 4TdTi)/(2Td+Nh) e(k-2)
         - 2KpTdN/(2Td+Nh) [y(k) - 2y(k-1) + y(k-2)]                 [errata]
    """
    Kp = _finite("Kp", Kp)
    Ti = _positive("Ti", Ti)
    Td = _positive("Td", Td)
    N = _positive("N", N)
    h = _positive("Ts", Ts)
    D = 2 * Td + N * h
    a = np.array([1.0, -4 * Td / D, -(N * h - 2 * Td) / D])
    b_e = np.array([
        Kp * (2 * Ti + h) / (2 * Ti),
        Kp / Ti * (N * h * h - 4 * Td * Ti) / D,
        Kp / (2 * Ti) * (N * h * h - 2 * h * Td - 2 * Ti * N * h + 4 * Td * Ti) / D,
    ])
    g = 2 * Kp * Td * N / D
    return TustinLaw(b_e=b_e, b_y=np.array([-g, 2 * g, -g]), a=a)


#: Defaults of the PID factory: the board ``labkit.device.connect()`` gives (the Arduino Uno:
#: 1 kHz, PWM 0..5 V) and conditional integration (needs no tuning constant, works for P/PD).
DEFAULT_TS = ARDUINO_UNO.Ts
DEFAULT_UMIN = ARDUINO_UNO.u_min
DEFAULT_UMAX = ARDUINO_UNO.u_max
DEFAULT_AW = "clamp"


def pid_vector(Kp: float, Ti: float = math.inf, Td: float = 0.0, N: float = 10.0,
               Ts: float = DEFAULT_TS, umin: float = DEFAULT_UMIN, umax: float = DEFAULT_UMAX,
               aw: int | str = DEFAULT_AW, Tt: float | None = None) -> list[float]:
    """The firmware's PID parameter vector ``[kp, ki, ad, bd, kb, umin, umax, aw]``
    (firmware/PROTOCOL.md section 3) from the eq 3.19 design at period ``Ts``.

    ``aw``: 0/"none", 1/"clamp"/"conditional" (conditional integration), 2/"backcalc"/
    "back-calculation" (kb = Ts/Tt; default Tt = sqrt(Ti Td), or Ti for a PI, the usual rule
    of thumb). ``labkit.controllers.from_vector("PID", pid_vector(...), Ts=Ts)`` (or
    :func:`pid_controller` with the same arguments) gives the float32 controller the
    firmware runs.
    """
    Ti = math.inf if Ti is None else Ti
    c = pid_three_part(Kp, Ti, Td, N, Ts)
    mode = _aw_mode(aw)
    umin = _finite("umin", umin)
    umax = _finite("umax", umax)
    if not umin < umax:
        raise DesignError(_(
                "umin must be < umax, got umin={umin}, umax={umax}").format(umin=umin, umax=umax))
    kb = 0.0
    if mode == 2:
        kb = float(Ts) / _positive("Tt", _default_tt(Ti, Td) if Tt is None else Tt)
    return [c.kp, c.ki, c.ad, c.bd, kb, umin, umax, float(mode)]


def pid_controller(Kp: float, Ti: float = math.inf, Td: float = 0.0, N: float = 10.0,
                   Ts: float = DEFAULT_TS, umin: float = DEFAULT_UMIN,
                   umax: float = DEFAULT_UMAX, aw: int | str = DEFAULT_AW,
                   Tt: float | None = None, scale: float = 1.0, notes: str = ""):
    """The kit's one PID factory: the float32 firmware controller ``labkit.controllers.PID``
    of the eq 3.19 design (seed 001; coefficients from :func:`pid_vector`), carrying its
    ``Ts`` and ``transfer()``, with its ``design`` dict filled in for ``labkit.export``.

    Defaults: ``Ti = inf`` (no integral action), ``Td = 0``, ``N = 10``, ``Ts = 1 ms``,
    ``umin, umax = 0, 5 V`` (the Arduino Uno board of ``labkit.device.connect()``),
    ``aw = "clamp"`` (conditional integration, as the firmware; "backcalc" with ``Tt`` and
    "none" are the others). ``Ti = None`` means inf.

    ``scale``: multiply Kp by it when the firmware's measurement is in other units than the
    design's (the thermal bench's firmware sees LM35 volts: 100 x the degC design gain).
    """
    scale = _positive("scale", scale)
    Ti = math.inf if Ti is None else Ti
    vec = pid_vector(Kp * scale, Ti, Td, N, Ts, umin, umax, aw, Tt)
    try:
        c = controllers.from_vector("PID", vec, Ts=Ts)
    except controllers.CoefficientError as exc:
        raise DesignError(_("pid_controller: {exc}").format(exc=exc)) from None
    c.design = {"form": _("PID seed 001 eq 3.19 (labkit.design.pid)"), "Kp": float(Kp),
                "Ti": None if vec[1] == 0.0 else float(Ti), "Td": float(Td), "N": float(N),
                "Ts": float(Ts), "aw": int(vec[7])}
    if Tt is not None:
        c.design["Tt"] = float(Tt)
    elif int(vec[7]) == 2:
        c.design["Tt"] = float(Ts) / vec[4]
    if scale != 1.0:
        c.design["gain_scale"] = scale
    if notes:
        c.design["notes"] = str(notes)
    return c


def _default_tt(Ti: float, Td: float) -> float:
    if math.isinf(_float("Ti", Ti)):
        raise DesignError(_(
                "back-calculation needs Tt when there is no integral action (Ti = inf)"))
    return math.sqrt(Ti * Td) if Td > 0 else float(Ti)


_AW = {"none": 0, "clamp": 1, "conditional": 1, "backcalc": 2, "back-calculation": 2}


def _aw_mode(aw: int | str) -> int:
    if isinstance(aw, str):
        if aw.lower() not in _AW:
            raise DesignError(_(
                    "aw must be one of {sorted__AW} or 0/1/2, got {aw!r}").format(
                    sorted__AW=sorted(_AW), aw=aw))
        return _AW[aw.lower()]
    if aw not in (0, 1, 2):
        raise DesignError(_(
                "aw must be 0 (none), 1 (clamp) or 2 (back-calculation), got {aw!r}").format(aw=aw))
    return int(aw)


# --------------------------------------------------------------------------------------------
# PI designs
# --------------------------------------------------------------------------------------------

@dataclass
class PIDesign:
    """A PI design for the first-order plant K/(tau s + 1) and what it really does.

    ``Kp``, ``Ti`` (C(s) = Kp(1 + 1/(Ti s)), seed 001 eq 3.25) and ``ki = 1/Ti`` (seed 003's
    form C(s) = kp(1 + ki/s), eq 5). ``closed_loop``: the true loop (eq 3.26 / 6, with its zero
    at -1/Ti); ``target``: the second-order model that was matched; ``true_overshoot`` and
    ``target_overshoot`` in percent; ``settling_time`` (2 % band) of the true loop.
    """

    Kp: float
    Ti: float
    K: float
    tau: float
    method: str
    closed_loop: object = field(repr=False)
    target: object = field(repr=False)
    true_overshoot: float = 0.0
    target_overshoot: float = 0.0
    settling_time: float = 0.0
    target_settling_time: float = 0.0

    @property
    def ki(self) -> float:
        return 1.0 / self.Ti

    def tustin(self, Ts: float) -> tuple[np.ndarray, np.ndarray]:
        """Eq 3.22 coefficients ``(b, a)`` of this PI at sampling period Ts."""
        return pi_tustin(self.Kp, self.Ti, Ts)

    def transfer(self, Ts: float, name: str = "C"):
        """Eq 3.22 at period Ts as a python-control TransferFunction with ``dt = Ts``:
        ``C(z) = (b0 z + b1)/(z - 1)``."""
        b, a = self.tustin(Ts)
        return control.tf(b, a, Ts, name=name, inputs="e", outputs="u")

    def vector(self, Ts: float, umin: float, umax: float, aw="backcalc",
               Tt=None) -> list[float]:
        """The firmware PID vector of this PI at period Ts (see :func:`pid_vector`)."""
        return pid_vector(self.Kp, self.Ti, 0.0, 10.0, Ts, umin, umax, aw, Tt)

    def controller(self, Ts: float, umin: float, umax: float, aw="backcalc", Tt=None,
                   scale: float = 1.0):
        """This PI at period Ts as the firmware's float32 ``labkit.controllers.PID`` (see
        :func:`pid_controller`)."""
        return pid_controller(self.Kp, self.Ti, 0.0, 10.0, Ts, umin, umax, aw, Tt, scale,
                              notes=f"PI by {self.method} for {self.K:g}/({self.tau:g} s + 1)")


def _plant(K: float, tau: float):
    return control.tf([K], [tau, 1.0], name="G")


def _step_numbers(sys, band: float = 0.02, points: int = 40001) -> tuple[float, float]:
    """Overshoot [%] and settling time [s] of a stable continuous system's step response on a
    fine grid (python-control's step_info uses a coarse default grid: 1.989 s instead of the
    exact 1.956 s for a first-order loop with tau = 0.5 s)."""
    slowest = min(abs(float(np.real(p))) for p in control.poles(sys))
    T = np.linspace(0.0, 12.0 / slowest, points)
    # the ZOH equivalent is exact at the samples for a step input; lfilter runs it in C
    num = np.asarray(sys.num[0][0], float)
    den = np.asarray(sys.den[0][0], float)
    bz, az, _unused = cont2discrete((num, den), T[1] - T[0], method="zoh")
    y = lfilter(np.atleast_1d(np.squeeze(bz)), az, np.ones(points))
    yf = float(control.dcgain(sys))
    overshoot = max(0.0, 100.0 * (float(y.max()) - yf) / abs(yf))
    out = np.nonzero(np.abs(y - yf) > band * abs(yf))[0]
    if len(out) == 0:
        return overshoot, 0.0
    k = int(out[-1])
    if k + 1 >= len(T):
        return overshoot, math.inf
    # linear interpolation of the last crossing of the band edge
    edge = yf + np.sign(y[k] - yf) * band * abs(yf)
    frac = (edge - y[k]) / (y[k + 1] - y[k]) if y[k + 1] != y[k] else 0.0
    return overshoot, float(T[k] + frac * (T[k + 1] - T[k]))


def _pi_closed_loop(K: float, tau: float, Kp: float, Ti: float):
    c = control.tf([Kp * Ti, Kp], [Ti, 0.0], name="C")
    return control.feedback(c * _plant(K, tau), 1, name="T")


def pi_matching(K: float, tau: float, zeta: float, wn: float, target: str = "3.27") -> PIDesign:
    """PI by second-order matching of the closed-loop denominator.

    The loop PI x K/(tau s + 1) has (seed 001 eq 3.26; seed 003 eq 6, delay ignored)
    ``H(s) = (K Kp/tau)(s + 1/Ti) / (s^2 + (1 + K Kp)/tau s + K Kp/(tau Ti))``.
    Matching the denominator with ``s^2 + 2 zeta wn s + wn^2`` gives

        Kp = (2 zeta wn tau - 1)/K,    Ti = K Kp/(tau wn^2)   (seed 003: ki = 1/Ti).

    ``target`` is the model compared with: "3.27" (seed 001, no zero: wn^2/(s^2+...)) or "eq4"
    (seed 003 eq 4, (2 zeta wn s + wn^2)/(s^2+...)). The zero at s = -1/Ti of the true loop is
    ignored by (3.27), so the true overshoot is larger than the formula's (seed 001 case:
    14.4 % against 10 %).
    """
    K = _finite("K", K)
    if K == 0:
        raise DesignError(_("plant gain K must be non-zero"))
    tau = _positive("tau", tau)
    zeta = _positive("zeta", zeta)
    wn = _positive("wn", wn)
    Kp = (2 * zeta * wn * tau - 1) / K
    if K * Kp <= 0:
        raise DesignError(
            _(
                    "2 zeta wn tau = {value0:.4g} <= 1: the spec is slower than the open loop; a "
                    "PI with positive gain cannot place these poles (choose a larger zeta*wn)").format(
                    value0=2 * zeta * wn * tau))
    Ti = K * Kp / (tau * wn * wn)
    if target == "3.27":
        tgt = control.tf([wn * wn], [1, 2 * zeta * wn, wn * wn], name="H_3_27")
    elif target == "eq4":
        tgt = control.tf([2 * zeta * wn, wn * wn], [1, 2 * zeta * wn, wn * wn], name="G_m")
    else:
        raise DesignError(_(
                "target must be '3.27' or 'eq4', got {target!r}").format(target=target))
    cl = _pi_closed_loop(K, tau, Kp, Ti)
    os_true, ts_true = _step_numbers(cl)
    os_tgt, ts_tgt = _step_numbers(tgt)
    return PIDesign(Kp, Ti, K, tau, "matching", cl, tgt, os_true, os_tgt, ts_true, ts_tgt)


def pi_cancellation(K: float, tau: float, ts: float, rule: float = 4.0) -> PIDesign:
    """PI that cancels the plant pole: Ti = tau, so the loop is first order,
    ``T(s) = 1/(tau_cl s + 1)`` with ``tau_cl = tau/(K Kp)``; no zero left, no overshoot.

    Kp is chosen so that ``rule * tau_cl = ts`` (rule = 4, the handout's ts = 4 tau: the exact
    2 % settling time is ln(50) tau_cl = 3.91 tau_cl, see the errata).
    """
    K = _finite("K", K)
    tau = _positive("tau", tau)
    ts = _positive("ts", ts)
    rule = _positive("rule", rule)
    if K == 0:
        raise DesignError(_("plant gain K must be non-zero"))
    tau_cl = ts / rule
    Kp = tau / (K * tau_cl)
    cl = _pi_closed_loop(K, tau, Kp, tau)
    tgt = control.tf([1.0], [tau_cl, 1.0], name="T_1st")
    os_true, ts_true = _step_numbers(cl)
    return PIDesign(Kp, tau, K, tau, "cancellation", cl, tgt, os_true, 0.0, ts_true,
                    math.log(50.0) * tau_cl)


def zoh_first_order(K: float, tau: float, Ts: float) -> tuple[float, float]:
    """ZOH of K/(tau s + 1) (seed 001 example 4.1, h = Ts): y(k+1) = phi y(k) + gamma u(k),
    phi = exp(-Ts/tau), gamma = K (1 - phi)."""
    K = _finite("K", K)
    phi = math.exp(-_positive("Ts", Ts) / _positive("tau", tau))
    return phi, K * (1.0 - phi)


# --------------------------------------------------------------------------------------------
# Discrete loop with saturation and anti-windup
# --------------------------------------------------------------------------------------------

@dataclass
class LoopResult:
    """Samples of a simulated discrete loop: t, r, y (measured), u (applied), v (unclamped),
    i (integrator state)."""

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    u: np.ndarray
    v: np.ndarray
    i: np.ndarray

    def overshoot(self, r_final: float | None = None, y_start: float | None = None) -> float:
        """Percent overshoot of y over the final reference, relative to the step size."""
        rf = float(self.r[-1]) if r_final is None else float(r_final)
        y0 = float(self.y[0]) if y_start is None else float(y_start)
        if rf == y0:
            raise DesignError(_("overshoot undefined: the reference does not move from y(0)"))
        return 100.0 * max(0.0, (float(np.max((self.y - rf) * np.sign(rf - y0)))) / abs(rf - y0))

    def saturated_time(self) -> float:
        """Time [s] during which the actuator was clamped."""
        h = float(self.t[1] - self.t[0]) if len(self.t) > 1 else 0.0
        return h * int(np.count_nonzero(self.u != self.v))


class PIDLaw:
    """The PID of eq 3.19 in float64 (the teaching twin of ``labkit.controllers.PID``):
    ``step(r, y) -> u`` with the clamp to ``[umin, umax]`` and anti-windup ``aw`` (0 none,
    1 conditional integration, 2 back-calculation with ``kb``). After a step, ``v`` is the
    unclamped output and ``I`` the integrator. The derivative's y1 starts at the first y
    (no derivative kick); ``bumpless_u0`` (not None) starts the integrator so that the first
    output equals it."""

    def __init__(self, c: PIDThreePart, umin: float, umax: float, mode: int, kb: float,
                 bumpless_u0: float | None = None):
        self.c, self.umin, self.umax, self.mode, self.kb = c, umin, umax, mode, kb
        self.bumpless_u0 = bumpless_u0
        self.reset()

    def reset(self) -> None:
        self.I = self.D = self.e1 = 0.0
        self.y1 = None
        self.v = 0.0

    def step(self, r: float, y: float) -> float:
        c = self.c
        e = r - y
        if self.y1 is None:                 # first sample
            self.y1 = y
            if self.bumpless_u0 is not None:
                self.I = self.bumpless_u0 - c.kp * e - c.ki * e
        self.D = c.ad * self.D - c.bd * (y - self.y1)
        In = self.I + c.ki * (e + self.e1)
        v = c.kp * e + In + self.D
        u = min(max(v, self.umin), self.umax)
        if self.mode == 1 and u != v and (v - u) * (c.ki * e) > 0:
            In = self.I
        elif self.mode == 2:
            In = In + self.kb * (u - v)
        self.I, self.e1, self.y1, self.v = In, e, y, v
        return u


def simulate_pid(plant, Kp: float, Ti: float, Td: float = 0.0, N: float = 10.0, *,
                 Ts: float | None = None, r, umin: float = -math.inf, umax: float = math.inf,
                 aw: int | str = "none", Tt: float | None = None, u0: float = 0.0,
                 bumpless: bool = False, output=None,
                 operating_point: tuple[float, float] | None = None) -> LoopResult:
    """Simulate the discrete PID of eq 3.19 (float64, :class:`PIDLaw`) closing the loop on
    ``plant`` in the kit's one sampled loop (:func:`labkit.loop.simulate`).

    ``plant``: a discrete python-control system with dt = Ts (e.g. ``control.c2d(G, Ts)``,
    ZOH), single input/output, started in equilibrium at the input ``u0`` (or at rest if it
    has an integrator and u0 = 0). ``Ts``: the period (default: the plant's dt). ``r``: reference samples (array; its length sets the
    horizon). ``output(y) -> y``: optional measurement map (noise, quantisation).
    Saturation clamps u to [umin, umax]. Anti-windup ``aw`` as in firmware/PROTOCOL.md:
    "none", "clamp" (hold the integrator while clamped and the error pushes further) or
    "backcalc" (I += kb (u - v), kb = Ts/Tt). The derivative's y1 starts at y(0), as in the
    firmware (no derivative kick at START). ``bumpless=True`` also starts the integrator at
    ``u0 - Kp e(0)``, so the first output equals ``u0``, the actuator value in use when the
    controller takes over (default False: I = 0 at START, as the firmware does).
    ``operating_point=(u_op, y_op)``: ``plant`` is a deviation model around it (a board
    file's ``u0``, ``y0``: it maps ``u - u_op`` to ``y - y_op``); ``r``, ``u0``, the clamps and
    the result are then in the board's absolute units (default None: ``y = plant(u)``).
    """
    if not isinstance(plant, control.InputOutputSystem) or not control.isdtime(plant, strict=True):
        raise DesignError(_(
                "plant must be a discrete-time python-control system (use control.c2d)"))
    if Ts is None:
        if plant.dt is True:
            raise DesignError(_("give Ts: the plant's sampling time is unspecified (dt=True)"))
        Ts = float(plant.dt)
    Ts = _positive("Ts", Ts)
    if plant.dt is not True and abs(float(plant.dt) - Ts) > 1e-12 * Ts:
        raise DesignError(_(
                "plant.dt = {plant_dt} differs from the controller's Ts = {Ts}").format(
                plant_dt=plant.dt, Ts=Ts))
    sys = control.ss(plant)
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    if B.shape[1] != 1 or C.shape[0] != 1:
        raise DesignError(_("plant must be single-input single-output"))
    if np.any(D != 0):
        raise DesignError(_("plant must be strictly proper (no direct feedthrough)"))
    c = pid_three_part(Kp, Ti, Td, N, Ts)
    mode = _aw_mode(aw)
    kb = Ts / _positive("Tt", _default_tt(Ti, Td) if Tt is None else Tt) if mode == 2 else 0.0
    # equilibrium state at input u0: x = A x + B u0
    try:
        x0 = np.linalg.solve(np.eye(A.shape[0]) - A, B[:, 0] * u0)
    except np.linalg.LinAlgError:
        if u0 != 0:
            raise DesignError(_("the plant has an integrator: it has no equilibrium at u0 != 0"))
        x0 = np.zeros(A.shape[0])
    # a deviation model around (u_op, y_op): y = y_op + G(u - u_op) = rest + G u with the
    # state shifted by the equilibrium at u_op, rest = y_op - G(1) u_op (the output at u = 0)
    rest = 0.0
    if operating_point is not None:
        try:
            u_op, y_op = (float(v) for v in operating_point)
        except (TypeError, ValueError):
            raise DesignError(_(
                    "operating_point must be (u_op, y_op), got {operating_point!r}").format(
                    operating_point=operating_point)) \
                from None
        u_op, y_op = _finite("operating_point u_op", u_op), _finite("operating_point y_op", y_op)
        if u_op != 0.0:
            try:
                dc = float((C @ np.linalg.solve(np.eye(A.shape[0]) - A, B))[0, 0])
            except np.linalg.LinAlgError:
                raise DesignError(_(
                        "the plant has an integrator: it has no equilibrium at the operating "
                        "point u_op = {u_op:g}").format(u_op=u_op)) from None
        else:
            dc = 0.0
        rest = y_op - dc * u_op
    if rest == 0.0:
        sensor = None if output is None else (lambda y: float(output(y)))
    else:
        sensor = (lambda y: float(y) + rest) if output is None else \
            (lambda y: float(output(float(y) + rest)))
    law = PIDLaw(c, umin, umax, mode, kb, bumpless_u0=u0 if bumpless else None)
    run = simulate(law, DiscretePlant(A, B[:, 0], C[0], x0=x0), r, Ts=Ts,
                   sensor=sensor, record=("v", "I"))
    return LoopResult(run.t, run.r, run.ym, run.u, run.extra["v"], run.extra["I"])


# --------------------------------------------------------------------------------------------
# Slider panel: PI by matching, with the amplifier's saturation and anti-windup
# --------------------------------------------------------------------------------------------

@dataclass
class PIExplore:
    """What :func:`pi_explore` computed: the design, the simulated loop, the readout text."""

    design: PIDesign
    loop: LoopResult
    readout: str
    overshoot: float
    t_step: float


def pi_explore(zeta: float, wn: float, step: float = 2.0, umax: float = 15.0,
               aw: int | str = "none", K: float = 1.2592, tau: float = 0.21, Ts: float = 1e-3,
               r0: float = 3.0, horizon: float = 2.0) -> PIExplore:
    """The callback of the chapter-2 panel (plain function, testable without a browser).

    Designs the PI by matching (``pi_matching``: seed 001 3.2.2) for (zeta, wn), and runs the
    discrete loop (eq 3.19, ZOH plant, period Ts) from equilibrium at ``r0`` (bumpless) through
    a reference step of ``step`` at t = 0.2 s, with the amplifier clamped at +/-``umax`` and
    anti-windup ``aw``. The readout compares the overshoot (3.27) promises, the true linear one
    and the one of the saturated discrete loop.
    """
    d = pi_matching(K, tau, zeta, wn)
    G = control.c2d(control.tf([K], [tau, 1.0], name="G"), Ts)
    n = int(round(horizon / Ts)) + 1
    t_step = 0.2
    r = np.where(np.arange(n) * Ts >= t_step - 1e-12, r0 + step, r0)
    loop = simulate_pid(G, d.Kp, d.Ti, Ts=Ts, r=r, umin=-umax, umax=umax, aw=aw, u0=r0 / K,
                        bumpless=True)
    os_loop = loop.overshoot(y_start=r0)
    text = "\n".join([
        f"Kp = {d.Kp:.4f}   Ti = {d.Ti:.5f} s   (zeta = {zeta:.3f}, wn = {wn:.2f} rad/s)",
        _("overshoot (3.27, no zero): {overshoot:6.2f} %").format(overshoot=d.target_overshoot),
        _(
                "overshoot, true linear:    {d_true_overshoot:6.2f} %").format(
                d_true_overshoot=d.true_overshoot),
        _(
                "overshoot, discrete loop with +/-{umax:g} V, aw = {aw}: {os_loop:6.2f} %").format(
                umax=umax, aw=aw, os_loop=os_loop),
        _(
                "actuator clamped for {loop_saturated_time:.3f} s, max |v| = "
                "{np_abs_loop_v_max:.2f} V").format(
                loop_saturated_time=loop.saturated_time(), np_abs_loop_v_max=np.abs(loop.v).max()),
    ])
    return PIExplore(d, loop, text, os_loop, t_step)


# --------------------------------------------------------------------------------------------
# Chapter 2's operating point: the levels of the step on a board with its own u0, y0
# --------------------------------------------------------------------------------------------

@dataclass(frozen=True)
class OperatingLevels:
    """The reference levels chapter 2 uses on one board (``low -> high`` the small step,
    ``mid`` the bumpless start), the board's operating point ``u0``, ``y0`` and gain ``K``
    (the deviation model ``y - y0 = K (u - u0)`` in steady state), ``asked`` the levels asked
    for (the handout's 3, 4, 5 V) and ``why`` they moved (empty: kept)."""

    low: float
    mid: float
    high: float
    u0: float
    y0: float
    K: float
    asked: tuple[float, float, float]
    why: str = ""

    @property
    def moved(self) -> bool:
        return bool(self.why)

    @property
    def rest(self) -> float:
        """The output at u = 0 (the board at rest): ``y0 - K u0``."""
        return self.y0 - self.K * self.u0

    def u_at(self, level: float) -> float:
        """The input that holds the output at ``level`` in steady state: u0 + (level - y0)/K."""
        return self.u0 + (float(level) - self.y0) / self.K

    def sentence(self, unit: str = "V") -> str:
        lv = _("{low:.4g} -> {high:.4g} {unit} (bumpless start at {mid:.4g} {unit})").format(
            low=self.low, high=self.high, mid=self.mid, unit=unit)
        # the input at the high level is exercise 2.1's answer: not printed
        head = (_(
                "levels of the step: {lv}, the low one held by u = {u_at_self_low:.4g} (u0 + (Y - "
                "y0)/K around the board's operating point u0 = {u0:.4g}, y0 = {y0:.4g} {unit})").format(
                lv=lv, u_at_self_low=self.u_at(self.low), u0=self.u0, y0=self.y0, unit=unit))
        if not self.why:
            return head + _("; the handout's levels, kept")
        a = ", ".join(f"{v:g}" for v in self.asked)
        return head + _(
                "; the handout's {a} {unit} moved: {why}").format(a=a, unit=unit, why=self.why)


def chapter2_levels(K: float, u0: float = 0.0, y0: float = 0.0, levels=(3.0, 4.0, 5.0), *,
                    umin: float = -15.0, umax: float = 15.0, ymin: float = -10.0,
                    ymax: float = 10.0, margin: float = 0.1) -> OperatingLevels:
    """The levels of chapter 2's steps on a board with gain ``K`` and operating point
    (``u0``, ``y0``): the handout's ``levels`` (seed 001: 3 -> 5 V, bumpless at 4 V) when the
    input that holds each (u0 + (Y - y0)/K) is inside the amplifier's ``[umin, umax]`` and each
    level inside the output range ``[ymin, ymax]`` (the ADC's), both less ``margin`` of the
    span at each end (room for the overshoot and the integrator); otherwise the same steps
    started at the board's own operating point y0 (where its model was identified), or, if
    that does not fit either, centred in what fits. :class:`DesignError` when no placement of
    the steps fits."""
    K, u0, y0 = _finite("K", K), _finite("u0", u0), _finite("y0", y0)
    if K == 0:
        raise DesignError(_("plant gain K must be non-zero"))
    asked = tuple(_finite("level", v) for v in levels)
    if len(asked) != 3 or not asked[0] < asked[1] < asked[2]:
        raise DesignError(_(
                "levels must be three increasing values (low, mid, high), got {levels!r}").format(
                levels=levels))
    if not (umin < umax and ymin < ymax):
        raise DesignError(_(
                "need umin < umax and ymin < ymax, got {umin}, {umax}, {ymin}, {ymax}").format(
                umin=umin, umax=umax, ymin=ymin, ymax=ymax))
    du, dy = margin * (umax - umin), margin * (ymax - ymin)
    # the outputs whose holding input is inside the amplifier's band, and inside the ADC's
    ends = sorted(y0 + K * (u - u0) for u in (umin + du, umax - du))
    lo, hi = max(ends[0], ymin + dy), min(ends[1], ymax - dy)

    def fits(lv) -> bool:
        return lo <= lv[0] and lv[2] <= hi

    def why_not(lv) -> str:
        bad = [v for v in lv if not lo <= v <= hi]
        return (_(
                "{join_f_v_4g_for_v_in_bad} outside {lo:.4g} .. {hi:.4g}, the outputs this board "
                "holds with u inside {umin_du:.4g} .. {umax_du:.4g} and y inside {ymin_dy:.4g} .. "
                "{ymax_dy:.4g}").format(
                join_f_v_4g_for_v_in_bad=', '.join(f'{v:.4g}' for v in bad), lo=lo, hi=hi, umin_du=umin + du, umax_du=umax - du, ymin_dy=ymin + dy, ymax_dy=ymax - dy))

    if fits(asked):
        return OperatingLevels(*asked, u0, y0, K, asked)
    steps = np.array(asked) - asked[0]
    at_op = tuple(float(v) for v in y0 + steps)
    if fits(at_op):
        return OperatingLevels(*at_op, u0, y0, K, asked,
                               _(
                                       "{why_not_asked}; the same steps from the board's "
                                       "operating point y0 = {y0:.4g}").format(
                                       why_not_asked=why_not(asked), y0=y0))
    if steps[-1] > hi - lo:
        raise DesignError(
            _(
                    "the steps of {steps_1:g} do not fit this board: {why_not_asked}; the board "
                    "holds only {lo:.4g} .. {hi:.4g} (K = {K:.4g}, u0 = {u0:.4g}, y0 = {y0:.4g})").format(
                    steps_1=steps[-1], why_not_asked=why_not(asked), lo=lo, hi=hi, K=K, u0=u0, y0=y0))
    start = 0.5 * (lo + hi) - 0.5 * steps[-1]
    centred = tuple(float(_sig_round(v)) for v in start + steps)
    if not fits(centred):
        centred = tuple(float(v) for v in start + steps)
    return OperatingLevels(*centred, u0, y0, K, asked,
                           _(
                                   "{why_not_asked}, and from y0 = {y0:.4g} as well; the same "
                                   "steps centred in {lo:.4g} .. {hi:.4g}").format(
                                   why_not_asked=why_not(asked), y0=y0, lo=lo, hi=hi))


def _sig_round(x: float, digits: int = 3) -> float:
    if x == 0 or not math.isfinite(x):
        return x
    return round(x, max(0, digits - 1 - math.floor(math.log10(abs(x)))))
