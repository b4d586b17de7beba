"""Re-fitting the linear part of a nominal model: its poles, zeros and gain, each within a
stated tolerance of the nominal value (issue 11, "re-fit the linear part").

A re-calibration (gain and time scale, :mod:`labkit.discrepancy.workflow`) keeps the shape of
the nominal response; when the nominal model's damping or pole ratio is off (seed 000 eq 12
folds a 3rd-order plant into a 2nd-order one), the added effect cannot bring the gap to the
noise floor. Here every real pole or zero gets a log-factor on its magnitude, every complex
pair a log-factor on its natural frequency and one on its damping ratio; the static gain is
kept (the workflow's gain factor carries it).

>>> lp = LinearParams.of(NominalModel([10680.0], [1.0, 103.3, 10680.0]))     # doctest: +SKIP
>>> lp.model(lp.x0 + 0.05).den; lp.moves(x)                                   # doctest: +SKIP
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from labkit.discrepancy.simulate import NominalModel
from labkit.i18n import _

__all__ = ["LinearParams", "LINEAR_TOL"]

#: How far each pole/zero parameter may move from the nominal (relative, +/-).
LINEAR_TOL = 0.30


def _groups(roots: np.ndarray):
    """Real roots and one representative (Im > 0) of each complex pair."""
    real = sorted(float(r.real) for r in roots if abs(r.imag) <= 1e-9 * max(1.0, abs(r)))
    cplx = sorted((complex(r) for r in roots if r.imag > 1e-9 * max(1.0, abs(r))),
                  key=lambda z: abs(z))
    return real, cplx


@dataclass
class LinearParams:
    """The parameter vector of a nominal model's linear part (all zeros: the nominal)."""

    nominal: NominalModel
    real_poles: list[float]
    pairs: list[complex]
    real_zeros: list[float]
    zero_pairs: list[complex]
    tol: float = LINEAR_TOL

    @classmethod
    def of(cls, model: NominalModel, tol: float = LINEAR_TOL) -> "LinearParams | None":
        """None when the model cannot be re-fitted (discrete-only, an integrator, a pole or
        zero at the origin, or a static gain)."""
        if not model.retimable or model.den_c.size < 2:
            return None
        p = np.roots(model.den_c)
        z = np.roots(model.num_c) if model.num_c.size > 1 else np.zeros(0)
        if np.any(np.abs(p) < 1e-12) or np.any(np.abs(z) < 1e-12):
            return None
        rp, pp = _groups(p)
        rz, zp = _groups(z)
        return cls(model, rp, pp, rz, zp, tol)

    @property
    def size(self) -> int:
        return len(self.real_poles) + 2 * len(self.pairs) + len(self.real_zeros) \
            + 2 * len(self.zero_pairs)

    @property
    def x0(self) -> np.ndarray:
        return np.zeros(self.size)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return (np.full(self.size, math.log(1.0 - self.tol)),
                np.full(self.size, math.log(1.0 + self.tol)))

    def _roots(self, x, reals, pairs):
        k = 0
        out = []
        for r in reals:
            out.append(r * math.exp(x[k]))
            k += 1
        for z in pairs:
            wn = abs(z) * math.exp(x[k])
            zeta = min(-z.real / abs(z) * math.exp(x[k + 1]), 0.999)
            k += 2
            re, im = -zeta * wn, wn * math.sqrt(1.0 - zeta * zeta)
            out += [complex(re, im), complex(re, -im)]
        return out, k

    def model(self, x, time_scale: float = 1.0) -> NominalModel:
        """The nominal with parameters ``x`` (and ``G(a s)``), same static gain, u0, y0."""
        m = self.nominal
        poles, k = self._roots(x, self.real_poles, self.pairs)
        zeros, _unused = self._roots(x[k:], self.real_zeros, self.zero_pairs)
        poles = [p / time_scale for p in poles]
        zeros = [z / time_scale for z in zeros]
        den = np.real(np.poly(poles)) if poles else np.ones(1)
        num = np.real(np.poly(zeros)) if zeros else np.ones(1)
        k_dc = m.num_c[-1] / m.den_c[-1]
        num = num * (k_dc * den[-1] / num[-1])
        return NominalModel(num, den, m.u0, m.y0, name=m.name)

    def moves(self, x, time_scale: float = 1.0) -> list[dict]:
        """What moved, one entry per parameter that changed by more than 0.5 %: name,
        nominal value, fitted value and a sentence ("the damping moved from 0.48 to 0.50")."""
        out = []
        x = np.asarray(x, float)
        k = 0

        def add(what, before, after, unit=""):
            if abs(after - before) > 0.005 * abs(before):
                out.append({"parameter": what, "nominal": before, "fitted": after,
                            "text": _("{what} moved from {before:.4g}{unit} to {after:.4g}{unit}").format(
                                what=what, before=before, after=after, unit=unit)})

        for kind, reals, pairs in (("pole", self.real_poles, self.pairs),
                                   ("zero", self.real_zeros, self.zero_pairs)):
            for r in reals:
                before = -1.0 / r if r < 0 else 1.0 / r
                after = before * math.exp(-x[k]) * time_scale
                add(_(
                        "the time constant of the real {kind} at {r:.4g} rad/s").format(
                        kind=kind, r=r), before, after,
                    " s")
                k += 1
            for z in pairs:
                wn0, zeta0 = abs(z), -z.real / abs(z)
                wn = wn0 * math.exp(x[k]) / time_scale
                zeta = min(zeta0 * math.exp(x[k + 1]), 0.999)
                add(_("the natural frequency of the {kind} pair").format(kind=kind), wn0, wn, " rad/s")
                add(_("the damping of the {kind} pair").format(kind=kind), zeta0, zeta)
                k += 2
        return out
