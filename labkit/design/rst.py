"""RST controllers by pole placement: the Bezout (Diophantine) equation of seed 002.

Everything here works with polynomials in powers of z^-1, stored as 1-D arrays of
coefficients ``[c0, c1, c2, ...]`` meaning ``c0 + c1 z^-1 + c2 z^-2 + ...`` (the notation of
seed 002). The plant is ``z^-d B(z^-1) / A(z^-1)`` with ``A`` monic and ``B`` *without* the
extra delay ``d`` (for a sampled plant ``B[0] = 0``: ``B = [0, b1, b2]``, seed 002 eq 8).

The controller (seed 002 figs 11-12, eq 32)::

    S(z^-1) u(k) = T(z^-1) r(k) - R(z^-1) y(k)

with the closed loop ``z^-d B T / P`` where ``P = A S + z^-d B R`` (eqs 23, 32). The fixed
parts (eqs 34-35) ``S = S' H_S`` (``H_S = 1 - z^-1``: the integrator, zero static error) and
``R = R' H_R`` (e.g. ``H_R = (1 + beta z^-1)^n``, eq 39: opens the loop at chosen
frequencies) turn the equation into eq 38, ``A' S' + B' R' = P`` with ``A' = A H_S`` and
``B' = z^-d B H_R``, solved here with the Sylvester matrix of eqs 45-48 (minimum-degree
solution: ``deg R' = deg A' - 1``, ``deg S' = deg B' - 1``, eq 42; ``deg S'`` grows when P has
more roots than that). The matrix is invertible exactly when ``A'`` and ``B'`` are coprime.

The pre-filter ``T`` (eq 29 and section VIII):

- ``"R1"`` (default): ``T = P(1)/B(1)``, a constant; with the integrator in ``H_S`` this is
  exactly ``R(1)`` (eq 29) and the closed loop keeps only the plant zeros (unit DC gain);
- ``"R"``: ``T = R``, the PID-like structure of eq 26 (controller zeros in the tracking path);
- ``"tracking"``: independent tracking and regulation, ``T = (P / A_m) A_m(1)/B(1)``, where the
  tracking model ``A_m`` (e.g. the dominant pair ``P_D`` of eq 33) divides ``P``: the auxiliary
  poles then cancel from ``y/r`` (they still shape the regulation and the noise response);
- an array: any ``T`` you give.

Also here: the PID <-> RST mapping (eqs 16-21), the noise-to-control transfer ``U/N``
(eqs 28 and 31 in the corrected form of the errata: ``-A R / P``), and a sample-by-sample
loop simulation with an N-bit ADC in the feedback path (the PSIM experiment of section IX).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control as ct
import numpy as np

from labkit import LabkitError
from labkit.boards import BoardError, BoardSpec
from labkit.controllers import RST
from labkit.loop import DiscretePlant, simulate
from labkit.i18n import _

__all__ = [
    "RSTError", "NotCoprimeError", "RSTDesign", "rst_place", "poly_from_poles",
    "polyval_zinv", "sylvester_matrix", "pid_to_rst", "rst_to_pid", "simulate_rst", "RSTLaw",
    "adc_board",
]


class RSTError(LabkitError):
    """A bad argument of an RST design (wrong polynomial, impossible pre-filter...)."""


class NotCoprimeError(RSTError):
    """A H_S and z^-d B H_R share a root: the Bezout equation has no unique solution."""


# ----------------------------------------------------------------------------- polynomials

def _poly(name: str, c, *, allow_empty: bool = False) -> np.ndarray:
    """Validate a z^-1 polynomial: a finite real 1-D array, trailing zeros trimmed."""
    try:
        a = np.atleast_1d(np.asarray(c, dtype=float))
    except (TypeError, ValueError) as exc:
        raise RSTError(_(
                "{name} must be a sequence of real numbers (powers of z^-1), got {c!r}").format(
                name=name, c=c)) from exc
    if a.ndim != 1:
        raise RSTError(_(
                "{name} must be 1-D (coefficients of z^0, z^-1, ...), got shape {a_shape}").format(
                name=name, a_shape=a.shape))
    if not np.all(np.isfinite(a)):
        raise RSTError(_("{name} has non-finite coefficients: {a}").format(name=name, a=a))
    nz = np.flatnonzero(a)
    if nz.size == 0:
        if allow_empty:
            return np.zeros(1)
        raise RSTError(_("{name} is the zero polynomial").format(name=name))
    return a[: nz[-1] + 1].copy()


def polyval_zinv(c, z) -> complex | float:
    """Value of ``c0 + c1 z^-1 + ...`` at ``z`` (``z = 1`` gives the sum of coefficients)."""
    c = np.asarray(c, dtype=float)
    zi = 1.0 / np.asarray(z, dtype=complex)
    val = sum(ck * zi ** k for k, ck in enumerate(c))
    return float(np.real(val)) if np.isrealobj(z) and np.isscalar(z) else val


def poly_from_poles(poles) -> np.ndarray:
    """``prod(1 - p z^-1)`` as a real z^-1 array (complex poles must come with conjugates)."""
    p = np.atleast_1d(np.asarray(poles, dtype=complex))
    c = np.poly(p) if p.size else np.ones(1)
    if np.max(np.abs(np.imag(c))) > 1e-9 * max(1.0, np.max(np.abs(c))):
        raise RSTError(_(
                "poles {poles} do not come in conjugate pairs: the polynomial would have complex "
                "coefficients").format(poles=poles))
    return np.real(c)


def _roots_z(c: np.ndarray) -> np.ndarray:
    """Roots in the z-plane of a z^-1 polynomial (``z^n c(z^-1)``; leading zeros = delay)."""
    return np.roots(c) if np.count_nonzero(c) > 1 else np.zeros(0, complex)


def _tf(num_zinv, den_zinv, dt, name=None):
    """python-control TransferFunction from z^-1 coefficient arrays (pad to equal length)."""
    num = np.asarray(num_zinv, dtype=float)
    den = np.asarray(den_zinv, dtype=float)
    n = max(num.size, den.size)
    num = np.concatenate([num, np.zeros(n - num.size)])
    den = np.concatenate([den, np.zeros(n - den.size)])
    kw = {"name": name} if name else {}
    return ct.tf(num, den, dt, **kw)


# ----------------------------------------------------------------------------- the design

@dataclass
class RSTDesign:
    """Result of :func:`rst_place`. ``R``, ``S``, ``T`` are z^-1 arrays, ``S[0] = 1``."""

    R: np.ndarray
    S: np.ndarray
    T: np.ndarray
    A: np.ndarray
    B: np.ndarray
    d: int
    P: np.ndarray
    Hs: np.ndarray
    Hr: np.ndarray
    Rp: np.ndarray        # R' (R = R' H_R)
    Sp: np.ndarray        # S' (S = S' H_S)
    t_mode: str = "R1"
    Ts: float | None = None
    meta: dict = field(default_factory=dict)

    @property
    def Bd(self) -> np.ndarray:
        """``z^-d B``: the plant numerator with the delay."""
        return np.concatenate([np.zeros(self.d), self.B])

    def residual(self) -> float:
        """max |A S + z^-d B R - P| (eq 23): 0 up to round-off for a correct design."""
        lhs = np.polyadd(np.convolve(self.A, self.S)[::-1],
                         np.convolve(self.Bd, self.R)[::-1])[::-1]
        n = max(lhs.size, self.P.size)
        lhs = np.concatenate([lhs, np.zeros(n - lhs.size)])
        p = np.concatenate([self.P, np.zeros(n - self.P.size)])
        return float(np.max(np.abs(lhs - p)))

    def _dt(self):
        return self.Ts if self.Ts is not None else True

    def closed_loop(self, name: str = "Hcl"):
        """``y/r = z^-d B T / P`` (eq 32) as a python-control TransferFunction."""
        return _tf(np.convolve(self.Bd, self.T), self.P, self._dt(), name)

    def noise_to_control(self, name: str = "U/N"):
        """``U/N = -A R / (A S + z^-d B R) = -A R / P`` (eq 28, corrected form of the errata;
        the seed's appendix code puts conv(B, S) where conv(B, R) belongs)."""
        return _tf(-np.convolve(self.A, self.R), self.P, self._dt(), name)

    def disturbance_to_output(self, name: str = "Y/W"):
        """Input disturbance ``w`` (added to u, fig 12) to the output: ``z^-d B S / P``."""
        return _tf(np.convolve(self.Bd, self.S), self.P, self._dt(), name)

    def controller(self, name: str = "R/S"):
        """The feedback part ``R/S`` (seed 002 eq 17: the 'PID' transfer function)."""
        return _tf(self.R, self.S, self._dt(), name)

    def plant(self, name: str = "G"):
        """``z^-d B / A``."""
        return _tf(self.Bd, self.A, self._dt(), name)

    def poles(self) -> np.ndarray:
        """Closed-loop poles (roots of P, with the poles at z = 0 of the nominal degree
        max(deg A S, deg z^-d B R)), sorted by decreasing magnitude."""
        n = max(self.A.size + self.S.size, self.Bd.size + self.R.size) - 2
        P = np.concatenate([self.P, np.zeros(max(0, n + 1 - self.P.size))])
        r = np.roots(P)
        return r[np.argsort(-np.abs(r), kind="stable")]

    def controller_poles(self) -> np.ndarray:
        """Roots of S (a root outside the unit circle = an unstable controller, eq 27)."""
        return _roots_z(self.S)

    def transfer(self, name: str = "C"):
        """The feedback part R/S with ``dt = Ts`` (``u = -(R/S) y`` for r = 0), named."""
        return self.controller(name)

    def to_controller(self, umin: float, umax: float):
        """The float32 firmware controller ``labkit.controllers.RST`` (PROTOCOL.md sec. 3),
        carrying this design's Ts."""
        return RST.from_polys(self.R, self.S, self.T, umin=umin, umax=umax, Ts=self.Ts)


def sylvester_matrix(Ap, Bp, ns: int, nr: int) -> np.ndarray:
    """The matrix M of seed 002 eqs 45-48 (eq 25 for the PID case): ``M x = p`` with
    ``x = [s'_0..s'_ns, r'_0..r'_nr]``; column j holds ``A'`` (or ``B'``) shifted down by j.
    Square when ``ns + nr + 2 = max(deg A' + ns, deg B' + nr) + 1``."""
    Ap = np.asarray(Ap, dtype=float)
    Bp = np.asarray(Bp, dtype=float)
    n = max(Ap.size + ns, Bp.size + nr)
    M = np.zeros((n, ns + nr + 2))
    for j in range(ns + 1):
        M[j:j + Ap.size, j] = Ap
    for j in range(nr + 1):
        M[j:j + Bp.size, ns + 1 + j] = Bp
    return M


def rst_place(A, B, P, d: int = 0, Hs=(1, -1), Hr=(1,), *, T="R1", Am=None,
              Ts: float | None = None, coprime_tol: float = 1e-9) -> RSTDesign:
    """Solve ``A S' H_S + z^-d B R' H_R = P`` (seed 002 eqs 37-38) by the Sylvester matrix.

    Parameters
    ----------
    A, B : plant ``z^-d B/A`` in powers of z^-1; A monic, B without the delay ``d``.
    P : desired closed-loop polynomial (monic), e.g. ``poly_from_poles([p1, p2, 0.1, 0])``.
    d : extra integer delay (samples).
    Hs, Hr : fixed parts of S and R (eqs 34-35, 39). ``Hs = (1,)`` removes the integrator.
    T : ``"R1"`` (default), ``"R"``, ``"tracking"`` (needs ``Am``) or an array (see module doc).
    Am : tracking model denominator for ``T="tracking"``; it must divide P.
    Ts : sampling period, used for the transfer functions (``dt``).

    Returns an :class:`RSTDesign` with ``R`` (includes ``H_R``), ``S`` (includes ``H_S``,
    ``S[0] = 1``) and ``T``. Raises :class:`NotCoprimeError` when ``A H_S`` and ``z^-d B H_R``
    have a common root (eq 48's matrix M singular) and :class:`RSTError` for bad arguments.
    """
    A = _poly("A", A)
    B = _poly("B", B)
    P = _poly("P", P)
    Hs = _poly("Hs", Hs)
    Hr = _poly("Hr", Hr)
    if not (isinstance(d, (int, np.integer)) and d >= 0):
        raise RSTError(_(
                "d (the delay in samples) must be an integer >= 0, got {d!r}").format(d=d))
    d = int(d)
    if abs(A[0] - 1.0) > 1e-12:
        raise RSTError(_(
                "A must be monic (A[0] = 1), got A[0] = {A_0:g}; divide A and B by it").format(
                A_0=A[0]))
    if abs(P[0] - 1.0) > 1e-12:
        raise RSTError(_("P must be monic (P[0] = 1), got P[0] = {P_0:g}").format(P_0=P[0]))
    if abs(Hs[0] - 1.0) > 1e-12:
        raise RSTError(_("Hs must start with 1 (so that s0 = 1), got Hs = {Hs}").format(Hs=Hs))
    if Ts is not None and not (np.isfinite(Ts) and Ts > 0):
        raise RSTError(_(
                "Ts must be a positive sampling period in seconds, got {Ts!r}").format(Ts=Ts))

    Ap = np.convolve(A, Hs)                                   # A' = A H_S
    Bp = np.concatenate([np.zeros(d), np.convolve(B, Hr)])    # B' = z^-d B H_R
    na, nb, npp = Ap.size - 1, Bp.size - 1, P.size - 1
    if nb < 0 or not np.any(Bp):
        raise RSTError(_("B is zero: the plant has no input"))
    ns = max(nb - 1, npp - na, 0)      # deg S'
    nr = na - 1                        # deg R'
    if nr < 0:
        raise RSTError(_(
                "A H_S has degree 0: nothing to place (give A with at least one pole or keep the "
                "integrator in Hs)"))
    M = sylvester_matrix(Ap, Bp, ns, nr)
    n = M.shape[0]
    p = np.zeros(n)
    p[: npp + 1] = P

    sv = np.linalg.svd(M, compute_uv=False)
    if sv[-1] <= coprime_tol * sv[0]:
        raise NotCoprimeError(_coprime_message(Ap, Bp, A, B, Hs, Hr, d, sv[-1] / sv[0]))
    x = np.linalg.solve(M, p)
    Sp, Rp = x[: ns + 1], x[ns + 1:]
    S = np.convolve(Sp, Hs)
    R = np.convolve(Rp, Hr)
    s0 = S[0]
    if abs(s0) < 1e-9:
        raise RSTError(_(
                "the solution has s0 = 0 (B[0] != 0 with d = 0 makes the loop algebraic): add a "
                "delay or give B with B[0] = 0"))
    # s0 = 1 unless B'[0] != 0: normalise so that s0 = 1 exactly (the firmware's form)
    S, R, Sp, Rp, P = S / s0, R / s0, Sp / s0, Rp / s0, P / s0
    S[0] = 1.0

    B1 = float(np.sum(B))
    if isinstance(T, str):
        mode = T
        if mode == "R":
            Tpoly = R.copy()
        elif mode in ("R1", "tracking"):
            if abs(B1) < 1e-300:
                raise RSTError(_(
                        "B(1) = 0 (a plant zero at z = 1): no pre-filter gives unit DC gain"))
            if mode == "R1":
                Tpoly = np.array([float(np.sum(P)) / B1])
            else:
                if Am is None:
                    raise RSTError(_(
                            "T=\"tracking\" needs Am, the tracking-model denominator (e.g. the "
                            "dominant pair P_D, eq 33), a factor of P"))
                Am_ = _poly("Am", Am)
                if abs(Am_[0] - 1.0) > 1e-12:
                    raise RSTError(_("Am must be monic, got Am = {Am}").format(Am=Am_))
                F = _exact_div_zinv(P, Am_)
                if F is None:
                    raise RSTError(_(
                            "Am = {Am} does not divide P = {P}: with independent tracking the "
                            "tracking poles must be among the roots of P").format(Am=Am_, P=P))
                Tpoly = F * float(np.sum(Am_)) / B1
        else:
            raise RSTError(_(
                    "T must be \"R1\", \"R\", \"tracking\" or an array, got {T!r}").format(T=T))
    else:
        mode = "custom"
        Tpoly = _poly("T", T)
    return RSTDesign(R=R, S=S, T=Tpoly, A=A, B=B, d=d, P=P, Hs=Hs, Hr=Hr, Rp=Rp, Sp=Sp,
                     t_mode=mode, Ts=Ts,
                     meta={"cond_M": float(sv[0] / sv[-1]), "deg_S'": ns, "deg_R'": nr})


def _exact_div_zinv(P: np.ndarray, D: np.ndarray, tol: float = 1e-8) -> np.ndarray | None:
    """F with P = D F (z^-1 polynomials, D monic) or None when D does not divide P."""
    nf = P.size - D.size
    if nf < 0:
        return None
    F = np.zeros(nf + 1)
    rem = P.astype(float).copy()
    for k in range(nf + 1):            # long division from the z^0 end
        F[k] = rem[k] / D[0]
        rem[k:k + D.size] -= F[k] * D
    scale = max(1.0, float(np.max(np.abs(P))))
    return F if np.max(np.abs(rem)) <= tol * scale else None


def _coprime_message(Ap, Bp, A, B, Hs, Hr, d, ratio) -> str:
    ra, rb = _roots_z(Ap), _roots_z(Bp)
    common = []
    for x in ra:
        if rb.size and np.min(np.abs(rb - x)) <= 1e-6 * max(1.0, abs(x)):
            common.append(x)
    where = ", ".join(f"z = {c.real:.6g}{c.imag:+.6g}j" if abs(c.imag) > 1e-12
                      else f"z = {c.real:.6g}" for c in common)
    hint = (_("common root(s) {where}").format(where=where) if common
            else _(
                    "the Sylvester matrix is singular to working precision (smallest/largest "
                    "singular value {ratio:.2e})").format(ratio=ratio))
    return (_("A*Hs and z^-d*B*Hr are not coprime: ") + hint + _(
            " (A = {A}, B = {B}, d = {d}, Hs = {Hs}, Hr = {Hr}). Cancel the common factor from "
            "the plant model, or change Hs/Hr so that they share no root with B/A (seed 002: M of "
            "eq 48 must be invertible)").format(A=A, B=B, d=d, Hs=Hs, Hr=Hr))


# ----------------------------------------------------------------------------- PID as RST

def pid_to_rst(K: float, Ti: float, Td: float, N: float, Ts: float):
    """Discrete PID of seed 002 eq 16-17 as ``(R, S)`` with ``S = (1 - z^-1)(1 + s1' z^-1)``.

    Discretisation: integral ``Ts/(Ti (1 - z^-1))``, filtered derivative
    ``Td s/(1 + s Td/N)`` with ``s -> (1 - z^-1)/Ts``, which gives eq 18
    ``s1' = -Td/(Td + N Ts)`` and a derivative gain ``g = -N s1' = N Td/(Td + N Ts)``:

        r0 = K (1 + Ts/Ti + g),  r1 = K (s1' (1 + Ts/Ti) - 1 - 2 g),  r2 = K (g - s1')

    Any finite values are mapped (the algebra needs no sign), so that the inverse of
    :func:`rst_to_pid` is exact even for a non-physical 'PID' (negative N).

    Note: the seed's eqs 19-21 write ``N Ts/Td`` where this derivation has ``N`` (their
    derivative gain would vanish as Ts -> 0); the form here is the one whose frequency
    response matches the continuous PID for small Ts (tested).
    """
    for nm, v in (("K", K), ("Ti", Ti), ("Td", Td), ("N", N), ("Ts", Ts)):
        if not np.isfinite(v):
            raise RSTError(_("{nm} must be finite, got {v!r}").format(nm=nm, v=v))
    if Ti == 0 or Ts <= 0 or N == 0 or Td + N * Ts == 0:
        raise RSTError(_(
                "need Ti != 0, Ts > 0, N != 0 and Td + N Ts != 0; got Ti={Ti}, Ts={Ts}, Td={Td}, "
                "N={N}").format(Ti=Ti, Ts=Ts, Td=Td, N=N))
    s1 = -Td / (Td + N * Ts)
    g = -N * s1
    r0 = K * (1 + Ts / Ti + g)
    r1 = K * (s1 * (1 + Ts / Ti) - 1 - 2 * g)
    r2 = K * (g - s1)
    return np.array([r0, r1, r2]), np.convolve([1.0, -1.0], [1.0, s1])


def rst_to_pid(R, S, Ts: float) -> dict:
    """Inverse of :func:`pid_to_rst`: ``{"K", "Ti", "Td", "N", "s1p"}`` from a PID-structured
    RST (deg R = 2, S = (1 - z^-1)(1 + s1' z^-1)). Negative Td or N mean that R/S is
    not a physical filtered PID (e.g. seed 002 eq 26 has s1' > 0: a controller pole on the
    negative real axis, which no positive Td, N can give)."""
    R = np.asarray(R, dtype=float)
    S = np.asarray(S, dtype=float)
    if R.size != 3 or S.size != 3 or abs(S[0] - 1) > 1e-12 or abs(np.sum(S)) > 1e-9:
        raise RSTError(_(
                "rst_to_pid needs R = [r0, r1, r2] and S = [1, s1, s2] with S(1) = 0 (an "
                "integrator); got R = {R}, S = {S}").format(R=R, S=S))
    s1p = S[1] + 1.0                               # S = 1 + (s1' - 1) z^-1 - s1' z^-2
    if abs(1 + s1p) < 1e-12:
        raise RSTError(_("s1' = -1: a second integrator, not a PID"))
    kts_ti = float(np.sum(R)) / (1 + s1p)          # K Ts/Ti
    K = (R[0] - R[2] - kts_ti) / (1 + s1p)
    g = R[2] / K + s1p
    Ti = K * Ts / kts_ti if kts_ti != 0 else np.inf
    N = -g / s1p if s1p != 0 else np.inf
    Td = g * Ts / (1 + s1p)
    return {"K": float(K), "Ti": float(Ti), "Td": float(Td), "N": float(N), "s1p": float(s1p)}


# ----------------------------------------------------------------------------- simulation

def adc_board(bits: int, vmin: float = 0.0, vmax: float = 5.0) -> BoardSpec:
    """A converter for :func:`simulate_rst`: a ``bits``-bit ADC on ``[vmin, vmax]`` (the
    kit's one quantiser, :class:`labkit.boards.BoardSpec`; its PWM is not used)."""
    try:
        return BoardSpec(f"adc{bits}", bits, float(vmin), float(vmax), 16, float(vmin),
                         float(vmax))
    except BoardError as exc:
        raise RSTError(_("ADC: {exc}").format(exc=exc)) from None


class RSTLaw:
    """``S(q^-1) u = T(q^-1) r - R(q^-1) y`` in float64 from rest (s0 = 1): ``step`` gives
    the unclamped v; ``track(u)`` puts the input actually applied (the clamped u) into the
    u history, as the firmware's anti-windup does."""

    def __init__(self, R, S, T):
        self.R, self.S, self.T = (np.asarray(x, dtype=float) for x in (R, S, T))
        self.reset()

    def reset(self) -> None:
        self.rh = np.zeros(self.T.size)      # r(k), r(k-1), ...
        self.yh = np.zeros(self.R.size)      # y(k), y(k-1), ...
        self.uh = np.zeros(self.S.size - 1)  # u(k-1), ...

    def step(self, r: float, y: float) -> float:
        self.rh = np.roll(self.rh, 1)
        self.rh[0] = r
        self.yh = np.roll(self.yh, 1)
        self.yh[0] = y
        return float(self.T @ self.rh - self.R @ self.yh - self.S[1:] @ self.uh)

    def track(self, u: float) -> None:
        if self.uh.size:
            self.uh = np.roll(self.uh, 1)
            self.uh[0] = u


def simulate_rst(design: RSTDesign, r, *, w=None, n=None, board: BoardSpec | None = None,
                 pwm: bool = False, adc_bits: int | None = None, adc_range=(0.0, 5.0),
                 u_limits=None, A=None, B=None, d=None) -> dict:
    """Sample-by-sample loop in the kit's one sampled loop (:func:`labkit.loop.simulate`):
    plant ``z^-d B/A`` (by default the design model; pass A, B, d for another 'true'
    plant), controller ``S u = T r - R y_m`` (:class:`RSTLaw`) with the measured
    ``y_m = ADC(y + n)``, input disturbance ``w`` added to u, optional clamp
    ``u_limits = (umin, umax)`` (the clamped u enters the history, as in the firmware).

    The ADC is ``board`` (a :class:`labkit.boards.BoardSpec`; ``pwm=True`` also quantises u
    through its PWM), or ``adc_bits`` on ``adc_range`` (:func:`adc_board`); neither: no
    quantisation. Returns ``{"k", "t", "r", "y", "ym", "u"}`` arrays (``t`` needs ``Ts``).

    The ZOH-discretised plant is exact at the sampling instants, so this is the PSIM
    experiment of seed 002 section IX (figs 18-23) without the continuous waveform in between.
    """
    r = np.asarray(r, dtype=float)
    if r.ndim != 1 or r.size < 1:
        raise RSTError(_("r must be a 1-D array of reference samples"))
    N_ = r.size
    if board is None and adc_bits:
        board = adc_board(adc_bits, *adc_range)
    Ap = design.A if A is None else _poly("A", A)
    Bp = design.B if B is None else _poly("B", B)
    dd = design.d if d is None else int(d)
    Bd = np.concatenate([np.zeros(dd), Bp])
    if u_limits is not None:
        umin, umax = float(u_limits[0]), float(u_limits[1])
        if not umin < umax:
            raise RSTError(_(
                    "u_limits must be (umin, umax) with umin < umax, got {u_limits}").format(
                    u_limits=u_limits))
        u_limits = (umin, umax)
    Ts = design.Ts if design.Ts is not None else 1.0
    G = _tf(Bd, Ap, design.Ts if design.Ts is not None else True)
    run = simulate(RSTLaw(design.R, design.S, design.T), DiscretePlant.from_system(G, Ts), r,
                   Ts=Ts, board=board, pwm=pwm, u_limits=u_limits, noise=n,
                   w=None if w is None else np.broadcast_to(np.asarray(w, float), (N_,)))
    out = {"k": np.arange(N_), "r": r.copy(), "y": run.y, "ym": run.ym, "u": run.u}
    if design.Ts is not None:
        out["t"] = run.t
    return out
