"""Float32 reference of the firmware controllers (firmware/PROTOCOL.md, section 3).

Every controller here computes exactly what the C core in ``firmware/core/`` computes: IEEE-754
float32 arithmetic (numpy float32 scalars) in the order PROTOCOL.md writes it, so, with the C
core compiled with ``-ffp-contract=off``, both agree bit for bit. The golden vectors that
``labkit.export`` writes into the generated headers come from here.

Conventions shared with the C core (also stated in firmware/EXPORT.md):

- ``clamp(v, lo, hi)`` is ``v < lo ? lo : (v > hi ? hi : v)`` (a NaN passes through).
- every sum ``a0*x0 + a1*x1 + ...`` is accumulated from ``0.0f`` left to right:
  ``acc = 0; acc = acc + a0*x0; acc = acc + a1*x1; ...``.
- the guard: when the unclamped output (``v`` of PID and SS, ``x`` of SOS, the sum of RST) is
  NaN or +/-Inf, the output becomes the safe value 0, the state is reset, ``fault`` is set to
  ``"NAN"``; then the output is clamped to ``[umin, umax]``.

Controllers: :class:`PID` (seed 001, eq. 3.19a-d with the derivative on the measurement and
filter N, eq. 3.18), :class:`SOS` (cascaded biquads, transposed direct form II), :class:`RST`
(seed 002: S(q^-1) u = T(q^-1) r - R(q^-1) y) and :class:`SS` (seed 001 ch. 5: state feedback,
integral action and a full-order observer). ``from_vector(type, values, Ts=...)`` rebuilds one
from the parameter vector that ``P``/``COMMIT`` upload; ``run(controller, r, y)`` replays
sequences.

Every controller owns its sample period: ``Ts`` (seconds; the period its discrete coefficients
were computed for, ``None`` only for a bare vector whose period nobody stated) and
``transfer()``, the python-control transfer function ``C(z)`` of its feedback path
(``u = -C(z) y`` with r = 0, i.e. ``u = C(z) e`` for a controller acting on the error) with
``dt = Ts``. The PID factory is :func:`labkit.design.pid_controller`.
"""

from __future__ import annotations

import math

import control as ct
import numpy as np
from scipy import signal

from labkit import LabkitError
from labkit.i18n import _

F32 = np.float32

#: Maximum sizes compiled into the firmware (PROTOCOL.md section 3).
LK_MAX_SOS = 4
LK_MAX_RST = 8
LK_MAX_SS = 4
#: Floats in the firmware's shadow parameter buffer.
LK_SHADOW_SIZE = 64

#: Numeric codes of the controller types (``LK_CTRL_TYPE`` in the generated header).
TYPE_CODES = {"OPEN": 0, "PID": 1, "SOS": 2, "RST": 3, "SS": 4}

_ZERO = F32(0.0)


class CoefficientError(LabkitError):
    """A parameter vector or design that the firmware would refuse (BADCOEF)."""


def _f32(x) -> np.float32:
    return F32(x)


def _period(Ts) -> float | None:
    """A controller's sample period: None or a positive finite number of seconds."""
    if Ts is None:
        return None
    try:
        v = float(Ts)
    except (TypeError, ValueError):
        raise CoefficientError(_(
                "Ts must be a sample period in seconds, got {Ts!r}").format(Ts=Ts)) from None
    if not (math.isfinite(v) and v > 0):
        raise CoefficientError(_(
                "Ts must be a positive finite sample period in seconds, got {Ts!r}").format(Ts=Ts))
    return v


def clamp(v: np.float32, lo: np.float32, hi: np.float32) -> np.float32:
    """``v < lo ? lo : (v > hi ? hi : v)``, as in the C core (a NaN passes through)."""
    if v < lo:
        return lo
    if v > hi:
        return hi
    return v


def _finite(x) -> bool:
    return bool(np.all(np.isfinite(np.asarray(x, dtype=np.float64))))


def _as_f32_array(values, what: str) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=np.float64).ravel()
    except (TypeError, ValueError) as exc:
        raise CoefficientError(_(
                "{what}: not a list of numbers ({exc})").format(what=what, exc=exc)) from None
    return arr.astype(np.float32)


def _check_clamps(umin, umax, what: str) -> None:
    if not (_finite([umin, umax]) and umin < umax):
        raise CoefficientError(
            _(
                    "{what}: bad clamp limits umin={float_umin:g}, umax={float_umax:g} (need "
                    "finite umin < umax)").format(
                    what=what, float_umin=float(umin), float_umax=float(umax)))


def _count(v, what: str, lo: int, hi: int) -> int:
    """A size field of a parameter vector: an integer-valued float in [lo, hi]."""
    fv = float(v)
    if not math.isfinite(fv) or fv != int(fv) or not lo <= int(fv) <= hi:
        raise CoefficientError(_(
                "{what} = {fv:g} must be an integer in {lo}..{hi}").format(
                what=what, fv=fv, lo=lo, hi=hi))
    return int(fv)


def _poly_roots_ok(coeffs, what: str, allow_integrator: bool = True, tol: float = 1e-6) -> None:
    """Roots of ``z^m + c1 z^(m-1) + ... + cm`` (``coeffs = [1, c1, ..., cm]``) strictly
    inside the unit circle, except (when allowed) one simple root at z = 1."""
    c = np.asarray(coeffs, dtype=np.float64)
    if len(c) <= 1:
        return
    roots = np.roots(c)
    at_one = np.abs(roots - 1.0) <= tol * max(1.0, float(np.sum(np.abs(c))))
    if allow_integrator and np.count_nonzero(at_one) == 1:
        rest = roots[~at_one]
    else:
        rest = roots
    if rest.size and np.max(np.abs(rest)) >= 1.0:
        worst = rest[np.argmax(np.abs(rest))]
        raise CoefficientError(
            _(
                    "{what}: unstable, pole {complex_worst:.6g} has |z| = {abs_worst:.9g} >= 1 "
                    "(allowed: |z| < 1, plus a single integrator at z = 1)").format(
                    what=what, complex_worst=complex(worst), abs_worst=abs(worst)))


class Controller:
    """Common part of the float32 reference controllers."""

    TYPE = "?"

    def __init__(self, umin, umax, Ts=None):
        self.umin = _f32(umin)
        self.umax = _f32(umax)
        #: Sample period [s] the coefficients were computed for (None: not stated).
        self.Ts = _period(Ts)
        #: ``None`` or ``"NAN"`` after the guard tripped.
        self.fault: str | None = None
        #: Design information kept for DESIGN.json and the header comment (plain numbers).
        self.design: dict = {}
        #: The parameter vector in double precision, before rounding to float32.
        self.vector64: np.ndarray | None = None

    # -- interface -------------------------------------------------------------------------
    def vector(self) -> np.ndarray:
        """The float32 parameter vector of PROTOCOL.md section 3 (what P/COMMIT upload)."""
        raise NotImplementedError

    def check(self) -> None:
        """Raise CoefficientError when the firmware would refuse these coefficients."""
        self._basic()
        self._stability(self._arrays32())

    def _basic(self) -> None:
        """Finite values, sizes and clamps."""
        raise NotImplementedError

    def _arrays32(self) -> dict:
        """The (float32) coefficients the stability check looks at, as float64 arrays."""
        raise NotImplementedError

    def _stability(self, arrays: dict) -> None:
        raise NotImplementedError

    def _init_check(self, src: dict) -> None:
        """Check at construction: basic checks, stability of the double-precision values
        ``src`` (before rounding) and of the float32 values, with a message that says so
        when only the rounding to float32 breaks stability."""
        self._basic()
        self._src = {k: np.asarray(v, dtype=np.float64) for k, v in src.items()}
        self._stability(self._src)
        try:
            self._stability(self._arrays32())
        except CoefficientError as exc:
            raise CoefficientError(
                _(
                        "rounding the coefficients to float32 breaks stability (the design is "
                        "stable in double precision): {exc}").format(exc=exc)) from None

    def reset(self) -> None:
        """Controller state as at START."""
        raise NotImplementedError

    def step(self, r, y) -> np.float32:
        """One control period: reference r and measurement y in, clamped output u out."""
        raise NotImplementedError

    def poles(self) -> np.ndarray:
        """Poles of the controller itself (z-plane), for the header comment."""
        raise NotImplementedError

    def transfer(self, name: str = "C"):
        """The feedback path ``C(z)`` of the float32 coefficients as a python-control
        TransferFunction with ``dt = Ts`` (``u = -C(z) y`` with r = 0; for SOS and PID
        without derivative this is ``U(z)/E(z)``). Linear: no clamp, no guard."""
        num, den = feedback_polys(self.TYPE, self.vector())
        return ct.tf(num, den, self._dt(), name=name, inputs="e", outputs="u")

    def _dt(self):
        return self.Ts if self.Ts is not None else True

    # -- shared ----------------------------------------------------------------------------
    def _guard(self, v: np.float32) -> np.float32:
        if not np.isfinite(v):
            self.reset()
            self.fault = "NAN"
            v = _ZERO
        return clamp(v, self.umin, self.umax)

    def copy(self):
        """A fresh controller with the same coefficients and Ts (state reset)."""
        c = from_vector(self.TYPE, self.vector(), Ts=self.Ts)
        c.design = dict(self.design)
        return c

    def __repr__(self) -> str:
        vals = ", ".join(f"{float(v):.9g}" for v in self.vector())
        return f"{type(self).__name__}([{vals}])"


# ------------------------------------------------------------------------------------------
class PID(Controller):
    """Discrete PID of seed 001, eq. 3.19a-d: Tustin integral (3.11), derivative on the
    measurement with filter N (3.18), output clamp and anti-windup.

    Vector ``kp, ki, ad, bd, kb, umin, umax, aw``. Build one from Kp, Ti, Td, N, Ts with
    :func:`labkit.design.pid_controller`.
    """

    TYPE = "PID"
    SIZE = 8

    def __init__(self, kp, ki, ad, bd, kb, umin, umax, aw=0, Ts=None):
        super().__init__(umin, umax, Ts)
        self.kp, self.ki, self.ad, self.bd, self.kb = (_f32(x) for x in (kp, ki, ad, bd, kb))
        self.aw = _f32(aw)
        self.vector64 = np.array([kp, ki, ad, bd, kb, umin, umax, aw], dtype=np.float64)
        self._init_check({"ad": float(ad)})
        self.reset()

    def vector(self) -> np.ndarray:
        return np.array([self.kp, self.ki, self.ad, self.bd, self.kb, self.umin, self.umax,
                         self.aw], dtype=np.float32)

    def _arrays32(self) -> dict:
        return {"ad": float(self.ad)}

    def _stability(self, arrays) -> None:
        ad = float(arrays["ad"])
        if not -1.0 < ad < 1.0:
            raise CoefficientError(
                _("PID: derivative filter pole ad = {ad:.9g} must be in (-1, 1)").format(ad=ad))

    def _basic(self) -> None:
        v = self.vector()
        if not _finite(v):
            raise CoefficientError(_(
                    "PID vector has a non-finite value: {v_tolist}").format(v_tolist=v.tolist()))
        if float(self.aw) not in (0.0, 1.0, 2.0):
            raise CoefficientError(_(
                    "PID: aw = {float_self_aw:g} must be 0, 1 or 2").format(
                    float_self_aw=float(self.aw)))
        _check_clamps(self.umin, self.umax, "PID")

    def reset(self) -> None:
        self.I = _ZERO
        self.D = _ZERO
        self.e1 = _ZERO
        self.y1 = _ZERO
        self._first = True

    def step(self, r, y) -> np.float32:
        r = _f32(r)
        y = _f32(y)
        if self._first:                       # bumpless: y1 := y at the first step
            self.y1 = y
            self._first = False
        e = r - y
        P = self.kp * e
        D = self.ad * self.D - self.bd * (y - self.y1)
        In = self.I + self.ki * (e + self.e1)
        v = P + In + D
        u = clamp(v, self.umin, self.umax)
        if self.aw == 1 and u != v and (v - u) * (self.ki * e) > 0:
            In = self.I                       # hold the integrator
        if self.aw == 2:
            In = In + self.kb * (u - v)       # back-calculation
        self.I = In
        self.D = D
        self.e1 = e
        self.y1 = y
        return self._guard(v) if not np.isfinite(v) else u

    def poles(self) -> np.ndarray:
        p = [1.0] if self.ki != 0 else []
        if self.bd != 0:
            p.append(float(self.ad))
        return np.array(p, dtype=complex)



# ------------------------------------------------------------------------------------------
class SOS(Controller):
    """Cascade of second-order sections in transposed direct form II acting on e = r - y.

    Vector ``n, g, [b0 b1 b2 a1 a2] * n, umin, umax`` (a0 = 1, n <= LK_MAX_SOS).
    Each section: ``w = b0*x + s1; s1 = b1*x - a1*w + s2; s2 = b2*x - a2*w; x = w``.
    """

    TYPE = "SOS"

    def __init__(self, g, sections, umin, umax, Ts=None):
        super().__init__(umin, umax, Ts)
        self.g = _f32(g)
        sec = np.asarray(sections, dtype=np.float64)
        if sec.ndim != 2 or sec.shape[1] != 5:
            raise CoefficientError(
                _(
                        "SOS: sections must be rows [b0, b1, b2, a1, a2]; got shape {sec_shape}").format(
                        sec_shape=sec.shape))
        if not 1 <= sec.shape[0] <= LK_MAX_SOS:
            raise CoefficientError(
                _(
                        "SOS: {sec_shape_0} sections; the firmware holds 1..{LK_MAX_SOS}").format(
                        sec_shape_0=sec.shape[0], LK_MAX_SOS=LK_MAX_SOS))
        self.sections = sec.astype(np.float32)
        self.vector64 = np.concatenate([[len(sec), float(g)], sec.ravel(), [umin, umax]])
        self._init_check({"sections": sec})
        self.reset()

    @classmethod
    def from_tf(cls, num, den=None, umin=0.0, umax=5.0, Ts=None) -> "SOS":
        """SOS from a discrete transfer function C(z) = num(z)/den(z) (descending powers of
        z, as python-control writes them) or from a python-control ``TransferFunction``
        (whose ``dt`` is then the controller's ``Ts``).

        Uses ``scipy.signal.tf2sos``; the gain of each section is normalised into ``g``.
        A strictly proper C(z) is delayed correctly (num is left-padded to den's length).
        """
        if den is None:
            if not hasattr(num, "num"):
                raise CoefficientError(_("SOS.from_tf: give num and den, or a TransferFunction"))
            tf = num
            if tf.ninputs != 1 or tf.noutputs != 1:
                raise CoefficientError(_("SOS.from_tf: the transfer function must be SISO"))
            if tf.dt in (None, 0):
                raise CoefficientError(_(
                        "SOS.from_tf: the transfer function is continuous; discretise it first "
                        "(control.c2d)"))
            if Ts is None and tf.dt is not True:
                Ts = float(tf.dt)
            elif Ts is not None and tf.dt is not True and not math.isclose(
                    float(tf.dt), float(Ts), rel_tol=1e-9):
                raise CoefficientError(_(
                        "SOS.from_tf: the transfer function has dt = {tf_dt:g} s but Ts = {Ts:g} "
                        "s was given").format(tf_dt=tf.dt, Ts=Ts))
            num, den = tf.num[0][0], tf.den[0][0]
        b = np.atleast_1d(np.asarray(num, dtype=np.float64))
        a = np.atleast_1d(np.asarray(den, dtype=np.float64))
        a = np.trim_zeros(a, "f")
        if a.size == 0 or not _finite(a) or not _finite(b):
            raise CoefficientError(_("SOS.from_tf: num/den must be finite and den non-zero"))
        b = np.trim_zeros(b, "f")
        if b.size == 0:
            b = np.zeros(1)
        if b.size > a.size:
            raise CoefficientError(
                _(
                        "SOS.from_tf: improper controller (deg num {b_size_1} > deg den "
                        "{a_size_1}); it cannot run causally").format(
                        b_size_1=b.size - 1, a_size_1=a.size - 1))
        delay = a.size - b.size                # relative degree: z^-delay in C(z)
        if a.size == 1:                       # a pure gain: one trivial section
            sos = np.array([[b[0] / a[0], 0.0, 0.0, 1.0, 0.0, 0.0]])
        else:
            # tf2sos pads the missing zeros with zeros at the origin, i.e. it returns the
            # sections of z^delay C(z); each such zero is then turned back into a delay.
            sos = signal.tf2sos(b, a)
        g = 1.0
        rows = []
        for s in sos:
            bb = s[:3] / s[3]
            aa = s[4:] / s[3]
            while delay > 0 and bb[2] == 0.0 and np.any(bb != 0.0):
                bb = np.array([0.0, bb[0], bb[1]])
                delay -= 1
            nz = np.flatnonzero(bb)
            lead = bb[nz[0]] if nz.size else 1.0
            g *= lead
            rows.append([*(bb / lead), *aa])
        if delay:
            raise CoefficientError(
                _(
                        "SOS.from_tf: could not place the delay z^-{delay} of C(z) in the sections").format(
                        delay=delay))
        b = np.concatenate([np.zeros(a.size - b.size), b])
        if len(rows) > LK_MAX_SOS:
            raise CoefficientError(
                _(
                        "SOS.from_tf: order {a_size_1} needs {len_rows} sections; the firmware "
                        "holds at most {LK_MAX_SOS} (order {value3})").format(
                        a_size_1=a.size - 1, len_rows=len(rows), LK_MAX_SOS=LK_MAX_SOS, value3=2 * LK_MAX_SOS))
        c = cls(g, rows, umin, umax, Ts=Ts)
        c.design = {"form": "SOS from C(z)", "num": b.tolist(), "den": a.tolist()}
        if c.Ts is not None:
            c.design["Ts"] = c.Ts
        return c

    def vector(self) -> np.ndarray:
        return np.concatenate([np.array([len(self.sections), self.g], dtype=np.float32),
                               self.sections.ravel(),
                               np.array([self.umin, self.umax], dtype=np.float32)])

    def _basic(self) -> None:
        if not (_finite(self.sections) and _finite(self.g)):
            raise CoefficientError(_("SOS: a coefficient is not finite"))
        _check_clamps(self.umin, self.umax, "SOS")

    def _arrays32(self) -> dict:
        return {"sections": self.sections.astype(np.float64)}

    def _stability(self, arrays) -> None:
        for i, (b0, b1, b2, a1, a2) in enumerate(np.asarray(arrays["sections"], float)):
            _poly_roots_ok([1.0, a1, a2], f"SOS section {i}")

    def reset(self) -> None:
        self.s1 = [_ZERO] * len(self.sections)
        self.s2 = [_ZERO] * len(self.sections)

    def step(self, r, y) -> np.float32:
        e = _f32(r) - _f32(y)
        x = self.g * e
        for i, (b0, b1, b2, a1, a2) in enumerate(self.sections):
            w = b0 * x + self.s1[i]
            self.s1[i] = b1 * x - a1 * w + self.s2[i]
            self.s2[i] = b2 * x - a2 * w
            x = w
        if not np.isfinite(x):
            return self._guard(x)
        return clamp(x, self.umin, self.umax)

    def poles(self) -> np.ndarray:
        return np.concatenate([np.roots([1.0, float(s[3]), float(s[4])])
                               for s in self.sections]).astype(complex)



# ------------------------------------------------------------------------------------------
class RST(Controller):
    """RST controller of seed 002: ``S(q^-1) u = T(q^-1) r - R(q^-1) y`` with ``s0 = 1``.

    Vector ``nr, ns, nt, r0..r_nr, s1..s_ns, t0..t_nt, umin, umax`` (degrees <= LK_MAX_RST).
    ``u = (sum t_i r(k-i) - sum r_i y(k-i)) - sum s_i u(k-i)``, each sum accumulated from 0
    left to right; the clamped u enters the u history (anti-windup).
    """

    TYPE = "RST"

    def __init__(self, R, S, T, umin, umax, Ts=None):
        super().__init__(umin, umax, Ts)
        R = np.atleast_1d(np.asarray(R, dtype=np.float64))
        S = np.atleast_1d(np.asarray(S, dtype=np.float64))
        T = np.atleast_1d(np.asarray(T, dtype=np.float64))
        if S.size == 0 or S[0] != 1.0:
            raise CoefficientError(_(
                    "RST: S must start with s0 = 1; got {S_tolist}").format(S_tolist=S.tolist()))
        for name, p in (("R", R), ("S", S), ("T", T)):
            if p.size == 0 or p.size - 1 > LK_MAX_RST:
                raise CoefficientError(
                    _(
                            "RST: degree of {name} is {p_size_1}; the firmware holds "
                            "0..{LK_MAX_RST}").format(
                            name=name, p_size_1=p.size - 1, LK_MAX_RST=LK_MAX_RST))
        self.R = R.astype(np.float32)
        self.S = S.astype(np.float32)
        self.T = T.astype(np.float32)
        self.vector64 = np.concatenate([[R.size - 1, S.size - 1, T.size - 1], R, S[1:], T,
                                        [umin, umax]]).astype(np.float64)
        self._init_check({"S": S})
        self.reset()

    @classmethod
    def from_polys(cls, R, S, T, umin=0.0, umax=5.0, Ts=None) -> "RST":
        """RST from coefficient arrays in powers of q^-1 (``R = [r0, r1, ...]``, ``S = [s0,
        s1, ...]``, ``T = [t0, ...]``), as the Bezout design of seed 002 gives them. When
        ``s0 != 1`` the three polynomials are divided by s0 (same control law)."""
        S = np.atleast_1d(np.asarray(S, dtype=np.float64))
        if S.size == 0 or not _finite(S) or S[0] == 0:
            raise CoefficientError(_(
                    "RST.from_polys: S must be finite with s0 != 0; got {S!r}").format(S=S))
        s0 = S[0]
        R = np.atleast_1d(np.asarray(R, dtype=np.float64)) / s0
        T = np.atleast_1d(np.asarray(T, dtype=np.float64)) / s0
        c = cls(R, S / s0, T, umin, umax, Ts=Ts)
        c.design = {"form": "RST seed 002", "R": R.tolist(), "S": (S / s0).tolist(),
                    "T": T.tolist()}
        if c.Ts is not None:
            c.design["Ts"] = c.Ts
        return c

    def vector(self) -> np.ndarray:
        head = np.array([self.R.size - 1, self.S.size - 1, self.T.size - 1], dtype=np.float32)
        return np.concatenate([head, self.R, self.S[1:], self.T,
                               np.array([self.umin, self.umax], dtype=np.float32)])

    def _basic(self) -> None:
        if not (_finite(self.R) and _finite(self.S) and _finite(self.T)):
            raise CoefficientError(_("RST: a coefficient of R, S or T is not finite"))
        _check_clamps(self.umin, self.umax, "RST")

    def _arrays32(self) -> dict:
        return {"S": self.S.astype(np.float64)}

    def _stability(self, arrays) -> None:
        _poly_roots_ok(arrays["S"], "RST: S(z)")

    def reset(self) -> None:
        self.rh = [_ZERO] * (self.T.size - 1)    # r(k-1), r(k-2), ...
        self.yh = [_ZERO] * (self.R.size - 1)    # y(k-1), ...
        self.uh = [_ZERO] * (self.S.size - 1)    # u(k-1), ... (clamped)

    def step(self, r, y) -> np.float32:
        r = _f32(r)
        y = _f32(y)
        acc_t = _ZERO
        acc_t = acc_t + self.T[0] * r
        for i in range(1, self.T.size):
            acc_t = acc_t + self.T[i] * self.rh[i - 1]
        acc_r = _ZERO
        acc_r = acc_r + self.R[0] * y
        for i in range(1, self.R.size):
            acc_r = acc_r + self.R[i] * self.yh[i - 1]
        acc_s = _ZERO
        for i in range(1, self.S.size):
            acc_s = acc_s + self.S[i] * self.uh[i - 1]
        v = (acc_t - acc_r) - acc_s
        if not np.isfinite(v):
            return self._guard(v)
        u = clamp(v, self.umin, self.umax)
        if self.rh:
            self.rh = [r] + self.rh[:-1]
        if self.yh:
            self.yh = [y] + self.yh[:-1]
        if self.uh:
            self.uh = [u] + self.uh[:-1]
        return u

    def poles(self) -> np.ndarray:
        return np.roots(self.S.astype(np.float64)).astype(complex)



# ------------------------------------------------------------------------------------------
class SS(Controller):
    """Discrete state feedback + integral action + full-order observer (seed 001 ch. 5).

    Vector ``n, Ad (n*n row-major), Bd (n), Cd (n), K (n), ki, L (n), umin, umax``.
    ``v = ki*z - K xh``; conditional integration ``z += r - y``; observer
    ``xh = Ad xh + Bd u + L (y - Cd xh)`` (the prediction form of PROTOCOL.md).
    """

    TYPE = "SS"

    def __init__(self, Ad, Bd, Cd, K, ki, L, umin, umax, Ts=None):
        super().__init__(umin, umax, Ts)
        Ad = np.atleast_2d(np.asarray(Ad, dtype=np.float64))
        n = Ad.shape[0]
        if Ad.shape != (n, n) or not 1 <= n <= LK_MAX_SS:
            raise CoefficientError(
                _(
                        "SS: Ad must be square n x n with n in 1..{LK_MAX_SS}; got {Ad_shape}").format(
                        LK_MAX_SS=LK_MAX_SS, Ad_shape=Ad.shape))
        vecs = {}
        for name, v in (("Bd", Bd), ("Cd", Cd), ("K", K), ("L", L)):
            a = np.asarray(v, dtype=np.float64).ravel()
            if a.size != n:
                raise CoefficientError(_(
                        "SS: {name} must have {n} entries; got {a_size}").format(
                        name=name, n=n, a_size=a.size))
            vecs[name] = a.astype(np.float32)
        self.Ad = Ad.astype(np.float32)
        self.Bd, self.Cd, self.K, self.L = vecs["Bd"], vecs["Cd"], vecs["K"], vecs["L"]
        self.ki = _f32(ki)
        self.vector64 = np.concatenate([[n], Ad.ravel(), *(np.asarray(x, float).ravel() for x in
                                        (Bd, Cd, K)), [float(ki)],
                                        np.asarray(L, float).ravel(), [umin, umax]])
        self._init_check({"Ad": Ad, "L": np.asarray(L, dtype=np.float64).ravel(),
                          "Cd": np.asarray(Cd, dtype=np.float64).ravel()})
        self.reset()

    @classmethod
    def from_design(cls, Ad, Bd, Cd, K, ki, L, umin=0.0, umax=5.0, check_loop=True,
                    Ts=None) -> "SS":
        """SS from a discrete model (Ad, Bd, Cd), the state-feedback gain K, the integral
        gain ki (u = ki*z - K x, z the sum of r - y) and the observer gain L (seed 001
        eq. 5.34 with the errata: the integrator state obeys z(k+1) = z(k) + r - Cd x).

        ``check_loop``: also require the nominal closed loop ``[[Ad - Bd K, Bd ki], [-Cd, 1]]``
        to be stable (the firmware only checks the observer ``Ad - L Cd``).
        """
        c = cls(Ad, Bd, Cd, K, ki, L, umin, umax, Ts=Ts)
        if check_loop:
            c.check_loop()
        c.design = {"form": "state feedback + integrator + observer, seed 001 ch. 5",
                    "Ad": np.asarray(Ad, dtype=float).tolist(),
                    "Bd": np.asarray(Bd, dtype=float).ravel().tolist(),
                    "Cd": np.asarray(Cd, dtype=float).ravel().tolist(),
                    "K": np.asarray(K, dtype=float).ravel().tolist(), "ki": float(ki),
                    "L": np.asarray(L, dtype=float).ravel().tolist()}
        if c.Ts is not None:
            c.design["Ts"] = c.Ts
        return c

    @property
    def n(self) -> int:
        return self.Ad.shape[0]

    def vector(self) -> np.ndarray:
        return np.concatenate([np.array([self.n], dtype=np.float32), self.Ad.ravel(), self.Bd,
                               self.Cd, self.K, np.array([self.ki], dtype=np.float32), self.L,
                               np.array([self.umin, self.umax], dtype=np.float32)])

    def observer_matrix(self) -> np.ndarray:
        """``Ad - L Cd`` of the float32 coefficients (in double precision)."""
        a = self._arrays32()
        return a["Ad"] - np.outer(a["L"], a["Cd"])

    def loop_matrix(self) -> np.ndarray:
        """Closed loop of the state feedback with the integrator (nominal plant = model)."""
        A = self.Ad.astype(np.float64)
        B = self.Bd.astype(np.float64)[:, None]
        C = self.Cd.astype(np.float64)[None, :]
        K = self.K.astype(np.float64)[None, :]
        top = np.hstack([A - B @ K, B * float(self.ki)])
        bottom = np.hstack([-C, np.ones((1, 1))])
        return np.vstack([top, bottom])

    def _basic(self) -> None:
        if not _finite(self.vector()):
            raise CoefficientError(_("SS: a coefficient is not finite"))
        _check_clamps(self.umin, self.umax, "SS")

    def _arrays32(self) -> dict:
        return {"Ad": self.Ad.astype(np.float64), "L": self.L.astype(np.float64),
                "Cd": self.Cd.astype(np.float64)}

    def _stability(self, arrays) -> None:
        obs = np.asarray(arrays["Ad"], float) - np.outer(arrays["L"], arrays["Cd"])
        eig = np.linalg.eigvals(obs)
        if np.max(np.abs(eig)) >= 1.0:
            raise CoefficientError(
                _(
                        "SS: observer Ad - L*Cd unstable, max |eig| = {np_max_np_abs_eig:.9g} >= 1").format(
                        np_max_np_abs_eig=np.max(np.abs(eig))))

    def check_loop(self) -> None:
        eig = np.linalg.eigvals(self.loop_matrix())
        if np.max(np.abs(eig)) >= 1.0:
            raise CoefficientError(
                _(
                        "SS: closed loop [[Ad - Bd*K, Bd*ki], [-Cd, 1]] unstable, max |eig| = "
                        "{np_max_np_abs_eig:.9g} >= 1").format(
                        np_max_np_abs_eig=np.max(np.abs(eig))))

    def reset(self) -> None:
        self.xh = [_ZERO] * self.n
        self.z = _ZERO

    def step(self, r, y) -> np.float32:
        r = _f32(r)
        y = _f32(y)
        n = self.n
        acc = _ZERO
        for j in range(n):
            acc = acc + self.K[j] * self.xh[j]
        v = self.ki * self.z - acc
        if not np.isfinite(v):
            return self._guard(v)
        u = clamp(v, self.umin, self.umax)
        if not (u != v and (v - u) * (self.ki * (r - y)) > 0):
            self.z = self.z + (r - y)
        acc = _ZERO
        for j in range(n):
            acc = acc + self.Cd[j] * self.xh[j]
        inn = y - acc
        new = []
        for i in range(n):
            row = _ZERO
            for j in range(n):
                row = row + self.Ad[i, j] * self.xh[j]
            new.append((row + self.Bd[i] * u) + self.L[i] * inn)
        self.xh = new
        return u

    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.observer_matrix()).astype(complex)



# ------------------------------------------------------------------------------------------
CLASSES = {"PID": PID, "SOS": SOS, "RST": RST, "SS": SS}


def vector_size(ctype: str, values) -> int:
    """Length the parameter vector of ``ctype`` must have, from its size fields."""
    v = np.asarray(values, dtype=np.float64).ravel()
    ctype = ctype.upper()
    if ctype == "PID":
        return PID.SIZE
    if v.size < 1:
        raise CoefficientError(_("{ctype} vector is empty").format(ctype=ctype))
    if ctype == "SOS":
        n = _count(v[0], "SOS n (sections)", 1, LK_MAX_SOS)
        return 2 + 5 * n + 2
    if ctype == "RST":
        if v.size < 3:
            raise CoefficientError(_("RST vector needs nr, ns, nt first"))
        nr = _count(v[0], "RST nr", 0, LK_MAX_RST)
        ns = _count(v[1], "RST ns", 0, LK_MAX_RST)
        nt = _count(v[2], "RST nt", 0, LK_MAX_RST)
        return 3 + (nr + 1) + ns + (nt + 1) + 2
    if ctype == "SS":
        n = _count(v[0], "SS n (states)", 1, LK_MAX_SS)
        return 1 + n * n + 4 * n + 1 + 2
    raise CoefficientError(_(
            "unknown controller type {ctype!r}; choose one of {join_CLASSES}").format(
            ctype=ctype, join_CLASSES=', '.join(CLASSES)))


def split_vector(ctype: str, values) -> dict:
    """Named parts of a parameter vector (float64 arrays, no rounding, no stability check):
    PID ``kp ki ad bd kb aw``; SOS ``g sections``; RST ``R S T``; SS ``Ad Bd Cd K ki L``;
    all ``umin umax``."""
    ctype = str(ctype).upper()
    v = np.asarray(values, dtype=np.float64).ravel()
    need = vector_size(ctype, v)
    if v.size != need:
        raise CoefficientError(_(
                "{ctype} vector has {v_size} values; it needs {need}").format(
                ctype=ctype, v_size=v.size, need=need))
    if not _finite(v):
        raise CoefficientError(_("{ctype} vector has a non-finite value").format(ctype=ctype))
    out = {"type": ctype, "umin": v[-2], "umax": v[-1]}
    if ctype == "PID":
        out.update(zip(("kp", "ki", "ad", "bd", "kb"), v[:5]))
        out.update(umin=v[5], umax=v[6], aw=v[7])
    elif ctype == "SOS":
        n = int(v[0])
        out.update(g=v[1], sections=v[2:2 + 5 * n].reshape(n, 5))
    elif ctype == "RST":
        nr, ns, nt = int(v[0]), int(v[1]), int(v[2])
        i = 3
        out["R"] = v[i:i + nr + 1]
        i += nr + 1
        out["S"] = np.concatenate([[1.0], v[i:i + ns]])
        i += ns
        out["T"] = v[i:i + nt + 1]
    else:
        n = int(v[0])
        i = 1
        out["Ad"] = v[i:i + n * n].reshape(n, n)
        i += n * n
        out["Bd"], out["Cd"], out["K"] = v[i:i + n], v[i + n:i + 2 * n], v[i + 2 * n:i + 3 * n]
        i += 3 * n
        out["ki"] = v[i]
        out["L"] = v[i + 1:i + 1 + n]
    return out


def _frac_add(n1, d1, n2, d2):
    return np.polyadd(np.polymul(n1, d2), np.polymul(n2, d1)), np.polymul(d1, d2)


def feedback_polys(ctype: str, values) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) in descending powers of z of the measurement path ``C(z)`` of a parameter
    vector, in float64 (``u = -C(z) y`` with r = 0; for SOS and PID without derivative this
    is ``U(z)/E(z)``). Linear: no clamp, no guard. :meth:`Controller.transfer` and the
    export's closed-loop check both use it."""
    p = split_vector(ctype, values)
    ctype = p["type"]
    if ctype == "PID":                # eq 3.19 with r = 0: kp + ki (z+1)/(z-1) + bd (z-1)/(z-ad)
        n, d = np.array([p["kp"]]), np.array([1.0])
        if p["ki"] != 0:
            n, d = _frac_add(n, d, p["ki"] * np.array([1.0, 1.0]), np.array([1.0, -1.0]))
        if p["bd"] != 0:
            n, d = _frac_add(n, d, p["bd"] * np.array([1.0, -1.0]), np.array([1.0, -p["ad"]]))
        return n, d
    if ctype == "SOS":
        n, d = np.array([p["g"]]), np.array([1.0])
        for b0, b1, b2, a1, a2 in p["sections"]:
            n, d = np.polymul(n, [b0, b1, b2]), np.polymul(d, [1.0, a1, a2])
        return n, d
    if ctype == "RST":                # R(z^-1)/S(z^-1): both times z^m, m the larger degree
        m = max(p["R"].size, p["S"].size)
        return (np.concatenate([p["R"], np.zeros(m - p["R"].size)]),
                np.concatenate([p["S"], np.zeros(m - p["S"].size)]))
    # SS: observer + integrator + state feedback (states xh, z; u = ki z - K xh)
    Ad, Bd, Cd, K, ki, L = (p[k] for k in ("Ad", "Bd", "Cd", "K", "ki", "L"))
    n = Ad.shape[0]
    Ac = np.zeros((n + 1, n + 1))
    Ac[:n, :n] = Ad - np.outer(L, Cd) - np.outer(Bd, K)
    Ac[:n, n] = Bd * ki
    Ac[n, n] = 1.0
    By = np.concatenate([L, [-1.0]])
    Cc = np.concatenate([-K, [ki]])
    num, den = signal.ss2tf(Ac, By[:, None], Cc[None, :], np.zeros((1, 1)))
    return -np.atleast_1d(np.squeeze(num)), den


def from_vector(ctype: str, values, Ts: float | None = None) -> Controller:
    """Build a controller from its PROTOCOL.md parameter vector; checks it like COMMIT.
    ``Ts``: the sample period the coefficients are for (the firmware's own period when the
    vector arrives over the link).

    Double-precision values are kept in ``vector64`` (so export can tell a design that only
    rounding to float32 breaks); the controller itself runs on their float32 rounding."""
    ctype = str(ctype).upper()
    try:
        v = np.asarray(values, dtype=np.float64).ravel()
    except (TypeError, ValueError) as exc:
        raise CoefficientError(_(
                "{ctype} vector: not a list of numbers ({exc})").format(ctype=ctype, exc=exc)) from None
    p = split_vector(ctype, v)
    if ctype == "PID":
        return PID(p["kp"], p["ki"], p["ad"], p["bd"], p["kb"], p["umin"], p["umax"], p["aw"],
                   Ts=Ts)
    if ctype == "SOS":
        return SOS(p["g"], p["sections"], p["umin"], p["umax"], Ts=Ts)
    if ctype == "RST":
        return RST(p["R"], p["S"], p["T"], p["umin"], p["umax"], Ts=Ts)
    return SS(p["Ad"], p["Bd"], p["Cd"], p["K"], p["ki"], p["L"], p["umin"], p["umax"], Ts=Ts)


def run(controller: Controller, r, y, reset: bool = True) -> np.ndarray:
    """Replay sequences r, y through ``controller`` (reset first): float32 array of u."""
    r = _as_f32_array(r, "r")
    y = _as_f32_array(y, "y")
    if r.size != y.size:
        raise LabkitError(_(
                "run: r has {r_size} samples but y has {y_size}").format(
                r_size=r.size, y_size=y.size))
    if reset:
        controller.reset()
        controller.fault = None
    u = np.empty(r.size, dtype=np.float32)
    for k in range(r.size):
        u[k] = controller.step(r[k], y[k])
    return u
