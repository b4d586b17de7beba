"""Discrete robust tracking with an observer (seed 001 ch. 5, PROTOCOL.md section 3 SS)."""

from __future__ import annotations

import numpy as np
import pytest

control = pytest.importorskip("control")

from labkit import LabkitError
from labkit.design import observer_gain, robust_tracking, state_feedback
from labkit.design.statefeedback import (StateFeedbackError, UncontrollableError,
                                         UnobservableError, check_controllable,
                                         check_observable, integral_augment, motor_model,
                                         simulate_ss)

TS = 1e-3
# handout-like motor (eq 4.18): Ra, La, J, f, Kg, Ka, Kt
MOTOR = dict(Ra=2.0, La=0.05, J=0.01, f=0.002, Kg=0.5, Ka=0.5, Kt=0.05)
CTRL = [0.95, 0.93 + 0.04j, 0.93 - 0.04j]
OBS = [0.6, 0.5]


@pytest.fixture(scope="module")
def plant():
    md = control.c2d(motor_model(**MOTOR), TS, "zoh")
    return md.A, md.B[:, 0], md.C[0], md.B[:, 1]


@pytest.fixture(scope="module")
def design(plant):
    Ad, Bd, Cd, _ = plant
    return robust_tracking(Ad, Bd, Cd, CTRL, OBS, Ts=TS)


def test_motor_model_is_eq_418():
    m = motor_model(**MOTOR)
    p = MOTOR
    np.testing.assert_allclose(m.A, [[-p["Ra"] / p["La"], -p["Kg"] / (p["Kt"] * p["La"])],
                                     [p["Ka"] * p["Kt"] / p["J"], -p["f"] / p["J"]]])
    np.testing.assert_allclose(m.B[:, 0], [1 / p["La"], 0])
    # steady state: vt/va = Kt Ka / (Ra f + Ka Kg)
    dc = control.dcgain(m)[0, 0]
    assert dc == pytest.approx(p["Kt"] * p["Ka"] / (p["Ra"] * p["f"] + p["Ka"] * p["Kg"]))
    with pytest.raises(StateFeedbackError, match="La"):
        motor_model(**{**MOTOR, "La": 0.0})


def test_gains_place_the_poles(design, plant):
    Ad, Bd, Cd, _ = plant
    Aa, Ba = integral_augment(Ad, Bd, Cd)
    Ka = np.r_[design.K, -design.ki]
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(Aa - np.outer(Ba, Ka))),
                               np.sort_complex(CTRL), atol=1e-9)
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(Ad - np.outer(design.L, Cd))),
                               np.sort_complex(OBS), atol=1e-9)
    # state feedback alone, by place and by acker, agree
    K1 = state_feedback(Ad, Bd, [0.9, 0.8], method="place")
    K2 = state_feedback(Ad, Bd, [0.9, 0.8], method="acker")
    np.testing.assert_allclose(K1, K2, rtol=1e-8)
    L2 = observer_gain(Ad, Cd, OBS)
    np.testing.assert_allclose(L2, design.L, rtol=1e-9)
    # repeated poles: auto falls back to acker, place refuses with a clear message
    K3 = state_feedback(Ad, Bd, [0.8, 0.8])
    np.testing.assert_allclose(np.linalg.eigvals(Ad - np.outer(Bd, K3)), [0.8, 0.8], atol=1e-6)
    with pytest.raises(StateFeedbackError, match="acker"):
        state_feedback(Ad, Bd, [0.8, 0.8], method="place")


def test_separation_principle(design):
    eig = design.closed_loop_eigs()
    assert eig.size == 5
    assert design.separation_error() < 1e-9
    # and it is not trivially block-diagonal in these coordinates: the xh rows couple to x
    M = design.closed_loop_matrix()
    assert np.max(np.abs(M[3:, :2])) > 0.1


def test_closed_loop_tracks_and_u_starts_at_zero(design):
    cl = design.closed_loop()
    assert cl.dt == TS
    assert control.dcgain(cl)[0] == pytest.approx(1.0, abs=1e-9)     # integral action
    resp = control.step_response(cl, T=np.arange(0, 0.4, TS))
    y = resp.outputs[0, 0]
    sim = simulate_ss(design, np.ones(y.size))
    np.testing.assert_allclose(sim["y"], y, atol=1e-9)     # simulate_ss = linear model


def test_observer_error_converges_as_designed(design):
    x0 = np.array([0.5, -0.2])
    sim = simulate_ss(design, np.zeros(40), x0=x0)
    e = sim["x"] - sim["xh"]
    Ao = design.Ad - np.outer(design.L, design.Cd)
    for k in (1, 5, 20):        # e(k+1) = (Ad - L Cd) e(k), whatever the control does
        np.testing.assert_allclose(e[k], np.linalg.matrix_power(Ao, k) @ x0, atol=1e-12)
    # asymptotic decay rate = the slowest observer pole, 0.6 per sample
    rate = (np.linalg.norm(e[30]) / np.linalg.norm(e[20])) ** (1 / 10)
    assert rate == pytest.approx(0.6, abs=0.01)


def test_load_torque_step_rejected_with_saturation(design, plant):
    Ad, Bd, Cd, Ed = plant
    N = 2000
    r = np.full(N, 0.5)
    td = np.where(np.arange(N) >= 1000, 0.05, 0.0)
    sim = simulate_ss(design, r, plant=(Ad, Bd, Cd, Ed), dist=td, u_limits=(-15.0, 15.0))
    assert abs(sim["y"][999] - 0.5) < 1e-4
    assert sim["y"][1000:1200].min() < 0.5 - 1e-3          # the load step pulls y down
    assert abs(sim["y"][-1] - 0.5) < 1e-4                   # integral action removes it
    assert sim["u"][-1] > sim["u"][999]                     # by more armature voltage
    # a step the clamp allows to reach (DC gain ~0.098: u = 3 V gives 0.295 V) saturates
    # the loop; the conditional integrator holds z while u is clamped
    rr = np.full(N, 0.25)
    sat = simulate_ss(design, rr, u_limits=(-3.0, 3.0))
    assert sat["u"].max() == pytest.approx(3.0)
    assert sat["y"][-1] == pytest.approx(0.25, abs=1e-4)
    lin = simulate_ss(design, rr)
    assert lin["u"].max() > 3.0
    # without anti-windup the integrator winds up further and the overshoot grows
    wound = simulate_ss(design, rr, u_limits=(-3.0, 3.0), anti_windup="none")
    assert np.max(np.abs(wound["z"])) > np.max(np.abs(sat["z"]))
    assert wound["y"].max() > 1.1 * 0.25 and sat["y"].max() < 1.01 * 0.25


def test_uncontrollable_unobservable_errors():
    A = np.diag([0.5, 0.8])
    B = np.array([1.0, 0.0])
    C = np.array([1.0, 0.0])
    with pytest.raises(UncontrollableError, match=r"uncontrollable mode\(s\) at 0\.8"):
        check_controllable(A, B)
    with pytest.raises(UnobservableError, match=r"unobservable mode\(s\) at 0\.8"):
        check_observable(A, C)
    with pytest.raises(UncontrollableError):
        robust_tracking(A, B, [1.0, 1.0], [0.5, 0.5, 0.5], [0.1, 0.1])
    with pytest.raises(UnobservableError):
        robust_tracking(A, [1.0, 1.0], C, [0.5, 0.5, 0.5], [0.1, 0.1])
    assert issubclass(UncontrollableError, LabkitError)


def test_zero_at_one_blocks_integral_action():
    # y(k) = x1(k) - x2(k) with x1 = x2 dynamics ... a plant with numerator (z - 1)
    G = control.tf([1, -1], [1, -1.5, 0.56], 0.1)
    s = control.ss(G)
    with pytest.raises(UncontrollableError, match="zero at z = 1"):
        robust_tracking(s.A, s.B[:, 0], s.C[0], [0.5, 0.5, 0.5], [0.1, 0.2])


def test_bad_pole_counts(plant):
    Ad, Bd, Cd, _ = plant
    with pytest.raises(StateFeedbackError, match="n \\+ 1 = 3"):
        robust_tracking(Ad, Bd, Cd, [0.9, 0.8], OBS)
    with pytest.raises(StateFeedbackError, match="conjugate"):
        robust_tracking(Ad, Bd, Cd, [0.9, 0.8 + 0.1j, 0.8 + 0.1j], OBS)
    with pytest.raises(StateFeedbackError, match="shape"):
        robust_tracking(np.ones((2, 3)), Bd, Cd, CTRL, OBS)


def test_bad_pole_values_and_initial_states(plant, design):
    Ad, Bd, Cd, _ = plant
    # s-plane poles given to the discrete design: named, with the z = exp(s Ts) hint
    with pytest.raises(StateFeedbackError, match="ctrl_poles .* unit circle.*exp"):
        robust_tracking(Ad, Bd, Cd, [-30.0, -40.0, -50.0], OBS)
    with pytest.raises(StateFeedbackError, match="obs_poles .* unit circle"):
        robust_tracking(Ad, Bd, Cd, CTRL, [1.0, 0.5])
    with pytest.raises(StateFeedbackError, match="obs_poles must be finite"):
        robust_tracking(Ad, Bd, Cd, CTRL, [np.nan, 0.5])
    with pytest.raises(StateFeedbackError, match="ctrl_poles must be a sequence"):
        robust_tracking(Ad, Bd, Cd, "fast", OBS)
    with pytest.raises(StateFeedbackError, match="poles must be"):
        state_feedback(Ad, Bd, [None, 0.5])
    with pytest.raises(StateFeedbackError, match="x0 must have 2 entries"):
        simulate_ss(design, np.ones(5), x0=[0.0, 1.0, 2.0])
    with pytest.raises(StateFeedbackError, match="xh0 must have 2 entries"):
        simulate_ss(design, np.ones(5), xh0=[0.0])


def test_protocol_anti_windup_works_for_both_signs_of_ki():
    """PROTOCOL.md's rule, hold when (v - u) ki (r - y) > 0, works for either sign of ki.
    The textbook rule without ki assumes ki > 0: with an inverting actuator (ki < 0) it
    holds the integrator exactly when it should unwind and the loop latches in saturation;
    with ki > 0 the two rules agree."""
    md = control.c2d(motor_model(**MOTOR), TS, "zoh")
    A, B, C = md.A, md.B[:, 0], md.C[0]
    rr = np.full(2000, 0.25)
    for sign in (+1.0, -1.0):
        d = robust_tracking(A, sign * B, C, CTRL, OBS, Ts=TS)
        assert np.sign(d.ki) == sign
        lim = (-3.0, 3.0)
        naive = simulate_ss(d, rr, u_limits=lim, anti_windup="unsigned")
        signed = simulate_ss(d, rr, u_limits=lim, anti_windup="protocol")
        none = simulate_ss(d, rr, u_limits=lim, anti_windup="none")
        assert signed["y"].max() < 1.01 * 0.25 < none["y"].max()
        assert signed["y"][-1] == pytest.approx(0.25, abs=1e-4)
        if sign > 0:
            np.testing.assert_allclose(naive["y"], signed["y"])
        else:                     # latch-up: y stays at the clamped value 0.295 V
            assert abs(naive["u"][-1]) == pytest.approx(3.0)
            assert naive["y"][-1] > 0.29
    with pytest.raises(StateFeedbackError, match="anti_windup"):
        simulate_ss(d, rr, anti_windup="maybe")


def test_third_order_plant_and_firmware_controller():
    """n = 3 (the firmware holds up to 4 states): 4 controller + 3 observer poles, separation,
    and the float32 SS of labkit.controllers reproduces simulate_ss."""
    from labkit.controllers import SS, run
    G = control.tf([2.0], [1, 3, 3, 1])
    s = control.c2d(control.ss(G), 0.05)
    d = robust_tracking(s.A, s.B[:, 0], s.C[0], [0.9, 0.85 + 0.1j, 0.85 - 0.1j, 0.8],
                        [0.3, 0.2, 0.1], Ts=0.05)
    assert d.separation_error() < 1e-8
    c = d.to_controller(umin=-5.0, umax=5.0)
    assert isinstance(c, SS) and c.n == 3
    assert c.Ts == 0.05 and c.transfer().dt == 0.05
    # C(z) = -U/Y closes the same loop: the plant's closed loop with it has the design's
    # controller + observer poles (separation)
    T = control.feedback(control.tf(s) * d.transfer(), 1)
    want = np.sort_complex(np.r_[d.ctrl_poles, d.obs_poles])
    got = np.sort_complex(control.minreal(T, 1e-6, verbose=False).poles())
    assert got.size == want.size
    np.testing.assert_allclose(np.poly(got), np.poly(want), atol=1e-5)
    sim = simulate_ss(d, np.ones(300), u_limits=(-5.0, 5.0))
    assert sim["y"][-1] == pytest.approx(1.0, abs=1e-6)
    u32 = run(c, np.ones(300), sim["y"])
    # float32 rounding of large gains (fast observer): agreement to 1e-4 of the u range
    np.testing.assert_allclose(u32, sim["u"], atol=1e-3)
