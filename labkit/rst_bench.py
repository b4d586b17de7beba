"""Chapter 6's bench: the board's Sallen-Key filter behind an F28335 at ``Ts = 50 us``, a step
record of it, and the second-order model identified from that record and sampled with a ZOH
(seed 002 section IV and eq 8).

The chapter designs on the model it identifies, not on the board file; its graded check cells
redo the identification from the board file. Both call :func:`identify_board`, so both see
the same record: the same levels, the same seeded noise, the same fit.

The step levels follow the board (:func:`record_levels`): the handout's bench steps the input
0.2 -> 0.6 V; on a board whose gain and resonance would carry the output's first peak past the
ADC's range (0..3 V on the F28335) the record would be clipped and the fit wrong, so both
levels are scaled down until that peak stays within ``headroom`` of the range.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import control
import numpy as np

from labkit import LabkitError
from labkit.boards import F28335, BoardSpec
from labkit.identify import FitReport, identify_capture, record_step
from labkit.io.capture import Capture
from labkit.plant import IdentifiedPlant, load
from labkit.virtual.lti import LTIPlant
from labkit.i18n import _

__all__ = ["TS", "LEVELS", "NOISE_STD", "BenchError", "record_levels", "board_at",
           "BenchModel", "identify_board", "sampled"]

#: seed 002's sampling period (20 kHz)
TS = 50e-6
#: the handout's bench step of the input [V]
LEVELS = (0.2, 0.6)
#: analogue noise at the ADC input [V rms]
NOISE_STD = 0.2e-3


class BenchError(LabkitError, ValueError):
    """A board the bench cannot record (no levels keep its output within the ADC)."""


def _overshoot(plant: IdentifiedPlant) -> float:
    """The first peak's overshoot (fraction) of the board's step: that of its complex pair,
    0 for real poles."""
    p = np.roots(plant.den)
    c = p[np.abs(p.imag) > 1e-9 * np.maximum(1.0, np.abs(p))]
    if c.size == 0:
        return 0.0
    q = c[0]
    zeta = -q.real / abs(q)
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta**2))


def record_levels(plant: IdentifiedPlant, adc_range=(0.0, 3.0), levels=LEVELS,
                  headroom: float = 0.9) -> tuple[float, float]:
    """The input levels ``(u0, u1)`` [V] of the step record: ``levels`` (the handout's
    0.2 -> 0.6 V) when the output's first peak ``K (u1 + (u1 - u0) Mp)`` stays below
    ``headroom`` of the ADC's top, else both scaled down by the same factor until it does
    (``Mp`` the overshoot of the board's resonance)."""
    u0, u1 = (float(v) for v in levels)
    K = float(plant.dc_gain)
    lo, hi = (float(v) for v in adc_range)
    if not (math.isfinite(K) and K > 0):
        raise BenchError(_(
                "{plant_source_or_board}: DC gain {K!r}: the bench needs a positive one").format(
                plant_source_or_board=plant.source or 'board', K=K))
    top = lo + headroom * (hi - lo)
    peak = K * (u1 + (u1 - u0) * _overshoot(plant))
    if peak <= top:
        return u0, u1
    f = top / peak
    if K * u0 * f <= lo:
        raise BenchError(_(
                "{plant_source_or_board}: no step of the input keeps its output within the ADC's "
                "{lo:g} .. {hi:g} V").format(
                plant_source_or_board=plant.source or 'board', lo=lo, hi=hi))
    return _down3(u0 * f), _down3(u1 * f)


def _down3(x: float) -> float:
    """``x > 0`` rounded down to 3 significant digits (a level that prints as it is)."""
    step = 10.0 ** (math.floor(math.log10(x)) - 2)
    return float(f"{math.floor(x / step * (1 + 1e-12)) * step:.3g}")


def board_at(Ts: float = TS, board: BoardSpec = F28335) -> BoardSpec:
    """The bench's converter board running at ``1/Ts``."""
    return dataclasses.replace(board, rate_hz=1.0 / Ts)


def sampled(G, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` in powers of z^-1 of the ZOH of ``G`` at ``Ts`` (eq 7 -> eq 8), ``B`` padded
    with its leading zero (one sample of delay)."""
    Gd = control.c2d(G, Ts, "zoh")
    A = np.asarray(Gd.den[0][0], float)
    num = np.asarray(Gd.num[0][0], float)
    return A, np.concatenate([np.zeros(len(A) - len(num)), num])


@dataclass
class BenchModel:
    """What :func:`identify_board` measured: the board file's plant (``truth``), the virtual
    bench and its converter board, the step ``record`` (levels ``u0``, ``u1``), the fit
    (``fit``: a :class:`labkit.identify.FitReport`), its notes, and the identified
    continuous model ``G`` with its ZOH ``A``, ``B`` at ``Ts``."""

    truth: IdentifiedPlant
    bench: LTIPlant
    board: BoardSpec
    record: Capture
    u0: float
    u1: float
    fit: FitReport
    notes: list
    G: object
    A: np.ndarray
    B: np.ndarray
    Ts: float

    def pair(self) -> tuple[float, float, float]:
        """``(wn, zeta, K_G)`` of the identified model."""
        den = np.asarray(self.G.den[0][0], float)
        num = np.asarray(self.G.num[0][0], float)
        wn = math.sqrt(den[2] / den[0])
        return wn, den[1] / den[0] / (2 * wn), float(num[-1] / den[2])


def identify_board(board, Ts: float = TS, seed: int = 3, name: str = "G") -> BenchModel:
    """Record a step of the board (a board file, or an :class:`IdentifiedPlant`) on the
    virtual bench (its filter behind an F28335 at ``1/Ts``, 0.2 mV of seeded noise), fit a
    second-order model to the record (:func:`labkit.identify.identify_capture`, the levels
    read from the record) and sample it (eq 8)."""
    truth = board if isinstance(board, IdentifiedPlant) else load(board)
    brd = board_at(Ts)
    bench = LTIPlant(truth.tf("G_bench"), board=brd, name="sallen-key", noise_std=NOISE_STD,
                     seed=seed)
    slowest = 1.0 / min(abs(q.real) for q in truth.tf().poles())
    u0, u1 = record_levels(truth, adc_range=(brd.adc_min, brd.adc_max))
    rec = record_step(bench, Ts, u0, u1, t_step=1e-3, duration=1e-3 + 8 * slowest, board=brd,
                      settle=20 * slowest, name="sallen-key step")
    fit, _unused, notes = identify_capture(rec, "second")
    G = fit.tf(name)
    A, B = sampled(G, Ts)
    return BenchModel(truth, bench, brd, rec, u0, u1, fit, notes, G, A, B, Ts)
