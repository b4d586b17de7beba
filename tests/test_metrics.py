"""labkit.metrics: models on a fine grid (eq 13, closed forms) and noisy measured records."""

import math

import numpy as np
import pytest

from labkit.identify import unit_step_from_poles
from labkit.metrics import MetricsError, model_step_metrics, step_metrics


def test_eq13_fine_grid_errata():
    import control as ct

    G = ct.tf([7239000], [1, 722.4, 78410, 7239000], name="eq13")
    m = model_step_metrics(G)
    assert m.rise_time == pytest.approx(15.41e-3, abs=0.01e-3)
    assert m.settling_time == pytest.approx(50.38e-3, abs=0.01e-3)
    # errata: 16.044 %; the exact value on an arbitrarily fine grid is 16.047 %
    assert m.overshoot == pytest.approx(16.044, abs=0.005)
    assert m.peak_time == pytest.approx(35.17e-3, abs=0.01e-3)
    assert m.y0 == 0.0 and m.yinf == pytest.approx(1.0)


def test_first_order_closed_form():
    import control as ct

    tau, K = 0.1, 2.0
    m = model_step_metrics(ct.tf([K], [tau, 1]), u0=1.0, u1=1.5)
    assert m.y0 == pytest.approx(2.0) and m.yinf == pytest.approx(3.0)
    assert m.rise_time == pytest.approx(tau * math.log(9), rel=1e-6)
    assert m.delay_time == pytest.approx(tau * math.log(2), rel=1e-6)
    assert m.settling_time == pytest.approx(tau * math.log(20), rel=1e-6)
    assert m.overshoot == 0.0


@pytest.mark.parametrize("zeta,wn", [(0.5, 100.0), (0.2, 10.0), (0.7, 3.0)])
def test_second_order_closed_form(zeta, wn):
    import control as ct

    m = model_step_metrics(ct.tf([wn ** 2], [1, 2 * zeta * wn, wn ** 2]), band=0.02)
    wd = wn * math.sqrt(1 - zeta ** 2)
    assert m.overshoot == pytest.approx(100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2)),
                                        abs=1e-4)
    assert m.peak_time == pytest.approx(math.pi / wd, rel=1e-5)
    # the envelope bounds the settling time from above
    envelope = -math.log(0.02 * math.sqrt(1 - zeta ** 2)) / (zeta * wn)
    assert 0.8 * envelope < m.settling_time <= envelope * (1 + 1e-6)


def _noisy_record(seed, zeta=0.48, wn=108.0, y0=1.012, dy=0.487, sigma=1.5e-3, lsb=3.6e-3):
    rng = np.random.default_rng(seed)
    t = (np.arange(2500) - 250) * 1e-4
    wd = wn * math.sqrt(1 - zeta ** 2)
    p = [complex(-zeta * wn, wd), complex(-zeta * wn, -wd)]
    clean = y0 + dy * unit_step_from_poles(p, t)
    noisy = clean + rng.normal(0, sigma, t.size)
    return t, clean, np.round(noisy / lsb) * lsb


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_noisy_quantised_record_near_truth(seed):
    t, clean, y = _noisy_record(seed)
    truth = step_metrics(t, clean, y0=1.012, yinf=1.012 + 0.487, peak_window=0.0)
    m = step_metrics(t, y)
    assert m.y0 == pytest.approx(1.012, abs=1e-3)
    assert m.yinf == pytest.approx(1.499, abs=1.5e-3)
    assert m.rise_time == pytest.approx(truth.rise_time, rel=0.02)
    assert m.delay_time == pytest.approx(truth.delay_time, rel=0.02)
    assert m.peak_time == pytest.approx(truth.peak_time, rel=0.02)
    assert m.peak == pytest.approx(truth.peak, abs=1.5e-3)
    assert m.overshoot == pytest.approx(truth.overshoot, abs=0.5)
    assert m.settling_time == pytest.approx(truth.settling_time, rel=0.03)
    assert m.settled


def test_baseline_convention_seed_v0():
    t, clean, y = _noisy_record(3)
    measured = step_metrics(t, y)
    seed_conv = step_metrics(t, y, y0=1.0)
    assert seed_conv.y0 == 1.0 and seed_conv.y0_source == "given"
    # a 12 mV baseline difference changes the overshoot by about 2.5 % of its value
    assert seed_conv.overshoot < measured.overshoot
    assert measured.overshoot - seed_conv.overshoot == pytest.approx(
        measured.overshoot * 0.012 / 0.499, rel=0.1)


def test_falling_step_and_no_pre_segment():
    t = np.linspace(0, 1, 1001)
    y = 5 - 2 * (1 - np.exp(-t / 0.1))
    m = step_metrics(t, y)
    assert m.y0_source.startswith("first sample")
    assert m.rise_time == pytest.approx(0.1 * math.log(9), rel=1e-3)
    assert m.yinf == pytest.approx(3.0, abs=1e-3)
    assert m.overshoot < 0.01


def test_zoomed_window_after_the_step_is_refused_unless_y0_given():
    # a scope window that starts 20 ms after the step (trigger point negative): its first
    # sample is not the initial level, so the figures would be meaningless
    tau = 5e-3
    t = 0.02 + np.arange(500) * 1e-4
    y = 1.0 + 0.5 * (1 - np.exp(-t / tau))
    with pytest.raises(MetricsError, match="starts at t = 0.02 s.*zoomed window.*pre-trigger segment.*y0="):
        step_metrics(t, y)
    m = step_metrics(t, y, y0=1.0)
    assert m.yinf == pytest.approx(1.5, abs=1e-3)
    # a record whose first sample is one period after the step is still accepted
    t1 = np.arange(1, 1001) * 1e-3
    m1 = step_metrics(t1, 1 - np.exp(-t1 / 0.1))
    assert m1.y0_source.startswith("first sample")


def test_not_settled_gives_nan_and_null_json():
    t = np.linspace(-0.1, 1.5, 1601)
    y = np.where(t < 0, 0.0, 1 - np.exp(-t / 0.5))
    m = step_metrics(t, y, yinf=1.0, band=0.02)
    assert not m.settled and math.isnan(m.settling_time)
    assert m.as_dict()["settling_time"] is None


@pytest.mark.parametrize("t,y,msg", [
    (np.arange(10.0), np.ones(10), "no step"),
    (np.arange(5.0), np.arange(5.0), "fewer than 10"),
    (np.arange(20.0), np.r_[np.arange(19.0), np.nan], "NaN"),
    (np.r_[0, 0, np.arange(18.0)], np.arange(20.0), "increasing"),
])
def test_bad_records(t, y, msg):
    with pytest.raises(MetricsError, match=msg):
        step_metrics(t, y)


def test_model_metrics_with_dead_time_and_unstable_model():
    import control as ct

    G = ct.tf([1.0], [0.2, 1.0])
    plain, delayed = model_step_metrics(G), model_step_metrics(G, delay=0.05)
    assert delayed.delay_time == pytest.approx(plain.delay_time + 0.05, rel=1e-6)
    assert delayed.rise_time == pytest.approx(plain.rise_time, rel=1e-6)
    with pytest.raises(MetricsError, match="not stable"):
        model_step_metrics(ct.tf([1.0], [1.0, -1.0]))


def test_times_are_printed_in_the_unit_that_suits_them():
    from labkit.metrics import format_time

    assert format_time(415.922222) == "415.922 s"
    assert format_time(0.0153) == " 15.300 ms"
    assert format_time(8.5e-5) == " 85.000 us"
    assert format_time(float("nan")) == "   n/a"
    # a thermal step (tau = 190 s): seconds, not 415922 ms
    t = np.linspace(-50, 2000, 4101)
    y = np.where(t < 0, 25.0, 25.0 + 10 * (1 - np.exp(-np.clip(t, 0, None) / 190.0)))
    text = step_metrics(t, y).summary("degC")
    line = next(ln for ln in text.splitlines() if ln.startswith("rise"))
    value, unit = line.split()[-2:]
    assert unit == "s" and float(value) == pytest.approx(190.0 * np.log(9), rel=2e-3)


def test_non_finite_step_time_or_levels_are_refused():
    t = np.linspace(-1, 1, 201)
    y = (t >= 0).astype(float)
    for kw in ({"t0": float("nan")}, {"y0": float("inf")}, {"yinf": float("nan")}):
        with pytest.raises(MetricsError, match="must be a finite number"):
            step_metrics(t, y, **kw)
