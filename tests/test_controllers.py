"""labkit.controllers: the float32 reference of firmware/PROTOCOL.md section 3."""

import numpy as np
import pytest
from scipy import signal

from labkit import controllers as C
from labkit.controllers import PID, RST, SOS, SS, CoefficientError
from labkit.design import pid_controller
from labkit.design.pid import DesignError

F = np.float32


def test_pid_hand_checked_steps():
    # kp=2, ki=0.5, ad=0.5, bd=1: every intermediate is exact in binary
    c = PID(2.0, 0.5, 0.5, 1.0, 0.0, -10.0, 10.0, 0)
    assert c.step(1.0, 0.0) == F(2.5)       # P=2, D=0 (y1:=y), I=0.5*(1+0)
    assert c.step(1.0, 0.5) == F(1.75)      # P=1, D=-0.5, I=0.5+0.5*1.5=1.25
    assert c.I == F(1.25) and c.D == F(-0.5) and c.e1 == F(0.5) and c.y1 == F(0.5)
    assert isinstance(c.step(1.0, 0.5), np.float32)


def test_pid_antiwindup_conditional_and_backcalc():
    c = PID(2.0, 0.5, 0.5, 1.0, 0.0, -1.0, 1.0, 1)
    assert c.step(1.0, 0.0) == F(1.0)       # v = 2.5 clamped
    assert c.I == F(0.0)                    # integrator held
    c = PID(2.0, 0.5, 0.5, 1.0, 0.5, -1.0, 1.0, 2)
    assert c.step(1.0, 0.0) == F(1.0)
    assert c.I == F(0.5 + 0.5 * (1.0 - 2.5))  # back-calculation: -0.25
    c = PID(2.0, 0.5, 0.5, 1.0, 0.0, -1.0, 1.0, 0)
    c.step(1.0, 0.0)
    assert c.I == F(0.5)                    # no anti-windup: integrates anyway


def test_pid_factory_formulas_seed001():
    # seed 001 3.2.2 (errata): cancellation PI Kp = 0.3335, Ti = tau = 0.21 s, Ts = 1 ms
    c = pid_controller(Kp=0.3335, Ti=0.21, Td=0.0, N=10.0, Ts=1e-3, umin=0.0, umax=5.0)
    assert c.ki == F(0.3335 * 1e-3 / (2 * 0.21))
    assert c.ad == 0 and c.bd == 0          # Td = 0: no derivative
    assert c.Ts == 1e-3 and c.aw == 1       # default: conditional integration
    c = pid_controller(1.0, 0.5, 0.05, 10.0, Ts=1e-3, aw="back-calculation", Tt=0.1)
    assert c.ad == F((0.1 - 0.01) / (0.1 + 0.01))
    assert c.bd == F(2 * 0.05 * 10 / 0.11)
    assert c.kb == F(1e-3 / 0.1) and c.aw == 2
    with pytest.raises(DesignError, match="Ti"):
        pid_controller(1.0, -1.0)
    with pytest.raises(DesignError, match="aw"):
        pid_controller(1.0, 1.0, aw="sometimes")
    with pytest.raises(DesignError, match="Ts"):
        pid_controller(1.0, 1.0, Ts=0.0)


def test_every_controller_carries_ts_and_transfer():
    """Ts is the design's period; transfer() is C(z) with dt = Ts, the same law as step()
    when nothing clamps (impulse response of e -> u)."""
    import control as ct

    ctrls = [pid_controller(1.0, 0.5, 0.05, 10.0, Ts=2e-3, umin=-1e6, umax=1e6, aw="none"),
             SOS.from_tf(ct.tf([0.5, -0.3, 0.1, 0.02], [1, -1.5, 0.7, -0.1], 1e-3),
                         umin=-1e6, umax=1e6),
             RST.from_polys([2.0, -1.5, 0.3], [1, -0.6, -0.4], [0.8, 0.1], umin=-1e6,
                            umax=1e6, Ts=5e-5),
             SS.from_design(**{**_ss_example(), "umin": -1e6, "umax": 1e6}, Ts=1e-3)]
    for c in ctrls:
        tf = c.transfer()
        assert c.Ts is not None and tf.dt == c.Ts and tf.name == "C"
        assert c.copy().Ts == c.Ts
        # u = -C(z) y for r = 0: an impulse on y at k = 5 (y(0) = 0, so the PID's bumpless
        # start changes nothing) gives the impulse response of -C
        n = 40
        y = np.zeros(n)
        y[5] = 1e-3
        u = C.run(c, np.zeros(n), y).astype(float)
        want = np.ravel(ct.forced_response(-tf, np.arange(n) * c.Ts, y).outputs)
        np.testing.assert_allclose(u, want, atol=1e-6, rtol=1e-4)
    with pytest.raises(CoefficientError, match="Ts"):
        PID(1, 0, 0, 0, 0, -1, 1, 0, Ts=-1.0)


def test_pid_linear_part_matches_seed_eq_3_19():
    rng = np.random.default_rng(3)
    r, y = np.ones(300), rng.normal(0.0, 0.1, 300)
    Kp, Ti, Td, N, h = 1.2, 0.07, 0.01, 10.0, 1e-3
    c = pid_controller(Kp, Ti, Td, N, Ts=h, umin=-1e6, umax=1e6, aw="none")
    u = C.run(c, r, y)
    e = r - y
    ki = Kp * h / (2 * Ti)
    ad, bd = (2 * Td - N * h) / (2 * Td + N * h), 2 * Kp * Td * N / (2 * Td + N * h)
    ui = signal.lfilter([ki, ki], [1, -1], e)
    ud = signal.lfilter([-bd], [1, -ad], np.diff(np.concatenate([[y[0]], y])))
    assert np.max(np.abs(u - (Kp * e + ui + ud))) < 1e-5


def test_float32_order_differs_from_double():
    # the reference really computes in float32: 0.1 + 0.2 style rounding shows up
    c = PID(0.1, 0.0, 0.0, 0.0, 0.0, -10.0, 10.0, 0)
    u = c.step(F(0.3), F(0.0))
    assert u == F(0.1) * F(0.3)
    assert u.dtype == np.float32


@pytest.mark.parametrize("num,den", [
    ([0.5, -0.3, 0.1, 0.02], [1, -1.5, 0.7, -0.1]),
    ([0.3, 0.1], [1, -1.5, 0.56]),                       # strictly proper: one delay
    ([0.2], [1, -1.5, 0.56, -0.05]),                     # two delays
    ([1.2, -1.1], [1, -1]),                              # PI with an integrator
])
def test_sos_from_tf_matches_lfilter(num, den):
    rng = np.random.default_rng(5)
    r, y = np.ones(200), rng.normal(0, 0.1, 200)
    s = SOS.from_tf(num, den, umin=-1e6, umax=1e6)
    u = C.run(s, r, y)
    b = np.concatenate([np.zeros(len(den) - len(num)), num])
    ref = signal.lfilter(b, den, r - y)
    assert np.max(np.abs(u - ref)) <= 2e-5 * np.max(np.abs(ref))


def test_sos_from_python_control_tf():
    import control as ct
    s = SOS.from_tf(ct.tf([0.3, 0.1], [1, -1.5, 0.56], 1e-3, name="C"))
    v = s.vector()
    assert v[0] == 1 and v[1] == F(0.3)
    assert v[2:7].tolist() == [0.0, 1.0, F(1 / 3), -1.5, F(0.56)]


def test_sos_stability_checks():
    ok = SOS(1.0, [[1, 0, 0, -1.0, 0.0]], -1, 1)           # integrator z = 1 allowed
    assert ok.poles().real.max() == 1.0
    with pytest.raises(CoefficientError, match="unstable"):
        SOS(1.0, [[1, 0, 0, -2.0, 1.0]], -1, 1)             # double root at z = 1
    with pytest.raises(CoefficientError, match="unstable"):
        SOS(1.0, [[1, 0, 0, 0.0, 1.0]], -1, 1)              # poles +/- j on the circle
    with pytest.raises(CoefficientError, match="unstable"):
        SOS(1.0, [[1, 0, 0, -0.5, 1.01]], -1, 1)
    with pytest.raises(CoefficientError, match="clamp"):
        SOS(1.0, [[1, 0, 0, 0.5, 0.0]], 1, 1)
    with pytest.raises(CoefficientError, match="sections"):
        SOS(1.0, [[1, 0, 0, 0.5, 0.0]] * 5, -1, 1)


def test_rst_hand_checked_and_lfilter():
    c = RST.from_polys([2.0, -1.0], [1.0, -0.5, -0.5], [1.0], umin=-100, umax=100)
    assert c.step(1.0, 0.5) == F(1.0 - 1.0)                       # t0 r - r0 y
    assert c.step(1.0, 0.25) == F(1.0 - (0.5 - 0.5) - (-0.5 * 0.0))  # 1 - 0 - (-0.5*0)
    rng = np.random.default_rng(7)
    r, y = np.ones(300), rng.normal(0, 0.1, 300)
    R, S, T = [2.0, -1.5, 0.3], [1, -0.6, -0.4], [0.8]
    u = C.run(RST.from_polys(R, S, T, umin=-1e6, umax=1e6), r, y)
    ref = signal.lfilter(T, S, r) - signal.lfilter(R, S, y)
    assert np.max(np.abs(u - ref)) <= 1e-5 * np.max(np.abs(ref))


def test_rst_clamped_u_enters_history():
    c = RST.from_polys([0.0], [1.0, -1.0], [1.0], umin=-2.0, umax=2.0)  # pure integrator of r
    u = C.run(c, np.ones(5), np.zeros(5))
    assert u.tolist() == [1.0, 2.0, 2.0, 2.0, 2.0]
    u = C.run(c, np.array([1, 1, 1, 1, -1.0]), np.zeros(5))
    assert u[-1] == F(1.0)                   # 2 - 1: no wind-up beyond the clamp


def test_rst_stability_seed002_eq27_refused():
    # seed 002 eq 27: S = 1 - 2.169 q^-1 + 1.169 q^-2 has a root at z = 1.169
    with pytest.raises(CoefficientError, match="1.169"):
        RST.from_polys([1.0], [1.0, -2.169, 1.169], [1.0])
    RST.from_polys([61.996, -122.714, 60.747], [1, -0.5006, -0.4994], [0.029])  # errata {0,0}
    with pytest.raises(CoefficientError, match="s0"):
        RST([1.0], [2.0, 1.0], [1.0], -1, 1)


def _ss_example():
    Ad = [[0.9, 0.1], [0.0, 0.8]]
    return dict(Ad=Ad, Bd=[0.0, 0.1], Cd=[1.0, 0.0], K=[0.5, 0.2], ki=0.01, L=[0.5, 0.3])


def test_ss_matches_double_precision_model():
    p = _ss_example()
    c = SS.from_design(**p, umin=-1e6, umax=1e6)
    rng = np.random.default_rng(9)
    r, y = np.ones(200), rng.normal(0, 0.1, 200)
    u = C.run(c, r, y)
    A, B, Cd, K, L = (np.asarray(p[k], float) for k in ("Ad", "Bd", "Cd", "K", "L"))
    xh, z, ref = np.zeros(2), 0.0, []
    for k in range(200):
        v = p["ki"] * z - K @ xh
        ref.append(v)
        z += r[k] - y[k]
        xh = A @ xh + B * v + L * (y[k] - Cd @ xh)
    assert np.max(np.abs(u - np.array(ref))) < 1e-5


def test_ss_conditional_integration_and_checks():
    p = _ss_example()
    c = SS.from_design(**p, umin=0.0, umax=0.001)
    assert c.step(1.0, 0.0) == F(0.0) and c.z == F(1.0)  # v = 0, not clamped: integrate
    u = c.step(1.0, 0.0)                     # v = ki*z = 0.01 > umax, (v-u)*e > 0: z held
    assert u == F(0.001) and c.z == F(1.0)
    assert c.xh == [F(0.0), F(0.1) * F(0.001)]
    bad = dict(p, L=[-5.0, 0.0])
    with pytest.raises(CoefficientError, match="observer"):
        SS.from_design(**bad)
    with pytest.raises(CoefficientError, match="closed loop"):
        SS.from_design(**dict(p, K=[-5.0, 0.0]))
    with pytest.raises(CoefficientError, match="entries"):
        SS.from_design(**dict(p, K=[1.0]))


def test_guard_nan_resets_and_faults():
    c = PID(2.0, 0.5, 0.5, 1.0, 0.0, -10.0, 10.0, 0)
    c.step(1.0, 0.0)
    u = c.step(1.0, float("nan"))
    assert u == 0.0 and c.fault == "NAN" and c.I == 0.0
    c = PID(2.0, 0.5, 0.5, 1.0, 0.0, 1.0, 10.0, 0)
    assert c.step(float("inf"), 0.0) == F(1.0)  # safe 0 then clamped to umin
    assert c.fault == "NAN"
    s = SOS(1.0, [[1, 0, 0, -0.5, 0.0]], -1, 1)
    assert s.step(float("nan"), 0.0) == 0.0 and s.fault == "NAN"


@pytest.mark.parametrize("ctrl", [
    pid_controller(1.0, 0.5, 0.05, 10.0, Ts=1e-3),
    SOS.from_tf([0.5, -0.3, 0.1, 0.02], [1, -1.5, 0.7, -0.1]),
    RST.from_polys([2.0, -1.5, 0.3], [1, -0.6, -0.4], [0.8, 0.1]),
    SS.from_design(**_ss_example()),
], ids=["PID", "SOS", "RST", "SS"])
def test_vector_round_trip_and_size_errors(ctrl):
    v = ctrl.vector()
    assert v.dtype == np.float32
    assert C.vector_size(ctrl.TYPE, v) == v.size
    back = C.from_vector(ctrl.TYPE, v)
    assert type(back) is type(ctrl) and np.array_equal(back.vector(), v)
    rng = np.random.default_rng(1)
    r, y = rng.uniform(0, 5, 50), rng.uniform(0, 5, 50)
    assert np.array_equal(C.run(back, r, y), C.run(ctrl, r, y))
    with pytest.raises(CoefficientError, match="needs"):
        C.from_vector(ctrl.TYPE, v[:-1])
    bad = v.copy()
    bad[-3] = np.nan
    with pytest.raises(CoefficientError):
        C.from_vector(ctrl.TYPE, bad)


def test_from_vector_errors():
    with pytest.raises(CoefficientError, match="unknown controller type"):
        C.from_vector("LQG", [1.0])
    with pytest.raises(CoefficientError, match="SOS n"):
        C.from_vector("SOS", [5, 1.0] + [0.0] * 27)
    with pytest.raises(CoefficientError, match="integer"):
        C.from_vector("SS", [1.5] + [0.0] * 8)
    with pytest.raises(C.LabkitError, match="samples"):
        C.run(PID(1, 0, 0, 0, 0, -1, 1, 0), [1, 2], [1])
