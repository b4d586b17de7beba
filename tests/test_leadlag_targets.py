"""The nearest feasible design target of chapter 4 (labkit.design.leadlag.feasible_target)."""

from __future__ import annotations

import numpy as np
import pytest

import control as ct

from labkit import handouts, specs
from labkit.design.leadlag import LeadLagError, check_target, feasible_target, leadlag_cancel

TS = 1e-3
ZETA, TS_D = 0.625736, 24.7579e-3          # seed 000's design point (errata 000-poles)
WN = specs.wn_from_settling_time(TS_D, ZETA)
PWM = (0.0, 3.3)                            # the F28335's PWM range


def _board(k, w, z, p3):
    """A third-order board: DC gain k, a complex pair (w, z) and a real pole at -p3."""
    den = np.polymul([1.0, 2 * z * w, w**2], [1.0, p3])
    return ct.c2d(ct.tf([k * w**2 * p3], den), TS, "zoh")


def test_the_handouts_target_is_feasible_on_the_handouts_board_and_kept():
    Gz = ct.c2d(handouts.SEED000_EQ13.tf("G"), TS, "zoh")
    t = feasible_target(Gz, ZETA, WN, u_limits=PWM)
    assert not t.moved and t.reason == "" and t.wn == WN
    assert abs(t.p - specs.z_poles(ZETA, WN, TS)) < 1e-12
    assert abs(t.design.K - leadlag_cancel(Gz, t.p).K) < 1e-12
    # the seed's 0.5 V step asks 1 + 0.5 K at the first sample, inside 0..3.3 V
    assert abs(t.u_range[1] - (1.0 + 0.5 * t.design.K)) < 1e-9
    assert "feasible" in t.summary() and "INFEASIBLE" not in t.summary()


def test_beyond_the_actuator_the_pole_moves_to_the_boundary_and_says_why():
    Gz = _board(0.66, 0.74 * 108.6, 0.44, 650.0)        # slow and low gain: K would be large
    d, reason, u = check_target(Gz, ZETA, WN, u_limits=PWM)
    assert d is not None and "beyond" in reason and u[1] > PWM[1]
    t = feasible_target(Gz, ZETA, WN, u_limits=PWM)
    assert t.moved and t.reason == reason and t.zeta == ZETA and t.wn < WN
    assert t.u_range[1] <= PWM[1] and t.u_range[0] >= PWM[0]
    # the boundary: a little faster than the new target is infeasible again
    assert check_target(Gz, ZETA, t.wn * 1.001, u_limits=PWM)[1]
    assert abs(t.u_range[1] - PWM[1]) < 1e-3
    text = t.summary()
    assert "INFEASIBLE" in text and f"{t.wn:.2f} rad/s" in text and "goes on" in text


def test_no_design_or_an_unstable_one_is_infeasible():
    Gz = _board(0.65, 1.64 * 108.6, 0.26, 0.76 * 614.0)
    d, reason, _ = check_target(Gz, ZETA, 2 * WN, u_limits=(-100.0, 100.0))
    assert d is None and "no lead-lag" in reason and "angle condition" in reason
    Gz = _board(1.0, 108.6, 0.5, 614.0)
    p_far = 0.2 + 0.9j                     # reachable, but the third pole leaves the circle
    zeta = -np.log(abs(p_far)) / abs(np.log(p_far))
    d, reason, _ = check_target(Gz, zeta, abs(np.log(p_far)) / TS, u_limits=(-100.0, 100.0))
    assert d is not None and "UNSTABLE" in reason


def test_nothing_feasible_raises_and_bad_arguments_are_refused():
    Gz = _board(1.0, 108.6, 0.5, 614.0)
    with pytest.raises(LeadLagError, match="no feasible pole"):
        feasible_target(Gz, ZETA, WN, u_limits=(0.0, 1.2))   # 1.5 V needs u = 1.5 V
    with pytest.raises(LeadLagError, match="zeta"):
        feasible_target(Gz, 1.2, WN, u_limits=PWM)
    with pytest.raises(LeadLagError, match="umin < umax"):
        check_target(Gz, ZETA, WN, u_limits=(3.3, 0.0))
