"""Chapter 6's targets (labkit.design.rst_targets) and bench (labkit.rst_bench): the handout's
specifications give eq 13, other ones are converted exactly, a target the actuator cannot
follow moves to the nearest feasible one, and the record's levels keep the ADC unclipped."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from labkit import handouts, rst_bench
from labkit.design import rst_targets as rt
from labkit.design.rst import poly_from_poles, rst_place
from labkit.plant import IdentifiedPlant
from labkit.specs import SpecError
from labkit.ui.zplane import step_figures

TS = 50e-6


def _sk(K=2.45, wn=1632.99, zeta=0.13268):
    return IdentifiedPlant((K * wn**2,), (1.0, 2 * zeta * wn, wn**2), model="second",
                           source="test board")


def _AB(plant):
    return rst_bench.sampled(plant.tf(), TS)


def test_unit_rise_time_matches_a_fine_simulated_step():
    for zeta in (0.2, 0.5, 0.6901, 0.9):
        t = np.linspace(0, 30, 600001)
        y = control.step_response(control.tf([1], [1, 2 * zeta, 1]), T=t).outputs
        tr = t[np.argmax(y >= 0.9)] - t[np.argmax(y >= 0.1)]
        assert rt.unit_rise_time(zeta) == pytest.approx(tr, abs=1e-4)
    # errata 002-dmp: at the handout's zeta a 5 ms rise needs wn = 420.07 rad/s (fine grid)
    assert rt.unit_rise_time(0.6914) / 5e-3 == pytest.approx(420.07, rel=1e-3)
    with pytest.raises(SpecError):
        rt.unit_rise_time(1.0)


def test_the_handouts_specs_give_eq_13_and_others_are_exact():
    d = rt.desired_loop()
    assert (d.zeta, d.wn) == pytest.approx((596.3 / (2 * math.sqrt(185953)), math.sqrt(185953)))
    assert np.allclose(d.tf().den[0][0], rt.EQ13_DEN)
    assert np.allclose(d.pair(TS), [0.9851 + 0.0153j, 0.9851 - 0.0153j], atol=1e-4)  # eq 15
    e = rt.desired_loop(8e-3, 10.0)
    t = np.arange(0, 0.1, 1e-6)
    f = step_figures(t, np.squeeze(control.step_response(e.tf(), T=t).outputs), yfinal=1.0)
    assert f["rise_time"] == pytest.approx(8e-3, rel=1e-3)
    assert f["overshoot"] == pytest.approx(10.0, rel=1e-3)
    for bad in (dict(rise_time=0.0), dict(rise_time=-1e-3), dict(overshoot=0.0),
                dict(overshoot=100.0), dict(rise_time="fast"), dict(overshoot=True)):
        with pytest.raises(SpecError):
            rt.desired_loop(**bad)


def test_the_handouts_target_is_feasible_across_the_class():
    for K, wn, zeta in ((1.225, 816.5, 0.0664), (4.9, 3266.0, 0.7), (2.45, 1632.99, 0.13268),
                        (1.225, 3266.0, 0.7), (4.9, 816.5, 0.0664)):
        A, B = _AB(_sk(K, wn, zeta))
        c = rt.feasible_loop(A, B, TS)
        assert not c.moved and c.used == c.requested
        assert 0.0 <= c.u_lo <= c.u_hi <= 3.3
        assert "infeasible" not in c.summary()


def test_a_target_beyond_the_actuator_moves_to_the_nearest_feasible_one():
    A, B = _AB(_sk(1.225, 816.5, 0.0664))
    c = rt.feasible_loop(A, B, TS, rise_time=0.2e-3, overshoot=5.0)
    assert c.moved and c.used.rise_time > 0.2e-3
    assert c.used.overshoot == 5.0
    assert "infeasible on this board" in c.summary() and "nearest feasible" in c.summary()
    assert c.u_lo >= 0.0 and c.u_hi <= 3.3
    # nearest: 1 % faster than the moved target leaves the actuator's range
    faster = rt.feasible_loop(A, B, TS, rise_time=0.99 * c.used.rise_time, overshoot=5.0)
    assert faster.moved
    # the control range reported is that of the designs on the moved target
    d = rst_place(A, B, poly_from_poles(list(c.used.pair(TS)) + [0.1, 0.0]), Ts=TS)
    u = np.squeeze(control.step_response(control.tf(np.convolve(d.A, d.T), d.P, TS),
                                         T=np.arange(4000) * TS).outputs) * 0.5 + 0.5 / (
        np.sum(B) / np.sum(A))
    assert u.max() <= c.u_hi + 1e-9


def test_a_reference_the_actuator_cannot_hold_is_refused():
    A, B = _AB(_sk(0.1, 1632.99, 0.3))                # 1 V needs 10 V of control
    with pytest.raises(rt.TargetError, match="steady control"):
        rt.feasible_loop(A, B, TS)
    with pytest.raises(rt.TargetError, match="u_limits"):
        rt.feasible_loop(*_AB(_sk()), TS, u_limits=(3.3, 0.0))


def test_record_levels_keep_the_first_peak_inside_the_adc():
    assert rst_bench.record_levels(handouts.SEED002_SALLEN_KEY) == rst_bench.LEVELS
    hot = _sk(4.9, 1632.99, 0.0664)
    u0, u1 = rst_bench.record_levels(hot)
    mp = math.exp(-math.pi * 0.0664 / math.sqrt(1 - 0.0664**2))
    assert 4.9 * (u1 + (u1 - u0) * mp) <= 0.9 * 3.0 + 1e-9
    assert u1 / u0 == pytest.approx(3.0, rel=1e-2) and u0 > 0
    with pytest.raises(rst_bench.BenchError, match="DC gain"):
        rst_bench.record_levels(_sk(-1.0))


def test_identify_board_recovers_a_hot_board_within_1_percent():
    hot = _sk(4.9, 3266.0, 0.0664)
    m = rst_bench.identify_board(hot)
    assert max(np.max(m.record["y"]), 0) < 3.0                  # not clipped
    wn, zeta, K = m.pair()
    assert (wn, zeta, K) == pytest.approx((3266.0, 0.0664, 4.9), rel=0.01)
    again = rst_bench.identify_board(hot)
    assert np.array_equal(again.A, m.A) and np.array_equal(again.B, m.B)   # seeded
