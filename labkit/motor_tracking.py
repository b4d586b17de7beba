"""Chapter 5's design targets on a motor board: the poles the robust tracking loop is
designed for (seed 001 chapter 5: state feedback + integrator + observer, eqs 5.9-5.35), moved
to the nearest feasible ones when the board cannot follow them.

The targets are the dominant pair (``zeta``, ``wn``), the third controller pole ``p3`` and the
observer pole ``obs`` of :func:`labkit.ui.sliders.ch5.poles_from_sliders`. A target is beyond
the actuator when the linear loop asks more than the board output's linear range (the
amplifier's +/-15 V over its gain -5: ``u_max = 3`` V) in the chapter's runs: the 2 V step
of tachometer voltage from rest with the load-torque step, and the take-over of a motor
turning at 1 V with the integrator and the observer at zero (section 5 of the notebook).
:func:`feasible_targets` then moves the observer pole (faster) and, if that is not enough,
``wn`` (slower) to the nearest that fit, by bisection on the control effort.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from labkit import LabkitError
from labkit.design.statefeedback import robust_tracking, simulate_ss
from labkit.i18n import _

__all__ = ["TrackingTargetError", "TrackingTarget", "effort", "feasible_targets"]


class TrackingTargetError(LabkitError, ValueError):
    """No target of chapter 5's kind fits the board."""


@dataclass(frozen=True)
class TrackingTarget:
    """The ``wn`` [rad/s] and observer pole ``obs`` to design for, the ones asked, the
    largest ``|u|`` [V] of the chapter's runs with them, and ``why`` they moved (empty when
    they did not)."""

    wn: float
    obs: float
    asked_wn: float
    asked_obs: float
    u_peak: float
    why: str = ""


def _poles(zeta, wn, p3, obs, Ts):
    if zeta < 1.0:
        s = complex(-zeta * wn, wn * math.sqrt(1 - zeta**2))
        pair = [np.exp(s * Ts), np.exp(s.conjugate() * Ts)]
    else:
        pair = [math.exp(-wn * Ts), math.exp(-1.05 * wn * Ts)]
    return np.array(pair + [p3], complex), np.array([obs, 0.8 * obs], complex)


def effort(model, zeta: float, wn: float, p3: float, obs: float, Ts: float,
           r_step: float = 2.0, load: float = 0.01, t_load: float = 0.6, v_start: float = 1.0,
           horizon: float = 1.0) -> float:
    """The largest ``|u|`` [V] the linear loop (no clamp) asks on ``model = (Ad, Bd, Cd,
    Ed)`` designed for the targets: a step of ``r_step`` from rest, and the take-over of the
    motor at rest at ``v_start`` (integrator and observer at zero), each with the load step
    ``load`` [N m] at ``t_load``."""
    Ad, Bd, Cd, Ed = (np.asarray(m, float) for m in model)
    ctrl, obsp = _poles(zeta, wn, p3, obs, Ts)
    d = robust_tracking(Ad, Bd, Cd, ctrl, obsp, Ts=Ts)
    n = int(round(horizon / Ts))
    t = np.arange(n) * Ts
    td = np.where(t >= t_load, load, 0.0)
    dc = np.linalg.solve(np.eye(Ad.shape[0]) - Ad, Bd)
    x0 = v_start * dc / float(Cd @ dc)
    runs = [simulate_ss(d, np.full(n, r_step), plant=(Ad, Bd, Cd, Ed), dist=td),
            simulate_ss(d, np.full(n, r_step), plant=(Ad, Bd, Cd, Ed), dist=td, x0=x0)]
    return float(max(np.max(np.abs(s["u"])) for s in runs))


def _largest(fits, lo: float, hi: float, rel: float = 0.005) -> float:
    """The largest x in [lo, hi] with fits(x), fits(lo) true and fits monotone (bisection)."""
    while hi - lo > rel * max(abs(hi), 1e-3):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if fits(mid) else (lo, mid)
    return lo


def feasible_targets(model, zeta: float, wn: float, p3: float, obs: float, Ts: float,
                     u_max: float = 3.0, obs_min: float = 0.3, wn_min: float = 5.0,
                     **runs) -> TrackingTarget:
    """The targets when the loop of :func:`effort` stays within ``+/-u_max``; else the
    nearest that do. The take-over of a turning motor with the observer at zero asks the
    most when the observer is slower than the motor's electrical pole (a motor of small
    ``La``): the observer pole moves first, faster (the largest ``obs`` in ``[obs_min,
    obs]`` that fits, to 0.5 %); if that is not enough, ``wn`` comes down as well (the
    largest in ``[wn_min, wn]``). :class:`TrackingTargetError` when nothing fits."""
    for name, v in (("zeta", zeta), ("wn", wn), ("Ts", Ts), ("u_max", u_max),
                    ("obs", obs), ("obs_min", obs_min), ("wn_min", wn_min)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                math.isfinite(v) and v > 0):
            raise TrackingTargetError(_(
                    "{name} = {v!r} must be a finite positive number").format(name=name, v=v))

    def peak(w, o):
        return effort(model, zeta, w, p3, o, Ts, **runs)

    first = peak(wn, obs)
    if first <= u_max:
        return TrackingTarget(float(wn), float(obs), float(wn), float(obs), first)
    why = (_(
            "wn = {wn:g} rad/s with the observer at {obs:g} asks |u| = {first:.2f} V, beyond the "
            "board output's linear range +/-{u_max:g} V (amplifier +/-15 V over its gain)").format(
            wn=wn, obs=obs, first=first, u_max=u_max))
    o_lo = min(obs_min, obs)
    if peak(wn, o_lo) <= u_max:
        o = _largest(lambda x: peak(wn, x) <= u_max, o_lo, float(obs))
        return TrackingTarget(float(wn), o, float(wn), float(obs), peak(wn, o),
                              why + _(
                                      ": the observer pole moves to {o:.3g} (faster)").format(o=o))
    w_lo = min(wn_min, wn)
    if peak(w_lo, o_lo) > u_max:
        raise TrackingTargetError(why + _(
                "; even wn = {w_lo:g} rad/s with the observer at {o_lo:g} does: choose a slower p3").format(
                w_lo=w_lo, o_lo=o_lo))
    w = _largest(lambda x: peak(x, o_lo) <= u_max, w_lo, float(wn))
    return TrackingTarget(w, o_lo, float(wn), float(obs), peak(w, o_lo),
                          why + _(
                                  ": the observer pole moves to {o_lo:g} and wn to {w:.3g} rad/s").format(
                                  o_lo=o_lo, w=w))
