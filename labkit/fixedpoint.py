"""Fixed-point (Q15) controllers for the AVR: scaling, the bit-exact reference of
firmware/core/lk_q15.c, the coefficient-quantisation check and the simavr cycle bench.

Seed 002 argues for Q0.15 arithmetic on a small MCU; this module is that argument made exact:

- :func:`to_fixed` turns a float controller (``labkit.controllers`` PID, SOS, RST, SS) into the
  int16 parameter vector of ``lk_q15.h`` for a board (:class:`labkit.boards.BoardSpec`): r and
  y become Q15 fractions of the ADC full scale, u of the actuator full scale; every sum of
  products gets its own number of fractional bits ``f``, the largest for which the int16
  coefficients fit and the L1 rule ``sum |c_q| < 2^16`` holds (so a sum of products of Q15
  signals is exact in 32 bits: no overflow, proven, not hoped for); the internal signals of
  an SOS cascade and the observer states are scaled by powers of two chosen from the L1 norm
  of the impulse response from the inputs to each of them (their worst-case peak for inputs
  inside the board's ranges).
- :class:`FixedController` steps exactly the integer arithmetic of ``lk_q15.c`` (Python ints:
  the same products, rounding shifts and saturations), so the golden vectors match bit for
  bit on the host and on the AVR.
- :func:`check_quantisation` refuses a design whose quantised coefficients move a closed-loop
  pole by more than a stated tolerance or out of the unit circle, and says so in plain words.
- :func:`export_header` is what ``labkit export --fixed-point`` writes (check, then the
  ``LK_Q15_*`` declarations of :func:`fixed_header`).
- :func:`avr_bench` measures the cycles of one step, float and Q15, on the ATmega328P in simavr
  (firmware/sim/q15_bench.c driving firmware/sim/q15_bench_avr.c), and checks both against
  their Python references on the AVR; :func:`bench_metrics` gives them as benchmark rows.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import control
import numpy as np
from scipy.optimize import linear_sum_assignment

from labkit import LabkitError
from labkit.boards import ARDUINO_UNO, BoardSpec
from labkit.controllers import TYPE_CODES, from_vector, run, split_vector
from labkit.i18n import N_, _

__all__ = ["FixedPointError", "QuantisationError", "FixedDesign", "FixedController",
           "QuantisationReport", "to_fixed", "quantised_coefficients", "check_quantisation",
           "closed_loop_poles", "fixed_header", "export_header", "golden_cases",
           "write_golden_header",
           "avr_bench", "bench_metrics", "sat16", "rshr", "q31", "add32", "to_q15",
           "from_q15", "from_code", "to_duty", "to_mv"]

FIRMWARE = Path(__file__).resolve().parent.parent / "firmware"
GOLDEN_HEADER = FIRMWARE / "tests" / "q15_golden.h"

I16_MIN, I16_MAX = -(1 << 15), (1 << 15) - 1
I32_MIN, I32_MAX = -(1 << 31), (1 << 31) - 1
F_MAX = 30          # largest number of fractional bits a coefficient group may have
F_SUM_MIN = 2       # smallest shift of a sum (lk_q15.c: three RST sums stay in int32)
K_RANGE = (-8, 8)   # power-of-two scaling of internal signals: 2^-8 .. 2^8 of the full scale


class FixedPointError(LabkitError, ValueError):
    """A controller that the fixed-point path cannot represent (or a bad argument)."""


class QuantisationError(FixedPointError):
    """The quantised coefficients move the closed loop too much; ``.report`` says how."""

    def __init__(self, message: str, report: "QuantisationReport"):
        super().__init__(message)
        self.report = report


# ------------------------------------------------------------------------------ primitives
def sat16(x: int) -> int:
    return I16_MAX if x > I16_MAX else I16_MIN if x < I16_MIN else x


def sat32(x: int) -> int:
    return I32_MAX if x > I32_MAX else I32_MIN if x < I32_MIN else x


def rshr(acc: int, f: int) -> int:
    """``floor((acc + 2^(f-1)) / 2^f)``: lk_q15_rshr (round half up, arithmetic shift)."""
    return acc if f == 0 else (acc + (1 << (f - 1))) >> f


def q31(p: int, f: int) -> int:
    """A product with ``f + 15`` fractional bits as Q31 (lk_q15_q31)."""
    if f >= 16:
        return rshr(p, f - 16)
    return sat32(p << (16 - f))


def add32(a: int, b: int) -> int:
    return sat32(a + b)


def _dot(c, x) -> int:
    acc = 0
    for cj, xj in zip(c, x):
        acc += cj * xj
    if not I32_MIN <= acc <= I32_MAX:  # impossible under the L1 rule: a bug, not a user error
        raise AssertionError(_("sum of products {acc} outside int32").format(acc=acc))
    return acc


def _round(x: float) -> int:
    return int(math.floor(x + 0.5))


def to_q15(v: float, full_scale: float) -> int:
    """Volts -> Q15 fraction of ``full_scale`` (rounded, saturated)."""
    return sat16(_round(float(v) / full_scale * 32768.0))


def from_q15(q: int, full_scale: float) -> float:
    return q * full_scale / 32768.0


def from_code(code: int, bits: int) -> int:
    """An n-bit converter code as Q15 of the converter's full scale (lk_q15_from_code)."""
    return int(code) << (15 - bits)


def to_duty(u: int, top: int) -> int:
    """Q15 u as a PWM compare value 0..top (lk_q15_to_duty)."""
    return 0 if u <= 0 else (int(u) * top + 16384) >> 15


def to_mv(u: int, fs_mv: int) -> int:
    """Q15 u in millivolts of a full scale of fs_mv (lk_q15_to_mv)."""
    return rshr(int(u) * fs_mv, 15)


def _group(values, bits: int = 16, f_min: int = 0, what: str = N_("coefficients")):
    """Quantise one coefficient group: the largest f in f_min..F_MAX with every
    ``|round(c 2^f)| <= 2^(bits-1) - 1`` and ``sum |c_q| <= 2^bits - 1`` (the L1 rule).
    Returns (list of ints, f)."""
    c = np.asarray(values, dtype=np.float64).ravel()
    lim = (1 << (bits - 1)) - 1
    if not np.all(np.isfinite(c)):
        raise FixedPointError(_(
                "{what}: not finite ({c_tolist})").format(what=_(what), c_tolist=c.tolist()))
    for f in range(F_MAX, f_min - 1, -1):
        q = [_round(x * 2.0 ** f) for x in c]
        if max((abs(v) for v in q), default=0) <= lim and sum(abs(v) for v in q) <= 2 * lim + 1:
            return q, f
    raise FixedPointError(
        _(
                "{what}: {np_max_np_abs_c:.6g} (sum of magnitudes {np_sum_np_abs_c:.6g}) is too "
                "large for {bits}-bit coefficients with at least {f_min} fractional bits; scale "
                "the design (the signal full scales of the board) or use the float path").format(
                what=_(what), np_max_np_abs_c=np.max(np.abs(c)), np_sum_np_abs_c=np.sum(np.abs(c)), bits=bits, f_min=f_min))


# ---------------------------------------------------------------------- designs
@dataclass
class FixedDesign:
    """A controller in the fixed-point form of lk_q15.h.

    ``words``: the int16 parameter vector; ``y_scale`` / ``u_scale``: volts of r, y and u at
    Q15 = 1.0 (32768); ``coefficients``: the quantised coefficients back in volts (what the
    fixed-point controller really computes, for the analysis); ``scaling``: the fractional
    bits and power-of-two signal scalings chosen, with the L1 bounds that justify them.
    """

    ctype: str
    words: list
    y_scale: float
    u_scale: float
    Ts: float | None
    coefficients: dict
    scaling: dict = field(default_factory=dict)
    bits: int = 16

    @property
    def type_code(self) -> int:
        return TYPE_CODES[self.ctype]

    def controller(self) -> "FixedController":
        return FixedController(self.ctype, self.words)

    def run(self, r, y) -> np.ndarray:
        """Replay r, y (volts) through the fixed-point controller: u in volts."""
        c = self.controller()
        rq = [to_q15(v, self.y_scale) for v in np.ravel(r)]
        yq = [to_q15(v, self.y_scale) for v in np.ravel(y)]
        return np.array([from_q15(c.step(a, b), self.u_scale) for a, b in zip(rq, yq)])


def _source(controller) -> tuple[str, dict, float | None]:
    ctype = getattr(controller, "TYPE", None)
    if ctype not in TYPE_CODES or ctype == "OPEN":
        raise FixedPointError(_(
                "to_fixed: expected a PID, SOS, RST or SS controller of labkit.controllers, got "
                "{type_controller___name}").format(
                type_controller___name=type(controller).__name__))
    vec = getattr(controller, "vector64", None)
    if vec is None:
        vec = controller.vector()
    return ctype, split_vector(ctype, vec), getattr(controller, "Ts", None)


def _scales(board: BoardSpec) -> tuple[float, float]:
    if not isinstance(board, BoardSpec):
        raise FixedPointError(
            _(
                    "board must be a labkit.boards.BoardSpec, not {type_board___name}").format(
                    type_board___name=type(board).__name__))
    y = max(abs(board.adc_min), abs(board.adc_max))
    u = max(abs(board.u_min), abs(board.u_max))
    if not (y > 0 and u > 0):
        raise FixedPointError(_(
                "board {board_name}: the ADC and actuator ranges must not be empty").format(
                board_name=board.name))
    return float(y), float(u)


def _l1(A, B, n_max: int = 20000) -> np.ndarray:
    """Per state, the L1 norm of the impulse response x(k+1) = A x + B w from w to x
    (sum over k >= 1 of |A^(k-1) B|); inf when A has a pole on or outside the unit circle."""
    A = np.atleast_2d(np.asarray(A, float))
    x = np.asarray(B, float).reshape(-1)
    if A.size and np.max(np.abs(np.linalg.eigvals(A))) >= 1.0 - 1e-12:
        return np.full(x.size, np.inf)
    total = np.zeros(x.size)
    for _unused in range(n_max):
        total += np.abs(x)
        x = A @ x
        if np.max(np.abs(x)) < 1e-12 * max(1.0, np.max(total)):
            break
    return total


def _k_of(bound: float, ref: float) -> int:
    """Power of two k with bound <= ref 2^k, inside K_RANGE.  An infinite bound (a signal
    behind an integrator: no peak for every bounded input) gets k = 1, twice the full scale,
    and saturates beyond (the output clamp bounds it in closed loop, not a proof)."""
    if not bound > 0:
        return 0
    if not math.isfinite(bound):
        return 1
    k = math.ceil(math.log2(bound / ref) - 1e-12)
    return min(max(k, K_RANGE[0]), K_RANGE[1])


def _clamps(p, u_scale):
    lo, hi = to_q15(p["umin"], u_scale), to_q15(p["umax"], u_scale)
    if not lo < hi:
        raise FixedPointError(_(
                "umin = {p_umin:g} V and umax = {p_umax:g} V are not distinct in Q15 of the "
                "actuator full scale {u_scale:g} V").format(
                p_umin=p['umin'], p_umax=p['umax'], u_scale=u_scale))
    return lo, hi


def to_fixed(controller, board: BoardSpec = ARDUINO_UNO, bits: int = 16) -> FixedDesign:
    """The fixed-point form of ``controller`` for ``board`` (see the module docstring).

    ``bits`` < 16 quantises the coefficients to fewer bits (for the analysis of
    :func:`check_quantisation`); only ``bits = 16`` gives a vector lk_q15.c runs."""
    if not isinstance(bits, int) or not 4 <= bits <= 16:
        raise FixedPointError(_(
                "bits = {bits!r}: coefficient words of 4..16 bits").format(bits=bits))
    ctype, p, Ts = _source(controller)
    Y, U = _scales(board)
    ry = Y / U
    lo, hi = _clamps(p, U)
    sc = {}
    if ctype == "PID":
        (kp,), fp = _group([p["kp"] * ry], bits, 0, "PID kp")
        (ki,), fi = _group([p["ki"] * ry], bits, 0, "PID ki")
        (bd,), fd = _group([p["bd"] * ry], bits, 0, "PID bd")
        (kb,), fb = _group([p["kb"]], bits, 0, "PID kb")
        fa = bits - 1
        ad = _round(p["ad"] * 2.0 ** fa)
        if not -(1 << fa) < ad < (1 << fa):
            raise FixedPointError(_(
                    "PID ad = {p_ad:g}: the derivative filter pole must be inside the unit circle").format(
                    p_ad=p['ad']))
        aw = int(p["aw"])
        s16 = 16 - bits  # analysis at fewer bits: the ad word keeps its Q15 binary point
        words = [kp, fp, ki, fi, ad << s16, bd, fd, kb, fb, lo, hi, aw]
        coef = {"kp": kp / 2.0 ** fp / ry, "ki": ki / 2.0 ** fi / ry, "ad": ad / 2.0 ** fa,
                "bd": bd / 2.0 ** fd / ry, "kb": kb / 2.0 ** fb}
        sc = {"f": {"kp": fp, "ki": fi, "ad": fa, "bd": fd, "kb": fb}}
    elif ctype == "SOS":
        sec = np.asarray(p["sections"], float)
        n = sec.shape[0]
        # peak of each section's output for |e| <= Y: L1 norm of the impulse response e -> w_i
        num, den = np.array([p["g"]]), np.array([1.0])
        ks, bounds = [], []
        for i in range(n):
            num, den = np.polymul(num, sec[i, :3]), np.polymul(den, [1.0, *sec[i, 3:]])
            bound = _tf_l1(num, den) * Y
            bounds.append(bound)
            ks.append(0 if i == n - 1 else _k_of(bound, U))
        words, rows, fs = [n], [], []
        w_prev = Y
        for i in range(n):
            w_i = U * 2.0 ** ks[i]
            gain = (p["g"] if i == 0 else 1.0) * w_prev / w_i
            b = sec[i, :3] * gain
            qb, fb = _group(b, bits, F_SUM_MIN, f"SOS section {i + 1} numerator")
            qa, fa = _group(sec[i, 3:], bits, F_SUM_MIN, f"SOS section {i + 1} denominator")
            words += [*qb, fb, *qa, fa]
            deq_b = np.array(qb, float) / 2.0 ** fb
            rows.append([*(deq_b / gain * (p["g"] if i == 0 else 1.0)),
                         *(np.array(qa, float) / 2.0 ** fa)])
            fs.append((fb, fa))
            w_prev = w_i
        words += [lo, hi]
        # the gain g is folded into section 1: the dequantised sections carry it
        coef = {"g": 1.0, "sections": np.array(rows)}
        sc = {"f": fs, "k": ks, "peak_volts": bounds,
              "proven": [math.isfinite(b) or i == n - 1 for i, b in enumerate(bounds)]}
    elif ctype == "RST":
        R, S, T = (np.asarray(p[k], float) for k in ("R", "S", "T"))
        qr, fr = _group(R * ry, bits, F_SUM_MIN, "RST R")
        qs, fs_ = _group(S[1:], bits, F_SUM_MIN, "RST S") if S.size > 1 else ([], 15)
        qt, ft = _group(T * ry, bits, F_SUM_MIN, "RST T")
        words = [R.size - 1, S.size - 1, T.size - 1, fr, fs_, ft, *qr, *qs, *qt, lo, hi]
        coef = {"R": np.array(qr, float) / 2.0 ** fr / ry,
                "S": np.concatenate([[1.0], np.array(qs, float) / 2.0 ** fs_]),
                "T": np.array(qt, float) / 2.0 ** ft / ry}
        sc = {"f": {"R": fr, "S": fs_, "T": ft}}
    else:
        Ad, Bd, Cd, K, L = (np.atleast_1d(np.asarray(p[k], float)) for k in
                            ("Ad", "Bd", "Cd", "K", "L"))
        n = Bd.size
        F = Ad - np.outer(L, Cd)
        umax_abs = min(max(abs(p["umin"]), abs(p["umax"])), U)
        bound = _l1(F, Bd) * umax_abs + _l1(F, L) * Y
        ks = [_k_of(b, Y) for b in bound]
        X = Y * 2.0 ** np.array(ks, float)
        words, Fq, Bq, Lq = [n], np.zeros((n, n)), np.zeros(n), np.zeros(n)
        fs = []
        for i in range(n):
            row = [*(F[i] * X / X[i]), Bd[i] * U / X[i], L[i] * Y / X[i]]
            q, f = _group(row, bits, F_SUM_MIN, f"SS observer row {i + 1}")
            words += [*q, f]
            deq = np.array(q, float) / 2.0 ** f
            Fq[i] = deq[:n] * X[i] / X
            Bq[i] = deq[n] * X[i] / U
            Lq[i] = deq[n + 1] * X[i] / Y
            fs.append(f)
        qk, fk = _group(K * X / U, bits, F_SUM_MIN, "SS K")
        (qki,), fki = _group([p["ki"] * ry], bits, 0, "SS ki")
        words += [*qk, fk, qki, fki, lo, hi]
        coef = {"F": Fq, "Bd": Bq, "L": Lq, "K": np.array(qk, float) / 2.0 ** fk * U / X,
                "ki": qki / 2.0 ** fki / ry}
        sc = {"f": fs, "fk": fk, "fki": fki, "k": ks, "peak_volts": bound.tolist()}
    coef.update(umin=p["umin"], umax=p["umax"])
    return FixedDesign(ctype, [int(w) for w in words], Y, U, Ts, coef, sc, bits)


def _tf_l1(num, den) -> float:
    """L1 norm of the impulse response of num(z^-1)/den(z^-1) (inf if not stable)."""
    m = max(len(num), len(den))
    num = np.concatenate([num, np.zeros(m - len(num))])
    den = np.concatenate([den, np.zeros(m - len(den))])
    if m == 1:
        return abs(num[0] / den[0])
    if np.max(np.abs(np.roots(den))) >= 1.0 - 1e-12:
        return math.inf
    # companion (controllable canonical) realisation of the strictly proper part
    a = den / den[0]
    b = num / den[0]
    d0 = b[0]
    c = b[1:] - d0 * a[1:]
    A = np.zeros((m - 1, m - 1))
    A[0, :] = -a[1:]
    A[1:, :-1] += np.eye(m - 2) if m > 2 else 0.0
    B = np.zeros(m - 1)
    B[0] = 1.0
    total, x = abs(d0), B.copy()
    for _unused in range(20000):
        h = float(c @ x)
        total += abs(h)
        x = A @ x
        if np.max(np.abs(x)) < 1e-13:
            break
    return total


def quantised_coefficients(controller, board: BoardSpec = ARDUINO_UNO, bits: int = 16) -> dict:
    """The coefficients (volts) that the fixed-point controller with ``bits``-bit words
    really uses."""
    return to_fixed(controller, board, bits).coefficients


# ---------------------------------------------------------------------- reference
class FixedController:
    """Bit-exact Python twin of lk_q15.c: ``step(r_q, y_q) -> u_q`` on Python ints."""

    def __init__(self, ctype: str, words):
        self.ctype = str(ctype).upper()
        self.w = [int(x) for x in words]
        if self.ctype not in ("PID", "SOS", "RST", "SS"):
            raise FixedPointError(_("unknown controller type {ctype!r}").format(ctype=ctype))
        w = self.w
        if self.ctype == "PID":
            if len(w) != 12:
                raise FixedPointError(_(
                        "PID fixed-point vector has {len_w} words; needs 12").format(len_w=len(w)))
        elif self.ctype == "SOS":
            self.n = w[0]
            self.sec = [w[1 + 7 * i:8 + 7 * i] for i in range(self.n)]
        elif self.ctype == "RST":
            nr, ns, nt = w[0], w[1], w[2]
            self.fr, self.fs, self.ft = w[3], w[4], w[5]
            k = 6
            self.R = w[k:k + nr + 1]
            k += nr + 1
            self.S = w[k:k + ns]
            k += ns
            self.T = w[k:k + nt + 1]
        else:
            n = self.n = w[0]
            k = 1
            self.rows = []
            for _unused in range(n):
                self.rows.append((w[k:k + n + 2], w[k + n + 2]))
                k += n + 3
            self.K, self.fk = w[k:k + n], w[k + n]
            k += n + 1
            self.ki, self.fki = w[k], w[k + 1]
        self.umin, self.umax = (w[9], w[10]) if self.ctype == "PID" else (w[-2], w[-1])
        if not self.umin < self.umax:
            raise FixedPointError(_("fixed-point vector: umin must be < umax"))
        self.reset()

    def reset(self) -> None:
        if self.ctype == "PID":
            self.I, self.D, self.e1, self.y1, self.first = 0, 0, 0, 0, True
        elif self.ctype == "SOS":
            self.st = [[0, 0, 0, 0] for _unused in range(self.n)]  # x1 x2 w1 w2
        elif self.ctype == "RST":
            self.rh = [0] * len(self.T)
            self.yh = [0] * len(self.R)
            self.uh = [0] * (len(self.S) + 1)
        else:
            self.x = [0] * self.n
            self.Z = 0

    def _clamp(self, v: int) -> int:
        return self.umin if v < self.umin else self.umax if v > self.umax else v

    def step(self, r: int, y: int) -> int:
        r, y = int(r), int(y)
        if self.ctype == "PID":
            kp, fp, ki, fi, ad, bd, fd, kb, fb, _unused, _unused, aw = self.w
            if self.first:
                self.y1, self.first = y, False
            e = sat16(r - y)
            dy = sat16(y - self.y1)
            self.D = sat16(rshr(ad * self.D, 15) - rshr(bd * dy, fd))
            ke = ki * e
            In = add32(self.I, q31(ke + ki * self.e1, fi))
            v = rshr(kp * e, fp) + rshr(In, 16) + self.D
            u = self._clamp(v)
            if aw == 1 and u != v and (v > u) == (ke > 0) and ke != 0:
                In = self.I
            elif aw == 2:
                In = add32(In, q31(kb * sat16(u - v), fb))
            self.I, self.e1, self.y1 = In, e, y
            return u
        if self.ctype == "SOS":
            x = sat16(r - y)
            for (b0, b1, b2, fb, a1, a2, fa), s in zip(self.sec, self.st):
                w = sat16(rshr(b0 * x + b1 * s[0] + b2 * s[1], fb) +
                          rshr(-a1 * s[2] - a2 * s[3], fa))
                s[1], s[0], s[3], s[2] = s[0], x, s[2], w
                x = w
            return self._clamp(x)
        if self.ctype == "RST":
            self.rh = [r] + self.rh[:-1]
            self.yh = [y] + self.yh[:-1]
            self.uh = [0] + self.uh[:-1]
            v = (rshr(_dot(self.T, self.rh), self.ft) - rshr(_dot(self.R, self.yh), self.fr)
                 - rshr(_dot(self.S, self.uh[1:]), self.fs))
            u = self._clamp(v)
            self.uh[0] = u
            return u
        n = self.n
        v = rshr(self.Z, 16) - rshr(_dot(self.K, self.x), self.fk)
        u = self._clamp(v)
        e = sat16(r - y)
        ke = self.ki * e
        if not (u != v and (v > u) == (ke > 0) and ke != 0):
            self.Z = add32(self.Z, q31(ke, self.fki))
        inp = self.x + [u, y]
        self.x = [sat16(rshr(_dot(a, inp), f)) for a, f in self.rows]
        assert len(self.x) == n
        return u

    def run(self, r, y) -> list:
        self.reset()
        return [self.step(a, b) for a, b in zip(r, y)]


# ---------------------------------------------------------------------- quantisation check
def _controller_ss(ctype: str, c: dict):
    """Linear state space (A, B, C, D) from y to u (r = 0, no clamp) of a controller given
    by its coefficients in volts (``split_vector`` form, or ``FixedDesign.coefficients``)."""
    if ctype == "PID":
        kp, ki, ad, bd = (float(c[k]) for k in ("kp", "ki", "ad", "bd"))
        # states I, D, e(k-1), y(k-1) (seed 001 eq. 3.19); without integral action the
        # integrator state would be an uncontrollable mode at z = 1: left out
        A = np.array([[1, 0, ki, 0], [0, ad, 0, bd], [0, 0, 0, 0], [0, 0, 0, 0]], float)
        B = np.array([-ki, -bd, -1.0, 1.0])
        C = np.array([1.0, ad, ki, bd])
        keep = [i for i in range(4) if not (i == 0 and ki == 0.0)]
        return A[np.ix_(keep, keep)], B[keep], C[keep], -(kp + ki + bd)
    if ctype == "SOS":
        num, den = np.array([float(c.get("g", 1.0))]), np.array([1.0])
        for s in np.asarray(c["sections"], float):
            num, den = np.polymul(num, s[:3]), np.polymul(den, [1.0, *s[3:]])
        return _tf_ss(-num, den)
    if ctype == "RST":
        return _tf_ss(-np.asarray(c["R"], float), np.asarray(c["S"], float))
    if "F" in c:
        F, Bd, L, K = (np.asarray(c[k], float) for k in ("F", "Bd", "L", "K"))
    else:
        Bd, L, K = (np.atleast_1d(np.asarray(c[k], float)) for k in ("Bd", "L", "K"))
        F = np.atleast_2d(np.asarray(c["Ad"], float)) - np.outer(L, np.asarray(c["Cd"], float))
    n = Bd.size
    A = np.zeros((n + 1, n + 1))
    A[:n, :n] = F - np.outer(Bd, K)
    A[:n, n] = Bd
    A[n, n] = 1.0
    B = np.concatenate([L, [-float(c["ki"])]])
    C = np.concatenate([-K, [1.0]])
    return A, B, C, 0.0


def _tf_ss(num, den):
    """num(q^-1)/den(q^-1) (den[0] != 0) as a controllable canonical state space."""
    m = max(len(num), len(den))
    num = np.concatenate([num, np.zeros(m - len(num))]) / den[0]
    den = np.concatenate([den, np.zeros(m - len(den))]) / den[0]
    if m == 1:
        return np.zeros((0, 0)), np.zeros(0), np.zeros(0), float(num[0])
    A = np.zeros((m - 1, m - 1))
    A[0, :] = -den[1:]
    if m > 2:
        A[1:, :-1] = np.eye(m - 2)
    B = np.zeros(m - 1)
    B[0] = 1.0
    return A, B, num[1:] - num[0] * den[1:], float(num[0])


def closed_loop_poles(ctype: str, coefficients: dict, plant_dt_tf) -> np.ndarray:
    """Poles of the loop plant -> controller (u from y, linear: no clamp)."""
    try:
        P = control.ss(plant_dt_tf)
    except Exception as exc:  # python-control raises several types
        raise FixedPointError(_(
                "plant_dt_tf: not a discrete SISO system ({exc})").format(exc=exc)) from None
    if not P.isdtime(strict=True) or P.ninputs != 1 or P.noutputs != 1:
        raise FixedPointError(_("plant_dt_tf must be a discrete-time SISO system (dt set)"))
    Ap, Bp, Cp, Dp = (np.asarray(m, float) for m in (P.A, P.B, P.C, P.D))
    Ac, Bc, Cc, Dc = _controller_ss(ctype, coefficients)
    npl, nc = Ap.shape[0], Ac.shape[0]
    Bp, Cp, Dp = Bp.reshape(npl), Cp.reshape(npl), float(Dp.ravel()[0])
    den = 1.0 - Dc * Dp
    if abs(den) < 1e-12:
        raise FixedPointError(_(
                "the loop has an algebraic loop (controller and plant both have direct "
                "feed-through with D_c D_p = 1)"))
    M = np.concatenate([Dc * Cp, Cc]) / den           # u = M [xp; xc]
    Ycl = np.concatenate([Cp, np.zeros(nc)]) + Dp * M  # y = Ycl [xp; xc]
    A = np.zeros((npl + nc, npl + nc))
    A[:npl, :npl] = Ap
    A[npl:, npl:] = Ac
    A[:npl, :] += np.outer(Bp, M)
    A[npl:, :] += np.outer(Bc, Ycl)
    return np.linalg.eigvals(A)


@dataclass
class QuantisationReport:
    """Closed-loop poles with the exact and with the quantised coefficients."""

    ok: bool
    bits: int
    tol: float
    poles: np.ndarray            # exact coefficients (double precision)
    poles_quantised: np.ndarray  # matched one to one with ``poles``
    moves: np.ndarray            # |quantised - exact|
    allowed: np.ndarray          # tol * (1 - |exact|)
    message: str

    def __str__(self) -> str:
        return self.message


def check_quantisation(controller, plant_dt_tf, bits: int = 16,
                       board: BoardSpec = ARDUINO_UNO, tol: float = 0.1) -> QuantisationReport:
    """Refuse a design that does not survive ``bits``-bit coefficients.

    The closed loop (``plant_dt_tf`` with the controller, linear) is computed with the exact
    coefficients and with the ones the fixed-point controller uses (:func:`to_fixed`).  Each
    quantised pole must stay inside the unit circle and within ``tol`` times its distance to
    the unit circle (1 - |p|) of the exact pole: with the default 0.1, a pole's decay rate
    changes by about 10 % at most.  Returns the report; raises :class:`QuantisationError`
    (with the report as ``.report``) otherwise.
    """
    if not (isinstance(tol, (int, float)) and 0 < tol < 1):
        raise FixedPointError(_(
                "tol = {tol!r}: a fraction in (0, 1) of the distance to |z| = 1").format(tol=tol))
    ctype, exact, Ts = _source(controller)
    dt = getattr(plant_dt_tf, "dt", None)
    if Ts is not None and isinstance(dt, (int, float)) and dt not in (True, 0) and \
            not math.isclose(float(dt), float(Ts), rel_tol=1e-9):
        raise FixedPointError(_(
                "plant_dt_tf has dt = {dt:g} s but the controller runs at Ts = {Ts:g} s").format(
                dt=dt, Ts=Ts))
    design = to_fixed(controller, board, bits)
    p = closed_loop_poles(ctype, exact, plant_dt_tf)
    q = closed_loop_poles(ctype, design.coefficients, plant_dt_tf)
    if np.max(np.abs(p)) >= 1.0:
        worst = p[np.argmax(np.abs(p))]
        raise FixedPointError(_(
                "the design itself is unstable: closed-loop pole {z_worst} has |z| = "
                "{abs_worst:.4f} >= 1 before any quantisation").format(
                z_worst=_z(worst), abs_worst=abs(worst)))
    rows, cols = linear_sum_assignment(np.abs(p[:, None] - q[None, :]))
    q = q[cols[np.argsort(rows)]]
    moves = np.abs(q - p)
    allowed = tol * (1.0 - np.abs(p))
    out = np.abs(q) >= 1.0
    far = moves > allowed
    ok = not (out.any() or far.any())
    if ok:
        i = int(np.argmax(moves / allowed))
        msg = _("{ctype} with {bits}-bit coefficients: every closed-loop pole stays within "
                "{tol:.0%} of its distance to the unit circle (largest move {move:.2e} of the "
                "pole at {pole}, allowed {allowed:.2e})").format(
            ctype=ctype, bits=bits, tol=tol, move=moves[i], pole=_z(p[i]), allowed=allowed[i])
    else:
        i = int(np.argmax(np.where(out, np.inf, moves / allowed)))
        what = (_("is on or outside the unit circle (|z| = {z:.6f}): the loop would not be "
                  "stable").format(z=abs(q[i])) if out[i] else
                _("moves by {move:.2e}, more than the {allowed:.2e} allowed ({tol:.0%} of its "
                  "distance {distance:.3g} to the unit circle)").format(
                    move=moves[i], allowed=allowed[i], tol=tol, distance=1 - abs(p[i])))
        advice = {"SOS": N_("second-order sections with the gain and the zeros spread over "
                            "them"), "RST": N_("second-order sections instead of the "
                                               "high-order polynomials R, S, T"),
                  "SS": N_("distinct instead of repeated poles (a multiple pole is the most "
                           "sensitive)"),
                  "PID": N_("a PID with separate gains")}[ctype]
        msg = _("{ctype} refused for {bits}-bit fixed point: with the quantised coefficients "
                "the closed-loop pole at {pole} goes to {moved}, which {what}. Use more bits "
                "(or the float path), {advice}, or a longer sampling period (poles further "
                "from z = 1).").format(ctype=ctype, bits=bits, pole=_z(p[i], q[i]),
                                       moved=_z(q[i], p[i]), what=what, advice=_(advice))
    report = QuantisationReport(ok, bits, tol, p, q, moves, allowed, msg)
    if not ok:
        raise QuantisationError(msg, report)
    return report


def _z(z, near=None) -> str:
    """A pole, with enough decimals to tell it from |z| = 1 (and from ``near``)."""
    z = complex(z)
    gaps = [abs(1.0 - abs(z))] + ([] if near is None else [abs(complex(near) - z)])
    gap = min(gaps)
    d = 4 if gap >= 1e-3 else min(12, math.ceil(-math.log10(max(gap, 1e-12))) + 2)
    return (f"{z.real:.{d}f}" if abs(z.imag) < 0.5 * 10 ** -d else
            f"{z.real:.{d}f}{z.imag:+.{d}f}j")


# ---------------------------------------------------------------------- headers, golden vectors
def fixed_header(design: FixedDesign, name: str = "LK_Q15") -> str:
    """C declarations of a fixed-point design (what ``export --fixed-point`` writes)."""
    if design.bits != 16:
        raise FixedPointError(_("only 16-bit designs run on lk_q15.c"))
    words = ", ".join(str(w) for w in design.words)
    ts = "" if design.Ts is None else f"#define {name}_TS {float(design.Ts)!r}f /* s */\n"
    return (f"#define {name}_TYPE {design.type_code} /* {design.ctype} */\n"
            f"#define {name}_NPARAMS {len(design.words)}\n"
            f"#define {name}_Y_FS {design.y_scale!r}f /* volts of r and y at Q15 1.0 */\n"
            f"#define {name}_U_FS {design.u_scale!r}f /* volts of u at Q15 1.0 */\n{ts}"
            f"static const int16_t {name}_PARAMS[{len(design.words)}] = {{{words}}};\n")


def export_header(controller, plant_dt_tf, board: BoardSpec = ARDUINO_UNO, tol: float = 0.1,
                  name: str = "LK_Q15") -> str:
    """What ``labkit export --fixed-point`` writes: the quantisation check against the loop
    with ``plant_dt_tf`` (raises :class:`QuantisationError` with the reason), then the
    declarations of :func:`fixed_header`, preceded by a comment with the check's verdict and
    the scaling chosen."""
    report = check_quantisation(controller, plant_dt_tf, bits=16, board=board, tol=tol)
    design = to_fixed(controller, board)
    scaling = "; ".join(f"{k} = {v}" for k, v in design.scaling.items() if k != "peak_volts")
    return (f"/* Q15 fixed point for {board.name} (firmware/core/lk_q15.h).\n"
            f" * {report.message}.\n * Fractional bits / signal scalings: {scaling}. */\n"
            + fixed_header(design, name))


#: The controllers firmware/sim/lk_sim.c times (seed 001 PI, seed 000 lead-lag + low-pass,
#: RST of degree 4 and 8, SS with n = 2 and 4), as (name, type, float vector).
BENCH_VECTORS = [
    ("pid", "PID", [0.3335, 0.000794047606, 0.6, 2.668, 0, 0, 5, 1]),
    ("sos2", "SOS", [2, 0.05, 1, -1.885992, 0.89715534, -1.6411941, 0.6411941, 1, 2, 1, -0.5,
                     0.3, 0, 5]),
    ("rst4", "RST", [4, 4, 4, 2, -3, 1.5, -0.2, 0.05, -2.5, 2.25, -0.875, 0.125, 0.35, 0, 0,
                     0, 0, 0, 5]),
    ("ss_observer", "SS", [2, 0.9, 0.1, 0, 0.95, 0, 0.05, 1, 0, 0.5, 0.2, 0.01, 0.3, 0.1, 0,
                           5]),
    ("rst8_max", "RST", [8, 8, 8, 1, -0.5, 0.25, -0.125, 0.0625, 0, 0, 0, 0, -4, 7, -7, 4.375,
                         -1.75, 0.4375, -0.0625, 0.00390625, 0.6875, 0, 0, 0, 0, 0, 0, 0, 0,
                         0, 5]),
    ("ss4_max", "SS", [4, 0.9, 0.1, 0, 0, 0, 0.8, 0.1, 0, 0, 0, 0.7, 0.1, 0, 0, 0, 0.6, 0, 0,
                       0, 0.05, 1, 0, 0, 0, 0.5, 0.2, 0.1, 0.05, 0.01, 0.1, 0, 0, 0, 0, 5]),
]


#: Golden-only cases: back-calculation anti-windup and a clamp inside the range (the PI of
#: seed 001 with a derivative, kb = h/Tt = 0.1, u in -1..2 V).
GOLDEN_EXTRA = [
    ("pid_back", "PID", [0.3335, 0.000794047606, 0.6, 2.668, 0.1, -1, 2, 2]),
]


def golden_cases(n: int = 64, board: BoardSpec = ARDUINO_UNO, seed: int = 13):
    """The bench controllers with input sequences: ``[(name, FixedDesign, float vector,
    r_q, y_q, u_q, u_float)]``; y is a first-order response quantised by the 10-bit ADC,
    with noise and a step of r in the middle (so clamps and anti-windup are exercised).
    ``u_float``: the float32 controller (labkit.controllers) on r, y = r_q, y_q times
    Y / 32768 (exact in float32), the golden vector of the float step on the AVR."""
    rng = np.random.default_rng(seed)
    Y, _unused = _scales(board)
    cases = []
    for name, ctype, vec in BENCH_VECTORS + GOLDEN_EXTRA:
        ctrl = from_vector(ctype, vec)
        d = to_fixed(ctrl, board)
        r = np.where(np.arange(n) < n // 2, 1.0, 2.5)
        y = 1.8 * (1 - np.exp(-np.arange(n) / 9.0)) + rng.normal(0, 0.05, n)
        y = np.clip(y, board.adc_min, board.adc_max)
        codes = np.clip(np.round(y / Y * 1024), 0, 1023).astype(int)
        yq = [int(c) * 32 for c in codes]  # 10-bit ADC: y_q = code << 5
        rq = [to_q15(v, Y) for v in r]
        uq = FixedController(ctype, d.words).run(rq, yq)
        scale = np.float32(Y / 32768.0)
        uf = run(ctrl, np.float32(rq) * scale, np.float32(yq) * scale)
        cases.append((name, d, np.asarray(ctrl.vector(), np.float32), rq, yq, uq, uf))
    return cases


def golden_header_text(cases=None) -> str:
    cases = golden_cases() if cases is None else cases
    out = ["/* Generated by labkit.fixedpoint.write_golden_header: do not edit.",
           " * Q15 golden vectors of labkit/fixedpoint.py (bit-exact reference of lk_q15.c) and",
           " * the float vectors of the same controllers, for test_q15.c and the AVR bench. */",
           "#ifndef Q15_GOLDEN_H", "#define Q15_GOLDEN_H", "#include <stdint.h>",
           "#ifdef __AVR__ /* the tables live in flash (2 KB of RAM) */",
           "#include <avr/pgmspace.h>", "#define Q15G_ROM PROGMEM",
           "#define Q15G_RD16(p) ((int16_t)pgm_read_word(p))",
           "#define Q15G_RDF(p) pgm_read_float(p)", "#else", "#define Q15G_ROM",
           "#define Q15G_RD16(p) (*(p))", "#define Q15G_RDF(p) (*(p))", "#endif", ""]

    def arr(ctype, name, vals):
        return f"static const {ctype} {name}[{len(vals)}] Q15G_ROM = {{{', '.join(vals)}}};"

    out.append(f"#define Q15G_Y_FS {cases[0][1].y_scale!r}f /* volts of r, y at Q15 1.0 */")
    for name, d, fvec, rq, yq, uq, uf in cases:
        out.append(arr("int16_t", f"q15g_{name}_w", [str(w) for w in d.words]))
        out.append(arr("float", f"q15g_{name}_fv", [f"{float(x).hex()}f" for x in fvec]))
        out.append(arr("float", f"q15g_{name}_uf", [f"{float(x).hex()}f" for x in uf]))
        for s, v in (("r", rq), ("y", yq), ("u", uq)):
            out.append(arr("int16_t", f"q15g_{name}_{s}", [str(x) for x in v]))
    out += ["", "typedef struct {", "    const char *name;", "    uint8_t type;",
            "    const int16_t *w;", "    uint16_t nw;", "    const float *fv;",
            "    uint16_t nfv;", "    const int16_t *r, *y, *u;", "    const float *uf;",
            "    uint16_t n;",
            "} q15_golden;", "", "static const q15_golden q15_golden_cases[] = {"]
    for name, d, fvec, rq, *_unused in cases:
        out.append(f"    {{\"{name}\", {d.type_code}, q15g_{name}_w, {len(d.words)}, "
                   f"q15g_{name}_fv, {len(fvec)}, q15g_{name}_r, q15g_{name}_y, q15g_{name}_u, "
                   f"q15g_{name}_uf, {len(rq)}}},")
    out += ["};", f"#define Q15_GOLDEN_N {len(cases)}", "", "#endif", ""]
    return "\n".join(out)


def write_golden_header(path=GOLDEN_HEADER) -> Path:
    path = Path(path)
    path.write_text(golden_header_text())
    return path


# ---------------------------------------------------------------------- simavr bench
def _simavr_flags(kind: str) -> list:
    """Compiler flags of libsimavr from pkg-config, as firmware/Makefile finds them."""
    if shutil.which("pkg-config"):
        res = subprocess.run(["pkg-config", f"--{kind}", "simavr"], capture_output=True,
                             text=True)
        if res.returncode == 0 and res.stdout.strip():
            return res.stdout.split()
    return ["-I/usr/include/simavr"] if kind == "cflags" else ["-lsimavr"]


def avr_bench(golden: Path = GOLDEN_HEADER, timeout: float = 120.0,
              profile: str | None = None) -> dict:
    """Build firmware/sim/q15_bench_avr.c (float lk_ctrl and Q15 lk_q15 steps on the golden
    cases) for the ATmega328P and run it in simavr (firmware/sim/q15_bench.c).

    Returns ``{"cycles": {name: max cycles}, "mean": {...}, "golden_ok": {case: bool},
    "profile": {symbol: cycles}}``; float steps are named after the case (``pid``, ...),
    fixed-point ones with ``_q15``.  ``profile``: a segment name whose cycles are split per
    function (PC sampling)."""
    for tool in ("avr-gcc", "gcc", "avr-nm"):
        if shutil.which(tool) is None:
            raise FixedPointError(_(
                    "the AVR bench needs {tool!r} (see firmware/README.md)").format(tool=tool))
    sim, core = FIRMWARE / "sim", FIRMWARE / "core"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        elf, host, syms = tmp / "bench.elf", tmp / "q15_bench", tmp / "syms.txt"
        cmds = [
            ["avr-gcc", "-mmcu=atmega328p", "-DF_CPU=16000000UL", "-Os", "-std=c99", "-Wall",
             "-Wextra", "-Werror", "-ffp-contract=off", "-ffunction-sections",
             "-fdata-sections", "-Wl,--gc-sections", f"-I{core}", f"-I{golden.parent}",
             str(sim / "q15_bench_avr.c"), str(core / "lk_ctrl.c"), str(core / "lk_q15.c"),
             str(core / "lk_link.c"),
             "-o", str(elf)],
            ["gcc", "-std=gnu99", "-O2", "-Wall", "-Wextra", "-Werror", *_simavr_flags("cflags"),
             str(sim / "q15_bench.c"), "-o", str(host), *_simavr_flags("libs"), "-lelf", "-lm"],
        ]
        for cmd in cmds:
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:
                raise FixedPointError(_(
                        "{cmd_0} failed:\n{res_stderr_2000}").format(
                        cmd_0=cmd[0], res_stderr_2000=res.stderr[-2000:]))
        nm = subprocess.run(["avr-nm", "-n", "-C", str(elf)], capture_output=True, text=True)
        syms.write_text(nm.stdout)
        args = [str(host), str(elf), "--syms", str(syms)]
        if profile:
            args += ["--profile", profile]
        res = subprocess.run(["timeout", str(int(timeout)), *args], capture_output=True,
                             text=True)
    out = {"cycles": {}, "mean": {}, "golden_ok": {}, "profile": {}, "log": res.stdout}
    for line in res.stdout.splitlines():
        p = line.split()
        if p[:1] == ["SEG"] and len(p) == 6:
            out["cycles"][p[1]] = int(p[3])
            out["mean"][p[1]] = float(p[4])
        elif p[:1] == ["GOLDEN"] and len(p) == 3:
            out["golden_ok"][p[1]] = p[2] == "ok"
        elif p[:1] == ["PROF"] and len(p) == 3:
            out["profile"][p[1]] = int(p[2])
    if res.returncode != 0 or not out["cycles"]:
        raise FixedPointError(_(
                "the AVR bench failed (exit {res_returncode}):\n{res_stdout_1500}{res_stderr_1000}").format(
                res_returncode=res.returncode, res_stdout_1500=res.stdout[-1500:], res_stderr_1000=res.stderr[-1000:]))
    return out


def _metric_name(seg: str) -> str:
    """Segment name of the bench -> the name ``python -m labkit bench`` reports:
    ``pid_q15`` -> ``avr_cycles_pid_q15``, ``rst8_max_q15`` -> ``avr_cycles_rst8_q15_max``;
    float steps of the controller alone -> ``avr_ctrl_cycles_<case>`` (the marked step of
    the firmware, measured by lk_sim, keeps ``avr_cycles_<case>``)."""
    if seg.endswith("_q15"):
        base = seg[:-4]
        if base.endswith("_max"):
            return f"avr_cycles_{base[:-4]}_q15_max"
        return f"avr_cycles_{base}_q15"
    if seg in ("frame_encode", "pid_q15_io"):
        return f"avr_cycles_{seg}"
    return f"avr_ctrl_cycles_{seg}"


def bench_metrics(result: dict | None = None) -> list:
    """The bench as benchmark rows (``{"name", "value", "unit", "detail"}``, the form of
    labkit/benchmarks/firmware.py): cycles of one Q15 step, of one float32 controller step
    alone and of lk_frame_encode, on the ATmega328P at 16 MHz (16000 cycles = 1 ms).
    Raises :class:`FixedPointError` when a Q15 golden vector is not bit-exact on the AVR."""
    res = avr_bench() if result is None else result
    bad = [k for k, ok in res["golden_ok"].items() if not ok]
    if bad:
        raise FixedPointError(_(
                "the AVR is not bit-exact with labkit.fixedpoint on {bad}").format(bad=bad))
    rows = []
    for seg, cyc in res["cycles"].items():
        kind = ("Q15 step (lk_q15.c)" if seg.endswith("_q15") else
                "lk_frame_encode (the stream frame of each step)" if seg == "frame_encode"
                else "integer PID step with its conversions (ADC code to Q15, Q15 to PWM "
                     "duty and to the frame's millivolts)" if seg == "pid_q15_io"
                else "float32 step of lk_ctrl.c alone")
        rows.append({"name": _metric_name(seg), "value": float(cyc), "unit": "cycles",
                     "detail": f"{kind}, longest of {seg.replace('_q15', '')} golden case; "
                               "budget 16000 at 1 kHz"})
    return rows
