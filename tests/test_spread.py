"""Unit-to-unit spread (labkit/virtual/spread.py): the shipped seed gives the handouts' benches,
any other seed another unit 5-15 % away, the same seed the same unit."""

from __future__ import annotations

import numpy as np
import pytest

from labkit import boardfiles, handouts
from labkit.virtual import spread


def test_the_shipped_seed_is_the_handouts_unit():
    assert set(spread.factors(spread.DEFAULT_SEED, "abc").values()) == {1.0}
    for key, plant in handouts.ALL.items():
        assert boardfiles.handout_board(key) == plant


@pytest.mark.parametrize("seed", [0, 1, 7, 2031, 123456789])
def test_other_seeds_move_every_parameter_5_to_15_percent(seed):
    k = spread.factors(seed, ["a", "b", "c", "d"], "bench")
    assert k == spread.factors(seed, ["a", "b", "c", "d"], "bench")      # reproducible
    assert k != spread.factors(seed, ["a", "b", "c", "d"], "other")      # benches independent
    for v in k.values():
        assert spread.LOW - 1e-12 <= max(v, 1 / v) - 1 <= spread.HIGH + 1e-12


def test_a_scaled_board_keeps_its_damping_and_form():
    import control as ct

    h = handouts.SEED002_SALLEN_KEY
    u = spread.scaled_plant(h, 1.1, 0.9, "test")
    wn0, z0 = ct.damp(h.tf(), doprint=False)[:2]
    wn1, z1 = ct.damp(u.tf(), doprint=False)[:2]
    assert np.allclose(z1, z0) and np.allclose(wn1, 0.9 * wn0)
    assert u.dc_gain == pytest.approx(1.1 * h.dc_gain, rel=1e-12)
    first = spread.scaled_plant(handouts.SEED001_MOTOR_FIRST_ORDER, 0.9, 1.2, "test")
    assert first.den[-1] == 1.0 and first.den[0] == pytest.approx(0.21 / 1.2)   # tau s + 1
    eq13 = spread.scaled_plant(handouts.SEED000_EQ13, 1.05, 1.1, "test")
    assert eq13.den[0] == 1.0 and eq13.y0 == pytest.approx(1.05 * handouts.SEED000_EQ13.y0)
    assert "test" in eq13.source


def test_two_seeds_give_two_boards(tmp_path):
    a = boardfiles.handout_board("seed000_eq13", 11)
    b = boardfiles.handout_board("seed000_eq13", 12)
    assert a != b and a != handouts.SEED000_EQ13
    assert "the unit of seed 11" in a.source
