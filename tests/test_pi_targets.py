"""Chapter 2's targets on a board (labkit.design.pi_targets): the handout's where the board
allows them, the nearest feasible ones where it does not, each with its reason."""

from __future__ import annotations

import numpy as np
import pytest
import control

from labkit.design import pid
from labkit.design.pi_targets import (amplifier_band, cancellation_target, chapter2_targets,
                                      holdable_level, matching_target, peak_u)
from labkit.ui.sliders.ch2 import pi_explorer_widget

H_K, H_TAU, ZETA = 1.2592, 0.21, 0.5912
BAND = amplifier_band(-15.0, 15.0)


def _inside(K, tau, Kp, Ti):
    lo, hi = peak_u(K, tau, Kp, Ti, 1e-3, 3.0, 5.0)
    return BAND[0] <= lo and hi <= BAND[1]


def test_handout_board_keeps_the_handout_targets():
    t = chapter2_targets(H_K, H_TAU, ZETA, 10.0, 2.0, 15.0)
    assert not t.moved
    assert (t.zeta, t.wn.used, t.ts.used, t.r_big.used) == (ZETA, 10.0, 2.0, 15.0)
    assert "as asked" in t.summary()


def test_peak_u_is_the_simulated_loop_s():
    d = pid.pi_matching(0.8, 0.35, ZETA, 10.0)
    Gd = control.c2d(control.tf([0.8], [0.35, 1.0]), 1e-3, "zoh")
    r = np.where(np.arange(6000) >= 1, 5.0, 3.0)
    run = pid.simulate_pid(Gd, d.Kp, d.Ti, Ts=1e-3, r=r, u0=3.0 / 0.8, bumpless=True)
    lo, hi = peak_u(0.8, 0.35, d.Kp, d.Ti, 1e-3, 3.0, 5.0)
    assert hi == pytest.approx(run.u.max(), rel=1e-6)
    assert lo == pytest.approx(run.u.min(), rel=1e-6)


def test_a_spec_slower_than_the_open_loop_moves_wn_up():
    tau = 0.011                                  # 2 zeta wn tau = 0.13 at the handout's wn
    t = matching_target(1.26, tau, ZETA, 10.0)
    assert t.moved and t.used > t.asked
    assert "slower than the open loop" in t.reason
    d = pid.pi_matching(1.26, tau, ZETA, t.used)
    assert 1.26 * d.Kp >= 0.1 - 1e-9
    assert 1.26 * pid.pi_matching(1.26, tau, ZETA, t.used * 0.99).Kp < 0.1   # the nearest


def test_a_target_beyond_the_amplifier_moves_wn_down_to_the_fastest_inside():
    K, tau = 0.5 * H_K, 2.0 * H_TAU             # a corner of chapter 2's class
    t = matching_target(K, tau, ZETA, 10.0)
    assert t.moved and t.used < 10.0 and "beyond the amplifier" in t.reason
    d = pid.pi_matching(K, tau, ZETA, t.used)
    assert _inside(K, tau, d.Kp, d.Ti)
    d_up = pid.pi_matching(K, tau, ZETA, t.used * 1.01)
    assert not _inside(K, tau, d_up.Kp, d_up.Ti)


def test_the_device_run_s_start_from_rest_counts_too():
    # on the handout's board a fast wn clamps first in the start from rest (0 -> 3 V)
    t = matching_target(H_K, H_TAU, ZETA, 100.0)
    assert t.moved and "the 0 -> 3 step" in t.reason
    d = pid.pi_matching(H_K, H_TAU, ZETA, t.used)
    lo, hi = peak_u(H_K, H_TAU, d.Kp, d.Ti, 1e-3, 0.0, 3.0)
    assert BAND[0] <= lo and hi <= BAND[1]
    # without the start (start=None) only the 3 -> 5 V step limits it: a faster wn
    assert matching_target(H_K, H_TAU, ZETA, 100.0, start=None).used > t.used


def test_cancellation_settling_time_moves_up_when_its_kick_clamps():
    K, tau = 0.5 * H_K, 2.0 * H_TAU
    assert not cancellation_target(K, tau, 2.0).moved
    t = cancellation_target(K, tau, 0.4, start=None)
    assert t.moved and t.used > 0.4
    assert _inside(K, tau, 4 * tau / (K * t.used), tau)
    assert not _inside(K, tau, 4 * tau / (K * t.used * 0.99), tau)


def test_windup_level_is_one_the_amplifier_holds():
    K = 0.5 * H_K
    t = holdable_level(K, 15.0)
    assert t.moved and t.used < 15.0
    assert BAND[1] * 0.99 <= t.used / K <= BAND[1]
    assert not holdable_level(H_K, 15.0).moved
    assert holdable_level(K, -15.0).used == -t.used


def test_impossible_steps_and_bad_limits_are_refused():
    with pytest.raises(pid.DesignError, match="outside the amplifier"):
        matching_target(0.2, 0.2, ZETA, 10.0)      # 5 V of output needs 25 V
    with pytest.raises(pid.DesignError, match="outside the amplifier"):
        cancellation_target(0.2, 0.2, 2.0)
    with pytest.raises(pid.DesignError, match="umin must be < umax"):
        amplifier_band(15.0, -15.0)
    with pytest.raises(pid.DesignError, match="margin"):
        amplifier_band(-15.0, 15.0, margin=0.6)
    with pytest.raises(pid.DesignError, match="wn must be a positive"):
        matching_target(H_K, H_TAU, ZETA, -1.0)


def test_panel_follows_the_board():
    panel = pi_explorer_widget(zeta=ZETA, wn=4.0, K=0.7, tau=0.4, ylabel="y [V]")
    assert panel.controls["wn"].min == 4.0 and panel.renders == 1 and panel.error == ""
