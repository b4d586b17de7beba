"""labkit.loop: the one sampled closed loop (ADC -> controller -> clamp -> PWM -> plant)."""

import control as ct
import numpy as np
import pytest

from labkit import LabkitError, loop
from labkit.boards import ARDUINO_UNO, F28335
from labkit.controllers import run
from labkit.design import pid_controller
from labkit.design.leadlag import RecursiveLaw
from labkit.virtual.lti import LTIPlant, zoh

G = ct.tf([1.2592], [0.21, 1.0], name="G")          # seed 001 first-order motor model
TS = 1e-3


def test_firmware_pid_on_the_board_is_what_the_firmware_computes():
    """The engine with the float32 PID and the Uno's converters: every u it applied is the
    PWM grid value of what the controller computed from the ADC grid value it was given."""
    c = pid_controller(Kp=0.3335, Ti=0.21, Ts=TS, umin=0.0, umax=5.0)
    r = np.where(np.arange(4000) >= 50, 2.0, 1.0)       # closed-loop tau = 0.5 s
    out = loop.simulate(c, G, r, board=ARDUINO_UNO)
    assert out.t[1] == pytest.approx(TS)                     # the period is the controller's
    lsb_adc, lsb_pwm = ARDUINO_UNO.adc_step, ARDUINO_UNO.pwm_step
    np.testing.assert_allclose(np.round(out.ym / lsb_adc) * lsb_adc, out.ym, atol=1e-12)
    np.testing.assert_allclose(np.round(out.u / lsb_pwm) * lsb_pwm, out.u, atol=1e-12)
    # replaying the measured sequence through a fresh controller gives the same outputs
    np.testing.assert_array_equal(run(c.copy(), r, out.ym).astype(float), out.v)
    assert abs(out.ym[-500:].mean() - 2.0) < 2 * lsb_adc      # integral action, to the LSB


def test_plant_forms_agree():
    """A continuous system (ZOH at Ts), its c2d and the virtual LTIPlant are one plant."""
    c = pid_controller(Kp=1.0, Ti=0.05, Ts=TS, umin=-10, umax=10)
    r = np.ones(300)
    a = loop.simulate(c, G, r)
    b = loop.simulate(c, ct.c2d(G, TS), r)
    p = LTIPlant(G)
    d = loop.simulate(c, p, r)
    np.testing.assert_allclose(a.y, b.y, atol=1e-12)
    np.testing.assert_allclose(a.y, d.y, atol=1e-12)
    with pytest.raises(LabkitError, match="dt"):
        loop.simulate(c, ct.c2d(G, 2 * TS), r)


def test_linear_shortcut_equals_sample_by_sample():
    """The lfilter path of a loop with nothing nonlinear in it is the same recursion."""
    Gz = ct.c2d(ct.tf([7239000.0], [1.0, 722.4, 78410.0, 7239000.0]), TS)
    num, den = Gz.num[0][0], Gz.den[0][0]
    cn, cd = np.array([4.148568, -7.82, 3.70]), np.array([1.0, -1.6411941, 0.6411941])
    law = RecursiveLaw(cn, cd)
    r = np.ones(200)
    fast = loop.simulate(law, loop.DiscretePlant.from_polys(num, den, TS), r, Ts=TS)
    slow = loop.simulate(law, loop.DiscretePlant.from_polys(num, den, TS), r, Ts=TS,
                         y_limits=(-1e9, 1e9))               # forces the per-sample loop
    np.testing.assert_allclose(fast.y, slow.y, atol=1e-9)
    np.testing.assert_allclose(fast.u, slow.u, atol=1e-9)


def test_clamp_noise_disturbance_and_errors():
    c = pid_controller(Kp=5.0, Ti=0.05, Ts=TS, umin=-100, umax=100)
    r = np.ones(100)
    out = loop.simulate(c, G, r, u_limits=(0.0, 1.0), w=0.1, noise=np.full(100, 0.01))
    assert out.u.max() <= 1.0 and out.u.min() >= 0.0
    assert np.any(out.v > 1.0)                                # the controller asked for more
    np.testing.assert_allclose(out.ym, out.y + 0.01)         # noise on the reading only
    with pytest.raises(LabkitError, match="Ts"):
        loop.simulate(object.__new__(type("C", (), {"step": None, "reset": None})), G, r)
    with pytest.raises(LabkitError, match="designed for Ts = 0.001 s .* Ts = 0.002 s"):
        loop.simulate(c, G, r, Ts=2e-3)
    with pytest.raises(LabkitError, match="umin < umax"):
        loop.simulate(c, G, r, u_limits=(1.0, 0.0))
    with pytest.raises(LabkitError, match="finite"):
        loop.simulate(c, G, [np.nan])
    with pytest.raises(LabkitError, match="plant"):
        loop.simulate(c, "G", r)


def test_measure_actuate_are_the_board_converters():
    assert loop.measure(2.5, F28335) == F28335.quantize_adc(2.5)
    assert loop.measure(9.0, None, (0.0, 5.0)) == 5.0
    p = LTIPlant(G)
    ua, y = loop.actuate(p, 7.0, TS, ARDUINO_UNO, u_limits=(0.0, 5.0))
    assert ua == ARDUINO_UNO.u_max and y == pytest.approx(p.output())


def test_one_zoh():
    A = np.array([[-1.0 / 0.21]])
    Ad, Bd = zoh(A, np.array([1.2592 / 0.21]), TS)
    phi = np.exp(-TS / 0.21)
    assert Ad[0, 0] == pytest.approx(phi, rel=1e-14)
    assert Bd[0] == pytest.approx(1.2592 * (1 - phi), rel=1e-12)
