"""Chapter 6's design targets: the specifications of seed 002 (eqs 11-12) -> the desired
closed loop (eq 13) -> its dominant pair P_D (eq 15), and the nearest target a board can
reach when its actuator cannot follow the one asked for.

The handout asks for a 10-90 % rise time of 5 ms and 5 % overshoot and reads them as
``185953/(s^2 + 596.3 s + 185953)`` (zeta 0.6914, wn 431.2 rad/s, eq 13). Errata ``002-dmp``:
on a fine time grid the same specifications give zeta 0.6901 and wn 420.07 rad/s (the paper
read t10 and t90 off a coarse grid); the kit keeps the handout's eq 13 for the handout's
specifications, so that eqs 13-28 reproduce, and computes any other specification exactly
(:func:`unit_rise_time`).

An RST places the closed loop anywhere the Bezout equation allows: a desired loop slower than
the open loop is no obstacle (eq 13 is four times slower than the filter). What limits the
target is the actuator: with ``T = R(1)`` the control answers a reference step with
``u/r = A T / P`` (eq 22), whose peak grows as the target gets faster. :func:`feasible_loop`
checks that peak for the chapter's reference step against the actuator's range and, when it
leaves the range, moves the rise time to the fastest one that stays inside (the overshoot is
kept): the nearest feasible target.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import control
import numpy as np
from scipy.optimize import brentq
from scipy.signal import lfilter

from labkit.design.rst import RSTError, poly_from_poles, rst_place
from labkit.specs import SpecError, zeta_from_overshoot
from labkit.i18n import _

__all__ = ["HANDOUT_RISE", "HANDOUT_OVERSHOOT", "EQ13_NUM", "EQ13_DEN", "DesiredLoop",
           "TargetError", "TargetCheck", "unit_rise_time", "desired_loop", "feasible_loop",
           "CHAPTER_DESIGNS"]

#: seed 002 eqs 11-12: 10-90 % rise time [s] and overshoot [%]
HANDOUT_RISE = 5e-3
HANDOUT_OVERSHOOT = 5.0
#: seed 002 eq 13 as printed (the appendix's 186e3): the handout's reading of eqs 11-12
EQ13_NUM = (185953.0,)
EQ13_DEN = (1.0, 596.3, 185953.0)
#: the RST designs of chapter 6 that drive the actuator (the auxiliary poles and H_R):
#: eq 29's T = R(1) with auxiliary poles {0.1, 0} and eq 49's {0.5, 0.5} with H_R = 1 + z^-1
CHAPTER_DESIGNS = (((0.1, 0.0), (1.0,)), ((0.5, 0.5), (1.0, 1.0)))


class TargetError(SpecError):
    """A target no rise time can reach on this board (e.g. a reference whose steady control
    is outside the actuator's range)."""


def unit_rise_time(zeta: float) -> float:
    """``wn * t_r``: the 10-90 % rise time of ``wn^2/(s^2 + 2 zeta wn s + wn^2)`` at
    ``wn = 1`` (exact, by root finding on the closed-form step response; 0 < zeta < 1).
    At the handout's zeta 0.6914, ``unit_rise_time(0.6914) / 5e-3`` = 420.05 rad/s (errata
    ``002-dmp``: 420.07 on its fine grid)."""
    zeta = float(zeta)
    if not 0.0 < zeta < 1.0:
        raise SpecError(_(
                "zeta must be in (0, 1) (an underdamped pair), got {zeta!r}").format(zeta=zeta))
    wd = math.sqrt(1.0 - zeta**2)
    phi = math.acos(zeta)

    def y(t):
        return 1.0 - math.exp(-zeta * t) / wd * math.sin(wd * t + phi)

    tpk = math.pi / wd          # y rises monotonically up to the first peak
    t10 = brentq(lambda t: y(t) - 0.1, 0.0, tpk, xtol=1e-14)
    t90 = brentq(lambda t: y(t) - 0.9, 0.0, tpk, xtol=1e-14)
    return t90 - t10


@dataclass(frozen=True)
class DesiredLoop:
    """The desired closed loop ``wn^2/(s^2 + 2 zeta wn s + wn^2)`` (eq 13) and the
    specifications it is for (``rise_time`` [s], ``overshoot`` [%]); ``source`` says where
    ``zeta``, ``wn`` came from."""

    zeta: float
    wn: float
    rise_time: float
    overshoot: float
    source: str

    def tf(self, name: str = "desired"):
        if self.source.startswith("seed 002 eq 13"):
            return control.tf(list(EQ13_NUM), list(EQ13_DEN), name=name)
        return control.tf([self.wn**2], [1.0, 2 * self.zeta * self.wn, self.wn**2], name=name)

    def pair(self, Ts: float) -> np.ndarray:
        """The dominant poles ``P_D`` (eq 15): the roots of the ZOH of :meth:`tf` at ``Ts``."""
        return np.roots(control.c2d(self.tf(), Ts, "zoh").den[0][0])

    def summary(self) -> str:
        num, den = self.tf().num[0][0], self.tf().den[0][0]
        return (_(
                "rise {rise_time_1e3:.3g} ms, overshoot {overshoot:.3g} % -> {num_0:.6g}/(s^2 + "
                "{den_1:.6g} s + {den_2:.6g}): zeta = {zeta:.4f}, wn = {wn:.2f} rad/s ({source})").format(
                rise_time_1e3=self.rise_time * 1e3, overshoot=self.overshoot, num_0=num[0], den_1=den[1], den_2=den[2], zeta=self.zeta, wn=self.wn, source=self.source))


def _spec(name: str, value, lo: float, hi: float, unit: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SpecError(_(
                "{name} must be a number [{unit}], got {value!r}").format(
                name=name, unit=unit, value=value)) from None
    if isinstance(value, bool) or not math.isfinite(v) or not lo < v < hi:
        raise SpecError(_(
                "{name} must be in ({lo:g}, {hi:g}) {unit}, got {value!r}").format(
                name=name, lo=lo, hi=hi, unit=unit, value=value))
    return v


def desired_loop(rise_time: float = HANDOUT_RISE,
                 overshoot: float = HANDOUT_OVERSHOOT) -> DesiredLoop:
    """The desired closed loop for a 10-90 % ``rise_time`` [s] and an ``overshoot`` [%]
    (seed 002 eqs 11-13): the handout's eq 13 for the handout's 5 ms and 5 % (errata
    ``002-dmp``: the kit keeps it), otherwise zeta from the overshoot (seed 000 eq 8) and
    ``wn = unit_rise_time(zeta) / rise_time``, exact."""
    rise_time = _spec("rise_time", rise_time, 0.0, math.inf, "s")
    overshoot = _spec("overshoot", overshoot, 0.0, 100.0, "%")
    if rise_time == HANDOUT_RISE and overshoot == HANDOUT_OVERSHOOT:
        wn = math.sqrt(EQ13_DEN[2])
        return DesiredLoop(EQ13_DEN[1] / (2 * wn), wn, rise_time, overshoot,
                           _("seed 002 eq 13, the handout's reading of eqs 11-12 "
                             "(errata 002-dmp)"))
    zeta = zeta_from_overshoot(overshoot)
    return DesiredLoop(zeta, unit_rise_time(zeta) / rise_time, rise_time, overshoot,
                       _("computed from the specifications"))


def _u_range(A, B, Ts, loop: DesiredLoop, r, designs) -> tuple[float, float]:
    """The lowest and highest control of the chapter's designs for the reference step
    ``r = (r0, r1)`` from the equilibrium at ``r0`` (noise-free, linear: eq 22)."""
    pd = list(loop.pair(Ts))
    n = int(round(8 * loop.rise_time / Ts)) + 200
    lo, hi = math.inf, -math.inf
    K = float(np.sum(B) / np.sum(A))
    for aux, Hr in designs:
        d = rst_place(A, B, poly_from_poles(pd + list(aux)), Hr=Hr, Ts=Ts)
        du = lfilter(np.convolve(d.A, d.T), d.P, np.full(n, r[1] - r[0]))
        u = r[0] / K + du
        lo, hi = min(lo, float(u.min())), max(hi, float(u.max()))
    return lo, hi


@dataclass(frozen=True)
class TargetCheck:
    """The target asked for (``requested``), the one the chapter goes on with (``used``:
    the same, or the nearest feasible), whether it ``moved``, why, and the control range of
    the chapter's designs for the reference step on ``used`` (``u_lo``, ``u_hi`` [V])."""

    requested: DesiredLoop
    used: DesiredLoop
    moved: bool
    reason: str
    u_lo: float
    u_hi: float
    u_limits: tuple

    def summary(self) -> str:
        lines = [_(
                "target asked for: {requested_summary}").format(
                requested_summary=self.requested.summary())]
        if self.moved:
            lines += [_("  infeasible on this board: {reason}").format(reason=self.reason),
                      _(
                              "  nearest feasible target: {used_summary}").format(
                              used_summary=self.used.summary())]
        lines.append(_(
                "  control for the reference step: {u_lo:.3f} .. {u_hi:.3f} V (actuator "
                "{u_limits_0:g} .. {u_limits_1:g} V)").format(
                u_lo=self.u_lo, u_hi=self.u_hi, u_limits_0=self.u_limits[0], u_limits_1=self.u_limits[1]))
        return "\n".join(lines)


def feasible_loop(A, B, Ts: float, rise_time: float = HANDOUT_RISE,
                  overshoot: float = HANDOUT_OVERSHOOT, *, u_limits=(0.0, 3.3),
                  r=(0.5, 1.0), designs=CHAPTER_DESIGNS) -> TargetCheck:
    """Check the target (``rise_time`` [s], ``overshoot`` [%]) on the sampled plant
    ``B/A`` (powers of z^-1, eq 8) at ``Ts``: the chapter's RST designs (``designs``: pairs
    of auxiliary poles and ``H_R``, ``T = R(1)``) answering the reference step
    ``r = (r0, r1)`` [V] must keep the control within ``u_limits`` [V]. When they do not, the
    rise time moves to the fastest one (3 significant digits, rounded up) that does, with
    the same overshoot, and :class:`TargetCheck` says so. :class:`TargetError` when no rise
    time can (the steady control ``r / G(1)`` itself is outside the range)."""
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    lo_u, hi_u = (float(v) for v in u_limits)
    if not lo_u < hi_u:
        raise TargetError(_(
                "u_limits must be (low, high) with low < high, got {u_limits!r}").format(
                u_limits=u_limits))
    K = float(np.sum(B) / np.sum(A))
    for rk in r:
        if not lo_u <= rk / K <= hi_u:
            raise TargetError(
                _(
                        "the reference {rk:g} V needs a steady control of {rk_K:.3g} V on this "
                        "board (DC gain {K:.3g}), outside the actuator's {lo_u:g} .. {hi_u:g} V: "
                        "no rise time reaches it").format(
                        rk=rk, rk_K=rk / K, K=K, lo_u=lo_u, hi_u=hi_u))
    want = desired_loop(rise_time, overshoot)

    def fits(loop):
        lo, hi = _u_range(A, B, Ts, loop, r, designs)
        return lo >= lo_u and hi <= hi_u, lo, hi

    ok, lo, hi = fits(want)
    if ok:
        return TargetCheck(want, want, False, "", lo, hi, (lo_u, hi_u))
    reason = _("a rise of {rise:.3g} ms needs a control of {lo:.3g} .. {hi:.3g} V for the step "
               "{r0:g} -> {r1:g} V, outside the actuator's {lo_u:g} .. {hi_u:g} V").format(
        rise=want.rise_time * 1e3, lo=lo, hi=hi, r0=r[0], r1=r[1], lo_u=lo_u, hi_u=hi_u)
    fast, slow = want.rise_time, want.rise_time
    for _unused in range(60):
        slow *= 2.0
        if fits(desired_loop(slow, overshoot))[0]:
            break
    else:
        raise TargetError(_(
                "{reason}; no rise time up to {slow:.3g} s keeps it inside").format(
                reason=reason, slow=slow))
    while slow / fast - 1 > 1e-4:
        mid = math.sqrt(fast * slow)
        if fits(desired_loop(mid, overshoot))[0]:
            slow = mid
        else:
            fast = mid
    digits = 10 ** (math.floor(math.log10(slow)) - 2)
    tr = math.ceil(slow / digits) * digits
    used = desired_loop(float(f"{tr:.3g}"), overshoot)
    ok, lo, hi = fits(used)
    if not ok:                                # rounding up to 3 digits always slows it down
        raise RSTError(_(
                "the nearest feasible rise {used_rise_time:g} s does not fit").format(
                used_rise_time=used.rise_time))
    return TargetCheck(want, used, True, reason, lo, hi, (lo_u, hi_u))
