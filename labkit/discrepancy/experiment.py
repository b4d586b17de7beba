"""The next experiment: when a record cannot tell candidate effects apart, which input would,
and that input generated for the board.

What separates what (the physics of each effect):

- a **rate limit** slows large input changes more than small ones, a lag or a delay slows
  every change alike: a staircase of steps of several amplitudes separates them;
- a **lag** (extra pole) rounds the start of a response, a **delay** shifts it: an input that
  switches about as fast as the suspected lag (a PRBS, a fast square wave) separates them;
- a **dead zone** hides small inputs around u0, a gain error scales every input alike: small
  steps around u0 find it;
- **saturation** clips only the largest inputs: steps up to the largest amplitude, and
  smaller ones, separate it from a gain error;
- **backlash** acts at every reversal of the input direction, a dead zone only around u0:
  reversals away from u0 separate them;
- a **commutator ripple** follows the speed (its frequency and amplitude with the output), a
  **periodic** disturbance (hum) does not: holding several output levels separates them.

>>> exp = separating_input(d, board=F28335)        # doctest: +SKIP
>>> exp.t, exp.u, exp.description                  # doctest: +SKIP
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from labkit.discrepancy.simulate import DiscrepancyError
from labkit.i18n import _

__all__ = ["Experiment", "separating_input", "suggest"]

_LAGS = {"extra_pole", "transport_delay", "backlash"}


def _needs(names: set[str]) -> list[str]:
    """Which contrasts the tied set ``names`` needs, in the order they are run."""
    out = []
    if ("rate_limit" in names and names & _LAGS) or names & {"saturation", "gain_error"} \
            or {"periodic", "commutator_ripple"} <= names:
        out.append("amplitudes")
    if {"extra_pole", "transport_delay"} <= names:
        out.append("fast")
    if "dead_zone" in names:
        out.append("small")
    if "backlash" in names:
        out.append("reversals")
    return out or ["amplitudes", "fast"]


def _tied_names(d) -> set[str]:
    """The named effects that have look-alikes, and the look-alikes."""
    ties = getattr(d, "ties", None) or {c: d.effect for c in d.indistinguishable}
    return set(ties) | set(ties.values())


def _effect_time(d) -> float:
    """The size of the tied lag/delay (seconds), from the fitted parameters."""
    sizes = []
    for r in d.ranking:
        if r["effect"] in _tied_names(d):
            p = r.get("params", {})
            for k in ("tau", "delay"):
                if k in p and p[k] and math.isfinite(p[k]):
                    sizes.append(float(p[k]))
    return max(sizes) if sizes else 0.0


_WORDS = {
    "amplitudes": _(
            "a staircase of steps of several amplitudes (small and large, both directions): a "
            "rate limit slows the large steps more than the small ones, a lag or a delay slows "
            "them all alike, saturation clips only the largest"),
    "fast": _(
            "a PRBS (or a fast square wave) switching every {hold} or so: a lag rounds each "
            "switch, a delay shifts it"),
    "small": _(
            "small steps around u0 (a tenth to a third of the amplitude, both signs): a dead zone "
            "hides them"),
    "reversals": _(
            "reversals of the input direction away from u0: backlash acts at each of them, a dead "
            "zone only around u0"),
}


def _fmt_s(s: float) -> str:
    return f"{s * 1e3:.3g} ms" if s < 1.0 else f"{s:.3g} s"


def suggest(d) -> str:
    """The next experiment in plain words for a :class:`~labkit.discrepancy.workflow.
    Diagnosis` with a tie ("" when nothing is ambiguous)."""
    if not d.indistinguishable:
        return ""
    names = _tied_names(d)
    needs = _needs(names)
    hold = _fmt_s(max(2.0 * _effect_time(d), 3.0 * _dt(d)))
    parts = [_WORDS[k].format(hold=hold) for k in needs]
    return (_("Run ") + _("; then ").join(parts)
            + _(
                    ". labkit generates this input for the board: "
                    "labkit.discrepancy.experiment.separating_input(diagnosis, board=...)."))


def _dt(d) -> float:
    t = np.asarray(d.t, float)
    return float(np.median(np.diff(t))) if t.size > 1 else 1.0


@dataclass
class Experiment:
    """An input to run on the board: sample times ``t`` [s] and the command ``u`` (already
    quantised to the board's actuator and inside its range when a board was given)."""

    t: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    Ts: float
    parts: list[str]
    description: str

    def __len__(self) -> int:
        return self.u.size


def separating_input(d=None, *, names=None, u0: float | None = None,
                     amplitude: float | None = None, tau: float | None = None,
                     Ts: float | None = None, effect_time: float | None = None,
                     board=None, seed: int = 0) -> Experiment:
    """The input that separates the candidates a record could not tell apart.

    ``d``: a Diagnosis (its tie, operating point, input amplitude, the model's dominant time
    constant, the record's sample time and the fitted size of the tied lag/delay are used);
    or give ``names`` (a set of effect names) with ``u0``, ``amplitude``, ``tau`` and ``Ts``.
    ``board``: a :class:`labkit.boards.BoardSpec`; the command is then clipped to the board's
    actuator range and quantised by its PWM/DAC (``quantize_u``). Seeded (``seed``)."""
    if d is not None:
        names = (_tied_names(d) or {d.effect}) if names is None else set(names)
        u0 = d.nominal.u0 if u0 is None else u0
        amplitude = float(np.max(np.abs(d.u - d.nominal.u0))) if amplitude is None else amplitude
        tau = d.nominal.dominant_time_constant() if tau is None else tau
        Ts = _dt(d) if Ts is None else Ts
        effect_time = _effect_time(d) if effect_time is None else effect_time
    if names is None or u0 is None or amplitude is None or tau is None or Ts is None:
        raise DiscrepancyError(_(
                "separating_input needs a Diagnosis, or names, u0, amplitude, tau and Ts"))
    for nm, v in (("amplitude", amplitude), ("tau", tau), ("Ts", Ts)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise DiscrepancyError(_(
                    "separating_input: {nm} must be a positive number, got {v!r}").format(
                    nm=nm, v=v))
    names = set(names)
    needs = _needs(names)
    rng = np.random.default_rng(seed)
    hold = max(int(round(5.0 * tau / Ts)), 5)          # a step settles in ~5 tau
    segs = [np.full(max(int(round(tau / Ts)), 5), float(u0))]    # start at rest
    for kind in needs:
        if kind == "amplitudes":
            for f in (0.25, -0.25, 1.0, -1.0, 0.5, -0.5, 0.1, 0.75):
                segs.append(np.full(hold, u0 + f * amplitude))
            segs.append(np.full(hold, float(u0)))
        elif kind == "fast":
            et = effect_time or 0.1 * tau
            sw = max(int(round(2.0 * et / Ts)), 3)
            n = max(int(round(30 * tau / Ts)), 40 * sw)
            bits = rng.integers(0, 2, n // sw + 1) * 2 - 1
            level = np.repeat(bits, sw)[:n].astype(float)
            segs.append(u0 + 0.5 * amplitude * level)
            segs.append(np.full(hold, float(u0)))
        elif kind == "small":
            for f in (0.1, -0.1, 0.2, -0.2, 0.33, -0.33):
                segs.append(np.full(hold, u0 + f * amplitude))
            segs.append(np.full(hold, float(u0)))
        elif kind == "reversals":
            for c in (0.5, -0.5):
                for f in (0.3, -0.3, 0.3, -0.3):
                    segs.append(np.full(hold, u0 + (c + f * 0.5) * amplitude))
            segs.append(np.full(hold, float(u0)))
    u = np.concatenate(segs)
    if board is not None:
        u = np.clip(u, board.u_min, board.u_max)
        u = np.array([board.quantize_u(float(v)) for v in u])
    t = np.arange(u.size) * float(Ts)
    words = _("; then ").join(_WORDS[k].format(hold=_fmt_s(max(2.0 * (effect_time or 0.1 * tau),
                                                             3.0 * Ts)))
                           for k in needs)
    desc = (_(
            "{u_size} samples every {Ts:.4g} s ({u_size_Ts:.4g} s) around u0 = {u0:g}: ").format(
            u_size=u.size, Ts=Ts, u_size_Ts=u.size * Ts, u0=u0)
            + words + (_("; quantised for {board}").format(board=board.name) if board is not None else ""))
    return Experiment(t, u, float(Ts), needs, desc)
