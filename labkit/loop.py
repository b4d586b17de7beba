"""The one sampled closed loop of the kit.

Every design check, bench run, slider, golden-vector generator and the virtual firmware runs
the same sequence once per period ``Ts`` (what the firmware's ISR does, firmware/PROTOCOL.md)::

    y   = plant output at the sampling instant (volts at the ADC pin, or the model's output)
    ym  = sensor(ADC(y + noise))        ADC: the board's quantiser (BoardSpec.quantize_adc)
    v   = controller.step(r, ym)        the controller clamps/anti-winds-up itself
    u   = clamp(v, u_limits)            the actuator's range (default: the board's PWM range)
    ua  = PWM(u) + w                    PWM: BoardSpec.quantize_u; w an input disturbance
    plant over Ts with ua held (ZOH)

:func:`simulate` runs it over a reference sequence; :func:`measure` and :func:`actuate` are
its two halves, for a caller that runs the controller itself (the virtual firmware).

A controller is anything with ``step(r, y) -> u`` and ``reset()``: the float32 firmware
references of :mod:`labkit.controllers` (then the loop computes what the firmware computes:
the reading is rounded to float32 by the controller, its arithmetic is float32, the plant and
the converters are the bench's float64 physics) or the float64 teaching laws of
:mod:`labkit.design` (``PIDLaw``, ``RecursiveLaw``, ``RSTLaw``, ``SSLaw``). Who uses it:
``design.simulate_pid``, ``simulate_recursive``, ``simulate_rst``, ``simulate_ss``,
``rmrac.run_rmrac_on_bench``, ``thermal.run_pi_on_bench``, the sliders (through those),
``export.golden_vectors`` and ``device.VirtualFirmware`` (``measure``/``actuate``). A controller that also has ``track(u)`` is told
the input actually applied (after the clamp and the PWM) before the next period, for laws
whose history holds the applied input (anti-windup by feeding back the clamped u). A linear
law that gives ``linear_polys() -> (num, den)`` of its C(z), on a plant built from
polynomials (:meth:`DiscretePlant.from_polys`), with nothing nonlinear in the loop, is run by
``scipy.signal.lfilter`` on the closed-loop polynomials: the same recursion, computed in C
(the chapter-4 slider runs it on every move). A plant is a virtual bench plant
(:class:`labkit.virtual.base.Plant`: ``step(u, dt) -> y`` and ``output()``), a python-control
LTI system (continuous: sampled by ZOH at Ts; discrete: dt must equal Ts) or a discrete
``(A, B, C[, D])`` tuple; see :func:`as_plant`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control as ct
import numpy as np
from scipy.signal import lfilter

from labkit import LabkitError
from labkit.boards import BoardSpec
from labkit.virtual.lti import tf_to_ss, zoh
from labkit.i18n import _

__all__ = ["LoopError", "LoopRun", "DiscretePlant", "as_plant", "measure", "actuate",
           "simulate"]


class LoopError(LabkitError, ValueError):
    """A bad argument of the closed-loop engine (plant, period, limits, sequences)."""


class DiscretePlant:
    """``x(k+1) = A x(k) + B u(k) + E d(k)``, ``y(k) = C x(k) + D u(k)`` at one period.

    ``output()`` is ``C x`` (what the ADC samples before u(k) is applied); ``step(u)``
    advances one period and returns the next ``C x``. ``E`` is an optional second input
    (a disturbance ``d``, e.g. a load torque) that :func:`simulate` feeds from ``dist``.
    """

    def __init__(self, A, B, C, D=0.0, *, E=None, x0=None, dt=None, name: str = "plant"):
        self.A = np.atleast_2d(np.asarray(A, dtype=float))
        n = self.A.shape[0] if self.A.size else 0
        if self.A.size and self.A.shape != (n, n):
            raise LoopError(_(
                    "{name}: A must be square, got shape {A_shape}").format(
                    name=name, A_shape=self.A.shape))
        self.B = np.asarray(B, dtype=float).reshape(n)
        self.C = np.asarray(C, dtype=float).reshape(n)
        self.D = float(np.asarray(D, dtype=float).ravel()[0]) if np.size(D) else 0.0
        self.E = None if E is None else np.asarray(E, dtype=float).reshape(n)
        self.dt = dt
        self.name = name
        self.x0 = np.zeros(n) if x0 is None else np.asarray(x0, dtype=float).reshape(n).copy()
        #: (num, den) in descending powers of z when built from a transfer function
        self.polys = None
        self._lazy = False
        self.reset()

    @classmethod
    def from_polys(cls, num, den, Ts: float, *, name: str = "plant"):
        """From ``G(z) = num(z)/den(z)`` (descending powers of z): the controllable canonical
        form of the difference equation (seed 000 eq 23), keeping the polynomials. The
        matrices are built when the plant is first stepped (the linear path needs none)."""
        den = np.asarray(den, dtype=float)
        p = cls.__new__(cls)
        p.polys = (np.asarray(num, dtype=float) / den[0], den / den[0])
        p.dt, p.name, p.E = Ts, name, None
        p._lazy = True
        n = den.size - 1
        p.x0 = np.zeros(n)
        return p

    def _build(self) -> None:
        A, B, C, D, _unused = tf_to_ss(self.polys)
        self.A, self.B, self.C, self.D = np.atleast_2d(A), B, C, D
        self._lazy = False

    @classmethod
    def from_system(cls, sys, Ts: float, *, x0=None, name: str | None = None):
        """From a SISO python-control system: continuous -> ZOH at Ts; discrete -> its
        own matrices, after checking that its dt is Ts."""
        s = ct.ss(sys)
        if s.ninputs != 1 or s.noutputs != 1:
            raise LoopError(_(
                    "the plant must be single-input single-output; it has {s_ninputs} inputs and "
                    "{s_noutputs} outputs").format(s_ninputs=s.ninputs, s_noutputs=s.noutputs))
        A, B, C, D = (np.asarray(m, dtype=float) for m in (s.A, s.B, s.C, s.D))
        if ct.isctime(s, strict=True):
            A, B = zoh(A, B, Ts)
        elif s.dt is not True and not math.isclose(float(s.dt), Ts, rel_tol=1e-9):
            raise LoopError(_(
                    "the plant's dt = {s_dt:g} s differs from the loop's Ts = {Ts:g} s: sample "
                    "the plant at the controller's period").format(s_dt=s.dt, Ts=Ts))
        return cls(A, B[:, 0], C[0], D[0, 0], x0=x0, dt=Ts, name=name or sys.name or "plant")

    def reset(self) -> None:
        if self._lazy:
            self._build()
        # plain Python floats: a loop step is a few multiply-adds, numpy's per-call overhead
        # would dominate (the sliders run hundreds of periods per move)
        self._A = [[float(a) for a in row] for row in self.A] if self.A.size else []
        self._B = [float(b) for b in self.B]
        self._C = [float(c) for c in self.C]
        self._E = None if self.E is None else [float(e) for e in self.E]
        self._x = [float(v) for v in self.x0]

    @property
    def x(self) -> np.ndarray:
        """The state now."""
        return np.array(self._x)

    def output(self) -> float:
        return sum(c * v for c, v in zip(self._C, self._x))

    def step(self, u: float, dt=None, d: float = 0.0) -> float:
        x = self._x
        if self._E is not None and d:
            x = [sum(a * v for a, v in zip(row, x)) + b * u + e * d
                 for row, b, e in zip(self._A, self._B, self._E)]
        else:
            x = [sum(a * v for a, v in zip(row, x)) + b * u for row, b in zip(self._A, self._B)]
        self._x = x
        return sum(c * v for c, v in zip(self._C, x))


def as_plant(plant, Ts: float):
    """The plant object :func:`simulate` steps: a virtual bench plant as it is, a
    python-control system as a :class:`DiscretePlant` at Ts, a ``(A, B, C[, D])`` tuple as
    a discrete plant (already at Ts)."""
    if isinstance(plant, DiscretePlant) or (hasattr(plant, "step") and hasattr(plant, "output")
                                            and not isinstance(plant, ct.InputOutputSystem)):
        return plant
    if isinstance(plant, ct.InputOutputSystem):
        return DiscretePlant.from_system(plant, Ts)
    if isinstance(plant, tuple) and len(plant) in (3, 4):
        return DiscretePlant(*plant, dt=Ts)
    raise LoopError(_(
            "cannot use {type_plant___name} as a plant: give a virtual bench plant, a "
            "python-control system or a discrete (A, B, C[, D]) tuple").format(
            type_plant___name=type(plant).__name__))


def measure(y: float, board: BoardSpec | None = None, y_limits=None) -> float:
    """What the controller reads for the plant output ``y``: the board's ADC (nearest code,
    saturating), or ``y`` clipped to ``y_limits`` (a converter with no quantisation), or y."""
    if board is not None:
        return board.quantize_adc(y)
    if y_limits is not None:
        lo, hi = y_limits
        return lo if y < lo else hi if y > hi else y
    return y


def actuate(plant, u: float, Ts: float, board: BoardSpec | None = None, u_limits=None,
            w: float = 0.0, pwm: bool = True) -> tuple[float, float]:
    """Clamp ``u`` to ``u_limits``, pass it through the board's PWM (``pwm``), add the input
    disturbance ``w`` and hold it on the plant for Ts. Returns ``(applied u, plant output
    at the next sampling instant)``."""
    if u_limits is not None:
        lo, hi = u_limits
        u = lo if u < lo else hi if u > hi else u
    if board is not None and pwm:
        u = board.quantize_u(u)
    return u, plant.step(u + w, Ts)


@dataclass
class LoopRun:
    """Samples of one closed-loop run (one row per period): ``t``, ``r``, ``y`` (plant
    output, with the feed-through of the applied input), ``ym`` (what the controller read),
    ``v`` (the controller's output), ``u`` (applied to the plant, after clamp and PWM);
    ``x`` (plant states, when asked for) and ``extra`` (controller attributes recorded)."""

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    ym: np.ndarray
    v: np.ndarray
    u: np.ndarray
    x: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


def _linear(ctrl_polys, plant_polys, r: np.ndarray, Ts: float) -> LoopRun:
    """The loop with nothing nonlinear in it (no converter, clamp, noise or disturbance):
    the same difference equations, run by ``scipy.signal.lfilter`` on the closed-loop
    polynomials ``y/r = C G/(1 + C G)``, ``u/r = C/(1 + C G)`` (from rest)."""
    cn, cd = (np.asarray(c, dtype=float) for c in ctrl_polys)
    gn, gd = plant_polys
    dd, ny, nu = np.convolve(cd, gd), np.convolve(cn, gn), np.convolve(cn, gd)
    m = max(dd.size, ny.size)
    char = np.zeros(m)
    char[m - dd.size:] += dd                                   # 1 + C G = 0
    char[m - ny.size:] += ny
    if char[0] == 0.0:
        raise LoopError(_("the closed loop is not causal (algebraic loop)"))
    y = lfilter(_pad(ny, m), char, r)
    u = lfilter(_pad(nu, m), char, r)
    return LoopRun(np.arange(r.size) * Ts, r.copy(), y, y.copy(), u, u.copy())


def _pad(c: np.ndarray, m: int) -> np.ndarray:
    if c.size == m:
        return c
    out = np.zeros(m)
    out[m - c.size:] = c
    return out


def _seq(name: str, value, n: int) -> np.ndarray | None:
    if value is None:
        return None
    a = np.broadcast_to(np.asarray(value, dtype=float), (n,))
    return a if np.any(a) else None


def simulate(controller, plant, r, *, Ts: float | None = None, board: BoardSpec | None = None,
             pwm: bool = True, u_limits=None, y_limits=None, noise=None, w=None, dist=None,
             sensor=None, record=(), states: bool = False, reset: bool = True) -> LoopRun:
    """Run the sampled loop of the module docstring over the reference samples ``r``.

    ``Ts``: the period (default ``controller.Ts``; a controller that carries another Ts is
    refused). ``board``: ADC and PWM quantisation
    (``pwm=False``: ADC only); ``u_limits``: actuator clamp (default: the board's PWM range
    when the board's PWM is used, else none); ``y_limits``: clip the measurement without a board.
    ``noise``: added to y before the ADC; ``w``: added to the applied u; ``dist``: the second
    input ``E d`` of a :class:`DiscretePlant`. ``sensor(ym) -> value`` maps the ADC reading
    to the controller's units. ``record``: names of controller attributes to log at the end
    of each period, after ``step`` and ``track`` (into ``extra``); ``states``: log the plant state (DiscretePlant). ``reset``: reset
    controller and plant first.
    """
    own = getattr(controller, "Ts", None)
    if Ts is None:
        Ts = own
    elif own is not None and not math.isclose(float(own), float(Ts), rel_tol=1e-9):
        raise LoopError(_(
                "the controller was designed for Ts = {float_own:g} s but the loop runs at Ts = "
                "{float_Ts:g} s: redesign at the loop's period (discrete coefficients do not "
                "carry over)").format(float_own=float(own), float_Ts=float(Ts)))
    if Ts is None or not (math.isfinite(float(Ts)) and float(Ts) > 0):
        raise LoopError(_(
                "the loop needs a positive sample period Ts; got {Ts!r} (give Ts= or a controller "
                "that carries its Ts)").format(Ts=Ts))
    Ts = float(Ts)
    r = np.asarray(r, dtype=float).ravel()
    n = r.size
    if n == 0 or not np.all(np.isfinite(r)):
        raise LoopError(_("r must be a non-empty sequence of finite reference samples"))
    if u_limits is None and board is not None and pwm:
        u_limits = (board.u_min, board.u_max)
    if u_limits is not None:
        u_limits = (float(u_limits[0]), float(u_limits[1]))
        if not u_limits[0] < u_limits[1]:
            raise LoopError(_(
                    "u_limits must be (umin, umax) with umin < umax, got {u_limits}").format(
                    u_limits=u_limits))
    p = as_plant(plant, Ts)
    lin = getattr(controller, "linear_polys", None)
    if (lin is not None and reset and board is None and u_limits is None and y_limits is None
            and noise is None and w is None and dist is None and sensor is None and not record
            and not states and getattr(p, "polys", None) is not None and not np.any(p.x0)):
        return _linear(lin(), p.polys, r, Ts)
    if reset or getattr(p, "_lazy", False):
        p.reset()
    if reset:
        controller.reset()
        if hasattr(controller, "fault"):
            controller.fault = None
    noise = _seq("noise", noise, n)
    w = _seq("w", w, n)
    dist = _seq("dist", dist, n)
    if dist is not None and getattr(p, "E", None) is None:
        raise LoopError(_("dist needs a DiscretePlant with a disturbance input E"))
    feed = getattr(p, "D", 0.0) if isinstance(p, DiscretePlant) else 0.0
    out_y, out_ym = np.empty(n), np.empty(n)
    out_v, out_u = np.empty(n), np.empty(n)
    extra = {name: [None] * n for name in record}
    X = np.empty((n, p.x.size)) if states else None
    if board is None and y_limits is None:
        def measure_(v, _b, _l):              # no converter: the loop reads y itself
            return v
    else:
        measure_ = measure
    step = controller.step
    track = getattr(controller, "track", None)
    y = p.output()
    lo, hi = u_limits if u_limits is not None else (-math.inf, math.inf)
    quant_u = board.quantize_u if (board is not None and pwm) else None
    for k in range(n):
        if states:
            X[k] = p.x
        ym = y if noise is None else y + noise[k]
        ym = measure_(ym, board, y_limits)
        if sensor is not None:
            ym = sensor(ym)
        v = float(step(r[k], ym))
        u = lo if v < lo else hi if v > hi else v
        if quant_u is not None:
            u = quant_u(u)
        if track is not None:
            track(u)
        ua = u if w is None else u + w[k]
        out_y[k] = y + feed * ua if feed else y
        out_ym[k], out_v[k], out_u[k] = ym, v, u
        for name in record:
            val = getattr(controller, name)
            extra[name][k] = val.copy() if isinstance(val, np.ndarray) else val
        if dist is not None:
            y = p.step(ua, Ts, dist[k])
        else:
            y = p.step(ua, Ts)
    extra = {name: np.asarray(vals, dtype=float) for name, vals in extra.items()}
    return LoopRun(np.arange(n) * Ts, r.copy(), out_y, out_ym, out_v, out_u, X, extra)
