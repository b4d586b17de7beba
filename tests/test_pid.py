"""Discrete PID of seed 001 (eqs 3.19, 3.21, 3.22, 3.23) and the PI designs (seeds 001, 003)."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest

from labkit import LabkitError
from labkit.design import pid
from labkit.ui.sliders.ch2 import pi_explorer_widget

CASES = [  # Kp, Ti, Td, N, h
    (1.3, 0.07, 0.01, 10.0, 1e-3),
    (1.1776, 0.07061, 0.02, 8.0, 1e-3),
    (4.2433, 336.77, 20.0, 10.0, 1.0),
    (0.5, 2.0, 0.3, 20.0, 0.05),
]


def _c2d(sys, h):
    d = control.c2d(sys, h, "tustin")
    num = np.atleast_1d(np.squeeze(d.num[0][0]))
    den = np.atleast_1d(np.squeeze(d.den[0][0]))
    return num / den[0], den / den[0]


def _close(a, b, tol=1e-12):
    a, b = np.asarray(a, float), np.asarray(b, float)
    scale = max(1.0, float(np.max(np.abs(b))))
    assert a.shape == b.shape and np.max(np.abs(a - b)) <= tol * scale, (a, b)


@pytest.mark.parametrize("Kp,Ti,Td,N,h", CASES)
def test_pi_tustin_is_c2d_tustin(Kp, Ti, Td, N, h):
    b, a = pid.pi_tustin(Kp, Ti, h)
    _close(b, [Kp * (2 * Ti + h) / (2 * Ti), Kp * (h - 2 * Ti) / (2 * Ti)])   # eq 3.22
    _close(a, [1.0, -1.0])
    ce, _ = pid.pid_continuous(Kp, Ti)
    num, den = _c2d(ce, h)
    _close(b, num)
    _close(a, den)


@pytest.mark.parametrize("Kp,Ti,Td,N,h", CASES)
def test_pid_single_equation_is_c2d_of_eq_3_7(Kp, Ti, Td, N, h):
    law = pid.pid_tustin(Kp, Ti, Td, N, h)
    ce, cy = pid.pid_continuous(Kp, Ti, Td, N)
    ne, de = _c2d(ce, h)          # (b0 + b1 z^-1)/(1 - z^-1)
    ny, dy = _c2d(cy, h)          # derivative part, eq 3.17
    # common denominator (1 - z^-1)(1 - ad z^-1) of eq 3.21
    _close(law.a, np.polymul(de, dy))
    _close(law.b_e, np.polymul(ne, dy))
    _close(law.b_y, np.polymul(ny, de))
    # the errata's e(t_k) coefficient, not the handout's Kp/(2Ti)(2Ti+h)/(2Td+Nh)
    assert law.b_e[0] == pytest.approx(Kp * (2 * Ti + h) / (2 * Ti), rel=1e-14)
    assert law.b_y[0] == pytest.approx(-2 * Kp * Td * N / (2 * Td + N * h), rel=1e-14)


@pytest.mark.parametrize("Kp,Ti,Td,N,h", CASES)
def test_three_part_form_equals_single_equation(Kp, Ti, Td, N, h):
    c = pid.pid_three_part(Kp, Ti, Td, N, h)
    _, cy = pid.pid_continuous(Kp, Ti, Td, N)
    ny, dy = _c2d(cy, h)                          # eq 3.17 / 3.18
    _close([1.0, -c.ad], dy)
    _close([-c.bd, c.bd], ny)
    rng = np.random.default_rng(1)
    e, y = rng.normal(size=200), rng.normal(size=200)
    # eq 3.19 a-d from zero initial conditions (y(t_-1) = 0, like the z-transform)
    ui = ud = e1 = y1 = 0.0
    u = np.empty(200)
    for k in range(200):
        ui = ui + c.ki * (e[k] + e1)
        ud = c.ad * ud - c.bd * (y[k] - y1)
        u[k] = c.kp * e[k] + ui + ud
        e1, y1 = e[k], y[k]
    np.testing.assert_allclose(u, pid.pid_tustin(Kp, Ti, Td, N, h).step(e, y), rtol=0,
                               atol=1e-9 * max(1.0, np.max(np.abs(u))))


@pytest.mark.parametrize("Kp,Ti,Td,N,h", CASES)
def test_pd_tustin_corrected_sign(Kp, Ti, Td, N, h):
    law = pid.pd_tustin(Kp, Td, N, h)
    ce, cy = pid.pid_continuous(Kp, math.inf, Td, N)
    ny, dy = _c2d(cy, h)
    _close(law.a, dy)
    _close(law.b_e, Kp * dy)
    _close(law.b_y, ny)
    assert law.b_y[0] < 0          # errata: the derivative acts on -y


def test_pi_matching_seed003():
    d1 = pid.pi_matching(1.0, 189.0, 3.5, 0.02, target="eq4")
    assert d1.Kp == pytest.approx(25.46, abs=1e-9)
    assert d1.ki == pytest.approx(0.0029693, abs=1e-7)     # 0.00296936
    d6 = pid.pi_matching(6.0, 189.0, 3.5, 0.02, target="eq4")
    assert d6.Kp == pytest.approx(4.2433, abs=5e-5)
    assert d6.ki == pytest.approx(0.0029693, abs=1e-7)
    # without the delay: real poles, no overshoot (seed 003 fig. 5)
    assert d6.true_overshoot == pytest.approx(0.0, abs=1e-9)
    assert np.all(np.abs(np.imag(control.poles(d6.closed_loop))) < 1e-12)


def test_pi_matching_seed001_true_overshoot():
    # the handout gives the specs (PO 10 %, ts 2 s) and no wn: wn = 10 rad/s is the kit's
    # choice (docs/errata.md, "the kit's choices"); with it, exactly Kp = 1.48304/1.2592
    # = 1.17776 and Ti = 0.070621 s (the handout prints no Kp or Ti here)
    d = pid.pi_matching(1.2592, 0.21, 0.5912, 10.0)
    assert d.Kp == pytest.approx(1.48304 / 1.2592, rel=1e-12)
    assert d.Kp == pytest.approx(1.17776, abs=5e-6)
    assert d.Ti == pytest.approx(0.070621, abs=5e-7)
    assert d.Ti == pytest.approx(1.2592 * d.Kp / (0.21 * 100), rel=1e-14)
    assert d.target_overshoot == pytest.approx(10.0, abs=0.01)   # what (3.27) promises
    assert d.true_overshoot == pytest.approx(14.37, abs=0.01)    # the zero at -1/Ti


def test_pi_cancellation():
    d = pid.pi_cancellation(1.2592, 0.21, 2.0)
    assert d.Ti == 0.21
    assert d.Kp == pytest.approx(0.3335, abs=1e-4)
    assert d.true_overshoot == pytest.approx(0.0, abs=1e-9)
    assert d.settling_time == pytest.approx(1.96, abs=0.005)
    assert d.settling_time == pytest.approx(math.log(50) * 0.5, rel=1e-4)


def test_zoh_first_order_example_4_1():
    phi, gamma = pid.zoh_first_order(1.2592, 0.21, 1e-3)
    assert phi == pytest.approx(0.9952494, abs=5e-8)
    assert gamma == pytest.approx(0.0059819, abs=5e-8)
    d = control.c2d(control.tf([1.2592], [0.21, 1]), 1e-3, "zoh")
    assert -d.den[0][0][1] == pytest.approx(phi, abs=1e-12)
    assert d.num[0][0][-1] == pytest.approx(gamma, abs=1e-12)


def test_pid_vector_feeds_the_firmware_controller():
    from labkit import controllers

    vec = pid.pid_vector(1.3, 0.07, 0.01, 10.0, 1e-3, -15.0, 15.0, "backcalc", Tt=0.05)
    c = pid.pid_three_part(1.3, 0.07, 0.01, 10.0, 1e-3)
    assert vec == [c.kp, c.ki, c.ad, c.bd, 1e-3 / 0.05, -15.0, 15.0, 2.0]
    ctrl = controllers.from_vector("PID", vec)
    ref = pid.pid_controller(Kp=1.3, Ti=0.07, Td=0.01, N=10.0, Ts=1e-3, umin=-15.0,
                             umax=15.0, aw="back-calculation", Tt=0.05)
    assert ref.Ts == 1e-3 and ref.design["Ts"] == 1e-3
    np.testing.assert_array_equal(ctrl.vector(), ref.vector())
    # a PI has no derivative: ad = 0 (not the -1 the firmware would refuse)
    pi_vec = pid.pi_matching(1.2592, 0.21, 0.5912, 10.0).vector(1e-3, -15, 15, aw="clamp")
    assert pi_vec[2] == 0.0 and pi_vec[3] == 0.0 and pi_vec[7] == 1.0
    controllers.from_vector("PID", pi_vec)
    # the design object gives the controller directly, design dict filled for export
    d = pid.pi_matching(6.068, 189.0, 3.5, 0.02, target="eq4")
    c = d.controller(1.0, 0.0, 13.0, aw="clamp", scale=100.0)
    assert isinstance(c, controllers.PID)
    np.testing.assert_array_equal(
        c.vector(), np.float32(pid.pid_vector(100 * d.Kp, d.Ti, 0, 10, 1.0, 0, 13, "clamp")))
    assert c.design["Kp"] == d.Kp and c.design["gain_scale"] == 100.0


def test_simulation_matches_float32_controller_and_linear_loop():
    """The float64 loop equals the firmware's float32 PID within float32 rounding, and,
    without saturation, python-control's closed loop of the same discrete design."""
    from labkit import controllers

    h = 1e-3
    d = pid.pi_matching(1.2592, 0.21, 0.5912, 10.0)
    G = control.c2d(control.tf([1.2592], [0.21, 1], name="G"), h)
    r = np.where(np.arange(2000) * h >= 0.1, 1.0, 0.0)
    res = pid.simulate_pid(G, d.Kp, d.Ti, Ts=h, r=r)
    b, a = d.tustin(h)
    T = control.feedback(control.tf(b, a, h) * control.tf(G), 1)
    y_lin = control.forced_response(T, np.arange(2000) * h, r).outputs
    np.testing.assert_allclose(res.y, y_lin, atol=1e-9)
    u32 = controllers.run(controllers.from_vector("PID", d.vector(h, -15, 15, aw="none")),
                          r, res.y)
    np.testing.assert_allclose(u32, res.u, atol=2e-5)


def test_anti_windup_fixes_windup_on_the_thermal_pi():
    """PI of seed 003 (k = 6.068, tau = 189 s, h = 1 s) asked for +30 degC: the 0-13 V PWM
    saturates ~80 s; the plain PI winds up and overshoots, clamping/back-calculation do not."""
    d = pid.pi_matching(6.068, 189.0, 3.5, 0.02, target="eq4")
    G = control.c2d(control.tf([6.068], [189.0, 1.0], name="G"), 1.0)
    r = np.full(1500, 30.0)
    runs = {aw: pid.simulate_pid(G, d.Kp, d.Ti, Ts=1.0, r=r, umin=0.0, umax=13.0, aw=aw)
            for aw in ("none", "clamp", "backcalc")}
    assert runs["none"].saturated_time() > 60
    assert runs["none"].overshoot() == pytest.approx(7.79, abs=0.05)
    assert runs["clamp"].overshoot() < 0.1
    assert runs["backcalc"].overshoot() < 0.1
    for res in runs.values():
        assert res.u.min() >= 0.0 and res.u.max() <= 13.0
        assert abs(res.y[-1] - 30.0) < 0.05
    # the same request without saturation limits: no overshoot either (it was the windup)
    free = pid.simulate_pid(G, d.Kp, d.Ti, Ts=1.0, r=r)
    assert free.overshoot() < 0.1


def test_bumpless_start():
    G = control.c2d(control.tf([1.2592], [0.21, 1], name="G"), 1e-3)
    r = np.full(500, 4.0)  # the loop takes over at the reference the plant already holds
    u0 = 4.0 / 1.2592
    res = pid.simulate_pid(G, 1.1776, 0.0706, Ts=1e-3, r=r, u0=u0, bumpless=True)
    assert res.u[0] == pytest.approx(u0, abs=1e-12)
    assert np.max(np.abs(res.u - u0)) < 1e-9
    kick = pid.simulate_pid(G, 1.1776, 0.0706, Ts=1e-3, r=r, u0=u0)
    assert abs(kick.u[0] - u0) > 1.0        # I = 0 at START: the output jumps


@pytest.mark.parametrize("call", [
    lambda: pid.pi_tustin(1.0, 0.0, 1e-3),
    lambda: pid.pi_tustin(1.0, 0.1, -1e-3),
    lambda: pid.pid_tustin(1.0, 0.1, 0.01, float("nan"), 1e-3),
    lambda: pid.pi_matching(1.0, 1.0, 0.1, 1.0),           # 2 zeta wn tau < 1
    lambda: pid.pid_vector(1.0, 0.1, umin=5.0, umax=1.0),
    lambda: pid.pid_vector(1.0, 0.1, aw="sometimes"),
    lambda: pid.simulate_pid(control.tf([1], [1, 1]), 1.0, 1.0, Ts=0.1, r=[1.0]),
    lambda: pid.pi_tustin("fast", 0.1, 1e-3),              # not a number: named, not ValueError
    lambda: pid.pid_three_part(1.0, None, 0.0, 10.0, 1e-3),
])
def test_bad_arguments_raise_labkit_errors(call):
    with pytest.raises(LabkitError, match="Kp|Ti|Ts|N|zeta|umin|aw|plant"):
        call()


def test_designed_pi_through_the_virtual_device_matches_the_design():
    """The seed-001 PI uploaded to the virtual firmware (motor model behind a +/-10 V 12-bit
    acquisition board and the +/-15 V amplifier, 1 kHz): the 3 -> 5 V step matches the
    discrete linear design within the converters' resolution."""
    from labkit.device import connect
    from labkit.boards import BoardSpec
    from labkit.virtual.lti import LTIPlant

    h = 1e-3
    G = control.tf([1.2592], [0.21, 1], name="G")
    d = pid.pi_matching(1.2592, 0.21, 0.5912, 10.0)
    board = BoardSpec("daq", 12, -10.0, 10.0, 16, -15.0, 15.0, 1000.0)
    ref = np.where(np.arange(3000) * h >= 1.0, 5.0, 3.0)
    with connect(bench=LTIPlant(G, board=board)) as dev:
        dev.upload(d.controller(h, -15.0, 15.0, aw="clamp"))
        cap = dev.run(3.0, ref=ref)
    T = control.feedback(control.tf(*d.tustin(h), h) * control.c2d(G, h), 1)
    design = control.forced_response(T, cap.t, cap["r"]).outputs
    assert np.max(np.abs(cap["y"] - design)) < 0.01          # ADC LSB 4.9 mV
    seg = cap.t >= 1.0
    assert 100 * (cap["y"][seg].max() - 5) / 2 == pytest.approx(14.5, abs=0.3)


def test_pi_explore_callback_and_panel():
    res = pid.pi_explore(0.5912, 10.0, step=2.0)
    assert res.design.true_overshoot == pytest.approx(14.37, abs=0.01)
    assert res.overshoot == pytest.approx(14.5, abs=0.2)          # discrete loop, no clamp
    assert res.loop.saturated_time() == 0.0 and "14.37 %" in res.readout
    wind = pid.pi_explore(0.5912, 10.0, step=12.0, aw="none")
    fixed = pid.pi_explore(0.5912, 10.0, step=12.0, aw="clamp")
    assert wind.overshoot > 20.0 and fixed.overshoot < 6.0
    panel = pi_explorer_widget()
    assert panel.renders == 1 and panel.error == ""
    panel.controls["aw"].value = "backcalc"
    panel.controls["step"].value = 12.0
    assert panel.renders == 3 and "aw = backcalc" in panel.readout.value
    assert panel.image.value[:4] == b"\x89PNG"
    with pytest.raises(LabkitError):
        pi_explorer_widget(zeta=5.0)
