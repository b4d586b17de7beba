"""The targets of chapter 2's PI designs on a board, moved to the nearest feasible ones.

Seed 001 section 3.2.2 designs a PI for the first-order board ``K/(tau s + 1)`` by matching
the closed-loop denominator with eq 3.27 (``zeta``, ``wn``) or by cancelling the pole for a
settling time ``ts`` (rule ``ts = 4 tau_cl``), runs the 3 -> 5 V step through the +/-15 V
amplifier and a large step (0 -> 15 V) to show windup. The handout's targets are made for its
plant, 1.2592/(0.21 s + 1); on another board one of them can be infeasible:

- matching needs ``2 zeta wn tau > 1`` (``Kp = (2 zeta wn tau - 1)/K`` must be positive): a
  spec slower than the open loop cannot be placed by a PI with positive gain;
- a fast target asks the amplifier for more than it gives: the linear design (and the
  comparison of the device run with it) holds only while ``u`` stays inside the clamps, in
  the 3 -> 5 V step and in the device run's start from rest (0 -> 3 V);
- the windup step must end at a level the amplifier can hold (``r/K`` inside the clamps).

Each function keeps what the handout fixes (``zeta``, the overshoot spec; the rule), moves the
one free target (``wn``; ``ts``; the level) to the nearest feasible value, rounded to three
significant digits on the feasible side, and says why (:class:`Target`).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace

import control
import numpy as np

from labkit.design.pid import (DesignError, OperatingLevels, _finite, _positive, pi_matching,
                               pi_tustin)
from labkit.i18n import _

__all__ = ["Target", "PITargets", "amplifier_band", "peak_u", "matching_target",
           "cancellation_target", "holdable_level", "chapter2_targets"]


@dataclass(frozen=True)
class Target:
    """One design target: what was ``asked``, what is ``used`` and, when they differ, why
    (``reason``)."""

    name: str
    asked: float
    used: float
    unit: str = ""
    reason: str = ""

    @property
    def moved(self) -> bool:
        return self.used != self.asked

    def line(self) -> str:
        """``'wn = 10 rad/s (as asked)'`` or ``'wn = 8.02 rad/s instead of 10: <reason>'``."""
        u = f" {self.unit}" if self.unit else ""
        if not self.moved:
            return _("{name} = {used:.4g}{u} (as asked)").format(name=self.name, used=self.used,
                                                                 u=u)
        return _("{name} = {used:.4g}{u} instead of {asked:.4g}{u}: {reason}").format(
            name=self.name, used=self.used, u=u, asked=self.asked, reason=self.reason)


def _sig(x: float, up: bool, digits: int = 3) -> float:
    """``x`` rounded to ``digits`` significant digits, up or down (towards the feasible side)."""
    if x == 0 or not math.isfinite(x):
        return x
    e = math.floor(math.log10(abs(x))) - digits + 1
    q = x / 10.0**e
    q = math.ceil(q - 1e-9) if up else math.floor(q + 1e-9)
    return float(round(q * 10.0**e, max(0, -e)))


def amplifier_band(umin: float, umax: float, margin: float = 0.025) -> tuple[float, float]:
    """The inputs the linear design may use: ``[umin, umax]`` less ``margin`` of the span at
    each end (the clamps are not reached by rounding or by the ADC's quantisation)."""
    umin, umax = _finite("umin", umin), _finite("umax", umax)
    if not umin < umax:
        raise DesignError(_(
                "umin must be < umax, got umin={umin}, umax={umax}").format(umin=umin, umax=umax))
    if not 0 <= margin < 0.5:
        raise DesignError(_("margin must be in [0, 0.5), got {margin!r}").format(margin=margin))
    m = margin * (umax - umin)
    return umin + m, umax - m


def peak_u(K: float, tau: float, Kp: float, Ti: float, Ts: float, r0: float,
           r1: float) -> tuple[float, float]:
    """``(min u, max u)`` of the discrete loop (eq 3.22 PI at period ``Ts`` on the ZOH board)
    resting at ``r0`` (``u = r0/K``, included) through a step of the reference to ``r1``,
    linear (no clamps), until it has settled."""
    K, tau = _finite("K", K), _positive("tau", tau)
    Ts = _positive("Ts", Ts)
    b, a = pi_tustin(Kp, Ti, Ts)
    Gd = control.c2d(control.tf([K], [tau, 1.0]), Ts, "zoh")
    Su = control.feedback(control.tf(b, a, Ts), Gd)        # r -> u
    p = np.abs(control.poles(Su))
    if np.any(p >= 1.0):
        return -math.inf, math.inf
    slowest = -Ts / math.log(max(float(p.max()), 1e-300)) if p.max() > 0 else Ts
    n = int(min(12.0 * slowest, 60.0) / Ts) + 2
    u = r0 / K + (r1 - r0) * np.squeeze(control.step_response(Su, np.arange(n) * Ts).outputs)
    return min(float(u.min()), r0 / K), max(float(u.max()), r0 / K)


def _within(lohi, band) -> bool:
    return band[0] <= lohi[0] and lohi[1] <= band[1]


def _steps(start, r0: float, r1: float) -> tuple[tuple[float, float], ...]:
    """The steps the chapter runs: ``start -> r0`` (the device run starts at rest and steps to
    ``r0`` at START; ``start=None``: no such step) and ``r0 -> r1``."""
    return ((r0, r1),) if start is None else ((_finite("start", start), r0), (r0, r1))


def _fits(K, tau, Kp, Ti, Ts, steps, band) -> bool:
    return all(_within(peak_u(K, tau, Kp, Ti, Ts, a, b), band) for a, b in steps)


def _worst(K, tau, Kp, Ti, Ts, steps, band) -> str:
    """``'the 3 -> 5 step would ask u from 6.97 to 17.5'``: the first step that leaves the band."""
    for a, b in steps:
        lo, hi = peak_u(K, tau, Kp, Ti, Ts, a, b)
        if not _within((lo, hi), band):
            return _(
                    "the {a:g} -> {b:g} step would ask u from {lo:.3g} to {hi:.3g}").format(
                    a=a, b=b, lo=lo, hi=hi)
    return _("every step stays inside")


def _steady(K: float, r0: float, r1: float, band) -> None:
    for r in (r0, r1):
        if not band[0] <= r / K <= band[1]:
            raise DesignError(
                _(
                        "the step {r0:g} -> {r1:g} needs u = {r_K:.4g} at {r:g} (r/K with K = "
                        "{K:.4g}), outside the amplifier's {band_0:.4g} .. {band_1:.4g}: no PI "
                        "holds it; choose a step the board can hold").format(
                        r0=r0, r1=r1, r_K=r / K, r=r, K=K, band_0=band[0], band_1=band[1]))


def _bisect(ok, good: float, bad: float, iters: int = 60) -> float:
    """The boundary between ``good`` (ok) and ``bad`` (not ok), approached from ``good``."""
    for _unused in range(iters):
        mid = math.sqrt(good * bad)
        if ok(mid):
            good = mid
        else:
            bad = mid
        if abs(bad - good) <= 1e-9 * good:
            break
    return good


def _kp_ti(K, tau, zeta, wn) -> tuple[float, float]:
    d = pi_matching(K, tau, zeta, wn)
    return d.Kp, d.Ti


def matching_target(K: float, tau: float, zeta: float, wn: float, *, Ts: float = 1e-3,
                    r0: float = 3.0, r1: float = 5.0, start: float | None = 0.0,
                    umin: float = -15.0, umax: float = 15.0, margin: float = 0.025,
                    min_loop_gain: float = 0.1) -> Target:
    """The ``wn`` of the PI by matching (:func:`labkit.design.pid.pi_matching`) nearest to the
    one asked that the board allows, ``zeta`` kept (it is the overshoot spec):

    - at least ``(1 + min_loop_gain)/(2 zeta tau)``, so that ``K Kp >= min_loop_gain``
      (``2 zeta wn tau <= 1`` is a spec slower than the open loop: Kp <= 0);
    - at most the largest ``wn`` whose steps ``start -> r0`` (the device run, from rest) and
      ``r0 -> r1`` keep ``u`` inside :func:`amplifier_band` (:func:`peak_u`, the discrete
      loop at ``Ts``).

    :class:`DesignError` when no ``wn`` satisfies both, or the step cannot be held at all.
    """
    K, tau = _finite("K", K), _positive("tau", tau)
    zeta, wn = _positive("zeta", zeta), _positive("wn", wn)
    if K == 0:
        raise DesignError(_("plant gain K must be non-zero"))
    band = amplifier_band(umin, umax, margin)
    _steady(K, r0, r1, band)
    lo = _sig((1.0 + _positive("min_loop_gain", min_loop_gain)) / (2 * zeta * tau), up=True)

    steps = _steps(start, r0, r1)

    def ok(w: float) -> bool:
        d = pi_matching(K, tau, zeta, w)
        return _fits(K, tau, d.Kp, d.Ti, Ts, steps, band)

    if not ok(lo):
        raise DesignError(
            _(
                    "no PI by matching fits this board: at the slowest wn = {lo:.4g} rad/s "
                    "{value1}, beyond the amplifier's {band_0:.4g} .. {band_1:.4g}").format(
                    lo=lo, value1=_worst(K, tau, *_kp_ti(K, tau, zeta, lo), Ts, steps, band), band_0=band[0], band_1=band[1]))
    if wn < lo:
        x = 2 * zeta * wn * tau
        why = (_("<= 1: the spec is slower than the open loop (Kp <= 0)") if x <= 1
               else _("barely above 1 (Kp almost 0)"))
        return Target("wn", wn, lo, "rad/s",
                      _(
                              "2 zeta wn tau = {x:.4g} (tau = {tau:.4g} s) is {why}; the slowest "
                              "wn with K Kp >= {min_loop_gain:g}").format(
                              x=x, tau=tau, why=why, min_loop_gain=min_loop_gain))
    if ok(wn):
        return Target("wn", wn, wn, "rad/s")
    w = _sig(_bisect(ok, lo, wn), up=False)
    w = w if ok(w) and w >= lo else lo
    return Target("wn", wn, w, "rad/s",
                  _(
                          "{value0}, beyond the amplifier's {band_0:.4g} .. {band_1:.4g}; the "
                          "fastest wn that stays inside").format(
                          value0=_worst(K, tau, *_kp_ti(K, tau, zeta, wn), Ts, steps, band), band_0=band[0], band_1=band[1]))


def cancellation_target(K: float, tau: float, ts: float, *, Ts: float = 1e-3,
                        r0: float = 3.0, r1: float = 5.0, start: float | None = 0.0,
                        umin: float = -15.0, umax: float = 15.0, margin: float = 0.025,
                        rule: float = 4.0) -> Target:
    """The settling time ``ts`` of the PI by cancellation (:func:`labkit.design.pid.
    pi_cancellation`: ``Ti = tau``, ``Kp = rule tau/(K ts)``) nearest to the one asked whose
    steps ``start -> r0`` and ``r0 -> r1`` keep ``u`` inside :func:`amplifier_band` (a faster
    loop needs a larger Kp, a larger kick of ``u`` at the step)."""
    K, tau, ts = _finite("K", K), _positive("tau", tau), _positive("ts", ts)
    rule = _positive("rule", rule)
    if K == 0:
        raise DesignError(_("plant gain K must be non-zero"))
    band = amplifier_band(umin, umax, margin)
    _steady(K, r0, r1, band)

    steps = _steps(start, r0, r1)

    def ok(t: float) -> bool:
        return _fits(K, tau, rule * tau / (K * t), tau, Ts, steps, band)

    if ok(ts):
        return Target("ts", ts, ts, "s")
    hi = ts
    while not ok(hi):
        hi *= 2.0
        if hi > 1e6 * ts:
            raise DesignError(_(
                    "no PI by cancellation keeps the steps to {r0:g} and {r1:g} inside the "
                    "amplifier's {band_0:.4g} .. {band_1:.4g}").format(
                    r0=r0, r1=r1, band_0=band[0], band_1=band[1]))
    t = _sig(_bisect(ok, hi, ts), up=True)
    t = t if ok(t) else hi
    return Target("ts", ts, t, "s",
                  _(
                          "with Kp = {rule_tau_K_ts:.4g} {value1}, beyond the amplifier's "
                          "{band_0:.4g} .. {band_1:.4g}; the fastest settling that stays inside").format(
                          rule_tau_K_ts=rule * tau / (K * ts), value1=_worst(K, tau, rule * tau / (K * ts), tau, Ts, steps, band), band_0=band[0], band_1=band[1]))


def holdable_level(K: float, level: float, *, umin: float = -15.0, umax: float = 15.0,
                   margin: float = 0.025, name: str = "r_big", unit: str = "V") -> Target:
    """The reference level nearest to ``level`` that the amplifier holds in steady state
    (``level/K`` inside :func:`amplifier_band`): a step beyond it never settles, so its
    overshoot and its windup mean nothing."""
    K, level = _finite("K", K), _finite(name, level)
    if K == 0:
        raise DesignError(_("plant gain K must be non-zero"))
    lo, hi = sorted(K * b for b in amplifier_band(umin, umax, margin))
    if lo <= level <= hi:
        return Target(name, level, level, unit)
    edge = hi if level > hi else lo
    used = _sig(edge, up=edge < 0)
    band = amplifier_band(umin, umax, margin)
    return Target(name, level, used, unit,
                  _(
                          "holding {level:g} needs u = {level_K:.4g} (r/K, K = {K:.4g}), beyond "
                          "the amplifier's {band_0:.4g} .. {band_1:.4g}; the level nearest to it "
                          "that it holds").format(
                          level=level, level_K=level / K, K=K, band_0=band[0], band_1=band[1]))


@dataclass(frozen=True)
class PITargets:
    """Chapter 2's targets on one board: ``zeta`` (kept), ``wn`` (matching), ``ts``
    (cancellation), ``r_big`` (the windup step's level), each a :class:`Target`."""

    zeta: float
    wn: Target
    ts: Target
    r_big: Target

    @property
    def moved(self) -> bool:
        return any(t.moved for t in (self.wn, self.ts, self.r_big))

    def summary(self) -> str:
        head = (_("targets moved to the nearest feasible ones on this board:") if self.moved
                else _("targets as asked (all feasible on this board):"))
        return "\n".join([head, _(
                "  zeta = {zeta:.4g} (the overshoot spec, kept)").format(zeta=self.zeta)]
                         + [f"  {t.line()}" for t in (self.wn, self.ts, self.r_big)])


def chapter2_targets(K: float, tau: float, zeta: float, wn: float, ts: float, r_big: float,
                     *, Ts: float = 1e-3, r0: float = 3.0, r1: float = 5.0,
                     start: float | None = 0.0, umin: float = -15.0, umax: float = 15.0,
                     margin: float = 0.025) -> PITargets:
    """:func:`matching_target`, :func:`cancellation_target` and :func:`holdable_level` for
    one board, as chapter 2 uses them: the matching PI runs on the device from rest
    (``start -> r0``, then ``r0 -> r1``); the cancellation PI only in the ``r0 -> r1``
    simulation."""
    kw = dict(Ts=Ts, r0=r0, r1=r1, umin=umin, umax=umax, margin=margin)
    return PITargets(_positive("zeta", zeta), matching_target(K, tau, zeta, wn, start=start,
                                                              **kw),
                     cancellation_target(K, tau, ts, start=None, **kw),
                     holdable_level(K, r_big, umin=umin, umax=umax, margin=margin))


def chapter2_targets_on(levels: OperatingLevels, tau: float, zeta: float, wn: float, ts: float,
                        r_big: float, *, Ts: float = 1e-3, umin: float = -15.0,
                        umax: float = 15.0, margin: float = 0.025):
    """:func:`labkit.design.pi_targets.chapter2_targets` for a board with an operating point:
    the steps ``levels.low -> levels.high`` (the device run from rest, u = 0, where the output
    is ``levels.rest``) and the windup step ``rest -> r_big``, in the board's absolute units.
    With the output measured from ``rest`` the board is ``K/(tau s + 1)`` on the absolute input,
    so the targets are those of the shifted levels; the levels are shifted back in the result."""
    b = levels.rest
    tg = chapter2_targets(levels.K, tau, zeta, wn, ts, r_big - b, Ts=Ts, r0=levels.low - b,
                          r1=levels.high - b, start=0.0, umin=umin, umax=umax, margin=margin)
    if b == 0.0:
        return tg

    def back(t):   # the texts name the shifted levels "a -> b": name the board's (in any language)
        why = t.reason
        rest = _("{level:.4g} (rest)").format(level=b)
        for shifted, board in (((0.0, levels.low - b), f"{rest} -> {levels.low:g}"),
                               ((levels.low - b, levels.high - b),
                                f"{levels.low:g} -> {levels.high:g}")):
            pair = re.escape(f"{shifted[0]:g} -> {shifted[1]:g}")
            why = re.sub(rf"(?<![\d.]){pair}(?![\d.])", lambda _m, s=board: s, why)
        return replace(t, reason=why)

    rb = tg.r_big
    if not rb.moved:
        return replace(tg, wn=back(tg.wn), ts=back(tg.ts), r_big=replace(rb, asked=r_big,
                                                                          used=r_big))
    why = (_(
            "holding {r_big:g} needs u = {levels_u_at_r_big:.4g} (u0 + (r - y0)/K), beyond the "
            "amplifier's {umin:g} .. {umax:g} (less the margin); the level nearest to it that it "
            "holds").format(
            r_big=r_big, levels_u_at_r_big=levels.u_at(r_big), umin=umin, umax=umax))
    return replace(tg, wn=back(tg.wn), ts=back(tg.ts),
                   r_big=replace(rb, asked=r_big, used=rb.used + b, reason=why))
