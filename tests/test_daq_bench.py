"""Chapter-2 experiments of seed 001 on the virtual bench (labkit.virtual.motor, section 2.3)."""

from __future__ import annotations

import numpy as np
import pytest

from labkit.virtual import motor as m


def test_acquisition_is_the_sine_within_the_adc_resolution():
    rec = m.sine_acquisition(2.0, 4.5, Ts=1e-3, duration=1.0, noise_rms=0.0)
    assert rec.t.size == 1001 and rec.Ts == 1e-3
    truth = 4.5 * np.sin(2 * np.pi * 2.0 * rec.t)
    assert np.max(np.abs(rec.adc - truth)) <= m.PCI1711.adc_step / 2 + 1e-12
    assert rec.t_scope.size == 10001 and rec.ch2.size == 0
    with pytest.raises(m.MotorBenchError, match="Ts"):
        m.sine_acquisition(Ts=0.0)


def test_offset_is_zeroed_to_millivolts():
    raw = m.sine_output(0.0, knob=0.0, duration=0.2)
    assert np.mean(raw.ch2) == pytest.approx(-15.0)          # +5 V x -5 saturates
    knob, hist = m.zero_offset()
    assert knob == pytest.approx(m.BOARD_OUTPUT_OFFSET, abs=0.01)
    assert abs(hist[-1][1]) < 5e-3 and len(hist) < 10
    out = m.sine_output(4.5, knob=knob, duration=2.0)
    assert np.max(out.ch2) == pytest.approx(4.5, abs=0.05)
    assert abs(np.mean(out.ch2)) < 0.02


def test_loopback_holds_each_sample_and_aliases_above_nyquist():
    fast = m.sine_loopback(Ts=1e-3, noise_rms=0.0)
    slow = m.sine_loopback(Ts=20e-3, noise_rms=0.0)
    err_fast = np.max(np.abs(fast.ch2 - fast.ch1))
    err_slow = np.max(np.abs(slow.ch2 - slow.ch1))
    # the hold's worst error is the sine's slope times h: 2 pi f A h
    assert err_fast <= 2 * np.pi * 2 * 4.5 * 1e-3 + 0.05
    assert err_slow == pytest.approx(2 * np.pi * 2 * 4.5 * 20e-3, rel=0.1)
    # 48 Hz sampled at 50 Hz: the output is a 2 Hz sine (50 - 48), phase reversed
    alias = m.sine_loopback(freq=48.0, Ts=20e-3, noise_rms=0.0)
    want = -4.5 * np.sin(2 * np.pi * 2.0 * alias.t)
    assert np.max(np.abs(alias.adc - want)) < 0.01
