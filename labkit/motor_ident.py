"""DC-motor parameter identification of seed 001, chapter 4 (experiments 4.1-4.3).

- Experiment 4.1 (section 4.3): steady tachometer voltage for DC armature levels
  (``steady_levels``); polynomial least squares (4.19)-(4.22) with ``a_q = 0`` (obs. 4.1 i)
  and the order chosen by the residual decrease (obs. 4.1 ii) (``choose_order``); the
  derivative of the polynomial gives the linear region (steps 3-4), a straight line through
  the points of that region (obs. 4.1 iii) locates the dead zone (``linear_region``).
- Experiment 4.2 (section 4.4): K-bar (4.28), Kt (4.29) and Kg = Ka (4.32) at an operating
  point (``gains``). Eq (4.32) neglects ``Ra f`` against ``Ka Kg`` in (4.30); once Ra and f
  are known, ``kg_from_4_30`` solves (4.30) exactly.
- Experiment 4.3 (section 4.5): least squares (4.40a)-(4.40b) on PRBS data, solved as
  (4.41a)-(4.41b) (errata: the handout's (4.41) cites (4.39a) where (4.40a) is meant), and
  (4.42) -> Ra, La, J, f (``ls_parameters``). The mechanical regression carries one extra
  column of ones: inside the linear region the Coulomb friction is a constant torque Tc, and
  without that column it would bias f and J (it also estimates Tc).
- The decoupled regressions (4.39) assume u_e and u_m constant between samples, which they are
  not (vt and ia move within a sample); on exact data this leaves a small bias.
  ``identify_parameters`` removes it (and the (4.32) approximation) by simulating the
  identified model (4.18) with the measured input and correcting the estimates until the same
  least squares applied to the simulated record returns the estimates of the measured one
  (a fixed-point iteration; on noise-free data it converges to the true parameters).
- Validation (section 4.6.3): the identified model (4.18) driven by the measured va, measured
  and simulated ia, vt overlaid, with fit % (``validate``).

``identify()`` runs the whole pipeline on the shipped records in ``data/motor``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import control
import numpy as np

from labkit import LabkitError
from labkit import identify as _identify
from labkit.design import pi_tustin
from labkit.io import load
from labkit.io.paths import data_path
from labkit.plant import IdentifiedPlant, PlantFileError, resolve
from labkit.virtual.motor import CURRENT_SENSOR_GAIN, RAD_S_PER_RPM, MotorParams
from labkit.i18n import _


class MotorIdentError(LabkitError):
    """The motor records or arguments cannot give the asked-for estimate."""


# -- experiment 4.1 ----------------------------------------------------------------------
@dataclass
class SteadyLevels:
    """Steady-state means per DC level (the student's table 4.1)."""

    u: np.ndarray       #: board output of each level [V]
    va: np.ndarray      #: armature voltage [V]
    vt: np.ndarray      #: tachometer voltage [V]
    vi: np.ndarray      #: current-sensor voltage [V]
    rpm: np.ndarray     #: optical tachometer [rpm]

    @property
    def w(self) -> np.ndarray:
        """Speed [rad/s] (obs. 4.3: Kt must be in V/(rad/s))."""
        return self.rpm * RAD_S_PER_RPM


def steady_levels(cap, steady_s: float = 0.5, min_hold_s: float | None = None) -> SteadyLevels:
    """Split a DC-level record at the changes of the board output ``u`` and average each
    channel over the last ``steady_s`` seconds of every level (levels shorter than
    ``min_hold_s``, default ``steady_s``, are dropped: e.g. a settling prefix cut short)."""
    for ch in ("u", "va", "vt"):
        if ch not in cap:
            raise MotorIdentError(_(
                    "DC-level record needs channel {ch!r}; it has {cap_names}").format(
                    ch=ch, cap_names=cap.names))
    u = cap["u"]
    t = cap.t
    edges = np.flatnonzero(np.diff(u) != 0) + 1
    starts = np.concatenate([[0], edges])
    ends = np.concatenate([edges, [u.size]])
    min_hold = steady_s if min_hold_s is None else min_hold_s
    out = {k: [] for k in ("u", "va", "vt", "vi", "rpm")}
    for a, b in zip(starts, ends):
        t_end = t[b - 1]
        if t_end - t[a] < min_hold:
            continue
        sel = slice(a, b)
        mask = t[sel] >= t_end - steady_s
        for k in out:
            out[k].append(float(np.mean(cap[k][sel][mask])) if k in cap else float("nan"))
    if len(out["u"]) < 2:
        raise MotorIdentError(_(
                "found {len_out_u} DC level(s) held >= {min_hold} s in "
                "{cap_source_or_the_record}; need at least 2").format(
                len_out_u=len(out['u']), min_hold=min_hold, cap_source_or_the_record=cap.source or _('the record')))
    return SteadyLevels(*(np.array(out[k]) for k in ("u", "va", "vt", "vi", "rpm")))


def _levels(va, vt) -> tuple[np.ndarray, np.ndarray]:
    """The DC levels of experiment 4.1 as float arrays; clear errors for bad shapes/values."""
    va = np.asarray(va, dtype=float)
    vt = np.asarray(vt, dtype=float)
    if va.ndim != 1 or va.shape != vt.shape:
        raise MotorIdentError(_(
                "va and vt must be 1-D of equal length, got shapes {va_shape} and {vt_shape}").format(
                va_shape=va.shape, vt_shape=vt.shape))
    if not (np.all(np.isfinite(va)) and np.all(np.isfinite(vt))):
        raise MotorIdentError(_("va and vt must be finite (NaN or inf in the DC levels)"))
    return va, vt


def fit_polynomial(va, vt, q: int, through_origin: bool = True) -> tuple[np.ndarray, float]:
    """Least-squares polynomial (4.19) of degree ``q``: coefficients ``[a0 .. aq]`` (highest
    power first, numpy.polyval order) and the residual norm ``||A x - b||_2`` (4.21)-(4.22).
    ``through_origin`` imposes ``a_q = 0`` (obs. 4.1 i). Columns are scaled before solving
    (same solution as (4.22), better conditioned)."""
    va, vt = _levels(va, vt)
    if q < 1:
        raise MotorIdentError(_("polynomial degree q must be >= 1, got {q!r}").format(q=q))
    low = 1 if through_origin else 0
    if va.size <= q - low + 1:
        raise MotorIdentError(_(
                "{va_size} points cannot fit a degree-{q} polynomial").format(va_size=va.size, q=q))
    s = float(np.max(np.abs(va))) or 1.0
    powers = np.arange(q, low - 1, -1)
    A = (va[:, None] / s) ** powers[None, :]
    x, *_unused = np.linalg.lstsq(A, vt, rcond=None)
    resid = float(np.linalg.norm(A @ x - vt))
    coeffs = x / s ** powers
    if through_origin:
        coeffs = np.append(coeffs, 0.0)
    return coeffs, resid


def choose_order(va, vt, q_max: int = 12, min_decrease: float = 0.1,
                 through_origin: bool = True) -> tuple[int, list[float]]:
    """Degree of (4.19) by obs. 4.1 (ii): raise q from 1 while the residual norm still drops
    significantly. A step counts as significant when it lowers ``||e||_2`` by at least
    ``min_decrease`` (relative); q stops at the first degree after which two successive
    steps are both insignificant (one flat step alone is common: a dead zone and a
    saturation make the curve roughly odd about the middle, so odd and even degrees
    alternate). Also stops where the scaled matrix becomes nearly singular. Returns q and the
    norms for q = 1, 2, ..."""
    va, vt = _levels(va, vt)
    norms = []
    for q in range(1, q_max + 1):
        try:
            coeffs, r = fit_polynomial(va, vt, q, through_origin)
        except MotorIdentError:
            break
        s = float(np.max(np.abs(va))) or 1.0
        A = (np.asarray(va, float)[:, None] / s) ** np.arange(q, 0 if through_origin else -1, -1)
        if np.linalg.cond(A) > 1e10:
            break
        norms.append(r)
    if not norms:
        raise MotorIdentError(_("not enough DC levels for any polynomial fit"))

    def significant(k):        # step from degree k to k + 1 (1-based degrees)
        return norms[k - 1] > 0 and (norms[k - 1] - norms[k]) / norms[k - 1] >= min_decrease

    q = 1
    while q < len(norms):
        if significant(q) or (q + 1 < len(norms) and significant(q + 1)):
            q += 1
        else:
            break
    return q, norms


def plateau_run(d, tol: float = 0.1) -> tuple[int, int]:
    """Indices ``(a, b)`` of the longest run of ``d`` within ``tol`` (relative) of its
    plateau, the median of the values above half the maximum (step 4 of experiment 4.1 on the
    derivative of the polynomial; ``d`` must have a positive maximum)."""
    d = np.asarray(d, dtype=float)
    top = float(np.max(d))
    if not top > 0:
        raise MotorIdentError(_(
                "the derivative never rises above zero (largest {top:.3g})").format(top=top))
    plateau = float(np.median(d[d >= 0.5 * top]))
    ok = np.abs(d - plateau) <= tol * plateau
    edges = np.diff(np.r_[0, ok.astype(int), 0])
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
    k = int(np.argmax(ends - starts))
    return int(starts[k]), int(ends[k])


@dataclass
class LinearRegion:
    """Result of experiment 4.1."""

    q: int                      #: chosen polynomial degree
    norms: list[float]          #: residual norms for q = 1, 2, ...
    coeffs: np.ndarray          #: polynomial (4.19), highest power first
    grid: np.ndarray            #: va grid of the derivative
    deriv: np.ndarray           #: dp/dva on the grid (step 3)
    lo: float                   #: linear region [V of va]
    hi: float
    slope: float                #: straight line vt = slope va + intercept in the region
    intercept: float
    dead_zone: float            #: va where that line crosses vt = 0

    def contains(self, va) -> np.ndarray:
        va = np.asarray(va, dtype=float)
        return (va >= self.lo) & (va <= self.hi)


def linear_region(va, vt, tol: float = 0.1, q: int | None = None, **order_kw) -> LinearRegion:
    """Experiment 4.1, steps 2-4: fit (4.19), differentiate, and take as linear region the
    longest interval where the derivative stays within ``tol`` (relative) of its plateau
    ("approximately parallel to the abscissa"); then fit a straight line to the points inside
    it (obs. 4.1 iii): its zero crossing is the end of the dead zone.

    The plateau is the median of the derivative where it exceeds half its maximum (where the
    shaft turns), not the maximum itself: a polynomial through the corner of the dead zone
    rings, and the highest swing of that ringing would make a region of a few tenths of a
    volt around itself (:func:`plateau_run`).

    Levels at which the tachometer reading is clipped (two or more levels with the same
    largest reading: the acquisition board's input limit) are left out first: they are the
    board, not the motor, and a polynomial through the corner would bend the derivative."""
    va, vt = _levels(va, vt)
    top = vt >= vt.max() - 1e-9 * (abs(vt.max()) + 1.0)
    if top.sum() >= 2 and (~top).sum() >= 3:
        va, vt = va[~top], vt[~top]
    if q is None:
        q, norms = choose_order(va, vt, **order_kw)
    else:
        norms = [fit_polynomial(va, vt, k)[1] for k in range(1, q + 1)]
    coeffs, _unused = fit_polynomial(va, vt, q)
    grid = np.linspace(va.min(), va.max(), 2001)
    d = np.polyval(np.polyder(coeffs), grid)
    k = int(np.argmax(d))
    if not d[k] > 0:
        raise MotorIdentError(
            _(
                    "the steady tachometer voltage does not rise with va (largest slope {d_k:.3g} "
                    "V/V over {va_min:.3g}..{va_max:.3g} V): the motor did not turn (amplifier "
                    "off, levels inside the dead zone, tachometer disconnected?)").format(
                    d_k=d[k], va_min=va.min(), va_max=va.max()))
    a, b = plateau_run(d, tol)
    lo, hi = float(grid[a]), float(grid[b])
    inside = (va >= lo) & (va <= hi)
    if inside.sum() < 2:
        raise MotorIdentError(_(
                "only {int_inside_sum} DC level(s) inside the linear region [{lo:.3f}, {hi:.3f}] "
                "V; use finer levels").format(int_inside_sum=int(inside.sum()), lo=lo, hi=hi))
    slope, intercept = np.polyfit(va[inside], vt[inside], 1)
    res = vt[inside] - (slope * va[inside] + intercept)
    spread = float(np.sum((vt[inside] - vt[inside].mean()) ** 2))
    if not slope > 0 or spread == 0 or float(np.sum(res ** 2)) > 0.1 * spread:
        raise MotorIdentError(
            _(
                    "no linear rise of vt with va in [{lo:.3g}, {hi:.3g}] V (line slope "
                    "{slope:.3g} V/V, explains less than 90 % of the variation): the motor did "
                    "not turn (amplifier off, levels inside the dead zone, tachometer "
                    "disconnected?)").format(lo=lo, hi=hi, slope=slope))
    return LinearRegion(q, norms, coeffs, grid, d, lo, hi, float(slope), float(intercept),
                        float(-intercept / slope))


# -- experiment 4.2 ----------------------------------------------------------------------
@dataclass
class Gains:
    """Result of experiment 4.2."""

    Kbar: float      #: DC gain vt/va at the operating point (4.28) [V/V]
    Kt: float        #: tachometer constant (4.29) [V s/rad]
    Kg: float        #: back-emf constant by (4.32) [V s/rad]; Ka = Kg (SI)
    va0: float       #: operating point
    vt0: float
    w0: float

    @property
    def Ka(self) -> float:
        return self.Kg


def gains(levels: SteadyLevels, va0: float | None = None) -> Gains:
    """Experiment 4.2: deviations from the operating point (the level nearest ``va0``,
    default the middle level) and the one-parameter least squares (4.28), (4.29); Kg by
    (4.32)."""
    va, vt, w = levels.va, levels.vt, levels.w
    if not np.all(np.isfinite(w)):
        raise MotorIdentError(_("experiment 4.2 needs the optical tachometer channel 'rpm'"))
    if va0 is not None:
        try:
            va0 = float(va0)
        except (TypeError, ValueError):
            raise MotorIdentError(_("va0 = {va0!r} must be a number (volts)").format(va0=va0)) from None
        if not math.isfinite(va0):
            raise MotorIdentError(_("va0 = {va0!r} must be finite").format(va0=va0))
    k = va.size // 2 if va0 is None else int(np.argmin(np.abs(va - va0)))
    dva, dvt, dw = va - va[k], vt - vt[k], w - w[k]
    if not np.any(dva) or not np.any(dw):
        raise MotorIdentError(_("experiment 4.2 needs at least two different levels"))
    kbar = float(dva @ dvt / (dva @ dva))            # (4.28)
    kt = float(dw @ dvt / (dw @ dw))                 # (4.29)
    return Gains(kbar, kt, kt / kbar, float(va[k]), float(vt[k]), float(w[k]))   # (4.32)


def kg_from_4_30(Kbar: float, Kt: float, Ra: float, f: float) -> float:
    """Solve (4.30) exactly for Kg = Ka: ``Kbar = Kt Kg / (Ra f + Kg^2)``, the root near
    (4.32)'s ``Kt / Kbar``."""
    disc = Kt * Kt - 4.0 * Kbar * Kbar * Ra * f
    if disc < 0:
        raise MotorIdentError(_(
                "(4.30) has no real Kg for Kbar={Kbar:.6g}, Kt={Kt:.6g}, Ra f={Ra_f:.6g}").format(
                Kbar=Kbar, Kt=Kt, Ra_f=Ra * f))
    return (Kt + math.sqrt(disc)) / (2.0 * Kbar)


# -- experiment 4.3 ----------------------------------------------------------------------
@dataclass
class Parameters:
    """Ra, La, J, f (4.42) with the discrete quantities of (4.41) they come from."""

    Ra: float
    La: float
    J: float
    f: float
    Tc: float            #: Coulomb torque from the intercept column [N m]
    Kg: float            #: Kg = Ka used in u_e, u_m (4.34)
    Kt: float
    phi_e: float = float("nan")
    gamma_e: float = float("nan")
    phi_m: float = float("nan")
    gamma_m: float = float("nan")
    iterations: int = 0

    def vector(self) -> np.ndarray:
        return np.array([self.Ra, self.La, self.J, self.f, self.Tc])

    def motor_params(self, base: MotorParams | None = None) -> MotorParams:
        """These estimates as ``MotorParams`` (other fields from ``base``)."""
        base = base or MotorParams()
        return base.replace(Ra=self.Ra, La=self.La, J=self.J, f=self.f, Kg=self.Kg,
                            Ka=self.Kg, Kt=self.Kt, Tc=max(self.Tc, 0.0))


@dataclass
class PrbsRecord:
    """Experiment 4.3 samples: va, ia (amps) and vt at t_k = t0 + k h."""

    h: float
    va: np.ndarray
    ia: np.ndarray
    vt: np.ndarray
    t: np.ndarray = field(default=None)


def prbs_record(cap, t_start: float | None = None,
                current_gain: float = CURRENT_SENSOR_GAIN) -> PrbsRecord:
    """The samples of an experiment-4.3 record used by the least squares: from ``t_start``
    (default 0.2 s before the PRBS starts, ``meta['prbs_start_s']``, when the motor is at
    its operating point) on; ia = 2.8633 vi (obs. 4.5)."""
    for ch in ("va", "vi", "vt"):
        if ch not in cap:
            raise MotorIdentError(_(
                    "PRBS record needs channel {ch!r}; it has {cap_names}").format(
                    ch=ch, cap_names=cap.names))
    if t_start is None:
        t_start = max(float(cap.meta.get("prbs_start_s", 0.0)) - 0.2, float(cap.t[0]))
    c = cap.slice(t_start, None)
    dt = np.diff(c.t)
    h = float(np.median(dt))
    if np.max(np.abs(dt - h)) > 1e-6 * h + 1e-12:
        raise MotorIdentError(_("PRBS record is not uniformly sampled"))
    return PrbsRecord(h, c["va"].copy(), current_gain * c["vi"], c["vt"].copy(), c.t.copy())


def ls_parameters(rec: PrbsRecord, Kg: float | None, Kt: float, Ka: float | None = None,
                  coulomb: bool = True) -> Parameters:
    """Experiment 4.3, steps 2-4: u_e, u_m (4.34); regressions (4.40a), (4.40b) solved by
    least squares (4.41a), (4.41b); Ra, La, f, J by (4.42). ``coulomb`` adds the column of
    ones to (4.40b) (constant Coulomb torque in the linear region).

    ``Kg=None`` estimates Kg from the same record: (4.40a) with u_e split into its two
    measured columns, ``ia(k+1) = phi_e ia(k) + gamma_e va(k) - gamma_e (Kg/Kt) vt(k)``,
    instead of taking Kg from (4.32); then Ka = Kg in (4.34b)."""
    h = rec.h
    ia, vt, va = rec.ia, rec.vt, rec.va
    if ia.size < 10:
        raise MotorIdentError(_("PRBS record too short for the least squares (4.40)"))
    if Kg is None:
        Me = np.column_stack([ia[:-1], va[:-1], vt[:-1]])
        xe, *_unused = np.linalg.lstsq(Me, ia[1:], rcond=None)
        Kg = float(-xe[2] * Kt / xe[1]) if xe[1] != 0 else float("nan")
    else:
        ue = va - (Kg / Kt) * vt                       # (4.34a)
        Me = np.column_stack([ia[:-1], ue[:-1]])       # (4.40a)
        xe, *_unused = np.linalg.lstsq(Me, ia[1:], rcond=None)       # (4.41a)
    Ka = Kg if Ka is None else Ka
    um = Ka * Kt * ia                                  # (4.34b)
    cols = [vt[:-1], um[:-1]] + ([np.ones(vt.size - 1)] if coulomb else [])
    Mm = np.column_stack(cols)                         # (4.40b)
    xm, *_unused = np.linalg.lstsq(Mm, vt[1:], rcond=None)   # (4.41b)
    phi_e, gamma_e = float(xe[0]), float(xe[1])
    phi_m, gamma_m = float(xm[0]), float(xm[1])
    if not (0 < phi_e < 1 and 0 < phi_m < 1 and gamma_e > 0 and gamma_m > 0 and Kg > 0):
        raise MotorIdentError(
            _(
                    "least squares gave phi_e={phi_e:.6g}, gamma_e={gamma_e:.6g}, "
                    "phi_m={phi_m:.6g}, gamma_m={gamma_m:.6g}, Kg={Kg:.6g}: not a stable "
                    "first-order pair; is the PRBS inside the linear region and are the channels "
                    "right?").format(
                    phi_e=phi_e, gamma_e=gamma_e, phi_m=phi_m, gamma_m=gamma_m, Kg=Kg))
    Ra = (1.0 - phi_e) / gamma_e                   # (4.42)
    La = -Ra * h / math.log(phi_e)
    f = (1.0 - phi_m) / gamma_m
    J = -f * h / math.log(phi_m)
    Tc = float(-xm[2] / (gamma_m * Kt)) if coulomb else 0.0
    return Parameters(Ra, La, J, f, Tc, float(Kg), Kt, phi_e, gamma_e, phi_m, gamma_m)


def simulate(params: MotorParams, va, h: float, x0=(0.0, 0.0), td=None):
    """The model (4.18), ZOH-discretised with step ``h``, driven by ``va`` (and load torque
    ``td``, scalar or array; the Coulomb torque enters here in the linear region) from
    ``x0 = (ia, vt)``; returns (ia, vt) at the sample instants."""

    va = np.asarray(va, dtype=float)
    td = np.broadcast_to(np.asarray(params.Tc if td is None else td, dtype=float), va.shape)
    sysd = control.c2d(params.linear_model(name="motor_model"), h, "zoh")
    resp = control.forced_response(sysd, U=np.vstack([va, td]), X0=np.asarray(x0, float))
    return resp.outputs[0], resp.outputs[1]


def _params_from(theta, Kt: float) -> MotorParams:
    Ra, La, J, f, Tc, Kg = (float(v) for v in theta)
    if min(Ra, La, J, Kg) <= 0:
        raise MotorIdentError(_(
                "the bias correction diverged (Ra={Ra:.4g}, La={La:.4g}, J={J:.4g}, Kg={Kg:.4g}); "
                "the record does not fit (4.18)").format(Ra=Ra, La=La, J=J, Kg=Kg))
    return MotorParams(Ra=Ra, La=La, J=J, f=max(f, 0.0), Kg=Kg, Ka=Kg, Kt=Kt, Tc=max(Tc, 0.0))


def identify_parameters(rec: PrbsRecord, Kbar: float, Kt: float, tol: float = 1e-12,
                        max_iter: int = 60) -> tuple[Parameters, Parameters]:
    """Returns (handout estimate, corrected estimate).

    The handout estimate is (4.40)-(4.42) with Kg from (4.32). The corrected one estimates
    Kg from the record too (``ls_parameters(Kg=None)``) and removes the bias of the decoupled
    regressions by indirect inference: with s(.) that least squares and theta = (Ra, La, J,
    f, Tc, Kg), iterate ``theta <- theta + s(measured) - s(simulate(theta))`` (simulate: the
    model (4.18) with the measured va and initial state). Its fixed point reproduces the
    measured statistics; on noise-free data it is the true motor."""
    handout = ls_parameters(rec, Kt / Kbar, Kt)                   # (4.32) -> (4.40)-(4.42)
    s_meas = ls_parameters(rec, None, Kt)
    theta = np.array([s_meas.Ra, s_meas.La, s_meas.J, s_meas.f, s_meas.Tc, s_meas.Kg])
    target = theta.copy()
    x0 = (rec.ia[0], rec.vt[0])
    it = 0
    for it in range(1, max_iter + 1):
        mp = _params_from(theta, Kt)
        ia_s, vt_s = simulate(mp, rec.va, rec.h, x0, td=theta[4])
        s = ls_parameters(PrbsRecord(rec.h, rec.va, ia_s, vt_s), None, Kt)
        sim = np.array([s.Ra, s.La, s.J, s.f, s.Tc, s.Kg])
        new = theta + (target - sim)
        change = np.max(np.abs(new - theta) / np.maximum(np.abs(new), 1e-300))
        theta = new
        if change < tol:
            break
    Ra, La, J, f, Tc, Kg = theta.tolist()
    return handout, Parameters(Ra, La, J, f, Tc, Kg, Kt, iterations=it)


# -- validation ----------------------------------------------------------------------------
def fit_percent(measured, simulated) -> float:
    """Normalised fit 100 (1 - ||y - y_sim|| / ||y - mean(y)||) [%]: ``labkit.identify.
    fit_percent`` (the one definition), its errors as :class:`MotorIdentError`."""
    try:
        return _identify.fit_percent(measured, simulated)
    except _identify.IdentifyError as exc:
        raise MotorIdentError(str(exc)) from None


@dataclass
class Validation:
    t: np.ndarray
    ia: np.ndarray
    vt: np.ndarray
    ia_sim: np.ndarray
    vt_sim: np.ndarray
    fit_ia: float
    fit_vt: float


def validate(params: Parameters, rec: PrbsRecord) -> Validation:
    """Section 4.6.3 items 2-3: simulate the identified (4.18) with the measured va (and the
    identified Coulomb torque as a constant load) and compare with the measured ia, vt."""
    mp = params.motor_params()
    ia_s, vt_s = simulate(mp, rec.va, rec.h, (rec.ia[0], rec.vt[0]), td=params.Tc)
    t = rec.t if rec.t is not None else rec.h * np.arange(rec.va.size)
    return Validation(t, rec.ia, rec.vt, ia_s, vt_s, fit_percent(rec.ia, ia_s),
                      fit_percent(rec.vt, vt_s))


# -- the whole pipeline ----------------------------------------------------------------------
@dataclass
class MotorIdentification:
    levels41: SteadyLevels
    region: LinearRegion
    levels42: SteadyLevels
    gains: Gains
    prbs: PrbsRecord
    handout: Parameters          #: (4.40)-(4.42) with Kg from (4.32)
    params: Parameters           #: bias-corrected
    validation: Validation

    def motor_params(self) -> MotorParams:
        return self.params.motor_params()


def identify(folder=None) -> MotorIdentification:
    """Run experiments 4.1, 4.2, 4.3 and the validation on the records in ``folder``
    (default the shipped ``data/motor``)."""


    folder = Path(folder) if folder is not None else data_path("motor")
    files = {k: folder / f"{k}.csv" for k in ("exp41_dc_levels", "exp42_operating_point",
                                              "exp43_prbs")}
    for k, p in files.items():
        if not p.exists():
            raise MotorIdentError(_(
                    "{p} is missing; regenerate it with 'python -m labkit data regenerate --only "
                    "motor'").format(p=p))
    lv41 = steady_levels(load(files["exp41_dc_levels"]))
    region = linear_region(lv41.va, lv41.vt)
    cap42 = load(files["exp42_operating_point"])
    lv42 = steady_levels(cap42)
    g = gains(lv42, cap42.meta.get("operating_point_va"))
    rec = prbs_record(load(files["exp43_prbs"]))
    lo, hi = float(rec.va.min()), float(rec.va.max())
    if not (region.lo <= lo and hi <= region.hi):
        raise MotorIdentError(_(
                "the PRBS spans va = {lo:.2f}..{hi:.2f} V, outside the linear region "
                "{region_lo:.2f}..{region_hi:.2f} V (obs. 4.2 ii)").format(
                lo=lo, hi=hi, region_lo=region.lo, region_hi=region.hi))
    handout, params = identify_parameters(rec, g.Kbar, g.Kt)
    return MotorIdentification(lv41, region, lv42, g, rec, handout, params,
                               validate(params, rec))


# -- the motor's board file ------------------------------------------------------------------
#: MotorParams fields a motor board file stores (under "motor")
BOARD_FIELDS = ("Ra", "La", "J", "f", "Kg", "Ka", "Kt", "Tc", "amp_gain")


def board(ident: MotorIdentification, source: str = "data/motor",
          name: str = "G_motor") -> IdentifiedPlant:
    """The board file of an identification: ``G(s)`` u -> vt of (4.18) (board output to
    tachometer voltage, amplifier gain included), the operating point of experiment 4.2, the
    fit of the validation (vt), and the identified parameters under ``"motor"`` (what
    chapter 5 designs on; :func:`params_from_board` reads them back)."""
    mp = ident.motor_params()
    g = ident.gains
    val = ident.validation
    rms = float(np.sqrt(np.mean((val.vt - val.vt_sim) ** 2)))
    motor = {k: float(getattr(mp, k)) for k in BOARD_FIELDS}
    return IdentifiedPlant.from_tf(
        mp.speed_model(name=name), delay=0.0, u0=float(mp.va_to_u(g.va0)), y0=float(g.vt0),
        source=str(source), model="motor (4.18)", fit_percent=float(val.fit_vt),
        residual_rms=rms, name=name, target=None, units={"u": "V", "y": "V"},
        notes=_(
                "seed 001 chapter 4: 4.1 linear region, 4.2 gains, 4.3 PRBS least squares "
                "(bias-corrected); fit % of vt in the validation (4.6.3)"),
        extra={"motor": motor, "fit_ia_percent": float(val.fit_ia),
               "linear_region_va": [float(ident.region.lo), float(ident.region.hi)]})


def params_from_board(plant: IdentifiedPlant, base: MotorParams | None = None) -> MotorParams:
    """The identified ``MotorParams`` of a motor board file (other fields from ``base``)."""
    motor = plant.extra.get("motor")
    where = plant.source or plant.name
    if not isinstance(motor, dict):
        raise PlantFileError(_(
                "{where}: not a motor board file (no 'motor' parameters; write one with "
                "labkit.motor_ident.board)").format(where=where))
    vals = {}
    for k in BOARD_FIELDS:
        v = motor.get(k)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise PlantFileError(_(
                    "{where}: motor parameter {k!r} is {v!r}, not a finite number").format(
                    where=where, k=k, v=v))
        vals[k] = float(v)
    return (base or MotorParams()).replace(**vals)


# -- closed loop of the speed (section 3.2.3 on the identified model) ------------------------
def pi_speed_loop(params: MotorParams, Kp: float, Ti: float, h: float,
                  name: str = "T_speed"):
    """Designed closed loop r -> vt of the PI (3.22, Tustin) around the identified (4.18)
    seen from the board output (amplifier gain included), ZOH at ``h``; linear, so it is the
    response to reference *changes* about an operating point outside the dead zone."""


    b, a = pi_tustin(Kp, Ti, h)
    C = control.tf(b, a, h, name="C_pi")                 # powers of z^-1: (b0 z + b1)/(z - 1)
    Gd = control.c2d(params.speed_model(), h, "zoh")
    return control.feedback(control.series(C, Gd), 1, name=name)


@dataclass(frozen=True)
class SpeedTarget:
    """The settling time the speed PI of chapter 3 is designed for: ``ts`` (feasible),
    ``asked`` (the target given) and ``why`` it moved (empty when it did not)."""

    ts: float
    asked: float
    why: str = ""


def feasible_ts(K: float, tau: float, ts: float, r0: float, r1: float, u_max: float,
                rule: float = 4.0) -> SpeedTarget:
    """The 2 % settling time nearest ``ts`` that the PI by cancellation
    (:func:`labkit.design.pid.pi_cancellation`: ``Kp = rule tau / (K ts)``) can meet on the
    plant ``K/(tau s + 1)`` for a reference step ``r0 -> r1`` with the board output clamped
    to ``+/-u_max``: within the actuator, the proportional kick ``|Kp| |r1 - r0|`` on top of
    the steady output ``|r1 / K|`` at most ``u_max`` (linear, the Coulomb offset aside). A
    target slower than the open loop (``ts > rule tau``, ``|K Kp| < 1``) is feasible: the
    handout's own 1 s on its 0.21 s motor is one; the integrator still removes the error."""
    for name, v in (("K", K), ("tau", tau), ("ts", ts), ("r0", r0), ("r1", r1),
                    ("u_max", u_max), ("rule", rule)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise MotorIdentError(_(
                    "{name} = {v!r} must be a finite number").format(name=name, v=v))
    if K == 0 or tau <= 0 or ts <= 0 or u_max <= 0 or rule <= 0:
        raise MotorIdentError(_(
                "need K != 0, tau, ts, u_max, rule > 0 (K={K!r}, tau={tau!r}, ts={ts!r}, "
                "u_max={u_max!r}, rule={rule!r})").format(
                K=K, tau=tau, ts=ts, u_max=u_max, rule=rule))
    room = abs(K) * u_max - abs(r1)
    if room <= 0:
        raise MotorIdentError(_(
                "the reference {r1:g} V needs |u| = {abs_r1_K:.3g} V in steady state, beyond the "
                "clamp {u_max:g} V").format(r1=r1, abs_r1_K=abs(r1 / K), u_max=u_max))
    fastest = rule * tau * abs(r1 - r0) / room
    if ts < fastest:
        return SpeedTarget(fastest, ts, _(
                "ts = {ts:g} s needs a proportional kick beyond the {u_max:g} V clamp for the "
                "{r0:g} -> {r1:g} V step (ts >= {fastest:.3g} s)").format(
                ts=ts, u_max=u_max, r0=r0, r1=r1, fastest=fastest))
    return SpeedTarget(float(ts), float(ts))


def bench_params(plant: IdentifiedPlant) -> tuple[MotorParams, str]:
    """The motor a motor board's records were taken on, and a sentence saying which: the
    virtual bench's true parameters when its records carry them (``meta['params']`` of
    ``exp43_prbs.csv`` in the board's source folder), else the identified parameters
    (:func:`params_from_board`: a real motor's logs, or a board whose records moved), so a
    chapter that runs "the bench" runs the identified model instead and says so."""
    identified = params_from_board(plant)
    where = resolve(plant.source) / "exp43_prbs.csv" if plant.source else None
    if where is not None and where.is_file():
        meta = load(where).meta.get("params")
        if isinstance(meta, dict):
            try:
                return MotorParams(**meta), _(
                        "bench: the virtual motor of {plant_source}").format(
                        plant_source=plant.source)
            except (TypeError, LabkitError):
                pass
        return identified, (_(
                "bench: {plant_source}/exp43_prbs.csv records no bench parameters (a real motor's "
                "log); the identified model stands for the bench").format(
                plant_source=plant.source))
    return identified, (_(
            "bench: the records of {plant_source_or} are not there; the identified model stands "
            "for the bench").format(plant_source_or=plant.source or '?'))


# -- the records' truth (a virtual bench's) or none (a real motor's logs) --------------------
#: what chapter 3 prints when its records carry no true parameters
NO_TRUTH = (_(
        "these records carry no true values (real logs: no 'params' in their metadata), so "
        "nothing here is compared with the bench's truth"))


def records_params(*caps) -> MotorParams | None:
    """The true ``MotorParams`` a virtual bench wrote into its records' metadata
    (``meta['params']``, :meth:`labkit.virtual.motor.MotorPlant.record`), or None when no
    record carries them (a real motor's logs, CSV files in the same format).
    :class:`MotorIdentError` when they are unreadable or the records disagree."""
    found = {}
    for cap in caps:
        p = cap.meta.get("params")
        if p is None:
            continue
        where = cap.source or "a record"
        if not isinstance(p, dict):
            raise MotorIdentError(_(
                    "{where}: meta 'params' is {type_p___name}, not the bench's parameters").format(
                    where=where, type_p___name=type(p).__name__))
        try:
            found[where] = MotorParams(**p)
        except (TypeError, LabkitError) as exc:
            raise MotorIdentError(_(
                    "{where}: meta 'params' are not a motor's ({exc})").format(
                    where=where, exc=exc)) from None
    values = list(found.values())
    if any(v != values[0] for v in values[1:]):
        raise MotorIdentError(_(
                "the records were taken on different benches (their meta 'params' differ: "
                "{join_map_str_found})").format(join_map_str_found=', '.join(map(str, found))))
    return values[0] if values else None


@dataclass(frozen=True)
class RecordsBench:
    """The motor chapter 3's simulated experiments run on: the virtual bench's true
    parameters when the records carry them (``true``), else the motor identified from the
    records (a stand-in for the real one), with the sentence that says which (``note``)."""

    params: MotorParams
    true: bool
    note: str

    @property
    def label(self) -> str:
        """What the printouts call it: "bench" or "identified" (the stand-in)."""
        return "bench" if self.true else "identified"


def records_bench(cap42, cap43, gains_42: Gains) -> RecordsBench:
    """The motor of records ``cap42`` (experiment 4.2) and ``cap43`` (4.3): their
    :func:`records_params`, or, for real logs, the bias-corrected identification of the PRBS
    record with the gains of 4.2 (:func:`identify_parameters`) standing in for the bench."""
    truth = records_params(cap42, cap43)
    if truth is not None:
        return RecordsBench(truth, True, _(
                "bench: the virtual motor these records were taken on (its true parameters are in "
                "their metadata)"))
    _unused, est = identify_parameters(prbs_record(cap43), gains_42.Kbar, gains_42.Kt)
    return RecordsBench(est.motor_params(), False, NO_TRUTH + _(
            ". The experiments this chapter simulates (the step of fig 4.3, Table 4.1, the speed "
            "loop) run on the motor identified from these records (experiment 4.3, corrected) "
            "standing in for yours; 'identified' marks its values"))
