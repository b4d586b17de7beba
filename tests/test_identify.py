"""labkit.identify: equivalents from figures of merit (seed 000 eqs 6-12, errata) and
least-squares step fits."""

import math

import numpy as np
import pytest

from labkit.identify import (IdentifyError, compare_models, first_order_from_band_time,
                             fit_step, second_order_from_figures, simulate_step,
                             unit_step_from_poles)


def test_eq7_first_order_equivalent_errata():
    G = first_order_from_band_time(4.88e-3)
    num, den = G.num[0][0], G.den[0][0]
    assert den[1] == pytest.approx(613.9, abs=0.05)
    assert num[0] == pytest.approx(den[1])          # 613.9/(s+613.9), not 631.9


def test_eq11_second_order_equivalent_errata():
    G, zeta, wn = second_order_from_figures(16.3265, 33.4e-3)
    den = G.den[0][0]
    assert zeta == pytest.approx(0.499706, abs=1e-6)
    assert wn == pytest.approx(108.5895, abs=5e-4)
    assert den[1] == pytest.approx(108.5, abs=0.05)
    assert den[2] == pytest.approx(11792, abs=1)
    assert G.num[0][0][0] == pytest.approx(den[2])


def test_eq12_equivalent_implies_35ms_peak():
    # eq 12: zeta 0.4997062, wn 103.330164 -> 10680/(s^2+103.3s+10680), t_pk = 35.1 ms
    import control as ct

    wn, zeta = 103.330164, 0.4997062
    assert wn ** 2 == pytest.approx(10680, abs=5)   # the seed rounds to 4 digits
    assert 2 * zeta * wn == pytest.approx(103.3, abs=0.05)
    tp = math.pi / (wn * math.sqrt(1 - zeta ** 2))
    assert tp == pytest.approx(35.1e-3, abs=0.05e-3)
    G, _, _ = second_order_from_figures(16.3265, tp)
    assert ct.dcgain(G) == pytest.approx(1.0)


def test_unit_step_from_poles_matches_python_control():
    import control as ct

    t = np.linspace(0, 0.2, 401)
    for poles in ([-650.0], [-50 + 90j, -50 - 90j], [-600.0, -54 + 94j, -54 - 94j],
                  [-100.0, -100.0]):
        den = np.real(np.poly(poles))
        G = ct.tf([den[-1]], den)
        ref = np.squeeze(ct.step_response(G, T=t).outputs)
        assert np.max(np.abs(unit_step_from_poles(poles, t) - ref)) < 1e-5
    assert np.all(unit_step_from_poles([-1.0], np.array([-1.0, 0.0])) == 0.0)


def _record(model_poles, K=0.98, b=1.01, delay=0.0, seed=0, sigma=1.5e-3, lsb=3.6e-3,
            dt=1e-4, n=2500, pre=250):
    rng = np.random.default_rng(seed)
    t = (np.arange(n) - pre) * dt
    y = b + K * 0.5 * unit_step_from_poles(model_poles, t - delay)
    y = y + rng.normal(0, sigma, t.size)
    return t, np.round(y / lsb) * lsb


def test_fit_third_order_recovers_parameters():
    a, wn, z = 640.0, 108.0, 0.48
    wd = wn * math.sqrt(1 - z * z)
    t, y = _record([-a, complex(-z * wn, wd), complex(-z * wn, -wd)])
    r = fit_step(t, y, "third", u0=1.0, u1=1.5)
    assert r.params["a"] == pytest.approx(a, rel=0.02)
    assert r.params["wn"] == pytest.approx(wn, rel=0.005)
    assert r.params["zeta"] == pytest.approx(z, rel=0.005)
    assert r.params["K"] == pytest.approx(0.98, rel=0.002)
    assert r.rms < 2.5e-3 and r.fit_percent > 98
    assert r.den[0] == 1.0 and r.den[-1] == pytest.approx(a * wn * wn, rel=0.03)
    assert r.num[0] == pytest.approx(r.params["K"] * r.den[-1], rel=1e-9)
    d = r.as_dict()
    assert set(d) >= {"num", "den", "delay", "rms", "fit_percent"}


def test_fit_fopdt_and_second_with_delay():
    t, y = _record([-1 / 0.004], K=1.2, delay=0.003, dt=4e-5)
    r = fit_step(t, y, "fopdt", u0=1.0, u1=1.5)
    assert r.params["tau"] == pytest.approx(0.004, rel=0.02)
    assert r.delay == pytest.approx(0.003, rel=0.02)
    assert r.params["K"] == pytest.approx(1.2, rel=0.005)
    wn, z = 300.0, 0.6
    wd = wn * math.sqrt(1 - z * z)
    t, y = _record([complex(-z * wn, wd), complex(-z * wn, -wd)], delay=0.002, dt=4e-5)
    r = fit_step(t, y, "second", u0=1.0, u1=1.5, delay=True)
    assert r.params["wn"] == pytest.approx(wn, rel=0.01)
    assert r.params["zeta"] == pytest.approx(z, rel=0.01)
    assert r.delay == pytest.approx(0.002, rel=0.03)


def test_first_order_fit_of_a_second_order_record_is_poor():
    wn, z = 108.0, 0.48
    wd = wn * math.sqrt(1 - z * z)
    t, y = _record([complex(-z * wn, wd), complex(-z * wn, -wd)])
    first = fit_step(t, y, "first", u0=1.0, u1=1.5)
    second = fit_step(t, y, "second", u0=1.0, u1=1.5)
    assert second.rms < 0.1 * first.rms
    assert first.fit_percent < 90 < second.fit_percent


def test_fit_report_predict_and_plot():
    import matplotlib

    matplotlib.use("Agg")
    t, y = _record([-500.0])
    r = fit_step(t, y, "first", u0=1.0, u1=1.5)
    assert np.allclose(r.predict(t), r.yhat)
    assert np.allclose(r.residuals, y - r.yhat)
    fig = r.plot()
    assert len(fig.axes) == 2
    assert "tau" in r.summary()
    assert r.tf().den[0][0][0] == pytest.approx(r.params["tau"])


def test_compare_models_ranks_the_true_model_first():
    import control as ct

    a, wn, z = 640.0, 108.0, 0.48
    wd = wn * math.sqrt(1 - z * z)
    t, y = _record([-a, complex(-z * wn, wd), complex(-z * wn, -wd)], K=1.0)
    true = ct.tf([a * wn * wn], np.polymul([1, a], [1, 2 * z * wn, wn * wn]))
    wrong = ct.tf([wn * wn], [1, 2 * 0.7 * wn, wn * wn])
    out = compare_models(t, y, {"true": true, "wrong": wrong})
    assert out["true"]["rms"] < 2.5e-3 < out["wrong"]["rms"]
    assert out["true"]["metrics"].overshoot == pytest.approx(out["measured"]["metrics"].overshoot,
                                                           abs=0.6)
    ys = simulate_step(true, t, baseline=1.01)
    assert ys[0] == 1.01 and ys[-1] == pytest.approx(1.51, abs=1e-3)


@pytest.mark.parametrize("kwargs,msg", [
    ({"model": "fourth"}, "unknown model"),
    ({"model": "second", "u0": 1.0, "u1": 1.0}, "equal"),
    ({"model": "first", "delay": True}, "fopdt"),
])
def test_fit_errors(kwargs, msg):
    t, y = _record([-500.0])
    with pytest.raises(IdentifyError, match=msg):
        fit_step(t, y, **kwargs)


def test_fit_of_flat_record_is_a_clear_error():
    t = np.arange(100) * 1e-3
    with pytest.raises(IdentifyError, match="no step"):
        fit_step(t, np.ones(100), "second")
