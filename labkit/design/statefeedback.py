"""Discrete robust tracking: state feedback + integral action + full-order observer.

Seed 001 chapter 5 works in continuous time; the firmware runs the discrete counterpart, with
the structure fixed by ``firmware/PROTOCOL.md`` section 3 (controller ``SS``)::

    u(k)    = ki z(k) - K xh(k)                       (eq 5.30, discrete)
    z(k+1)  = z(k) + r(k) - y(k)                      (eq 5.10a / 5.34 corrected: the
                                                       integrator of the error)
    xh(k+1) = Ad xh(k) + Bd u(k) + L (y(k) - Cd xh(k))   (prediction observer, eq 5.23)

With the plant ``x(k+1) = Ad x(k) + Bd u(k)``, ``y = Cd x`` the state-feedback part is the
pole placement of the augmented pair (the discrete counterpart of eqs 5.12-5.13)::

    Aa = [[Ad, 0], [-Cd, 1]],  Ba = [Bd; 0],  u = -[K, -ki] [x; z]

and the observer error ``e = x - xh`` obeys ``e(k+1) = (Ad - L Cd) e(k)`` (eqs 5.17, 5.29).
In the coordinates ``(x, z, e)`` the closed loop is block triangular (eq 5.35), so its
eigenvalues are the controller poles plus the observer poles: the separation principle,
checked numerically by :meth:`SSDesign.separation_error` on the matrix in the original
coordinates ``(x, z, xh)``. Note the errata: eq 5.34 must read ``xdot_I = r - c x``.

Placing the augmented poles needs ``(Ad, Bd)`` controllable and no plant zero at z = 1
(the discrete form of Theorem 5.2, whose continuous condition is "no zero at s = 0");
the observer needs ``(Cd, Ad)`` observable. Both are checked with clear errors naming the
mode (PBH test).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np

from labkit import LabkitError
from labkit.controllers import SS
from labkit.loop import DiscretePlant, simulate
from labkit.i18n import _

__all__ = [
    "StateFeedbackError", "UncontrollableError", "UnobservableError", "check_controllable",
    "check_observable", "state_feedback", "observer_gain", "integral_augment",
    "robust_tracking", "SSDesign", "SSLaw", "simulate_ss", "motor_model",
]


class StateFeedbackError(LabkitError):
    """A bad argument of a state-feedback / observer design."""


class UncontrollableError(StateFeedbackError):
    """(A, B) is not controllable: some poles cannot be moved by state feedback."""


class UnobservableError(StateFeedbackError):
    """(C, A) is not observable: some states cannot be estimated by an observer."""


def _mat(name, M, shape=None) -> np.ndarray:
    try:
        a = np.atleast_2d(np.asarray(M, dtype=float))
    except (TypeError, ValueError) as exc:
        raise StateFeedbackError(_(
                "{name} must be a real matrix, got {M!r}").format(name=name, M=M)) from exc
    if not np.all(np.isfinite(a)):
        raise StateFeedbackError(_("{name} has non-finite entries").format(name=name))
    if shape is not None and a.shape != shape:
        raise StateFeedbackError(_(
                "{name} must have shape {shape}, got {a_shape}").format(
                name=name, shape=shape, a_shape=a.shape))
    return a


def _abc(A, B=None, C=None):
    A = _mat("A", A)
    n = A.shape[0]
    if A.shape != (n, n):
        raise StateFeedbackError(_(
                "A must be square, got shape {A_shape}").format(A_shape=A.shape))
    out = [A]
    if B is not None:
        B = np.asarray(B, dtype=float).reshape(-1, 1) if np.ndim(B) <= 1 else _mat("B", B)
        if B.shape != (n, 1):
            raise StateFeedbackError(_(
                    "B must be a column of {n} entries (single input), got shape {B_shape}").format(
                    n=n, B_shape=B.shape))
        out.append(B)
    if C is not None:
        C = np.asarray(C, dtype=float).reshape(1, -1) if np.ndim(C) <= 1 else _mat("C", C)
        if C.shape != (1, n):
            raise StateFeedbackError(_(
                    "C must be a row of {n} entries (single output), got shape {C_shape}").format(
                    n=n, C_shape=C.shape))
        out.append(C)
    return out


def _pbh_modes(A, B, tol):
    """Eigenvalues lam of A with rank [lam I - A, B] < n (uncontrollable modes)."""
    n = A.shape[0]
    bad = []
    for lam in np.linalg.eigvals(A):
        M = np.hstack([lam * np.eye(n) - A, B.astype(complex)])
        s = np.linalg.svd(M, compute_uv=False)
        if s[-1] <= tol * max(1.0, s[0]):
            bad.append(lam)
    return bad


def _fmt(z) -> str:
    z = complex(z)
    return f"{z.real:.6g}{z.imag:+.6g}j" if abs(z.imag) > 1e-12 else f"{z.real:.6g}"


def check_controllable(A, B, *, tol: float = 1e-9, what: str = "(A, B)") -> None:
    """Raise :class:`UncontrollableError` naming the uncontrollable modes (Theorem 5.1)."""
    A, B = _abc(A, B)
    n = A.shape[0]
    s = np.linalg.svd(control.ctrb(A, B), compute_uv=False)
    modes = _pbh_modes(A, B, tol)
    if modes or s[-1] <= tol * max(1.0, s[0]):
        rank = int(np.sum(s > tol * max(1.0, s[0])))
        names = ", ".join(_fmt(m) for m in modes) or "(numerically)"
        raise UncontrollableError(
            _(
                    "{what} is not controllable: controllability matrix rank {rank} < {n}; "
                    "uncontrollable mode(s) at {names}. State feedback cannot move these poles "
                    "(seed 001 Theorem 5.1); choose another input or a minimal model").format(
                    what=what, rank=rank, n=n, names=names))


def check_observable(A, C, *, tol: float = 1e-9, what: str = "(C, A)") -> None:
    """Raise :class:`UnobservableError` naming the unobservable modes (section 5.6)."""
    A, C = _abc(A, None, C)
    n = A.shape[0]
    s = np.linalg.svd(control.obsv(A, C), compute_uv=False)
    modes = _pbh_modes(A.T, C.T, tol)                 # duality: PBH on (A^T, C^T)
    if modes or s[-1] <= tol * max(1.0, s[0]):
        rank = int(np.sum(s > tol * max(1.0, s[0])))
        names = ", ".join(_fmt(m) for m in modes) or "(numerically)"
        raise UnobservableError(
            _(
                    "{what} is not observable: observability matrix rank {rank} < {n}; "
                    "unobservable mode(s) at {names}. no observer gain L can place these poles "
                    "(seed 001 sec. 5.6); measure another output or use a minimal model").format(
                    what=what, rank=rank, n=n, names=names))


def _pole_array(name: str, poles) -> np.ndarray:
    """Poles as a 1-D complex array; a clear error for text, None or non-finite values."""
    try:
        arr = np.atleast_1d(np.asarray(poles, dtype=complex)).reshape(-1)
    except (TypeError, ValueError):
        raise StateFeedbackError(_(
                "{name} must be a sequence of numbers (poles), got {poles!r}").format(
                name=name, poles=poles)) from None
    if not np.all(np.isfinite(arr)):
        raise StateFeedbackError(_("{name} must be finite, got {arr}").format(name=name, arr=arr))
    return arr


def _place(A, B, poles, method: str) -> np.ndarray:
    poles = _pole_array("poles", poles)
    n = A.shape[0]
    if poles.size != n:
        raise StateFeedbackError(_(
                "need {n} poles, got {poles_size}: {poles}").format(
                n=n, poles_size=poles.size, poles=poles))
    if np.max(np.abs(np.sort_complex(poles) - np.sort_complex(poles.conj()))) > 1e-9:
        raise StateFeedbackError(_(
                "complex poles must come in conjugate pairs: {poles}").format(poles=poles))
    if method not in ("place", "acker", "auto"):
        raise StateFeedbackError(_(
                "method must be \"place\", \"acker\" or \"auto\", got {method!r}").format(
                method=method))
    repeated = any(np.sum(np.abs(poles - p) < 1e-9) > 1 for p in poles)
    if method == "place" and repeated:
        raise StateFeedbackError(
            _(
                    "poles {poles} have a repeated value: control.place (Kautsky-Nichols) cannot "
                    "place a pole more times than there are inputs; use method='acker' or 'auto'").format(
                    poles=poles))
    if method == "acker" or (method == "auto" and repeated):
        K = control.acker(A, B, poles)
    else:
        K = control.place(A, B, poles)
    return np.asarray(K, dtype=float).reshape(-1)


def state_feedback(A, B, poles, method: str = "auto") -> np.ndarray:
    """K with eig(A - B K) = poles (``control.place``; ``acker`` for repeated poles)."""
    A, B = _abc(A, B)
    check_controllable(A, B)
    return _place(A, B, poles, method)


def observer_gain(A, C, poles, method: str = "auto") -> np.ndarray:
    """L with eig(A - L C) = poles (duality: place on (A^T, C^T))."""
    A, C = _abc(A, None, C)
    check_observable(A, C)
    return _place(A.T, C.T, poles, method)


def integral_augment(Ad, Bd, Cd):
    """``(Aa, Ba)`` of the plant plus the error integrator z(k+1) = z(k) + r - Cd x."""
    Ad, Bd, Cd = _abc(Ad, Bd, Cd)
    n = Ad.shape[0]
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n] = Ad
    Aa[n, :n] = -Cd[0]
    Aa[n, n] = 1.0
    Ba = np.vstack([Bd, [[0.0]]])
    return Aa, Ba


@dataclass
class SSDesign:
    """Discrete robust-tracking design; gains in the layout of PROTOCOL.md section 3."""

    Ad: np.ndarray
    Bd: np.ndarray        # (n,)
    Cd: np.ndarray        # (n,)
    K: np.ndarray         # (n,)
    ki: float
    L: np.ndarray         # (n,)
    ctrl_poles: np.ndarray
    obs_poles: np.ndarray
    Ts: float | None = None
    meta: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.Ad.shape[0]

    def closed_loop_matrix(self) -> np.ndarray:
        """State matrix of plant + integrator + observer, states ``(x, z, xh)``, no clamp."""
        n = self.n
        A, B, C = self.Ad, self.Bd.reshape(-1, 1), self.Cd.reshape(1, -1)
        K, L = self.K.reshape(1, -1), self.L.reshape(-1, 1)
        M = np.zeros((2 * n + 1, 2 * n + 1))
        M[:n, :n] = A                                 # x+ = A x + B (ki z - K xh)
        M[:n, n:n + 1] = B * self.ki
        M[:n, n + 1:] = -B @ K
        M[n, :n] = -C                                 # z+ = z + r - C x
        M[n, n] = 1.0
        M[n + 1:, :n] = L @ C                         # xh+ = A xh + B u + L (C x - C xh)
        M[n + 1:, n:n + 1] = B * self.ki
        M[n + 1:, n + 1:] = A - B @ K - L @ C
        return M

    def closed_loop_eigs(self) -> np.ndarray:
        return np.linalg.eigvals(self.closed_loop_matrix())

    def separation_error(self) -> float:
        """Largest distance between eig(closed loop) and controller+observer poles."""
        want = np.concatenate([self.ctrl_poles, self.obs_poles]).astype(complex)
        got = list(self.closed_loop_eigs())
        worst = 0.0
        for w in want:                     # greedy matching, each eigenvalue used once
            i = int(np.argmin([abs(g - w) for g in got]))
            worst = max(worst, abs(got[i] - w))
            got.pop(i)
        return worst

    def closed_loop(self, name: str = "SScl"):
        """python-control ss of the loop: input r, outputs y and u (linear, no clamp)."""
        n = self.n
        M = self.closed_loop_matrix()
        Bm = np.zeros((2 * n + 1, 1))
        Bm[n, 0] = 1.0
        Cm = np.zeros((2, 2 * n + 1))
        Cm[0, :n] = self.Cd
        Cm[1, n] = self.ki
        Cm[1, n + 1:] = -self.K
        return control.ss(M, Bm, Cm, np.zeros((2, 1)), self.Ts if self.Ts else True,
                          name=name, inputs=["r"], outputs=["y", "u"])

    def transfer(self, name: str = "C"):
        """The feedback path ``C(z) = -U/Y`` (observer + integrator + K, r = 0) with
        ``dt = Ts``: what :meth:`to_controller` runs, without the clamp."""
        return SS(self.Ad, self.Bd, self.Cd, self.K, self.ki, self.L, -1e30, 1e30,
                  Ts=self.Ts).transfer(name)

    def to_controller(self, umin: float, umax: float):
        """``labkit.controllers.SS`` (float32 firmware reference) from these gains, carrying
        this design's Ts."""
        return SS.from_design(self.Ad, self.Bd, self.Cd, self.K, self.ki, self.L,
                              umin=umin, umax=umax, Ts=self.Ts)


def robust_tracking(Ad, Bd, Cd, ctrl_poles, obs_poles, *, Ts: float | None = None,
                    method: str = "auto") -> SSDesign:
    """Design ``K, ki`` (n + 1 poles ``ctrl_poles``) and ``L`` (n poles ``obs_poles``).

    Raises :class:`UncontrollableError` when (Ad, Bd) is not controllable or the plant has a
    zero at z = 1 (the integrator would cancel it), :class:`UnobservableError` when (Cd, Ad)
    is not observable.
    """
    Ad, Bd, Cd = _abc(Ad, Bd, Cd)
    n = Ad.shape[0]
    check_controllable(Ad, Bd, what=_("the plant (Ad, Bd)"))
    check_observable(Ad, Cd, what=_("the plant (Cd, Ad)"))
    Aa, Ba = integral_augment(Ad, Bd, Cd)
    try:
        check_controllable(Aa, Ba, what=_("the plant with the integrator (Aa, Ba)"))
    except UncontrollableError as exc:
        raise UncontrollableError(
            str(exc) + _(
                    ". The plant has a zero at z = 1 (DC gain 0): integral action cannot be "
                    "placed (discrete counterpart of seed 001 Theorem 5.2)")) from None
    cp = _pole_array("ctrl_poles", ctrl_poles)
    op = _pole_array("obs_poles", obs_poles)
    for name, pp in (("ctrl_poles", cp), ("obs_poles", op)):
        if np.any(np.abs(pp) >= 1.0):
            raise StateFeedbackError(
                _(
                        "{name} {np_round_pp_6} must lie inside the unit circle (|z| < 1): this "
                        "is the discrete design; map s-plane poles with z = exp(s Ts) (e.g. "
                        "labkit.specs.z_poles(zeta, wn, Ts))").format(
                        name=name, np_round_pp_6=np.round(pp, 6)))
    if cp.size != n + 1:
        raise StateFeedbackError(_(
                "ctrl_poles needs n + 1 = {n_1} poles (plant states + the integrator), got "
                "{cp_size}").format(n_1=n + 1, cp_size=cp.size))
    if op.size != n:
        raise StateFeedbackError(_(
                "obs_poles needs n = {n} poles, got {op_size}").format(n=n, op_size=op.size))
    Ka = _place(Aa, Ba, cp, method)
    L = _place(Ad.T, Cd.T, op, method)
    return SSDesign(Ad=Ad, Bd=Bd[:, 0].copy(), Cd=Cd[0].copy(), K=Ka[:n].copy(),
                    ki=float(-Ka[n]), L=L, ctrl_poles=cp, obs_poles=op, Ts=Ts)


class SSLaw:
    """The PROTOCOL.md ``SS`` law in float64: ``v = ki z - K xh`` (``step``), then, given the
    applied u (``track``), the gated integrator ``z += r - y`` and the prediction observer
    ``xh = Ad xh + Bd u + L (y - Cd xh)``. ``gate``: sign(ki) for the firmware's rule, 1 for
    the textbook rule, 0 for none (see :func:`simulate_ss`)."""

    def __init__(self, design: "SSDesign", gate: float, xh0=None):
        self.d, self.gate = design, gate
        self.xh0 = np.zeros(design.n) if xh0 is None else np.asarray(xh0, float).reshape(-1)
        self.reset()

    def reset(self) -> None:
        self.xh = self.xh0.copy()
        self.z = 0.0
        self._ry = (0.0, 0.0, 0.0)

    def step(self, r: float, y: float) -> float:
        v = self.d.ki * self.z - float(self.d.K @ self.xh)
        self._ry = (r, y, v)
        self.z_k, self.xh_k = self.z, self.xh        # the states this output came from
        return v

    def track(self, u: float) -> None:
        d = self.d
        r, y, v = self._ry
        if not (self.gate != 0.0 and u != v and self.gate * (v - u) * (r - y) > 0):
            self.z = self.z + (r - y)
        self.xh = d.Ad @ self.xh + d.Bd * u + d.L * (y - float(d.Cd @ self.xh))


def simulate_ss(design: SSDesign, r, *, plant=None, dist=None, u_limits=None, x0=None,
                xh0=None, n_meas=None, anti_windup="protocol") -> dict:
    """Run the PROTOCOL.md ``SS`` loop (float64, :class:`SSLaw`) against a discrete plant in
    the kit's one sampled loop (:func:`labkit.loop.simulate`).

    ``plant``: None (the design model) or ``(Ad, Bd, Cd, Ed)`` of the 'true' plant, where
    ``Ed`` is the column of a disturbance input (e.g. load torque) given by ``dist`` (samples,
    held constant over a period). ``u_limits = (umin, umax)`` clamps u and gates the
    integrator (conditional integration). ``anti_windup``:

    - ``"protocol"`` (or True): the firmware's rule, hold z when ``u != v`` and
      ``(v - u) ki (r - y) > 0`` (integrating would push v further past the clamp), right
      for either sign of ki;
    - ``"unsigned"``: the textbook rule without ki, hold when ``(v - u)(r - y) > 0``. It
      assumes ``ki > 0`` (a positive error raises u): with an inverting actuator (the motor
      bench's amplifier, gain -5) ``ki < 0`` and it holds the integrator exactly when it
      should unwind -- kept to show why the firmware multiplies by ki;
    - ``"none"`` (or False): always integrate (to show the windup).

    ``n_meas`` adds measurement noise to y.
    Returns ``k, r, y, u, z, x, xh`` (``x``, ``xh``: arrays of shape (N, n)) and ``t``.
    """
    r = np.asarray(r, dtype=float)
    N = r.size
    if plant is None:
        Ap, Bp, Cp, Ep = design.Ad, design.Bd, design.Cd, np.zeros(design.n)
    else:
        if len(plant) != 4:
            raise StateFeedbackError(_("plant must be (Ad, Bd, Cd, Ed) of the true plant"))
        Ap, Bpm, Cpm = _abc(*plant[:3])
        Bp, Cp = Bpm[:, 0], Cpm[0]
        Ep = np.asarray(plant[3], dtype=float).reshape(-1)
        if Ep.size != Ap.shape[0]:
            raise StateFeedbackError(_(
                    "Ed must have {Ap_shape_0} entries, got {Ep_size}").format(
                    Ap_shape_0=Ap.shape[0], Ep_size=Ep.size))
    if u_limits is not None and not u_limits[0] < u_limits[1]:
        raise StateFeedbackError(_(
                "u_limits must be (umin, umax) with umin < umax, got {u_limits}").format(
                u_limits=u_limits))
    aw = {True: "protocol", False: "none"}.get(anti_windup, anti_windup)
    if aw not in ("protocol", "unsigned", "none"):
        raise StateFeedbackError(_(
                "anti_windup must be \"protocol\", \"unsigned\" or \"none\", got {anti_windup!r}").format(
                anti_windup=anti_windup))
    gate = {"protocol": float(np.sign(design.ki)), "unsigned": 1.0, "none": 0.0}[aw]
    x = np.zeros(Ap.shape[0]) if x0 is None else np.asarray(x0, float).reshape(-1)
    xh = np.zeros(design.n) if xh0 is None else np.asarray(xh0, float).reshape(-1)
    for name, v, size in (("x0", x, Ap.shape[0]), ("xh0", xh, design.n)):
        if v.size != size:
            raise StateFeedbackError(_(
                    "{name} must have {size} entries (one per state), got {v_size}").format(
                    name=name, size=size, v_size=v.size))
    law = SSLaw(design, gate, xh)
    true = DiscretePlant(Ap, Bp, Cp, E=Ep if dist is not None else None, x0=x)
    run = simulate(law, true, r, Ts=design.Ts or 1.0, u_limits=u_limits, noise=n_meas,
                   dist=dist, record=("z_k", "xh_k"), states=True)
    out = {"k": np.arange(N), "r": r.copy(), "y": run.ym, "u": run.u, "z": run.extra["z_k"],
           "x": run.x, "xh": run.extra["xh_k"].reshape(N, design.n)}
    if design.Ts:
        out["t"] = run.t
    return out


def motor_model(Ra: float, La: float, J: float, f: float, Kg: float, Ka: float, Kt: float,
                *, name: str = "motor"):
    """Continuous armature-controlled DC motor of seed 001 eq 4.18 (states ia, vt).

    Inputs ``va`` (armature voltage) and ``td`` (load torque, eq 4.14b), output ``vt``
    (tachometer voltage, eq 4.17). Use ``labkit.virtual.motor.MotorParams.linear_model()``
    for the bench's own parameters; this is the handout model with parameters you pass in.
    """
    for nm, v in (("Ra", Ra), ("La", La), ("J", J), ("f", f), ("Kg", Kg), ("Ka", Ka),
                  ("Kt", Kt)):
        if not (np.isfinite(v) and v > 0):
            raise StateFeedbackError(_(
                    "motor parameter {nm} must be positive, got {v!r}").format(nm=nm, v=v))
    A = [[-Ra / La, -Kg / (Kt * La)], [Ka * Kt / J, -f / J]]
    B = [[1 / La, 0.0], [0.0, -Kt / J]]
    C = [[0.0, 1.0]]
    return control.ss(A, B, C, [[0.0, 0.0]], name=name, inputs=["va", "td"],
                      outputs=["vt"], states=["ia", "vt"])
