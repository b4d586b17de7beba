"""Unit-to-unit spread: every bench built with a seed other than the shipped one is another
unit of the same kind, its physical parameters a few percent away from the handout's.

A class regenerates its data with its own seed (``python -m labkit data regenerate --seed N``)
and ``course release --roster`` gives each student a seed of their own; with only the noise
reseeded, every student would find the same numbers (a class seed moved chapter 2b's gain by
0.25 %), so answers copied from a neighbour or from the committed notebooks would pass. Here
each named parameter gets a factor ``1 +/- U(low, high)`` (5-15 % by default, never closer to
1 than ``low``, so two units differ by more than the checks' tolerances), drawn from the seed;
the shipped seed :data:`DEFAULT_SEED` gives factor 1 everywhere, so ``data/`` stays the
handouts' benches. The spread stays far inside every chapter's board class (0.5x-2x).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from labkit.plant import IdentifiedPlant

#: the seed of the shipped data/ (the handouts' nominal benches)
DEFAULT_SEED = 2019
#: the spread of a unit's parameters: |factor - 1| is drawn uniformly in this range
LOW, HIGH = 0.05, 0.15


def factors(seed: int, names, what: str = "") -> dict[str, float]:
    """One factor per name for the unit of ``seed`` (``what`` keeps benches independent:
    the motor's Ra factor is not the heater's k factor)."""
    names = list(names)
    if int(seed) == DEFAULT_SEED:
        return {n: 1.0 for n in names}
    salt = int.from_bytes(what.encode("utf-8")[:8].ljust(8, b"\0"), "little")
    rng = np.random.default_rng([int(seed) & 0xFFFFFFFF, salt])
    out = {}
    for n in names:
        size = rng.uniform(LOW, HIGH)
        out[n] = float(1.0 + size if rng.random() < 0.5 else 1.0 / (1.0 + size))
    return out


def scaled_plant(plant: IdentifiedPlant, gain: float, speed: float, note: str) -> IdentifiedPlant:
    """``plant`` with its DC gain times ``gain`` and its time scale divided by ``speed``
    (every pole and zero times ``speed``, the delay over ``speed``; the damping is kept).
    ``y0`` moves with the gain, so the board's rest point stays y0 = K u0 when it was."""
    num, den = np.asarray(plant.num, float), np.asarray(plant.den, float)

    def stretch(p):
        n = p.size - 1
        return p / speed ** np.arange(n, -1, -1)

    num_s, den_s = stretch(num), stretch(den)   # s -> s/speed keeps the DC gain
    # keep the handout's normalisation: the coefficient that was 1 stays 1 (monic, or the
    # time-constant form tau s + 1)
    ones = np.flatnonzero(den == 1.0)
    norm = den_s[ones[0]] if ones.size else den_s[0]
    return replace(plant, num=tuple(gain * num_s / norm), den=tuple(den_s / norm),
                   y0=plant.y0 * gain, delay=plant.delay / speed,
                   source=f"{plant.source}; {note}")
