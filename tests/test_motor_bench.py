"""The DC motor virtual bench (labkit.virtual.motor): physics, instruments, shipped data."""

from __future__ import annotations

import math

import numpy as np
import pytest

from labkit import LabkitError
from labkit.io import load
from labkit.io.paths import data_path
from labkit.virtual import motor
from labkit.virtual.motor import PCI1711, MotorParams, MotorPlant


def test_default_params_match_the_handout_first_order_model():
    p = MotorParams()
    # seed 001 section 3.2.2: Kbar = 1.2592, tau = 0.21 s; (4.30) with the bench values
    assert p.dc_gain() == pytest.approx(p.Kt * p.Ka / (p.Ra * p.f + p.Ka * p.Kg))
    assert p.dc_gain() == pytest.approx(1.2592, rel=0.005)
    import control

    slow = max(control.poles(p.linear_model()).real)
    assert -1.0 / slow == pytest.approx(0.21, rel=0.02)
    assert p.Ka == p.Kg                       # SI units (obs. 4.4)
    assert p.dead_zone() == pytest.approx(p.Ra * p.Tc / p.Ka)


def test_linear_model_is_eq_4_18_and_named():
    p = MotorParams()
    sys = p.linear_model()
    A = np.array([[-p.Ra / p.La, -p.Kg / (p.Kt * p.La)], [p.Ka * p.Kt / p.J, -p.f / p.J]])
    np.testing.assert_allclose(sys.A, A, rtol=1e-15)
    np.testing.assert_allclose(sys.B[:, 0], [1 / p.La, 0.0], rtol=1e-15)
    np.testing.assert_allclose(sys.B[:, 1], [0.0, -p.Kt / p.J], rtol=1e-15)
    assert sys.name == "motor"
    assert sys.input_labels == ["va", "td"] and sys.output_labels == ["ia", "vt"]
    one = p.linear_model(torque_input=False, amplifier=True, name="G")
    assert one.input_labels == ["u"] and one.name == "G"
    np.testing.assert_allclose(one.B[:, 0], [-5.0 / p.La, 0.0], rtol=1e-15)
    import control

    # DC gain va -> vt of (4.18) is Kbar (4.30)
    assert control.dcgain(p.linear_model(torque_input=False))[1] == pytest.approx(p.dc_gain())


def test_amplifier_gain_offset_saturation():
    p = MotorParams(amp_offset=0.3)
    assert p.amplifier(-1.0) == pytest.approx(5.3)
    assert p.amplifier(-10.0) == 15.0 and p.amplifier(10.0) == -15.0
    assert p.va_to_u(5.3) == pytest.approx(-1.0)
    assert MotorPlant.board is PCI1711
    assert PCI1711.adc_bits == 12 and (PCI1711.adc_min, PCI1711.adc_max) == (-10.0, 10.0)
    # 12-bit quantisation: LSB = 20/4095 V
    assert PCI1711.quantize_adc(1.0) - PCI1711.quantize_adc(0.999) in (0.0, pytest.approx(
        20 / 4095))


def test_steady_state_and_dead_zone_of_the_simulation():
    p = MotorParams()
    dz = p.dead_zone()
    for va in (dz - 0.05, dz + 0.5, 3.0, 6.0, -4.0):
        plant = MotorPlant(p, noise=False)
        cap = plant.record(np.full(6000, va), quantize=False)
        out = plant.outputs()
        assert out["vt"] == pytest.approx(float(p.steady_vt(va)), abs=1e-6)
        assert out["ia"] == pytest.approx(float(p.steady_current(va)), abs=1e-6)
        assert cap["vi"][-1] * p.current_gain == pytest.approx(out["ia"], abs=1e-3)
    plant = MotorPlant(p, noise=False)
    plant.record(np.full(2000, dz - 0.05), quantize=False)
    assert plant.w == 0.0                     # inside the dead zone the shaft never moved


def test_record_obeys_the_zoh_model_inside_the_linear_region():
    """Noise-free samples equal the ZOH discretisation of (4.18) + constant Coulomb torque."""
    import control

    p = MotorParams()
    plant = MotorPlant(p, noise=False)
    plant.record(np.full(1500, 4.5), quantize=False)          # reach the operating point
    va = 4.5 + 2.0 * motor.prbs(7, 60, seed=5).repeat(20)
    cap = plant.record(va, quantize=False)
    sysd = control.c2d(p.linear_model(), 1e-3, "zoh")
    x0 = [cap["vi"][0] * p.current_gain, cap["vt"][0]]
    resp = control.forced_response(sysd, U=np.vstack([cap["va"], np.full(va.size, p.Tc)]),
                                   X0=x0)
    np.testing.assert_allclose(resp.outputs[1], cap["vt"], atol=1e-10)
    np.testing.assert_allclose(resp.outputs[0], cap["vi"] * p.current_gain, atol=1e-10)


def test_load_torque_step_slows_the_motor():
    p = MotorParams()
    td = 0.01
    plant = MotorPlant(p, noise=False, load_step=(4.0, td))
    plant.record(np.full(4000, 5.0), quantize=False)
    v_before = plant.outputs()["vt"]
    plant.record(np.full(4000, 5.0), quantize=False)
    v_after = plant.outputs()["vt"]
    # steady state of (4.18): dvt = -Kt td / (f + Ka Kg / Ra)
    expect = -p.Kt * td / (p.f + p.Ka * p.Kg / p.Ra)
    assert v_after - v_before == pytest.approx(expect, rel=1e-5)


def test_plant_interface_step_and_outputs():
    plant = MotorPlant(seed=3)
    ys = [plant.step(-1.0, 1e-3) for _ in range(800)]     # u = -1 V -> va = +5 V
    out = plant.outputs()
    assert set(out) >= {"vt", "vi", "va", "rpm", "ia", "w"}
    assert ys[-1] == out["vt"]
    assert out["rpm"] == round(out["rpm"])               # 1 rpm display resolution
    assert out["vt"] == pytest.approx(plant.params.Kt * out["w"], abs=0.02)
    plant.reset()
    again = [plant.step(-1.0, 1e-3) for _ in range(800)]
    assert again == ys                                     # seeded noise
    other = MotorPlant(seed=4)
    assert [other.step(-1.0, 1e-3) for _ in range(800)] != ys
    # a long step is integrated in 1 ms pieces: same state as 10 x 1 ms (noise-free)
    a, b = MotorPlant(noise=False), MotorPlant(noise=False)
    a.step(-1.0, 0.01)
    for _ in range(10):
        b.step(-1.0, 1e-3)
    assert a.w == pytest.approx(b.w, rel=1e-12) and a.ia == pytest.approx(b.ia, rel=1e-12)


def test_errors_are_labkit_errors():
    with pytest.raises(LabkitError, match="Ra"):
        MotorParams(Ra=-1.0)
    with pytest.raises(LabkitError, match="unknown MotorParams"):
        MotorParams().replace(Rb=1.0)
    with pytest.raises(LabkitError, match="finite"):
        MotorPlant().step(float("nan"), 1e-3)
    with pytest.raises(LabkitError, match="n_bits"):
        motor.prbs(4)
    with pytest.raises(LabkitError, match="non-empty"):
        MotorPlant().record([])


def test_prbs_is_maximal_length():
    seq = motor.prbs(7)
    assert seq.size == 127 and set(np.unique(seq)) == {-1.0, 1.0}
    assert int((seq > 0).sum()) == 64          # an m-sequence has one more 1 than 0
    # two-level autocorrelation: -1 at every non-zero lag
    for lag in (1, 5, 60):
        assert float(seq @ np.roll(seq, lag)) == -1.0


def test_generate_data_small_and_loadable(tmp_path):
    paths = motor.generate_data(tmp_path, 7)
    assert sorted(p.name for p in paths) == sorted(motor.EXPERIMENTS)
    assert sum(p.stat().st_size for p in paths) < 400_000
    for p in paths:
        cap = load(p)
        assert cap.meta["bench"] == "motor" and cap.meta["seed"] in (7, 8, 9)
        # seed 7 is another unit of the motor: its parameters 5-15 % from the handout's
        unit, nominal = MotorParams(**cap.meta["params"]), MotorParams()
        for name in ("Ra", "La", "J", "f", "Kg", "Tc"):
            ratio = getattr(unit, name) / getattr(nominal, name)
            assert 1.05 - 1e-9 <= max(ratio, 1 / ratio) <= 1.15 + 1e-9, (name, ratio)
        assert unit.Ka == unit.Kg and unit.Kt == nominal.Kt
    again = motor.generate_data(tmp_path / "again", 7)
    assert [p.read_bytes() for p in again] == [p.read_bytes() for p in paths]


def test_shipped_data_is_what_the_generator_writes(tmp_path):
    from labkit.commands.data import DEFAULT_SEED

    fresh = motor.generate_data(tmp_path, DEFAULT_SEED)
    for p in fresh:
        shipped = data_path("motor", p.name)
        assert shipped.read_bytes() == p.read_bytes(), f"{shipped} is stale: regenerate it"
    cap = load(data_path("motor", "exp43_prbs.csv"))
    assert math.isclose(cap.dt, 1e-3, rel_tol=1e-9)
    assert cap.names == ["u", "va", "vi", "vt"]
