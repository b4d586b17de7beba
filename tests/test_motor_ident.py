"""Motor identification pipeline (seed 001 experiments 4.1-4.3) on bench data."""

from __future__ import annotations

import numpy as np
import pytest

from labkit import LabkitError
from labkit import motor_ident as mi
from labkit.io import Capture, load
from labkit.io.paths import data_path
from labkit.virtual import motor
from labkit.virtual.motor import MotorParams

NAMES = ("Ra", "La", "J", "f")


@pytest.fixture(scope="module")
def shipped():
    return mi.identify()


@pytest.fixture(scope="module")
def ideal(tmp_path_factory):
    """Noise-free records of the unit of seed 11 (its parameters 5-15 % from the handout's:
    labkit.virtual.spread), identified."""
    folder = tmp_path_factory.mktemp("ideal")
    motor.generate_data(folder, 11, noise=False)
    ident = mi.identify(folder / "motor")
    ident.unit = MotorParams(**load(folder / "motor" / "exp43_prbs.csv").meta["params"])
    return ident


def true_params(name="exp43_prbs.csv") -> MotorParams:
    """The bench's parameters, read from the record's metadata (not hard-coded)."""
    return MotorParams(**load(data_path("motor", name)).meta["params"])


def test_noise_free_pipeline_recovers_the_motor_exactly(ideal):
    p = ideal.unit
    assert p != MotorParams()                   # another unit than the handout's
    for k in NAMES:
        assert getattr(ideal.params, k) == pytest.approx(getattr(p, k), rel=1e-6), k
    assert ideal.params.Kg == pytest.approx(p.Kg, rel=1e-6)
    assert ideal.params.Tc == pytest.approx(p.Tc, rel=1e-6)
    # (4.28), (4.29): exact up to the levels' residual settling (1.5 s holds, tau = 0.21 s)
    assert ideal.gains.Kbar == pytest.approx(p.dc_gain(), rel=1e-3)
    assert ideal.gains.Kt == pytest.approx(p.Kt, rel=1e-9)
    assert ideal.validation.fit_ia > 99.9999 and ideal.validation.fit_vt > 99.9999


def test_least_squares_4_40_exact_data_with_known_gains():
    """(4.40)-(4.42) on samples generated exactly by the decoupled models (4.39)."""
    p = MotorParams()
    h = 1e-3
    rng = np.random.default_rng(0)
    n = 3000
    va = 4.5 + 2.0 * np.sign(rng.standard_normal(n))
    phi_e, phi_m = np.exp(-h * p.Ra / p.La), np.exp(-h * p.f / p.J)
    ia, vt = np.zeros(n), np.zeros(n)
    for k in range(n - 1):       # (4.39a), (4.39b) with the Coulomb torque in u_m
        ue = va[k] - p.Kg / p.Kt * vt[k]
        um = p.Ka * p.Kt * ia[k] - p.Kt * p.Tc
        ia[k + 1] = phi_e * ia[k] + (1 - phi_e) / p.Ra * ue
        vt[k + 1] = phi_m * vt[k] + (1 - phi_m) / p.f * um
    rec = mi.PrbsRecord(h, va, ia, vt)
    for kg in (p.Kg, None):
        est = mi.ls_parameters(rec, kg, p.Kt)
        for k in NAMES + ("Tc", "Kg"):
            assert getattr(est, k) == pytest.approx(getattr(p, k), rel=1e-9), k


def test_shipped_noisy_data_within_3_percent(shipped):
    p = true_params()
    for k in NAMES:
        assert getattr(shipped.params, k) == pytest.approx(getattr(p, k), rel=0.03), k
    assert shipped.params.Kg == pytest.approx(p.Kg, rel=0.03)
    assert shipped.validation.fit_ia > 95.0 and shipped.validation.fit_vt > 95.0


def test_dead_zone_and_linear_region(shipped):
    p = true_params("exp41_dc_levels.csv")
    r = shipped.region
    assert abs(r.dead_zone - p.dead_zone()) < 0.1
    # the linear region lies between the dead zone and the tachometer's ADC clipping (10 V)
    assert p.dead_zone() < r.lo < r.hi < p.dead_zone() + 10.0 / p.dc_gain()
    assert r.slope == pytest.approx(p.dc_gain(), rel=0.01)
    assert r.q >= 3 and len(r.norms) >= r.q
    # the PRBS of experiment 4.3 stays inside it (obs. 4.2 ii)
    assert r.lo <= shipped.prbs.va.min() and shipped.prbs.va.max() <= r.hi


def test_gains_4_28_to_4_32(shipped):
    p = true_params("exp42_operating_point.csv")
    g = shipped.gains
    assert g.Kbar == pytest.approx(p.dc_gain(), rel=0.01)
    assert g.Kt == pytest.approx(p.Kt, rel=0.01)
    # (4.32) neglects Ra f: Kt / Kbar = Kg (1 + Ra f / (Ka Kg))
    assert g.Kg == pytest.approx(g.Kt / g.Kbar)
    assert g.Kg == pytest.approx(p.Kg * (1 + p.Ra * p.f / (p.Ka * p.Kg)), rel=0.01)
    # (4.30) solved exactly with the true Ra f gives Kg back
    assert mi.kg_from_4_30(p.dc_gain(), p.Kt, p.Ra, p.f) == pytest.approx(p.Kg, rel=1e-12)


def test_handout_estimate_shows_the_4_32_bias(shipped):
    """With Kg from (4.32) the decoupled least squares are far off (the notebook shows it);
    the corrected pipeline is not."""
    p = true_params()
    assert abs(shipped.handout.Kg / p.Kg - 1) > 0.1
    assert abs(shipped.handout.La / p.La - 1) > 0.5
    assert shipped.params.iterations < 60


def test_polynomial_least_squares_and_order():
    x = np.linspace(0.5, 10, 30)
    y = 0.01 * x ** 3 - 0.2 * x ** 2 + 1.5 * x
    c, r = mi.fit_polynomial(x, y, 3)
    np.testing.assert_allclose(c, [0.01, -0.2, 1.5, 0.0], atol=1e-12)
    assert r < 1e-10
    q, norms = mi.choose_order(x, y + 1e-4 * np.sin(7 * x))
    assert q == 3
    assert norms[0] > norms[1] > norms[2]


def test_gains_on_exact_lines():
    va = np.array([3.0, 3.5, 4.0, 4.5, 5.0])
    vt = 1.25 * (va - 0.7)
    w = vt / 0.08
    lv = mi.SteadyLevels(va / -5, va, vt, np.zeros(5), w / motor.RAD_S_PER_RPM)
    g = mi.gains(lv, 4.0)
    assert g.Kbar == pytest.approx(1.25, rel=1e-12)
    assert g.Kt == pytest.approx(0.08, rel=1e-12)
    assert g.Kg == pytest.approx(0.064, rel=1e-12)
    assert g.va0 == 4.0
    with pytest.raises(mi.MotorIdentError, match="va0 = 'four' must be a number"):
        mi.gains(lv, "four")
    with pytest.raises(mi.MotorIdentError, match="must be finite"):
        mi.gains(lv, float("nan"))


def test_fit_percent():
    y = np.sin(np.linspace(0, 6, 100))
    assert mi.fit_percent(y, y) == 100.0
    assert mi.fit_percent(y, np.full(100, y.mean())) == pytest.approx(0.0)


def test_errors_name_the_problem(tmp_path):
    cap = Capture.from_arrays([0.0, 1.0, 2.0], {"u": [0, 0, 0], "va": [0, 0, 0]})
    with pytest.raises(LabkitError, match="'vt'"):
        mi.steady_levels(cap)
    with pytest.raises(LabkitError, match="'vi'"):
        mi.prbs_record(cap)
    with pytest.raises(LabkitError, match="missing"):
        mi.identify(tmp_path)
    with pytest.raises(LabkitError, match="degree"):
        mi.fit_polynomial([1, 2, 3], [1, 2, 3], 0)
    with pytest.raises(LabkitError, match="equal length"):
        mi.choose_order([1.0, 2.0, 3.0, 4.0], [1.0, 2.0])
    with pytest.raises(LabkitError, match="shape"):
        mi.fit_percent([1.0, 2.0, 3.0], [1.0, 2.0])
    # a motor that never turns (all levels in the dead zone, or the amplifier off): the
    # tachometer shows only noise, and there is no linear region / dead zone to report
    va = np.arange(0.0, 10.01, 0.25)
    rng = np.random.default_rng(3)
    for vt in (np.zeros_like(va), 0.005 * rng.standard_normal(va.size)):
        with pytest.raises(LabkitError, match="did not turn"):
            mi.linear_region(va, vt)


def test_pi_closed_loop_through_the_device_matches_the_design(shipped):
    """Chapter 3's last cell: the PI designed on the identified model, run by the virtual
    firmware on the motor bench, follows the designed step response."""
    import control

    import labkit.device
    from labkit.design import pid as pid_design
    from labkit.virtual.motor import MotorPlant

    model = shipped.motor_params()
    G = model.speed_model()
    assert G.name == "G_motor" and G.input_labels == ["u"] and G.output_labels == ["vt"]
    tau = -1.0 / max(control.poles(G).real)
    d = pid_design.pi_cancellation(float(control.dcgain(G)), tau, ts=1.0)
    assert d.Kp < 0                                       # the amplifier inverts
    pi = pid_design.pid_controller(d.Kp, d.Ti, Ts=1e-3, umin=-3.0, umax=3.0, aw="conditional")
    with labkit.device.connect(bench=MotorPlant(seed=1)) as dev:
        dev.upload(pi)
        run = dev.step(3.0, 5.0, t_step=2.0, duration=4.0)
    T = mi.pi_speed_loop(model, d.Kp, d.Ti, 1e-3)
    after = run.t >= 2.0
    y_design = 3.0 + 2.0 * control.step_response(T, T=np.round(run.t[after] - 2.0, 9)).outputs
    assert mi.fit_percent(run["y"][after], y_design) > 97.0
    assert np.mean(run["y"][-200:]) == pytest.approx(5.0, abs=0.01)
    assert np.mean(run["y"][1800:2000]) == pytest.approx(3.0, abs=0.01)
