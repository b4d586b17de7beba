"""Nominal models and their augmented versions, simulated fast on a measured input.

A nominal model is a SISO transfer function around an operating point,
``y - y0 = G(s) (u - u0)`` (or ``G(z)`` with a sample time ``dt``). It is simulated with the
measured input from rest at the operating point, discretised once per parameter set by ZOH at
the record's sample time (exact for the piecewise-constant input a DAC/PWM applies) and run
with ``scipy.signal.lfilter``.

Re-calibration: a gain factor ``g`` and a time scale ``a`` give ``g G(a s)`` (``a > 1`` is a
slower plant). ``G(a s)`` discretised at ``dt`` equals ``G(s)`` discretised at ``dt/a``.
Discrete models are turned into continuous ones by inverting the ZOH (matrix logarithm) so
they can be re-timed; models with poles at z <= 0 (pure delays, ringing poles) cannot, and are
simulated as given with ``a`` fixed at 1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.signal

from labkit import LabkitError
from labkit.discrepancy.effects import apply_input_effects, quantize


class DiscrepancyError(LabkitError):
    """A bad model, record or argument given to the discrepancy workflow."""


def _poly(coeffs, what: str) -> np.ndarray:
    try:
        a = np.atleast_1d(np.asarray(coeffs, dtype=float)).ravel()
    except (TypeError, ValueError):
        raise DiscrepancyError(f"model {what} must be a list of numbers, got {coeffs!r}") from None
    if a.size == 0 or not np.all(np.isfinite(a)):
        raise DiscrepancyError(f"model {what} must be a non-empty list of finite numbers")
    a = np.trim_zeros(a, "f")
    if a.size == 0:
        raise DiscrepancyError(f"model {what} is all zeros")
    return a


class NominalModel:
    """``y - y0 = G (u - u0)``, G = num/den in powers of s (``dt=None``) or of z (``dt``)."""

    def __init__(self, num, den, u0: float = 0.0, y0: float = 0.0, dt: float | None = None,
                 name: str = "G"):
        self.num = _poly(num, "num")
        self.den = _poly(den, "den")
        if self.num.size > self.den.size:
            raise DiscrepancyError(
                f"model is improper: num has degree {self.num.size - 1} > den degree "
                f"{self.den.size - 1}")
        for nm, v in (("u0", u0), ("y0", y0)):
            if not isinstance(v, (int, float)) or not math.isfinite(v):
                raise DiscrepancyError(f"model {nm} must be a finite number, got {v!r}")
        if dt is not None and (not isinstance(dt, (int, float)) or not dt > 0
                               or not math.isfinite(dt)):
            raise DiscrepancyError(f"model dt must be a positive number of seconds, got {dt!r}")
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
            raise DiscrepancyError("the nominal model must be SISO (one input, one output)")
        tf = control.ss2tf(sys) if isinstance(sys, control.StateSpace) else sys
        num, den = tf.num[0][0], tf.den[0][0]
        dt = None if not tf.dt else float(tf.dt)
        if tf.dt is True:
            raise DiscrepancyError("a discrete model needs a numeric sample time dt")
        return cls(num, den, u0, y0, dt, name=getattr(sys, "name", None) or "G")

    @classmethod
    def from_dict(cls, d, source: str = "model") -> "NominalModel":
        """From the MODEL.json mapping: {"num", "den", "u0", "y0", optional "dt"}."""
        if not isinstance(d, dict):
            raise DiscrepancyError(f"{source}: expected a JSON object with num and den")
        missing = [k for k in ("num", "den") if k not in d]
        if missing:
            raise DiscrepancyError(f"{source}: missing key(s) {', '.join(missing)}")
        unknown = set(d) - {"num", "den", "u0", "y0", "dt", "name"}
        if unknown:
            raise DiscrepancyError(f"{source}: unknown key(s) {', '.join(sorted(unknown))}")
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


def _expm_small(M: np.ndarray) -> np.ndarray:
    """exp(M) of a small matrix by scaling and squaring a degree-12 Taylor series (plain
    numpy products: scipy's expm goes through threaded LAPACK calls that cost milliseconds
    per call on a busy machine, and the fits call this thousands of times)."""
    nrm = float(np.max(np.sum(np.abs(M), axis=1)))
    s = max(0, int(math.ceil(math.log2(nrm))) + 1) if nrm > 0.5 else 0
    X = M / (2.0 ** s)
    E = np.eye(M.shape[0])
    term = np.eye(M.shape[0])
    for k in range(1, 13):
        term = term @ X / k
        E = E + term
    for _ in range(s):
        E = E @ E
    return E


def zoh_tf(num: np.ndarray, den: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation of num/den (powers of s) at ``dt``: (b, a) in powers of z^-1 for
    ``scipy.signal.lfilter``; equal to ``scipy.signal.cont2discrete(..., method="zoh")``."""
    den = np.asarray(den, float)
    num = np.asarray(num, float) / den[0]
    den = den / den[0]
    n = den.size - 1
    num = np.concatenate((np.zeros(n + 1 - num.size), num))
    D = num[0]
    C = num[1:] - D * den[1:]
    M = np.zeros((n + 1, n + 1))
    M[0, :n] = -den[1:]                  # controllable canonical form
    M[1:n, 0:n - 1] += np.eye(n - 1)
    M[0, n] = 1.0
    E = _expm_small(M * dt)
    Ad, Bd = E[:n, :n], E[:n, n]
    a = np.real(np.poly(Ad))
    b = np.real(np.poly(Ad - np.outer(Bd, C))) + (D - 1.0) * a
    return b, a


class LinearSim:
    """The nominal linear part on one record's time base: ``response(v, a, tau2)`` is
    ``G(a s)/(tau2 s + 1)`` driven by the input deviation ``v`` from rest."""

    def __init__(self, model: NominalModel, dt: float):
        self.model, self.dt = model, float(dt)
        if not model.retimable and abs(model.dt - dt) > 1e-3 * dt:
            raise DiscrepancyError(
                f"the discrete model has dt = {model.dt:g} s but the record is sampled at "
                f"{dt:g} s, and the model cannot be re-sampled (it has poles at z <= 0)")

    def coefficients(self, a: float = 1.0, tau2: float = 0.0):
        m = self.model
        if not m.retimable:                       # powers of z: align to powers of z^-1
            num = np.concatenate((np.zeros(m.den.size - m.num.size), m.num))
            den = m.den
            if tau2 > 0:                         # ZOH of 1/(tau2 s + 1) in series
                p = math.exp(-self.dt / tau2)
                num = np.polymul(num, [0.0, 1.0 - p])
                den = np.polymul(den, [1.0, -p])
            return num, den
        num, den = m.num_c, m.den_c
        if a != 1.0:
            num = num * a ** np.arange(num.size - 1, -1, -1)
            den = den * a ** np.arange(den.size - 1, -1, -1)
        if tau2 > 0:
            den = np.polymul(den, [tau2, 1.0])
        if den.size == 1:                         # static gain
            return np.array([num[-1] / den[0]]), np.array([1.0])
        return zoh_tf(num, den, self.dt)

    def response(self, v: np.ndarray, a: float = 1.0, tau2: float = 0.0) -> np.ndarray:
        b, d = self.coefficients(a, tau2)
        return scipy.signal.lfilter(b, d, v)


def uniform_time(t: np.ndarray, what: str = "record") -> float:
    """The sample time of a (nearly) uniformly sampled record; jitter up to 5 % of the median
    interval is accepted (serial logs), more is an error."""
    t = np.asarray(t, float)
    if t.size < 20:
        raise DiscrepancyError(f"{what} has {t.size} samples; the workflow needs at least 20")
    d = np.diff(t)
    dt = float(np.median(d))
    if not dt > 0:
        raise DiscrepancyError(f"{what}: time must increase")
    if np.max(np.abs(d - dt)) > 0.05 * dt:
        mean_dt = (t[-1] - t[0]) / (t.size - 1)
        if np.max(np.abs(t - (t[0] + mean_dt * np.arange(t.size)))) > 0.5 * mean_dt:
            k = int(np.argmax(np.abs(d - dt)))
            raise DiscrepancyError(
                f"{what} is not uniformly sampled (interval {d[k]:g} s at sample {k + 1}, "
                f"median {dt:g} s); resample it first")
        dt = mean_dt
    return dt


@dataclass
class AugmentedModel:
    """The nominal model with its re-calibration and the added effects; ``simulate(t, u)``
    returns the predicted output."""

    nominal: NominalModel
    gain: float = 1.0                 # g: factor on the nominal gain
    time_scale: float = 1.0           # a: G(a s)
    effects: dict[str, dict[str, float]] = field(default_factory=dict)

    def simulate(self, t, u) -> np.ndarray:
        t = np.asarray(t, float)
        u = np.asarray(u, float)
        dt = uniform_time(t)
        return self.simulate_dt(dt, u)

    def simulate_dt(self, dt: float, u: np.ndarray) -> np.ndarray:
        m = self.nominal
        v = apply_input_effects(u, m.u0, dt, self.effects)
        tau2 = self.effects.get("extra_pole", {}).get("tau", 0.0)
        s = LinearSim(m, dt).response(v, self.time_scale, tau2)
        g = self.gain * self.effects.get("gain_error", {}).get("gain_factor", 1.0)
        y = m.y0 + self.effects.get("offset", {}).get("offset", 0.0) + g * s
        if "quantization" in self.effects:
            q = self.effects["quantization"]
            y = quantize(y, q["step"], q["origin"])
        return y

    def to_nominal(self, name: str | None = None) -> NominalModel:
        """The augmented model as a new nominal transfer function, when every added effect is
        linear (extra_pole, offset, gain_error): ``g G(a s)/(tau2 s + 1)`` around
        ``(u0, y0 + offset)`` -- "add it to the model" and carry on with the next record."""
        nonlinear = set(self.effects) - {"extra_pole", "offset", "gain_error"}
        if nonlinear:
            raise DiscrepancyError(
                f"{', '.join(sorted(nonlinear))} is not linear: it cannot be folded into a "
                "transfer function; simulate the AugmentedModel instead")
        m = self.nominal
        if not m.retimable:
            raise DiscrepancyError("a discrete-only nominal model cannot be re-timed")
        g = self.gain * self.effects.get("gain_error", {}).get("gain_factor", 1.0)
        a = self.time_scale
        num = g * m.num_c * a ** np.arange(m.num_c.size - 1, -1, -1)
        den = m.den_c * a ** np.arange(m.den_c.size - 1, -1, -1)
        if "extra_pole" in self.effects:
            den = np.polymul(den, [self.effects["extra_pole"]["tau"], 1.0])
        y0 = m.y0 + self.effects.get("offset", {}).get("offset", 0.0)
        return NominalModel(num, den, m.u0, y0, name=name or f"{m.name}_augmented")

    def describe(self) -> str:
        parts = [f"{self.nominal.name} with gain x{self.gain:.4f}, time scale x{self.time_scale:.4f}"]
        for name, p in self.effects.items():
            parts.append(name + "(" + ", ".join(f"{k}={v:.4g}" for k, v in p.items()) + ")")
        return " + ".join(parts)

    def to_dict(self) -> dict:
        return {"nominal": self.nominal.to_dict(), "gain": self.gain,
                "time_scale": self.time_scale, "effects": self.effects}
