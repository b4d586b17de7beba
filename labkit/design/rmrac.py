"""RMRAC (robust model-reference adaptive control) of seed 003, section IV.B (Ioannou and
Tsakalis 1986), for a plant whose modelled part has relative degree one (scalar signals).

Equations 9-14 of seed 003, as they are written::

    u      = theta * omega + c0 * ref                       (9)   omega = y (regressor)
    theta' = -Gamma * eps1 * zeta / m^2 - Gamma * sigma * theta   (10)
    eps1   = y - ym + theta * zeta - v                      (11)  ym = Wm[ref]
    zeta   = Wm[omega],   v = Wm[theta * omega]             (12)
    m'     = -delta0 * m + delta1 * (|u| + |y| + 1)         (13)
    Wm(s) = am/(s + am), am = 0.015; Gamma = 5; delta0 = 0.5; delta1 = 0.9; M0 = 2;
    sigma0 = 0.1; c0 = 1                                   (14)

sigma is the switching sigma-modification: 0 for |theta| < M0, sigma0 (|theta|/M0 - 1) up to
2 M0, sigma0 beyond. The filters and integrators are discretised by forward Euler at Ts = 1 s,
as the seed's section V says it did.

The seed's C code differs from its equations in two places (errata); ``variant="code"`` runs
the code's version:

- normaliser: the code integrates ``delta1 + |u| + |y|`` where eq 13 has
  ``delta1 (|u| + |y| + 1)`` (steady state m = (delta1 + |u| + |y|)/delta0 instead of
  delta1 (|u| + |y| + 1)/delta0: about 11 % larger at the thermal operating point);
- v: the code filters ``theta * zeta`` (i.e. Wm[theta Wm[y]], filtered twice) where eq 12 has
  ``v = Wm[theta * omega]``.

Besides, the code updates theta with zeta and m of sample k+1 (it filters first); the
equations variant is plain forward Euler (every right-hand side at sample k).

``variant="code"`` also starts from the code's initial values (theta = 0.3, v = -23.5,
zeta = xm = 25, m = 1.5 delta1/delta0); ``"equations"`` starts consistently at the initial
output y0 (zeta = xm = y0, v = theta0 y0, m at its equilibrium).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import control as ct
import numpy as np

from labkit import LabkitError
from labkit.io.capture import Capture
from labkit.loop import simulate
from labkit.thermal import reference_samples
from labkit.virtual.thermal import ThermalPlant, adc_code, adc_to_degc_seed003
from labkit.i18n import _


class AdaptiveError(LabkitError):
    """Bad RMRAC parameter or call."""


@dataclass(frozen=True)
class RMRACParams:
    """Seed 003 eq 14 (and Ts = 1 s of section V)."""

    am: float = 0.015
    bm: float = 0.015
    gamma: float = 5.0
    delta0: float = 0.5
    delta1: float = 0.9
    M0: float = 2.0
    sigma0: float = 0.1
    c0: float = 1.0
    Ts: float = 1.0

    def __post_init__(self):
        for name in ("am", "gamma", "delta0", "M0", "Ts"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise AdaptiveError(_(
                        "RMRACParams.{name} must be positive, got {v!r}").format(name=name, v=v))
        for name in ("bm", "delta1", "sigma0", "c0"):
            if not math.isfinite(getattr(self, name)):
                raise AdaptiveError(_("RMRACParams.{name} must be finite").format(name=name))
        if self.am * self.Ts >= 2 or self.delta0 * self.Ts >= 2:
            raise AdaptiveError(_(
                    "Ts too large for the Euler discretisation (am Ts and delta0 Ts must be < 2)"))


@dataclass
class RMRAC:
    """The adaptive law, one :meth:`step` per sample: ``u = step(y, ref)``.

    ``variant``: "equations" (eqs 9-14) or "code" (the seed's C function). ``init``: "code"
    (the C function's static initial values) or "consistent" (filters at rest at ``y0``);
    default: the variant's own. The returned u is the law's value; the caller applies the
    actuator limits (0..13 V on the thermal bench).
    """

    params: RMRACParams = field(default_factory=RMRACParams)
    variant: str = "equations"
    theta0: float = 0.3
    y0: float = 25.0
    init: str | None = None
    theta: float = field(init=False)
    zeta: float = field(init=False)
    v: float = field(init=False)
    xm: float = field(init=False)
    m: float = field(init=False)
    sigma: float = field(init=False)
    eps1: float = field(init=False)

    def __post_init__(self):
        if self.variant not in ("equations", "code"):
            raise AdaptiveError(_(
                    "variant must be 'equations' or 'code', got {variant!r}").format(
                    variant=self.variant))
        if self.init is None:
            self.init = "code" if self.variant == "code" else "consistent"
        if self.init not in ("code", "consistent"):
            raise AdaptiveError(_(
                    "init must be 'code' or 'consistent', got {init!r}").format(init=self.init))
        self.reset()

    def reset(self) -> None:
        p = self.params
        self.theta = float(self.theta0)
        self.sigma = 0.0
        self.eps1 = 0.0
        if self.init == "code":        # static initialisers of the seed's RMRAC()
            self.v, self.zeta, self.xm = -23.5, 25.0, 25.0
            self.m = (p.delta1 / p.delta0) * 1.5
        else:
            y0 = float(self.y0)
            self.zeta = self.xm = y0
            self.v = self.theta * y0
            u0 = self.theta * y0 + p.c0 * y0
            self.m = p.delta1 * (abs(u0) + abs(y0) + 1.0) / p.delta0

    @property
    def Ts(self) -> float:
        """The sample period [s] the law is discretised for (``params.Ts``)."""
        return self.params.Ts

    def transfer(self, name: str = "C"):
        """The law frozen at the current theta: ``u = theta y + c0 ref``, i.e. the feedback
        path ``C(z) = -theta`` (a static gain, ``dt = Ts``); the adaptation moves it."""
        return ct.tf([-float(self.theta)], [1.0], self.Ts, name=name, inputs="e",
                     outputs="u")

    def switching_sigma(self, theta: float) -> float:
        p = self.params
        a = abs(theta)
        if a < p.M0:
            return 0.0
        if a < 2 * p.M0:
            return p.sigma0 * (a / p.M0 - 1.0)
        return p.sigma0

    def step(self, y: float, ref: float) -> float:
        """One sample: measured y, reference ref -> the control law u (eq 9)."""
        p = self.params
        y = float(y)
        ref = float(ref)
        Ts, a = p.Ts, 1.0 - p.am * p.Ts
        th = self.theta
        u = th * y + p.c0 * ref                                  # (9), omega = y
        self.eps1 = y - self.xm + th * self.zeta - self.v        # (11), ym = xm
        self.sigma = self.switching_sigma(th)
        if self.variant == "code":
            # the seed's C function, line by line: filters first, then theta with the
            # updated zeta and m
            self.xm = a * self.xm + p.bm * Ts * ref
            self.zeta = a * self.zeta + p.bm * Ts * y
            self.v = a * self.v + p.bm * th * self.zeta * Ts      # Wm[theta*zeta]
            self.m = (1 - p.delta0 * Ts) * self.m + (p.delta1 + abs(u) + abs(y)) * Ts
            self.theta = ((1 - p.gamma * self.sigma * Ts) * th
                          - Ts * p.gamma * self.eps1 * self.zeta / (self.m * self.m))
            return u
        # eqs 10-13, forward Euler: every right-hand side at sample k
        dtheta = -p.gamma * self.eps1 * self.zeta / (self.m * self.m) - p.gamma * self.sigma * th
        dm = -p.delta0 * self.m + p.delta1 * (abs(u) + abs(y) + 1.0)          # (13)
        self.xm = a * self.xm + p.bm * Ts * ref                  # ym = Wm[ref]
        self.zeta = a * self.zeta + p.bm * Ts * y                # zeta = Wm[omega]   (12)
        self.v = a * self.v + p.bm * Ts * th * y                 # v = Wm[theta omega] (12)
        self.m = self.m + Ts * dm
        self.theta = th + Ts * dtheta                            # (10)
        return u


class _BenchLaw:
    """RMRAC in the loop's controller form ``step(r, y)``; ``ym_k`` is the reference model's
    output the step started from (what seed 003's code logs)."""

    def __init__(self, ctrl: RMRAC):
        self.ctrl = ctrl
        self.Ts = ctrl.Ts

    def reset(self) -> None:
        self.ctrl.reset()

    def step(self, r: float, y: float) -> float:
        self.ym_k = self.ctrl.xm
        return self.ctrl.step(y, r)

    def __getattr__(self, name):                  # theta, m, v, eps1 of the law
        return getattr(self.ctrl, name)


def run_rmrac_on_bench(ctrl: RMRAC, plant=None, duration: float = 3600.0, ref=32.0):
    """Close the RMRAC on the thermal bench from ambient, in the kit's one sampled loop
    (:func:`labkit.loop.simulate`): each Ts read the ADC (y in degC as seed 003's code
    converts it), compute u, clamp it to the PWM range 0..13 V and write the 8-bit PWM.
    ``ref``: a constant, an array (one per sample) or a function of time.

    Returns a ``labkit.io.capture.Capture`` with t, r, y, ym (reference model), u (applied),
    u_law (before the clamp), theta, m, v, eps1.
    """
    plant = ThermalPlant() if plant is None else plant
    board = plant.board
    t, rr = reference_samples(ref, duration, ctrl.params.Ts)
    run = simulate(_BenchLaw(ctrl), plant, rr, Ts=ctrl.params.Ts, board=board,
                   sensor=lambda v: float(adc_to_degc_seed003(adc_code(v, board))),
                   record=("ym_k", "theta", "m", "v", "eps1"))
    cols = {"y": run.ym, "ym": run.extra["ym_k"], "u": run.u, "u_law": run.v,
            "theta": run.extra["theta"], "m": run.extra["m"], "v": run.extra["v"],
            "eps1": run.extra["eps1"]}
    if not np.all(np.isfinite(cols["theta"])):
        raise AdaptiveError(_("the adaptive law diverged (theta is not finite)"))
    meta = {"bench": "thermal", "controller": f"RMRAC seed 003 ({ctrl.variant})",
            "init": ctrl.init, "params": asdict(ctrl.params)}
    units = {"r": "degC", "y": "degC", "ym": "degC", "u": "V", "u_law": "V", "theta": "1",
             "m": "1", "v": "degC", "eps1": "degC"}
    return Capture.from_arrays(t, {"r": rr, **cols}, units=units, meta=meta)


def theta_star(k: float, ambient: float, ref: float, c0: float = 1.0) -> float:
    """The theta for which the bench's steady state is y = ref under u = theta y + c0 ref:
    ref = ambient + k (theta ref + c0 ref)  ->  theta* = (1 - k c0)/k - ambient/(k ref)."""
    if k == 0 or ref == 0:
        raise AdaptiveError(_("theta_star needs k != 0 and ref != 0"))
    return (1.0 - k * c0) / k - ambient / (k * ref)
