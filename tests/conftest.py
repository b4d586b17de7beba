"""Shared fixtures.

``real_data`` points at ../shared/data/real. Tests that need it skip when it is absent,
except under CI (``CI`` set), where its absence is a failure: CI must exercise them.
"""

from __future__ import annotations

import os

import pytest

from labkit.io.paths import real_data_dir


def _need_real(sub: str | None = None):
    root = real_data_dir()
    path = root / sub if (root is not None and sub) else root
    if path is None or not path.exists():
        msg = f"real data not found ({sub or 'shared/data/real'})"
        if os.environ.get("CI"):
            pytest.fail(msg + " and CI is set: the real-data tests must run in CI")
        pytest.skip(msg)
    return path


@pytest.fixture
def real_data():
    """Path of ../shared/data/real (skip, or fail under CI, when absent)."""
    return _need_real()


@pytest.fixture
def sct2_data():
    """Path of the seed-000 oscilloscope captures."""
    return _need_real("sct2_projeto1")


@pytest.fixture
def tclab_csv():
    """Path of the real TCLab step test."""
    return _need_real("tclab/tclab_step_test.csv")
