"""A generic linear plant for the virtual device: any python-control LTI model on a board.

The default bench of ``labkit.device.connect()`` is :func:`default_plant`: the seed-001 motor
first-order model ``1.2592/(0.21 s + 1)`` (velocity in volts at the tachometer for volts at the
amplifier input; seed 001, example 4.1 and section 3.2.2) driven by an Arduino Uno's PWM and read
by its 10-bit ADC.
"""

from __future__ import annotations

import control as ct
import numpy as np
from scipy.signal import cont2discrete

from labkit import LabkitError
from labkit.boards import ARDUINO_UNO, BoardSpec
from labkit.virtual.base import Plant
from labkit.i18n import _

#: Seed 001 motor model (gain K = 1.2592, time constant tau = 0.21 s).
MOTOR_K = 1.2592
MOTOR_TAU = 0.21


def zoh(A, B, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """The one zero-order-hold discretisation of the kit: ``(Ad, Bd)`` of
    ``x' = A x + B u`` with u held over ``Ts`` (``scipy.signal.cont2discrete``, exact: the
    matrix exponential of ``[[A, B], [0, 0]] Ts``). ``B`` may have several columns (a
    disturbance input, an affine term); a 1-D B gives a 1-D Bd."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    B = np.asarray(B, dtype=float)
    flat = B.ndim == 1
    B2 = B.reshape(-1, 1) if flat else B
    n = A.shape[0]
    Ad, Bd, _unused, _unused, _unused = cont2discrete((A, B2, np.zeros((1, n)), np.zeros((1, B2.shape[1]))),
                                    float(Ts), method="zoh")
    return Ad, (Bd[:, 0] if flat else Bd)


class LTIPlant(Plant):
    """A continuous-time (or discrete, with its own dt) SISO LTI model as a virtual plant.

    ``sys``: a python-control ``TransferFunction`` or ``StateSpace``, a ``(num, den)`` pair or an
    ``(A, B, C, D)`` tuple, from actuator volts to the sensor volts at the ADC pin. The model is discretised exactly (ZOH) for each ``dt`` the
    caller uses. ``noise_std`` [V] adds seeded Gaussian sensor noise; ``offset`` [V] is added
    to the output.
    """

    def __init__(self, sys, board: BoardSpec = ARDUINO_UNO, name: str = "lti",
                 noise_std: float = 0.0, offset: float = 0.0, seed: int = 0,
                 safe_u: float = 0.0):
        self.A, self.B, self.C, self.D, self.dt = tf_to_ss(sys)
        self.board = board
        self.name = name
        self.noise_std = float(noise_std)
        self.offset = float(offset)
        self.seed = seed
        self.safe_u = float(safe_u)
        self._cache: dict[float, tuple] = {}
        self.reset()

    def reset(self) -> None:
        self.x = np.zeros(self.A.shape[0])
        self.y = self.offset
        self._rng = np.random.default_rng(self.seed)

    def _discrete(self, dt: float):
        key = round(dt, 15)
        if key not in self._cache:
            if self.dt:                       # a discrete model runs at its own period
                if not np.isclose(self.dt, dt):
                    raise LabkitError(_(
                            "LTIPlant {name}: discrete model with dt = {dt} stepped with dt = "
                            "{dt_}").format(name=self.name, dt=self.dt, dt_=dt))
                Ad, Bd = self.A, self.B
            else:                             # exact ZOH
                Ad, Bd = zoh(self.A, self.B, dt)
            self._cache[key] = (Ad, Bd, self.C, self.D)
        return self._cache[key]

    def step(self, u: float, dt: float) -> float:
        A, B, C, D = self._discrete(dt)
        self.x = A @ self.x + B * float(u)
        y = float(C @ self.x) + D * float(u) + self.offset
        if self.noise_std:
            y += self.noise_std * float(self._rng.standard_normal())
        self.y = y
        return y

    def output(self) -> float:
        return self.y

    def outputs(self) -> dict[str, float]:
        return {}


def tf_to_ss(sys):
    """(A, B, C, D, dt) of a python-control LTI, a ``(num, den)`` pair (descending powers of
    s, or of z for a discrete model: the realisation is the same) or an ``(A, B, C, D)``
    tuple; dt = 0 unless a python-control system says otherwise. ``(num, den)`` gives the
    controllable canonical form."""
    if hasattr(sys, "A") or hasattr(sys, "num"):            # python-control objects
        ss = ct.ss(sys)
        if ss.ninputs != 1 or ss.noutputs != 1:
            raise LabkitError(_(
                    "LTIPlant: the model must be SISO; it has {ss_ninputs} inputs and "
                    "{ss_noutputs} outputs").format(ss_ninputs=ss.ninputs, ss_noutputs=ss.noutputs))
        dt = ss.dt
        if dt is True:
            raise LabkitError(_("LTIPlant: a discrete model needs a numeric sampling period"))
        return (np.asarray(ss.A, float), np.asarray(ss.B, float)[:, 0],
                np.asarray(ss.C, float)[0], float(np.asarray(ss.D)[0, 0]), float(dt or 0.0))
    try:
        parts = [np.atleast_1d(np.asarray(p, dtype=float)) for p in sys]
    except (TypeError, ValueError):
        raise LabkitError(_(
                "LTIPlant: cannot use {sys!r} as a model; give a python-control system, (num, "
                "den) or (A, B, C, D)").format(sys=sys)) from None
    if len(parts) == 4:
        A = np.atleast_2d(parts[0])
        return A, parts[1].ravel(), parts[2].ravel(), float(parts[3].ravel()[0]), 0.0
    if len(parts) != 2:
        raise LabkitError(_(
                "LTIPlant: a model tuple has 2 (num, den) or 4 (A, B, C, D) parts; got {len_parts}").format(
                len_parts=len(parts)))
    num, den = np.trim_zeros(parts[0], "f"), np.trim_zeros(parts[1], "f")
    if den.size == 0 or num.size > den.size:
        raise LabkitError(_(
                "LTIPlant: improper or empty model num={parts_0}, den={parts_1}").format(
                parts_0=parts[0], parts_1=parts[1]))
    a = den / den[0]
    b = np.concatenate([np.zeros(den.size - num.size), num]) / den[0]
    n = a.size - 1
    if n == 0:
        return np.zeros((0, 0)), np.zeros(0), np.zeros(0), float(b[0]), 0.0
    D = float(b[0])
    A = np.zeros((n, n))                                    # controllable canonical form
    A[0, :] = -a[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros(n)
    B[0] = 1.0
    C = b[1:] - D * a[1:]
    return A, B, C, D, 0.0


def default_plant(board: BoardSpec = ARDUINO_UNO) -> LTIPlant:
    """The seed-001 motor first-order model ``1.2592/(0.21 s + 1)`` on an Arduino-like board."""
    return LTIPlant(([MOTOR_K], [MOTOR_TAU, 1.0]), board=board, name="motor-first-order")
