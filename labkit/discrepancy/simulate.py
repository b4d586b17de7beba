"""Nominal models and their augmented versions, simulated fast on a measured input.

A nominal model is a SISO transfer function around an operating point,
``y - y0 = G(s) (u - u0)`` (or ``G(z)`` with a sample time ``dt``). It is simulated with the
measured input from rest at the operating point, on the record's own time base
(:class:`TimeBase`), by ZOH (exact for the piecewise-constant input a DAC/PWM applies): a
uniform record is discretised once per parameter set by ``scipy.signal.cont2discrete`` and run
with ``scipy.signal.lfilter``; a serial log with jitter and missing samples is simulated over
each actual interval, exactly, in the modal form of the state space
(:func:`zoh_response_nonuniform`) -- never resampled.

Re-calibration: a gain factor ``g`` and a time scale ``a`` give ``g G(a s)`` (``a > 1`` is a
slower plant). ``G(a s)`` discretised at ``dt`` equals ``G(s)`` discretised at ``dt/a``.
Discrete models are turned into continuous ones by inverting the ZOH (matrix logarithm) so
they can be re-timed; models with poles at z <= 0 (pure delays, ringing poles) cannot, and are
simulated as given with ``a`` fixed at 1.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.signal

from labkit import LabkitError
from labkit.discrepancy.effects import apply_input_effects, output_disturbance, quantize
from labkit.virtual.lti import zoh
from labkit.i18n import _


class DiscrepancyError(LabkitError):
    """A bad model, record or argument given to the discrepancy workflow."""


def _poly(coeffs, what: str) -> np.ndarray:
    try:
        a = np.atleast_1d(np.asarray(coeffs, dtype=float)).ravel()
    except (TypeError, ValueError):
        raise DiscrepancyError(_(
                "model {what} must be a list of numbers, got {coeffs!r}").format(
                what=what, coeffs=coeffs)) from None
    if a.size == 0 or not np.all(np.isfinite(a)):
        raise DiscrepancyError(_(
                "model {what} must be a non-empty list of finite numbers").format(what=what))
    a = np.trim_zeros(a, "f")
    if a.size == 0:
        raise DiscrepancyError(_("model {what} is all zeros").format(what=what))
    return a


class NominalModel:
    """``y - y0 = G (u - u0)``, G = num/den in powers of s (``dt=None``) or of z (``dt``)."""

    def __init__(self, num, den, u0: float = 0.0, y0: float = 0.0, dt: float | None = None,
                 name: str = "G"):
        self.num = _poly(num, "num")
        self.den = _poly(den, "den")
        if self.num.size > self.den.size:
            raise DiscrepancyError(
                _(
                        "model is improper: num has degree {num_size_1} > den degree {den_size_1}").format(
                        num_size_1=self.num.size - 1, den_size_1=self.den.size - 1))
        for nm, v in (("u0", u0), ("y0", y0)):
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise DiscrepancyError(_(
                        "model {nm} must be a finite number, got {v!r}").format(nm=nm, v=v))
        if dt is not None and (not isinstance(dt, (int, float)) or not dt > 0
                               or not math.isfinite(dt)):
            raise DiscrepancyError(_(
                    "model dt must be a positive number of seconds, got {dt!r}").format(dt=dt))
        self.u0, self.y0 = float(u0), float(y0)
        self.dt = None if dt is None else float(dt)
        self.name = name
        lead = self.den[0]
        self.num, self.den = self.num / lead, self.den / lead
        # continuous-time form used for re-timing (None: discrete-only model)
        if self.dt is None:
            self.num_c, self.den_c = self.num, self.den
        else:
            self.num_c, self.den_c = _d2c(self.num, self.den, self.dt)
        self.poles = np.roots(self.den_c if self.den_c is not None else self.den)

    # -- construction -------------------------------------------------------------
    @classmethod
    def from_lti(cls, sys, u0: float = 0.0, y0: float = 0.0) -> "NominalModel":
        """From a python-control SISO system (TransferFunction or StateSpace)."""
        import control

        if not (sys.ninputs == 1 and sys.noutputs == 1):
            raise DiscrepancyError(_("the nominal model must be SISO (one input, one output)"))
        tf = control.ss2tf(sys) if isinstance(sys, control.StateSpace) else sys
        num, den = tf.num[0][0], tf.den[0][0]
        dt = None if not tf.dt else float(tf.dt)
        if tf.dt is True:
            raise DiscrepancyError(_("a discrete model needs a numeric sample time dt"))
        return cls(num, den, u0, y0, dt, name=getattr(sys, "name", None) or "G")

    @classmethod
    def from_dict(cls, d, source: str = "model") -> "NominalModel":
        """From the MODEL.json mapping: {"num", "den", "u0", "y0", optional "dt"}."""
        if not isinstance(d, dict):
            raise DiscrepancyError(_(
                    "{source}: expected a JSON object with num and den").format(source=source))
        missing = [k for k in ("num", "den") if k not in d]
        if missing:
            raise DiscrepancyError(_(
                    "{source}: missing key(s) {join_missing}").format(
                    source=source, join_missing=', '.join(missing)))
        unknown = set(d) - {"num", "den", "u0", "y0", "dt", "name"}
        if unknown:
            raise DiscrepancyError(_(
                    "{source}: unknown key(s) {join_sorted_unknown}").format(
                    source=source, join_sorted_unknown=', '.join(sorted(unknown))))
        for key in ("num", "den", "u0", "y0", "dt"):     # JSON true is not the number 1
            v = d.get(key)
            if isinstance(v, bool) or (isinstance(v, list) and any(isinstance(x, bool) for x in v)):
                raise DiscrepancyError(_(
                        "{source}: '{key}' holds a boolean ({v!r}), not a number").format(
                        source=source, key=key, v=v))
        try:
            return cls(d["num"], d["den"], d.get("u0", 0.0), d.get("y0", 0.0), d.get("dt"),
                       name=str(d.get("name", "G")))
        except DiscrepancyError as exc:
            raise DiscrepancyError(f"{source}: {exc}") from None

    def to_dict(self) -> dict:
        d = {"num": self.num.tolist(), "den": self.den.tolist(), "u0": self.u0, "y0": self.y0}
        if self.dt is not None:
            d["dt"] = self.dt
        return d

    def lti(self):
        """The python-control TransferFunction of G."""
        import control

        if self.dt is None:
            return control.tf(self.num, self.den, name=self.name)
        return control.tf(self.num, self.den, self.dt, name=self.name)

    @property
    def retimable(self) -> bool:
        return self.den_c is not None

    def dc_gain(self) -> float:
        if self.dt is None:
            return float(self.num[-1] / self.den[-1]) if self.den[-1] != 0 else math.inf
        s_num, s_den = np.sum(self.num), np.sum(self.den)
        return float(s_num / s_den) if s_den != 0 else math.inf

    def dominant_time_constant(self, duration: float | None = None) -> float:
        """1/|Re p| of the slowest stable, non-integrating pole [s] (the time scale the
        effect parameters are normalised by)."""
        if self.den_c is not None:
            re = np.abs(self.poles.real)
        else:                               # discrete-only: poles -> equivalent s-plane
            mags = np.abs(self.poles)
            with np.errstate(divide="ignore"):
                re = np.where(mags > 0, -np.log(np.maximum(mags, 1e-300)) / self.dt, np.inf)
            re = np.abs(re)
        re = re[re > 1e-9]
        if re.size:
            return float(1.0 / re.min())
        return float(duration / 10.0) if duration else 1.0


def _d2c(num, den, dt):
    """Invert the ZOH: continuous (num, den) whose ZOH at dt is the given G(z); None when the
    matrix logarithm is not real (poles at z <= 0)."""
    n = den.size - 1
    if n == 0:
        return num, den
    zp = np.roots(den)
    if np.any(np.abs(zp) < 1e-9) or np.any((np.abs(zp.imag) < 1e-12) & (zp.real < 0)):
        return None, None
    A, B, C, D = scipy.signal.tf2ss(num, den)
    M = np.zeros((n + 1, n + 1))
    M[:n, :n], M[:n, n:] = A, B
    M[n, n] = 1.0
    try:
        L = scipy.linalg.logm(M) / dt
    except (ValueError, np.linalg.LinAlgError):
        return None, None
    if np.max(np.abs(np.imag(L))) > 1e-8 * max(1.0, np.max(np.abs(L))):
        return None, None
    L = np.real(L)
    if not np.allclose(scipy.linalg.expm(L * dt), M, atol=1e-9):
        return None, None
    nc, dc = scipy.signal.ss2tf(L[:n, :n], L[:n, n:], C, D)
    nc = np.trim_zeros(np.where(np.abs(nc[0]) < 1e-12 * np.max(np.abs(nc[0])), 0.0, nc[0]), "f")
    return nc, dc


class TimeBase:
    """The record's own time base: sample times ``t``, the interval ``h[k]`` over which the
    input sample ``u[k]`` is held (ZOH: ``h[k] = t[k+1] - t[k]``; the last sample is held for
    the median interval), the median interval ``dt`` and whether the record is uniform.

    A serial log's clock wanders and the host misses frames (an interval of twice the period):
    such a record is simulated over its actual intervals, exactly (ZOH over each interval),
    not resampled. Only a time that does not increase is not a time base."""

    #: largest relative deviation of an interval from the median still simulated as uniform
    UNIFORM_TOL = 1e-3

    def __init__(self, t, what: str = "record"):
        t = np.asarray(t, float).ravel()
        if t.size < 20:
            raise DiscrepancyError(_(
                    "{what} has {t_size} samples; the workflow needs at least 20").format(
                    what=what, t_size=t.size))
        d = np.diff(t)
        bad = np.flatnonzero(~(d > 0))
        if bad.size:
            k = int(bad[0]) + 1
            raise DiscrepancyError(
                _(
                        "{what}: time does not increase at sample {k} (t = {t_k_1:.9g} s then "
                        "{t_k:.9g} s): not a time base (sort the rows or remove the repeated ones)").format(
                        what=what, k=k, t_k_1=t[k - 1], t_k=t[k]))
        self.t = t
        self.dt = float(np.median(d))
        self.h = np.append(d, self.dt)
        rel = np.abs(d - self.dt) / self.dt
        self.uniform = float(np.max(rel)) <= self.UNIFORM_TOL
        whole = np.maximum(np.round(d / self.dt), 1.0)
        self.missing = int(np.sum(whole - 1))
        self.jitter = float(np.max(np.abs(d / whole - self.dt)) / self.dt)
        if self.uniform:              # rounding of printed time stamps: use the mean interval
            self.dt = float((t[-1] - t[0]) / (t.size - 1))
            self.h = np.full(t.size, self.dt)

    @classmethod
    def uniform_grid(cls, dt: float, n: int) -> "TimeBase":
        return cls(np.arange(n) * float(dt))

    @property
    def n(self) -> int:
        return self.t.size

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0])

    def describe(self) -> str:
        """One sentence for the report."""
        if self.uniform:
            return _("uniform sampling every {dt:.4g} s").format(dt=self.dt)
        d = self.h[:-1]
        return (_(
                "simulated over each actual interval (ZOH), not resampled: intervals {d_min:.4g} "
                "to {d_max:.4g} s around a median of {dt:.4g} s (jitter up to {value3:.0f} %), "
                "{missing} missing sample(s)").format(
                d_min=d.min(), d_max=d.max(), dt=self.dt, value3=100 * self.jitter, missing=self.missing))

    def subset(self, idx) -> "TimeBase":
        return TimeBase(self.t[idx])


def _as_timebase(tb) -> TimeBase | float:
    return tb if isinstance(tb, TimeBase) else float(tb)


def _ss(num: np.ndarray, den: np.ndarray):
    """Controllable-canonical state space of num/den (powers of s), proper."""
    A, B, C, D = scipy.signal.tf2ss(num, den)
    return A, B[:, 0], C[0], float(D[0, 0])


def zoh_tf(num: np.ndarray, den: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation of num/den (powers of s) at ``dt`` by
    :func:`labkit.virtual.lti.zoh`: (b, a) in powers of z^-1 for ``scipy.signal.lfilter``."""
    den = np.asarray(den, float)
    num = np.asarray(num, float)
    if den.size == 1:
        return np.array([num[-1] / den[0]]), np.array([1.0])
    return _zoh_ss(*_ss(num, den), dt)


def _zoh_ss(A, B, C, D, dt):
    Ad, Bd = zoh(A, B, dt)                      # the kit's one ZOH; C and D carry over
    a = np.real(np.poly(Ad))
    b = np.real(np.poly(Ad - np.outer(Bd, C))) + (D - 1.0) * a
    return b, a


def _modes(A, B, C):
    """Eigen-decomposition (poles, input and output weights) of a continuous state space;
    repeated poles (an eigenbasis worse than 1e10) are split by a relative 1e-7 (a defective matrix has no eigenbasis; the
    response changes by about that much)."""
    lam, V = np.linalg.eig(A)
    if V.size and np.linalg.cond(V) > 1e10:
        n = lam.size
        scale = max(1.0, float(np.max(np.abs(lam))))
        p = np.roots(np.poly(A)) + 1e-7 * scale * np.arange(1, n + 1)
        den = np.real(np.poly(p))
        num = np.real(np.poly(A - np.outer(B, C))) - np.real(np.poly(A))
        num[np.abs(num) < 1e-12 * np.max(np.abs(num), initial=1e-300)] = 0.0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", scipy.signal.BadCoefficients)
            A, B, C, _unused = _ss(np.trim_zeros(num, "f") if np.any(num) else np.zeros(1), den)
        lam, V = np.linalg.eig(A)
    bm = np.linalg.solve(V, B.astype(complex))
    cm = C @ V
    return lam, bm, cm


def zoh_response_nonuniform(A, B, C, D, h: np.ndarray, t: np.ndarray, v: np.ndarray):
    """Response at the sample times ``t`` of the continuous system (A, B, C, D) driven from
    rest by ``v[k]`` held over ``[t[k], t[k] + h[k])``: exact ZOH over every interval, in
    modal form. Mode i obeys ``x(t_k) = sum_{m<k} exp(p_i (t_k - t_{m+1})) c_m`` with
    ``c_m = b_i v_m (exp(p_i h_m) - 1) / p_i``, evaluated as a cumulative sum in blocks short
    enough that the exponentials stay representable."""
    y = D * v
    if A.size == 0:
        return y
    lam, bm, cm = _modes(A, B, C)
    tt = t - t[0]
    n = v.size
    out = np.zeros(n)
    for p, b, c in zip(lam, bm, cm):
        if p.imag < -1e-12 * max(1.0, abs(p)):
            continue                           # its conjugate carries it (2 Re below)
        pair = p.imag > 1e-12 * max(1.0, abs(p))
        if not pair:
            p, b, c = p.real, b.real if abs(b.imag) < 1e-12 * abs(b) else b, c
        z = p * h
        small = np.abs(z) < 1e-8
        zs = np.where(small, 1.0, z)
        phi = np.where(small, 1.0, np.expm1(zs) / zs) * h
        cin = b * phi * v                      # contribution over [t_m, t_m+1] at t_m+1
        rate = max(abs(p.real), 1e-300)
        x = np.zeros(n, complex if (pair or np.iscomplexobj(cin)) else float)
        if rate * float(np.min(h)) > 40.0:     # settles within every interval
            x[1:] = cin[:-1]
            out += (2.0 if pair else 1.0) * np.real(c * x)
            continue
        if rate * float(np.max(h)) > 150.0:    # a long gap: step by step (rare)
            decay = np.exp(z)
            for k in range(n - 1):
                x[k + 1] = decay[k] * x[k] + cin[k]
            out += (2.0 if pair else 1.0) * np.real(c * x)
            continue
        s, xs = 0, 0.0
        while s < n - 1:
            # block [s, e]: |Re p| (t_e - t_s) <= 200
            e = int(np.searchsorted(tt, tt[s] + 200.0 / rate, side="right")) - 1
            e = min(max(e, s + 1), n - 1)
            rel = tt[s:e + 1] - tt[s]
            grow = np.exp(-p * rel)            # exp(-p (t - t_s)) (<= e^200)
            acc = np.concatenate(([0.0], np.cumsum(grow[1:] * cin[s:e])))
            x[s:e + 1] = (xs + acc) / grow
            s, xs = e, x[e]
        out += (2.0 if pair else 1.0) * np.real(c * x)
    return out + y


class LinearSim:
    """The nominal linear part on one record's time base: ``response(v, a, tau2)`` is
    ``G(a s)/(tau2 s + 1)`` driven from rest by the input deviation ``v`` (ZOH).

    ``timebase``: a :class:`TimeBase` or a sample time in seconds (uniform). A uniform record
    is discretised once per parameter set (``scipy.signal.cont2discrete``) and filtered with
    ``scipy.signal.lfilter``; a jittered one is simulated over each actual interval
    (:func:`zoh_response_nonuniform`)."""

    def __init__(self, model: NominalModel, timebase):
        tb = _as_timebase(timebase)
        self.tb = tb if isinstance(tb, TimeBase) else None
        self.model = model
        self.dt = tb.dt if isinstance(tb, TimeBase) else tb
        self.uniform = self.tb is None or self.tb.uniform
        if not model.retimable:
            if not self.uniform:
                raise DiscrepancyError(
                    _(
                            "the discrete model has poles at z <= 0 and cannot be simulated on a "
                            "record with an irregular time base; give a continuous-time model (or "
                            "resample the record at the model's dt)"))
            if abs(model.dt - self.dt) > 1e-3 * self.dt:
                raise DiscrepancyError(
                    _(
                            "the discrete model has dt = {model_dt:g} s but the record is sampled "
                            "at {dt:g} s, and the model cannot be re-sampled (it has poles at z "
                            "<= 0)").format(model_dt=model.dt, dt=self.dt))
        if model.retimable and model.den_c.size > 1:
            self._ss = _ss(model.num_c, model.den_c)
        else:
            self._ss = None

    def _state_space(self, a: float, tau2: float):
        m = self.model
        if self._ss is None:
            k = float(m.num_c[-1] / m.den_c[-1])
            A, B, C, D = np.zeros((0, 0)), np.zeros(0), np.zeros(0), k
        else:
            A, B, C, D = self._ss
            if a != 1.0:                         # G(a s): x' = (A x + B v) / a
                A, B = A / a, B / a
        if tau2 > 0:                             # then 1/(tau2 s + 1) in series
            n = A.shape[0]
            A2 = np.zeros((n + 1, n + 1))
            A2[:n, :n] = A
            A2[n, :n] = C / tau2
            A2[n, n] = -1.0 / tau2
            B2 = np.append(B, D / tau2)
            C2 = np.zeros(n + 1)
            C2[n] = 1.0
            A, B, C, D = A2, B2, C2, 0.0
        return A, B, C, D

    def coefficients(self, a: float = 1.0, tau2: float = 0.0):
        """(b, a) of the ZOH discretisation at the record's (uniform) sample time."""
        m = self.model
        if not m.retimable:                       # powers of z: align to powers of z^-1
            num = np.concatenate((np.zeros(m.den.size - m.num.size), m.num))
            den = m.den
            if tau2 > 0:                         # ZOH of 1/(tau2 s + 1) in series
                p = math.exp(-self.dt / tau2)
                num = np.polymul(num, [0.0, 1.0 - p])
                den = np.polymul(den, [1.0, -p])
            return num, den
        A, B, C, D = self._state_space(a, tau2)
        if A.size == 0:                           # static gain
            return np.array([D]), np.array([1.0])
        return _zoh_ss(A, B, C, D, self.dt)

    def response(self, v: np.ndarray, a: float = 1.0, tau2: float = 0.0) -> np.ndarray:
        if self.uniform:
            b, d = self.coefficients(a, tau2)
            return scipy.signal.lfilter(b, d, v)
        return zoh_response_nonuniform(*self._state_space(a, tau2), self.tb.h, self.tb.t, v)


@dataclass
class AugmentedModel:
    """The nominal model with its re-calibration and the added effects; ``simulate(t, u)``
    returns the predicted output."""

    nominal: NominalModel
    gain: float = 1.0                 # g: factor on the nominal gain
    time_scale: float = 1.0           # a: G(a s)
    effects: dict[str, dict[str, float]] = field(default_factory=dict)

    def simulate(self, t, u) -> np.ndarray:
        """The predicted output on the record's own time base (see :class:`TimeBase`)."""
        return self.simulate_dt(TimeBase(t), np.asarray(u, float))

    def simulate_dt(self, dt, u: np.ndarray) -> np.ndarray:
        """As :meth:`simulate`, with a sample time (uniform) or a :class:`TimeBase`."""
        m = self.nominal
        tb = _as_timebase(dt)
        h = tb.h if isinstance(tb, TimeBase) and not tb.uniform else None
        step = tb.dt if isinstance(tb, TimeBase) else tb
        v = apply_input_effects(u, m.u0, step, self.effects, h=h)
        tau2 = self.effects.get("extra_pole", {}).get("tau", 0.0)
        s = LinearSim(m, tb).response(v, self.time_scale, tau2)
        g = self.gain * self.effects.get("gain_error", {}).get("gain_factor", 1.0)
        y = m.y0 + self.effects.get("offset", {}).get("offset", 0.0) + g * s
        if {"drift", "periodic", "commutator_ripple"} & set(self.effects):
            t = tb.t if isinstance(tb, TimeBase) else np.arange(u.size) * step
            y = y + output_disturbance(t, self.effects, g * s)
        if "quantization" in self.effects:
            q = self.effects["quantization"]
            y = quantize(y, q["step"], q["origin"], q.get("noise", 0.0))
        return y

    def to_nominal(self, name: str | None = None) -> NominalModel:
        """The augmented model as a new nominal transfer function, when every added effect is
        linear (extra_pole, offset, gain_error): ``g G(a s)/(tau2 s + 1)`` around
        ``(u0, y0 + offset)`` -- "add it to the model" and carry on with the next record."""
        nonlinear = set(self.effects) - {"extra_pole", "offset", "gain_error"}
        if nonlinear:
            raise DiscrepancyError(
                _(
                        "{join_sorted_nonlinear} is not linear: it cannot be folded into a "
                        "transfer function; simulate the AugmentedModel instead").format(
                        join_sorted_nonlinear=', '.join(sorted(nonlinear))))
        m = self.nominal
        if not m.retimable:
            raise DiscrepancyError(_("a discrete-only nominal model cannot be re-timed"))
        g = self.gain * self.effects.get("gain_error", {}).get("gain_factor", 1.0)
        a = self.time_scale
        num = g * m.num_c * a ** np.arange(m.num_c.size - 1, -1, -1)
        den = m.den_c * a ** np.arange(m.den_c.size - 1, -1, -1)
        if "extra_pole" in self.effects:
            den = np.polymul(den, [self.effects["extra_pole"]["tau"], 1.0])
        y0 = m.y0 + self.effects.get("offset", {}).get("offset", 0.0)
        return NominalModel(num, den, m.u0, y0, name=name or f"{m.name}_augmented")

    def describe(self) -> str:
        parts = [_(
                "{nominal_name} with gain x{gain:.4f}, time scale x{time_scale:.4f}").format(
                nominal_name=self.nominal.name, gain=self.gain, time_scale=self.time_scale)]
        for name, p in self.effects.items():
            parts.append(name + "(" + ", ".join(f"{k}={v:.4g}" for k, v in p.items()) + ")")
        return " + ".join(parts)

    def to_dict(self) -> dict:
        return {"nominal": self.nominal.to_dict(), "gain": self.gain,
                "time_scale": self.time_scale, "effects": self.effects}
