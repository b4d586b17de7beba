"""nbval runs of the notebooks: notebooks that read the real captures in ../shared/data/real
recorded their outputs with that data present. Where it is absent (a student's laptop) they
are skipped with the reason, as tests/conftest.py does for the unit tests; under CI (``CI``
set) the data must be there, so they run and fail loudly if it is not."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from labkit.io.paths import real_data_dir


#: Notebooks whose outputs come from the real captures (directly or through
#: labkit.discrepancy.cases); the others run everywhere.
REAL_DATA_NOTEBOOKS = {
    "01_plant_identification.ipynb",
    "02b_thermal_adaptive.ipynb",
    "07_model_discrepancy.ipynb",
}


def pytest_collection_modifyitems(config, items):
    if real_data_dir() is not None or os.environ.get("CI"):
        return
    for item in items:
        name = Path(str(item.fspath)).name
        if name in REAL_DATA_NOTEBOOKS:
            item.add_marker(pytest.mark.skip(
                reason=f"{name} reads ../shared/data/real, which is not on this machine "
                       "(its stored outputs were made with it)"))
