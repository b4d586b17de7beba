"""Lead-lag controller by pole-pair cancellation and the root-locus conditions (seed 000).

Seed 000, section 2.5.3, designs a digital controller for a ZOH-sampled plant (eq 16)

    C(z) = K (z - alpha)(z - alpha*) / ((z - 1)(z - beta))        (eq 18, signs per errata)

- the zeros ``alpha, alpha*`` cancel the plant's complex pole pair;
- the pole at ``z = 1`` gives zero steady-state error to a step;
- ``beta`` (real) comes from the angle condition: the loop's phase at the target pole ``p``
  must be an odd multiple of 180 degrees, so ``p`` lies on the root locus;
- ``K`` comes from the magnitude condition ``|C(p) G(p)| = 1`` (eq 19).

:func:`leadlag_cancel` works for any discrete plant with a complex pole pair and any target
pole inside the unit circle. Everything is evaluated exactly at ``p`` from the polynomials
(no ``minreal``): for the seed-000 plant this gives K = 4.148568 (errata 000: the seed prints
0.1487..., its leading 4 dropped, and its 4.148766 carries ``minreal`` round-off).

The module also simulates the recursive equations (eqs 23-25) with ADC/PWM quantisation and
actuator saturation (:func:`simulate_recursive`) and makes the "drifted" plants of the seed's
story (:func:`scale_frequency`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np
from scipy.signal import lfilter

from labkit import LabkitError
from labkit.controllers import SOS
from labkit.loop import DiscretePlant, simulate
from labkit.specs import settling_time, z_poles
from labkit.i18n import _


class LeadLagError(LabkitError):
    """The plant or the target pole does not admit the cancellation design."""


def _siso_tf(Gz, argname: str = "Gz"):
    if isinstance(Gz, ct.StateSpace):
        Gz = ct.ss2tf(Gz)
    if not isinstance(Gz, ct.TransferFunction):
        raise LeadLagError(
            _(
                    "{argname} must be a python-control TransferFunction or StateSpace, got "
                    "{type_Gz___name}").format(argname=argname, type_Gz___name=type(Gz).__name__)
        )
    if Gz.ninputs != 1 or Gz.noutputs != 1:
        raise LeadLagError(_(
                "{argname} must be SISO, got {Gz_noutputs}x{Gz_ninputs}").format(
                argname=argname, Gz_noutputs=Gz.noutputs, Gz_ninputs=Gz.ninputs))
    return Gz


def _lead_trim(c) -> np.ndarray:
    """Drop leading zeros of a polynomial (np.trim_zeros(c, "f"), without its overhead:
    the chapter-4 slider runs this on every move)."""
    c = np.atleast_1d(np.asarray(c, dtype=float))
    nz = np.flatnonzero(c)
    return c[nz[0]:] if nz.size else c[:0]


def _polyadd(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a + b for polynomials in descending powers (aligned at the constant term)."""
    out = np.zeros(max(a.size, b.size))
    out[out.size - a.size:] += a
    out[out.size - b.size:] += b
    return out


def _discrete_plant(Gz, argname: str = "Gz"):
    """(num, den, Ts) of a discrete SISO plant, den monic; clear errors otherwise."""
    Gz = _siso_tf(Gz, argname)
    dt = Gz.dt
    if dt is None or dt is False or dt == 0:
        raise LeadLagError(
            _(
                    "{argname} is continuous-time; sample it first, e.g. control.c2d(G, Ts, "
                    "'zoh') (seed 000 eq 16)").format(argname=argname)
        )
    if dt is True:
        raise LeadLagError(_(
                "{argname} has an unspecified sampling time (dt=True); give dt=Ts").format(
                argname=argname))
    num = _lead_trim(Gz.num[0][0])
    den = _lead_trim(Gz.den[0][0])
    if num.size == 0 or not np.any(num):
        raise LeadLagError(_("{argname} is identically zero").format(argname=argname))
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise LeadLagError(_("{argname} has non-finite coefficients").format(argname=argname))
    num, den = num / den[0], den / den[0]
    return num, den, float(dt)


def _pick_pair(poles: np.ndarray, cancel, tol: float = 1e-4):
    """The complex plant pole (positive imaginary part) that the controller zeros cancel.
    Roots with a relative imaginary part below ``tol`` count as real (a repeated real pole
    comes out of the root finder with an imaginary part of order eps^(1/m), ~1e-5 for a
    triple pole)."""
    upper = [q for q in poles if q.imag > tol * max(1.0, abs(q))]
    if not upper:
        raise LeadLagError(
            _("the plant has no complex pole pair to cancel (poles: ")
            + ", ".join(f"{q:.6g}" for q in poles)
            + _("); the seed-000 lead-lag design needs one")
        )
    if cancel is None:
        # the dominant (slowest) pair: the largest magnitude
        return max(upper, key=abs)
    c = complex(cancel)
    c = complex(c.real, abs(c.imag))
    return min(upper, key=lambda q: abs(q - c))


@dataclass(frozen=True)
class LeadLagDesign:
    """Result of :func:`leadlag_cancel` (seed 000 eqs 17-20).

    Attributes: ``K`` (gain, eq 19), ``alpha`` (cancelled plant pole, positive imaginary
    part), ``beta`` (real controller pole from the angle condition), ``C`` (the controller,
    a python-control TransferFunction with ``dt = Ts``), ``Gz`` (the plant), ``p`` (target
    pole, positive imaginary part), ``Ts``; ``beta_angle`` is the angle of ``p - beta``
    [rad] the angle condition asks for, ``zero_angles``/``pole_angles`` the sums of the
    angles from the loop's zeros and known poles (plant poles and z = 1) to ``p``.
    """

    K: float
    alpha: complex
    beta: float
    C: object
    Gz: object
    p: complex
    Ts: float
    beta_angle: float
    zero_angles: float
    pole_angles: float
    warnings: tuple = field(default=())

    @property
    def loop(self):
        """Open loop C(z) G(z) (eq 21 before any simplification)."""
        return ct.series(self.Gz, self.C, name="CG")

    def closed_loop(self, Gz=None):
        """Closed loop r -> y with unity feedback (eq 22), NOT simplified: it still holds the
        cancelled pole pair and the zeros that cancel it. ``Gz`` lets you close the loop
        around another plant (e.g. a drifted one) with this controller."""
        G = self.Gz if Gz is None else _siso_tf(Gz)
        return ct.feedback(ct.series(G, self.C), 1, name="T")

    def effort(self, Gz=None):
        """Transfer r -> u = C / (1 + C G), the control effort."""
        G = self.Gz if Gz is None else _siso_tf(Gz)
        return ct.feedback(self.C, G, name="U")

    def minimal_closed_loop(self, Gz=None, tol: float = 1e-6):
        """The closed loop after cancelling pole-zero pairs closer than ``tol``.

        For the seed-000 design this leaves 3 poles: the designed pair p, p* and a third,
        real pole (0.447218): eq 22 (order 7 in the seed) is a non-minimal realisation.
        """
        T = ct.minreal(self.closed_loop(Gz), tol=tol, verbose=False)
        T.name = "Tmin"
        return T

    def transfer(self, name: str = "C"):
        """C(z) with ``dt = Ts`` (eq 18), the controller acting on e = r - y."""
        return ct.tf(self.C.num[0][0], self.C.den[0][0], self.Ts, name=name, inputs="e",
                     outputs="u")

    def to_controller(self, umin: float, umax: float):
        """The float32 firmware controller (``labkit.controllers.SOS``, cascaded biquads)
        of C(z), carrying this design's Ts."""
        return SOS.from_tf(self.C, umin=umin, umax=umax, Ts=self.Ts)

    def controller_coefficients(self):
        """(num, den) of C(z) in powers of z (den monic): b0 z^2 + b1 z + b2 over
        z^2 + a1 z + a2, the coefficients of the recursive equation (eq 24)."""
        return (np.asarray(self.C.num[0][0], float), np.asarray(self.C.den[0][0], float))


def leadlag_cancel(Gz, p, cancel=None) -> LeadLagDesign:
    """Design C(z) = K (z-alpha)(z-alpha*)/((z-1)(z-beta)) placing closed-loop poles at p, p*.

    Parameters
    ----------
    Gz : discrete python-control TransferFunction (or StateSpace) with ``dt = Ts``, e.g.
        ``control.c2d(G, Ts, 'zoh')`` (seed 000 eq 16). It must have a complex pole pair.
    p : the desired closed-loop pole (complex, inside the unit circle; either member of the
        conjugate pair), e.g. ``labkit.specs.z_poles(zeta, wn, Ts)`` (eq 17).
    cancel : optional complex number: cancel the plant's complex pair nearest to it
        (default: the pair of largest magnitude, the slowest, dominant one).

    Returns a :class:`LeadLagDesign`. Raises :class:`LeadLagError` when the plant is not a
    discrete SISO system, has no complex pair, or when ``p`` is real, outside the unit circle,
    on a plant pole/zero, or not reachable with a real beta and K > 0 (angle condition).
    """
    num, den, Ts = _discrete_plant(Gz)
    try:
        p = complex(p)
    except (TypeError, ValueError):
        raise LeadLagError(_("p must be a complex number, got {p!r}").format(p=p)) from None
    if not np.isfinite(p.real) or not np.isfinite(p.imag):
        raise LeadLagError(_("p must be finite, got {p}").format(p=p))
    if abs(p) >= 1.0:
        raise LeadLagError(
            _(
                    "p = {p:.6g} has |p| = {abs_p:.6g} >= 1: a closed-loop pole outside (or on) "
                    "the unit circle is unstable; choose |p| < 1").format(p=p, abs_p=abs(p))
        )
    if abs(p.imag) <= 1e-12 * max(1.0, abs(p)):
        raise LeadLagError(
            _(
                    "p = {p_real:.6g} is real: the design places a complex pair p, p*; give a "
                    "complex p (e.g. labkit.specs.z_poles(zeta, wn, Ts) with zeta < 1)").format(
                    p_real=p.real)
        )
    p = complex(p.real, abs(p.imag))

    poles = np.roots(den)
    zeros = np.roots(num) if num.size > 1 else np.array([], dtype=complex)
    alpha = _pick_pair(poles, cancel)
    scale = max(1.0, abs(p))
    for q in list(poles) + list(zeros) + [1.0 + 0j]:
        if abs(p - q) < 1e-9 * scale:
            raise LeadLagError(_(
                    "p = {p:.6g} coincides with a plant pole/zero or z = 1").format(p=p))

    Gp = np.polyval(num, p) / np.polyval(den, p)          # plant at p, evaluated exactly
    zc = (p - alpha) * (p - np.conj(alpha))               # controller zeros at p
    # sums of the angles from the loop's zeros and known poles to p (root-locus condition)
    zero_angles = float(np.sum(np.angle(p - zeros)) + np.angle(p - alpha)
                        + np.angle(p - np.conj(alpha)))
    pole_angles = float(np.sum(np.angle(p - poles)) + np.angle(p - 1.0))
    # angle condition: arg C(p)G(p) = zero_angles - pole_angles - arg(p - beta) = pi (mod 2pi)
    # (computed from the complex values, so no sum-of-angles wrap-around issue)
    theta = float(np.mod(np.angle(Gp * zc / (p - 1.0)) - np.pi, 2 * np.pi))
    eps = 1e-9
    if not (eps < theta < np.pi - eps):
        raise LeadLagError(
            _(
                    "angle condition: the extra pole must see p under {np_degrees_theta:.3f} deg, "
                    "which no real beta gives with K > 0 (p lies on the complementary root locus "
                    "of this structure); move p or change the controller structure").format(
                    np_degrees_theta=np.degrees(theta))
        )
    beta = float(p.real - p.imag / np.tan(theta))
    C0 = zc / ((p - 1.0) * (p - beta))
    K = float(1.0 / abs(C0 * Gp))                          # magnitude condition (eq 19)

    cnum = K * np.real(np.poly([alpha, np.conj(alpha)]))
    cden = np.real(np.poly([1.0, beta]))
    C = ct.tf(cnum, cden, Ts, name="C", inputs="e", outputs="u")
    warns = []
    if abs(beta) >= 1.0:
        warns.append(
            _(
                    "controller pole beta = {beta:.6g} is outside the unit circle: the controller "
                    "is unstable on its own (the firmware's coefficient check refuses it)").format(
                    beta=beta)
        )
    # p, p* are placed, but the other closed-loop poles go where the root locus takes them;
    # the cancelled pair stays in the loop (internally) whatever the controller does
    char = _polyadd(np.convolve(cden, den), np.convolve(cnum, num))      # 1 + C G = 0
    bad = [q for q in np.roots(char) if abs(q) >= 1.0 - 1e-9]
    if bad:
        warns.append(
            _("closed loop UNSTABLE: besides p, p* it has pole(s) ")
            + ", ".join(f"{q.real:.6g}{q.imag:+.6g}j (|z| {abs(q):.4f})" for q in bad)
            + _(" on or outside the unit circle; move p (or cancel another pair)")
        )
    Gname = _siso_tf(Gz)
    return LeadLagDesign(K=K, alpha=complex(alpha), beta=beta, C=C, Gz=Gname, p=p, Ts=Ts,
                         beta_angle=theta, zero_angles=zero_angles, pole_angles=pole_angles,
                         warnings=tuple(warns))


def scale_frequency(G, factor: float, name: str | None = None):
    """The continuous plant G(s / factor): every pole and zero multiplied by ``factor``, the
    DC gain kept. ``factor = 0.9`` is a plant 10 % slower (rise, peak and settling times
    about 11 % longer) -- the kind of drift seed 000 reports after four weeks."""
    G = _siso_tf(G, "G")
    if G.dt not in (0, None):
        raise LeadLagError(_("scale_frequency needs a continuous-time plant (dt = 0)"))
    if not factor > 0:
        raise LeadLagError(_("factor must be > 0, got {factor!r}").format(factor=factor))
    num = np.trim_zeros(np.asarray(G.num[0][0], float), "f")
    den = np.trim_zeros(np.asarray(G.den[0][0], float), "f")
    n = den.size - 1
    m = num.size - 1
    # G(s/f) = sum b_i (s/f)^(m-i) / sum a_i (s/f)^(n-i); multiply through by f^n
    dnew = den * factor ** np.arange(n + 1)
    nnew = num * factor ** (n - m + np.arange(m + 1))
    return ct.tf(nnew, dnew, name=name or f"{G.name}_x{factor:g}".replace(".", "p"))


@dataclass
class LoopRecord:
    """Samples of a simulated loop (seed 000 eqs 23-25): r, e, u (applied), v (controller
    output before saturation), y (plant output), ym (what the ADC read) and the actuator
    limits used (None: no clamp)."""

    t: np.ndarray
    r: np.ndarray
    e: np.ndarray
    u: np.ndarray
    v: np.ndarray
    y: np.ndarray
    ym: np.ndarray
    u_limits: tuple | None = None

    @property
    def saturated(self) -> np.ndarray:
        """Boolean mask of the samples where the actuator clamped (v outside the limits;
        PWM quantisation alone does not count)."""
        if self.u_limits is None:
            return np.zeros(self.v.shape, dtype=bool)
        return (self.v < self.u_limits[0]) | (self.v > self.u_limits[1])


def _monic(num, den, what):
    num = _lead_trim(num)
    den = _lead_trim(den)
    if den.size == 0 or den[0] == 0:
        raise LeadLagError(_("{what} has a zero denominator").format(what=what))
    if num.size > den.size:
        raise LeadLagError(_(
                "{what} is improper (numerator degree > denominator degree)").format(what=what))
    b = np.concatenate([np.zeros(den.size - num.size), num]) / den[0]
    return b, den / den[0]


class RecursiveLaw:
    """The controller's recursive equation (seed 000 eq 24) with e = r - y (eq 25):
    ``v[k] = sum_i d_i e[k-i] - sum_i g_i h[k-i]``, where the history h holds the
    controller's own output v (``windup=True``, as the SOS firmware's internal state) or the
    input actually applied (``windup=False``: the clamped u, as the RST firmware)."""

    def __init__(self, bc: np.ndarray, ac: np.ndarray, windup: bool = True):
        self._polys = (np.asarray(bc, dtype=float), np.asarray(ac, dtype=float))
        self.b0 = float(bc[0])
        self.bc = [float(x) for x in bc[1:]]      # d_1, d_2, ... (plain floats: this runs
        self.ac = [float(x) for x in ac[1:]]      # once per sample, in the sliders too)
        self.windup = windup
        self.reset()

    def reset(self) -> None:
        nc = len(self.ac)
        self.e_hist = [0.0] * nc       # e[k-1], e[k-2], ...
        self.v_hist = [0.0] * nc       # controller output (or applied input) history
        self.v = 0.0
        self._e = 0.0

    def step(self, r: float, y: float) -> float:
        e = r - y
        v = self.b0 * e
        for d, eh, g, vh in zip(self.bc, self.e_hist, self.ac, self.v_hist):
            v += d * eh - g * vh
        self.v = v
        self._e = e
        return v

    def linear_polys(self):
        """(num, den) of C(z): without a clamp the history choice makes no difference."""
        return self._polys

    def track(self, u: float) -> None:
        if self.e_hist:
            self.e_hist = [self._e] + self.e_hist[:-1]
            self.v_hist = [self.v if self.windup else u] + self.v_hist[:-1]


def simulate_recursive(Gz, C, r, *, board=None, u_limits=None,
                       windup: bool = True) -> LoopRecord:
    """Simulate the loop sample by sample (seed 000 eqs 23-25) in the kit's one sampled
    loop (:func:`labkit.loop.simulate`).

    Plant (eq 23): ``Gz`` (strictly proper, as a ZOH plant is), stepped one period at a time.
    Controller (eq 24): v[k] = sum_i d_i e[k-i] - sum_i g_i v[k-i] (or of u, see ``windup``),
    :class:`RecursiveLaw`. Error (eq 25): e[k] = r[k] - c_adc[k].

    ``board`` (a :class:`labkit.boards.BoardSpec`, e.g. ``F28335``) quantises the
    measurement through the ADC and the actuator through the PWM, both saturating at the
    converters' ranges; ``u_limits=(umin, umax)`` clamps the actuator (default: the board's
    PWM range, or no clamp without a board). With ``windup=True`` the controller's own
    history holds its unclamped output (as the SOS firmware's internal state does); with
    ``False`` the clamped value re-enters it (anti-windup as in the RST firmware).
    Plant and controller start at rest at zero (the seed's start-up step from 0 V).
    """
    num_p, den_p, Ts = _discrete_plant(Gz)
    bp, ap = _monic(num_p, den_p, "Gz")
    if bp[0] != 0.0:
        raise LeadLagError(_("Gz must be strictly proper (a ZOH plant is): algebraic loop"))
    Cd = _siso_tf(C, "C")
    bc, ac = _monic(Cd.num[0][0], Cd.den[0][0], "C")
    r = np.asarray(r, dtype=float)
    if r.ndim != 1 or r.size == 0 or not np.all(np.isfinite(r)):
        raise LeadLagError(_("r must be a non-empty 1-D array of finite values"))
    if u_limits is None and board is not None:
        u_limits = (board.u_min, board.u_max)
    if u_limits is not None:
        lo, hi = float(u_limits[0]), float(u_limits[1])
        if not lo < hi:
            raise LeadLagError(_(
                    "u_limits must be (umin, umax) with umin < umax, got {u_limits}").format(
                    u_limits=u_limits))
        u_limits = (lo, hi)
    plant = DiscretePlant.from_polys(bp, ap, Ts)       # eq 23
    run = simulate(RecursiveLaw(bc, ac, windup), plant, r, Ts=Ts, board=board,
                   u_limits=u_limits)
    return LoopRecord(t=run.t, r=run.r, e=run.r - run.ym, u=run.u, v=run.v, y=run.y,
                      ym=run.ym, u_limits=u_limits)


# ============================================================ feasible design targets ==
@dataclass(frozen=True)
class PoleTarget:
    """The desired pole a chapter-4 design goes on with (:func:`feasible_target`).

    ``zeta``, ``wn`` [rad/s] and ``p`` (eq 17, with wd) of the design; ``requested_wn`` the
    natural frequency asked for (the damping is kept); ``reason`` why the requested pole is
    infeasible on this plant ("" when it is feasible: then ``wn == requested_wn``);
    ``design`` the :class:`LeadLagDesign` at ``p``; ``u_range`` the (min, max) of the
    linear control signal over the step from the operating point; ``u_limits`` the
    actuator's range it was judged against."""

    zeta: float
    wn: float
    Ts: float
    p: complex
    requested_wn: float
    reason: str
    design: LeadLagDesign
    u_range: tuple
    u_limits: tuple

    @property
    def moved(self) -> bool:
        """True when the requested target was infeasible and the pole was moved."""
        return bool(self.reason)

    def summary(self) -> str:
        """What a student reads: feasible as asked, or why not and where the pole went."""
        ts_req = settling_time(self.zeta, self.requested_wn)
        head = (_(
                "requested: zeta = {zeta:.4f}, wn = {requested_wn:.2f} rad/s (envelope ts5% "
                "{ts_req_1e3:.2f} ms)").format(
                zeta=self.zeta, requested_wn=self.requested_wn, ts_req_1e3=ts_req * 1e3))
        u = (_(
                "u over the step {u_range_0:.3f} .. {u_range_1:.3f} V within {u_limits_0:g} .. "
                "{u_limits_1:g} V").format(
                u_range_0=self.u_range[0], u_range_1=self.u_range[1], u_limits_0=self.u_limits[0], u_limits_1=self.u_limits[1]))
        if not self.moved:
            return _(
                    "{head}: feasible on this board (K = {design_K:.4f}, {u})").format(
                    head=head, design_K=self.design.K, u=u)
        ts = settling_time(self.zeta, self.wn)
        return (_(
                "{head}: INFEASIBLE on this board, {reason}.\nnearest feasible target (same "
                "zeta): wn = {wn:.2f} rad/s ({wn_self_requested_wn:.3f}x), envelope ts5% "
                "{ts_1e3:.2f} ms; K = {design_K:.4f}, {u}. The chapter goes on with it.").format(
                head=head, reason=self.reason, wn=self.wn, wn_self_requested_wn=self.wn / self.requested_wn, ts_1e3=ts * 1e3, design_K=self.design.K, u=u))


def _step_effort(design: LeadLagDesign, r0: float, step: float, n: int) -> np.ndarray:
    """The linear control signal [V] of a ``step`` from the operating point ``r0`` (the
    plant's input ``r0 / G(1)`` plus the effort transfer C / (1 + C G) times the step)."""
    gnum, gden, _unused = _discrete_plant(design.Gz)
    cnum, cden = design.controller_coefficients()
    num = np.convolve(cnum, gden)
    den = _polyadd(np.convolve(cden, gden), np.convolve(cnum, gnum))
    u0 = r0 / (np.sum(gnum) / np.sum(gden))
    return u0 + step * lfilter(num, den, np.ones(n))


def check_target(Gz, zeta: float, wn: float, *, u_limits, r0: float = 1.0,
                 step: float = 0.5):
    """``(design, reason, u_range)`` of the lead-lag at the pole ``(zeta, wn)`` on ``Gz``:
    ``reason`` is "" when the design exists (angle condition with K > 0), its controller
    and closed loop are stable and the linear control signal of a ``step`` from ``r0``
    stays within ``u_limits``; otherwise it says which of these fails (``design`` is None
    when none exists)."""
    _num, _den, Ts = _discrete_plant(Gz)
    lo, hi = (float(u_limits[0]), float(u_limits[1]))
    if not lo < hi:
        raise LeadLagError(_(
                "u_limits must be (umin, umax) with umin < umax, got {u_limits}").format(
                u_limits=u_limits))
    p = complex(z_poles(zeta, wn, Ts))
    try:
        d = leadlag_cancel(Gz, p)
    except LeadLagError as exc:
        return None, _("no lead-lag places the pole there ({exc})").format(exc=exc), (np.nan, np.nan)
    if d.warnings:
        return d, "; ".join(d.warnings), (np.nan, np.nan)
    n = int(min(20000, np.ceil(10.0 / (zeta * wn * Ts)) + 50))
    u = _step_effort(d, r0, step, n)
    u_range = (float(np.min(u)), float(np.max(u)))
    if u_range[1] > hi or u_range[0] < lo:
        return d, (_(
                "the {step:g} V step from {r0:g} V asks the actuator for {u_range_0:.3f} .. "
                "{u_range_1:.3f} V, beyond its {lo:g} .. {hi:g} V").format(
                step=step, r0=r0, u_range_0=u_range[0], u_range_1=u_range[1], lo=lo, hi=hi)), \
            u_range
    return d, "", u_range


def feasible_target(Gz, zeta: float, wn: float, *, u_limits, r0: float = 1.0,
                    step: float = 0.5, span: tuple = (0.1, 10.0)) -> PoleTarget:
    """The desired pole ``(zeta, wn)`` if the lead-lag by cancellation is feasible there on
    ``Gz``, else the nearest feasible one with the same damping (seed 000 section 2.4's
    overshoot kept, the settling time moved).

    Feasible (:func:`check_target`): the angle condition has a real beta with K > 0, the
    controller and the closed loop are stable, and the linear control signal of the
    experiment (a ``step`` [V] from the operating point ``r0`` [V], seed 000 section 2.5.5:
    1.0 -> 1.5 V) stays within the actuator's ``u_limits`` (the F28335's PWM, 0 .. 3.3 V).
    ``wn`` is searched over ``span`` times the requested value (nearest in ratio), then
    refined by bisection to the boundary of the feasible region. :class:`LeadLagError`
    when nothing in the span is feasible.
    """
    zeta, wn = float(zeta), float(wn)
    if not (0.0 < zeta < 1.0) or not (np.isfinite(wn) and wn > 0):
        raise LeadLagError(_(
                "zeta = {zeta!r} must be in (0, 1) and wn = {wn!r} positive").format(
                zeta=zeta, wn=wn))
    _num, _den, Ts = _discrete_plant(Gz)
    limits = (float(u_limits[0]), float(u_limits[1]))

    def target(w, reason, d, u):
        return PoleTarget(zeta=zeta, wn=float(w), Ts=Ts, p=complex(z_poles(zeta, w, Ts)),
                          requested_wn=wn, reason=reason, design=d, u_range=u,
                          u_limits=limits)

    d, reason, u = check_target(Gz, zeta, wn, u_limits=limits, r0=r0, step=step)
    if not reason:
        return target(wn, "", d, u)
    # the pole must stay inside the unit circle's useful part: wd Ts < pi
    top = min(span[1], 0.99 * np.pi / (Ts * np.sqrt(1.0 - zeta**2)) / wn)
    grid = np.exp(np.linspace(np.log(span[0]), np.log(top), 241))
    order = np.argsort(np.abs(np.log(grid)), kind="stable")
    for i in order:
        di, ri, ui = check_target(Gz, zeta, wn * grid[i], u_limits=limits, r0=r0,
                                  step=step)
        if ri:
            continue
        # bisect (in log wn) between this feasible factor and the requested one
        good, bad = np.log(grid[i]), 0.0
        for _unused in range(40):
            mid = 0.5 * (good + bad)
            dm, rm, um = check_target(Gz, zeta, wn * np.exp(mid), u_limits=limits, r0=r0,
                                      step=step)
            if rm:
                bad = mid
            else:
                good, di, ui = mid, dm, um
            if abs(good - bad) < 1e-6:
                break
        return target(wn * np.exp(good), reason, di, ui)
    raise LeadLagError(
        _(
                "no feasible pole with zeta = {zeta:.4g} and wn in {span_0_wn:.4g} .. "
                "{top_wn:.4g} rad/s on this plant (at the requested wn: {reason}); change zeta, "
                "the actuator range or the step").format(
                zeta=zeta, span_0_wn=span[0] * wn, top_wn=top * wn, reason=reason))
