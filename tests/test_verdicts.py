"""Residuals that should be zero print as verdicts, real differences print their value."""

import math

import numpy as np
import pytest

from labkit.verdicts import agrees, below, fmt_tol, largest


def test_round_off_prints_the_tolerance_not_the_digits():
    # the same residual on two machines (2.2e-16 here, 5.6e-16 there) prints the same
    assert below(2.2e-16, 1e-12) == below(5.6e-16, 1e-12) == "< 1e-12"
    assert agrees(np.array([3e-14, -8e-14]), 1e-9) == "agrees to better than 1e-9"
    assert below([np.zeros(3), np.full((2, 2), 1e-13)], 1e-12) == "< 1e-12"   # ragged parts


def test_a_real_difference_prints_its_value():
    assert below(3.2e-5, 1e-9) == "3.2e-05 (more than 1e-9)"
    assert agrees([0.0, -0.02], 1e-9) == "differs by 2.0e-02 (more than 1e-9)"
    assert "nan" in below(np.array([0.0, np.nan]), 1e-9)        # never a silent pass
    assert math.isnan(largest([1.0, np.inf]))


def test_tolerances_print_short_and_must_be_positive():
    assert [fmt_tol(t) for t in (1e-9, 1e-12, 2.5e-3, 1.0)] == ["1e-9", "1e-12", "2.5e-3", "1e0"]
    for bad in (0.0, -1e-9, float("nan"), "1e-9"):
        with pytest.raises(ValueError, match="tolerance"):
            fmt_tol(bad)
