"""Thermal bench (seed 003), FOPDT identification and the seed-003 PI as written and fixed."""

from __future__ import annotations

import math

import numpy as np
import pytest

from labkit import LabkitError
from labkit import thermal as th
from labkit.io import load
from labkit.virtual.base import Plant
from labkit.virtual.thermal import (THERMAL_BOARD, ThermalPlant, degc_to_pin, generate_data,
                                    pin_to_degc, step_capture)


def test_board_is_the_seed003_arduino():
    assert THERMAL_BOARD.adc_bits == 10 and THERMAL_BOARD.adc_max == 1.1
    assert THERMAL_BOARD.pwm_bits == 8 and THERMAL_BOARD.u_max == 13.0
    assert THERMAL_BOARD.rate_hz == 1.0
    # errata eq 1: the PWM resolution is 13/255 = 0.0510 V, not 0.0051 V
    assert THERMAL_BOARD.quantize_u(0.0510) == pytest.approx(13 / 255, abs=1e-12)
    assert 13 / 255 == pytest.approx(0.0510, abs=5e-5)


def test_plant_interface_and_parameters():
    p = ThermalPlant()
    assert isinstance(p, Plant) and p.name == "thermal" and p.board is THERMAL_BOARD
    assert (p.k, p.tau, p.delay, p.ambient) == (6.068, 189.0, 5.0, 25.9)
    assert pin_to_degc(degc_to_pin(47.3)) == pytest.approx(47.3, abs=1e-12)
    with pytest.raises(LabkitError):
        ThermalPlant(tau=0.0)
    with pytest.raises(LabkitError):
        p.step(1.0, 0.0)
    with pytest.raises(LabkitError):
        p.step(float("nan"), 1.0)


def test_noise_free_step_is_fopdt_plus_sensor_lag():
    p = ThermalPlant(noise_v=0.0)
    u, dt = 7.5, 0.5
    t = np.arange(1, 1201) * dt
    y = np.array([pin_to_degc(p.step(u, dt)) for _ in t])
    # exact cascade k/(tau s+1) * 1/(ts s+1) after the dead time
    s = np.clip(t - p.delay, 0, None)
    a, b = p.tau, p.sensor_tau
    h = 1 - (a * np.exp(-s / a) - b * np.exp(-s / b)) / (a - b)
    np.testing.assert_allclose(y, p.ambient + p.k * u * h, atol=1e-9)
    assert np.all(y[t <= p.delay] == pytest.approx(p.ambient, abs=1e-12))


def test_input_changes_are_delayed_exactly():
    p = ThermalPlant(noise_v=0.0, sensor_tau=0.0)
    for _ in range(3):
        p.step(13.0, 1.0)          # on for 3 s, then off
    ys = [pin_to_degc(p.step(0.0, 1.0)) for _ in range(10)]
    # the heater sees 13 V from t = 5 s to t = 8 s only
    x = 6.068 * 13 * (1 - math.exp(-3 / 189))
    assert ys[-1] == pytest.approx(25.9 + x * math.exp(-5 / 189), abs=1e-9)
    assert ys[1] == pytest.approx(25.9, abs=1e-12)       # t = 5 s: nothing yet


def test_step_capture_reproduces_the_seed_figure_2():
    cap = step_capture()
    assert cap.units["y"] == "degC" and cap.units["u"] == "V"
    assert cap["u"][-1] == pytest.approx(150 / 255 * 13, abs=1e-12)
    assert np.mean(cap["y"][:1]) == pytest.approx(25.9, abs=0.15)
    assert np.mean(cap["y"][-100:]) == pytest.approx(72.3, abs=0.2)   # seed: 72.3 degC
    again = step_capture()
    np.testing.assert_array_equal(cap["y"], again["y"])              # seeded noise
    other = step_capture(ThermalPlant(seed=7))
    assert not np.array_equal(cap["y"], other["y"])


def test_generate_data_writes_a_labkit_log(tmp_path):
    paths = generate_data(tmp_path, 2019)
    assert paths == [tmp_path / "thermal" / "step.csv"]
    cap = load(paths[0])
    assert {"u", "y", "adc", "pwm"} <= set(cap.names)
    assert cap.meta["bench"] == "thermal" and cap.meta["plant"]["k"] == 6.068
    assert len(cap.t) == 1501 and cap.t[-1] == 1500.0


def test_fopdt_from_the_bench_step():
    cap = step_capture()
    u1 = cap["u"][-1]
    m = th.fopdt_63(cap.t, cap["y"], 0.0, u1, 1.0)
    assert m.k == pytest.approx(6.068, rel=0.01)
    assert m.tau == pytest.approx(189.0, rel=0.05)
    assert 5.0 <= m.delay <= 12.0          # dead time + sensor lag, read at a threshold
    ls = th.fopdt_lsq(cap.t, cap["y"], 0.0, u1, 1.0)
    assert ls.k == pytest.approx(6.068, rel=0.005)
    assert ls.tau == pytest.approx(189.0 + 2.0, rel=0.02)   # sensor lag adds to tau
    assert 5.0 <= ls.delay <= 8.0
    assert ls.rms(cap.t, cap["y"]) < 0.08                  # ADC LSB 0.1075 degC
    assert m.rms(cap.t, cap["y"]) < 0.5


def test_fopdt_of_the_real_tclab_step(tclab_csv):
    cap = load(tclab_csv)
    t, y = cap.t, cap["T1"]
    for fit in (th.fopdt_63, th.fopdt_lsq):
        m = fit(t, y, 0.0, 50.0, 0.0)            # Q1: 0 -> 50 % at t = 0
        print(m.summary(uunit="%"), f"rms {m.rms(t, y):.3f} degC")
        assert m.rms(t, y) < 0.5
        assert 0.7 < m.k < 0.85 and 120 < m.tau < 200 and 5 < m.delay < 25


def test_fopdt_errors():
    t = np.arange(50.0)
    with pytest.raises(LabkitError):
        th.fopdt_63(t, np.zeros(50), 0.0, 1.0, 0.0)          # does not move
    with pytest.raises(LabkitError):
        th.fopdt_63(t, t, 1.0, 1.0, 0.0)                     # no input step
    with pytest.raises(LabkitError):
        th.fopdt_63(t[::-1], t, 0.0, 1.0, 0.0)               # time not increasing


def test_seed003_pi_one_sample_by_hand():
    w = th.Seed003PI.as_written()
    assert w.pwm_scale == 19.0 and th.Seed003PI.fixed().pwm_scale == pytest.approx(19.6154, 1e-4)
    assert 19 / (255 / 13) - 1 == pytest.approx(-0.031, abs=5e-4)  # errata: -3.1 %
    code = 260                                # t = (260*1.1/1023 + 0.02)*100 = 29.957 degC
    temp = (code * 1.1 / 1023 + 0.02) * 100
    e = 32.0 - temp
    assert e == pytest.approx(2.0430, abs=1e-4)
    ui = 26 * 0.003 * e
    assert w.step(code) == int((ui + 26 * e) / 6 * 19) == 168   # 168.7 truncated
    assert w.ui == pytest.approx(ui, abs=1e-12)
    assert th.Seed003PI.fixed().ui_max == pytest.approx(78.0)   # 13 V x k = 6


def test_seed003_pi_integer_division_shows_in_the_integrator():
    """Same loop, same temperature in steady state: the integrator of the C code must supply
    255/13 / 19 = 1.032 times more (it makes up the 3.1 % PWM scaling)."""
    w = th.run_pi_on_bench(th.Seed003PI.as_written(), duration=3000)
    f = th.run_pi_on_bench(th.Seed003PI(integer_division=False), duration=3000)
    for cap in (w, f):
        assert np.mean(cap["y"][-600:]) == pytest.approx(32.0, abs=0.1)
    ratio = np.mean(w["ui"][-600:]) / np.mean(f["ui"][-600:])
    assert ratio == pytest.approx((255 / 13) / 19, abs=0.003)


def test_seed003_pi_overshoot_is_the_delay_at_32_degc():
    """r = 32 degC (seed fig. 7): the loop overshoots with or without the fixes; that is the
    ignored 5 s dead time (errata: 17.6 % in the linear model with the delay)."""
    w = th.run_pi_on_bench(th.Seed003PI.as_written(), duration=1800)
    f = th.run_pi_on_bench(th.Seed003PI.fixed(), duration=1800)
    assert th.overshoot(w) > 15.0 and th.overshoot(f) > 15.0


def test_seed003_pi_windup_fixed():
    """r = 60 degC: the PWM saturates for minutes; the 0..255 clamp lets the integrator wind
    far above 78 (the largest useful value) and the loop overshoots; the fixed loop does not."""
    w = th.run_pi_on_bench(th.Seed003PI.as_written(r=60.0), duration=2400)
    f = th.run_pi_on_bench(th.Seed003PI.fixed(r=60.0), duration=2400)
    assert w["ui"].max() > 140.0 and f["ui"].max() <= 78.0
    assert th.overshoot(w) == pytest.approx(14.4, abs=1.0)
    assert th.overshoot(f) < 1.0
    for cap in (w, f):
        assert np.mean(cap["y"][-300:]) == pytest.approx(60.0, abs=0.15)


def test_firmware_pid_on_the_bench_through_the_device_matches_the_design():
    """The matching PI as the firmware's PID (LM35 volts: gain x 100), run by the virtual
    firmware on the thermal bench, against the same discrete loop on the bench's linear model
    (ZOH, 5 samples of delay, sensor lag, 0..13 V clamp): within the ADC/frame quantisation."""
    import control

    from labkit.design import pid
    from labkit.device import connect

    plant = ThermalPlant()
    d = pid.pi_matching(plant.k, plant.tau, 3.5, 0.02, target="eq4")
    ctrl = d.controller(1.0, 0.0, 13.0, aw="clamp", scale=100.0)
    with connect(bench="thermal") as dev:
        assert dev.version()["adc"] == "10,0,1.1"
        dev.upload(ctrl)
        cap = dev.run(1200, ref=float(degc_to_pin(32.0)))
    measured = pin_to_degc(cap["y"])
    gz = control.c2d(plant.transfer_function(delay=False), 1.0)
    g = control.ss(control.tf(gz) * control.tf([1], [1, 0, 0, 0, 0, 0], 1.0))
    sim = pid.simulate_pid(g, d.Kp, d.Ti, Ts=1.0, r=np.full(len(cap.t), 32.0 - plant.ambient),
                           umin=0.0, umax=13.0, aw="clamp")
    err = measured - (plant.ambient + sim.y)
    assert np.sqrt(np.mean(err ** 2)) < 0.1 and np.max(np.abs(err)) < 0.3
    assert np.mean(measured[-200:]) == pytest.approx(32.0, abs=0.1)
