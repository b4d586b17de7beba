"""Chapter 7: where simulation and measurement disagree (the discrepancy workflow).

>>> from labkit.discrepancy import diagnose, NominalModel
>>> d = diagnose(NominalModel([1.0], [0.5, 1.0]), t, u, y)    # doctest: +SKIP
>>> d.effect, d.params, d.gap_before, d.gap_after; print(d.explanation); d.plot()
>>> d.indistinguishable, d.next_experiment; exp = d.experiment(board=F28335)  # doctest: +SKIP

- :mod:`~labkit.discrepancy.effects`: the library of physical augmentations
- :mod:`~labkit.discrepancy.simulate`: nominal and augmented models, fast simulation
- :mod:`~labkit.discrepancy.workflow`: ``diagnose()`` and its criterion
- :mod:`~labkit.discrepancy.report`: localisation, plain-language report, figure
- :mod:`~labkit.discrepancy.linear`: re-fitting the nominal's poles and zeros
- :mod:`~labkit.discrepancy.experiment`: the next experiment that separates tied candidates
- :mod:`~labkit.discrepancy.battery`: the seeded battery of records with hidden effects
- :mod:`~labkit.discrepancy.independent`: the physics battery, written without the fitting code
"""

from labkit.discrepancy.effects import EFFECT_NAMES, LIBRARY
from labkit.discrepancy.experiment import Experiment, separating_input
from labkit.discrepancy.simulate import AugmentedModel, DiscrepancyError, NominalModel, TimeBase
from labkit.discrepancy.workflow import (Diagnosis, diagnose, first_order_model, noise_estimate,
                                         noise_floor, whiteness)

__all__ = ["EFFECT_NAMES", "LIBRARY", "AugmentedModel", "DiscrepancyError", "NominalModel",
           "TimeBase", "Diagnosis", "diagnose", "first_order_model", "noise_floor",
           "noise_estimate", "whiteness", "Experiment", "separating_input"]
