"""Shared fixtures: the real captures shipped in ``data/real/`` (``$LABKIT_REAL_DATA``
overrides the folder). They are part of the repository, so these fixtures never skip: a
missing file is an error naming it."""

from __future__ import annotations

import os

import pytest

# The tests read labkit's English messages, whatever the machine's locale (the pt_BR edition's
# notebooks choose their language in their first cell; tests of Portuguese set it themselves).
os.environ["LABKIT_LANG"] = "en"

from labkit.io.paths import real_data_dir, real_data_path


@pytest.fixture
def real_data():
    """Path of the real-capture folder (``data/real``)."""
    return real_data_dir()


@pytest.fixture
def sct2_data():
    """Path of the seed-000 oscilloscope captures."""
    return real_data_path("sct2_projeto1")


@pytest.fixture
def tclab_csv():
    """Path of the real TCLab step test."""
    return real_data_path("tclab", "tclab_step_test.csv")
