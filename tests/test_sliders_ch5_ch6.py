"""Slider callbacks of chapters 5 and 6: plain functions, then the ipywidgets wiring."""

from __future__ import annotations

import numpy as np
import pytest

control = pytest.importorskip("control")
pytest.importorskip("matplotlib")

from labkit.design import rst_place
from labkit.design.rst import poly_from_poles
from labkit.ui.sliders import SliderError, ch5, ch6


@pytest.fixture(scope="module")
def s5():
    return ch5.default_state()


@pytest.fixture(scope="module")
def s6():
    return ch6.default_state()


def test_ch5_update_places_the_poles_and_tracks(s5):
    res = ch5.update(s5, zeta=0.8, wn=30.0, p3=0.95, obs=0.7)
    assert res.ok and res.separation_error < 1e-9
    Ts = s5.Ts
    wd = 30.0 * np.sqrt(1 - 0.8**2)
    want = np.exp(Ts * complex(-0.8 * 30.0, wd))
    assert np.min(np.abs(res.ctrl_poles - want)) < 1e-12
    np.testing.assert_allclose(np.sort(res.obs_poles.real), [0.56, 0.7])
    # the simulated loop reaches the reference and rejects the load step
    k_load = int(round(s5.t_load / Ts))
    assert res.y[k_load - 1] == pytest.approx(s5.r_step, rel=2e-3)
    assert res.load_dip > 0.01
    assert "all specs:" in res.readout and res.passed
    # observer error: starts at 0 (xh0 = x0 = 0) and stays 0 without a disturbance
    assert np.max(res.obs_error[:k_load]) < 1e-9


def test_ch5_slower_observer_worsens_the_load_dip(s5):
    fast = ch5.update(s5, obs=0.5)
    slow = ch5.update(s5, obs=0.95)
    assert slow.load_dip > 3 * fast.load_dip
    # the controller gains do not depend on the observer (separation)
    np.testing.assert_allclose(fast.K, slow.K)
    assert fast.ki == pytest.approx(slow.ki)


def test_ch5_faster_poles_use_more_control_and_can_fail(s5):
    slow = ch5.update(s5, wn=20.0)
    fast = ch5.update(s5, wn=110.0, zeta=0.5, p3=0.8)
    assert fast.settling_time < slow.settling_time
    assert np.max(np.abs(fast.u)) > np.max(np.abs(slow.u))
    # +/-0.5 V: the clamp is hit, conditional integration (signed, PROTOCOL.md) keeps it fine
    res = ch5.update(ch5.default_state(u_limits=(-0.5, 0.5)), wn=110.0, zeta=0.5, p3=0.8)
    assert np.max(np.abs(res.u)) == pytest.approx(0.5) and res.passed
    # +/-0.3 V cannot hold the step against the load: the output never settles, FAIL (no crash)
    tight = ch5.default_state(u_limits=(-0.3, 0.3))
    res = ch5.update(tight, wn=110.0, zeta=0.5, p3=0.8)
    assert np.max(np.abs(res.u)) <= 0.3 + 1e-12
    assert not res.passed and "FAIL" in res.readout and np.isnan(res.settling_time)
    with pytest.raises(SliderError, match="zeta"):
        ch5.update(s5, zeta=0.0)


def test_ch6_defaults_are_the_seed_design(s6):
    res = ch6.update(s6, aux1=0.1, aux2=0.0, hr_order=0, adc_bits=16)
    np.testing.assert_allclose(res.S, [1, -0.5503, -0.4497], rtol=2e-3)
    np.testing.assert_allclose(res.R, [55.788, -110.465, 54.702], rtol=2e-3)
    assert res.overshoot == pytest.approx(4.95, abs=0.02)
    assert res.rise_time == pytest.approx(4.85e-3, abs=s6.Ts)
    assert res.un_3000_db == pytest.approx(-0.2, abs=0.1)
    assert res.un_max_db == pytest.approx(46.0, abs=1.0)
    assert "max |U/N|" in res.readout and "FAIL" in res.readout     # 46 dB > the 40 dB budget


def test_ch6_aux_poles_and_hr_reduce_noise_not_tracking(s6):
    base = ch6.update(s6, aux1=0.0, aux2=0.0, hr_order=0, adc_bits=12)
    better = ch6.update(s6, aux1=0.5, aux2=0.5, hr_order=1, beta=1.0, adc_bits=12)
    assert better.un_max_db < base.un_max_db - 15
    assert better.u_noise_rms < base.u_noise_rms / 4
    assert better.overshoot == pytest.approx(base.overshoot, abs=0.05)   # T = R(1): same y
    assert better.passed
    # H_R = 1 + z^-1 puts a zero of R at z = -1: R(-1) = 0, the loop is open at Nyquist
    assert abs(np.polyval(better.R[::-1], -1.0)) < 1e-9
    # same numbers as the design function called directly
    A, B = ch6.sampled_plant(s6.Ts)
    d = rst_place(A, B, poly_from_poles(list(ch6.desired_pair(s6.Ts)) + [0.5, 0.5]),
                  Hr=(1, 1))
    np.testing.assert_allclose(better.R, d.R)


def test_ch6_adc_bits(s6):
    q = [ch6.update(s6, adc_bits=b).u_noise_rms for b in (10, 12, 16)]
    assert q[0] > 2 * q[1] > 2 * q[2]
    with pytest.raises(SliderError, match="adc_bits"):
        ch6.update(s6, adc_bits=11)
    with pytest.raises(SliderError, match="hr_order"):
        ch6.update(s6, hr_order=3)


def test_widgets_redraw_on_slider_move():
    pytest.importorskip("ipywidgets")
    p5 = ch5.make_widget()
    first = p5.readout.value
    n = p5.renders
    p5.controls["obs"].value = 0.9
    assert p5.renders == n + 1 and p5.readout.value != first
    assert p5.explorer.result.obs_poles[0] == pytest.approx(0.9)
    assert p5.image.value[:8] == b"\x89PNG\r\n\x1a\n"
    p6 = ch6.make_widget()
    before = p6.explorer.result.un_max_db
    p6.controls["hr_order"].value = 1
    assert p6.explorer.result.un_max_db < before
    assert "H_R=(1+1.00z^-1)^1" in p6.readout.value


def _texts(fig):
    return [t.get_text() for t in fig.findobj(lambda a: hasattr(a, "get_text"))]


@pytest.mark.parametrize("mod", [ch5, ch6])
def test_panel_readout_once_zoom_near_one_and_first_line_fits(mod):
    """Issue 10 item 5: the readout is the HTML only (not repeated in the figure), its first
    line is short and never wraps, and a close-up panel separates the poles near z = 1."""
    ex = (ch5.Ch5Explorer if mod is ch5 else ch6.Ch6Explorer)()
    _, text = ex.move(encode=False)
    fig = ex.explorer.figure
    assert ex.explorer.ax_text is None
    body = text.splitlines()
    assert not any(line in t for t in _texts(fig) for line in body[1:] if line.strip())
    assert len(body[0]) <= 48
    from labkit.ui.sliders import readout_html
    assert "white-space:pre;" in readout_html(text)
    # the close-up: every pole of the result within its limits is drawn there, and the
    # closest pair of distinct poles near z = 1 is several marker sizes apart on its scale
    zoom = ex.explorer.ax_zoom
    x0, x1, y0, y1 = zoom.get_xlim() + zoom.get_ylim()
    assert (x0, x1, y0, y1) == pytest.approx(ex.state.zoom)
    near = np.unique(np.round(np.concatenate([np.atleast_1d(v) for v in
                                              ex.result.poles.values()]), 9))
    near = near[(near.real > x0) & (near.real < x1) & (np.abs(near.imag) < y1)]
    assert near.size >= 3
    drawn = np.concatenate([ln.get_xdata() + 1j * ln.get_ydata()
                            for _, ln, _ in ex.explorer._zoom_lines])
    for p in near:
        assert np.min(np.abs(drawn - p)) < 1e-8
    # on the main panel these poles lie within a few hundredths: the zoom spreads them
    gaps = np.abs(near[:, None] - near[None, :])[np.triu_indices(near.size, 1)]
    assert gaps.min() / (x1 - x0) > 0.1
    main = ex.explorer.ax_z.get_xlim()
    assert gaps.min() / (main[1] - main[0]) < 0.03


@pytest.mark.parametrize("name", ["slider_update_ms_ch5", "slider_update_ms_ch6"])
def test_panel_moves_only_blit_and_are_benchmarked(name):
    """A slider move redraws only the changed artists (one full draw at start); its time is a
    benchmark figure (``python -m labkit bench --only placement``, goal < 20 ms), not an
    assertion here."""
    from labkit.benchmarks import placement

    ex = ch5.Ch5Explorer() if name.endswith("ch5") else ch6.Ch6Explorer()
    moves = ([dict(obs=o) for o in (0.5, 0.6, 0.7)] if name.endswith("ch5")
             else [dict(aux1=a) for a in (0.0, 0.1, 0.2)])
    m = placement.measure_panel_update(ex, moves)
    assert m["full_redraws"] == 0 and m["moves"] == 3 and m["median_ms"] > 0


def test_ch6_ideal_response_is_the_sampled_loop(s6):
    """The linear filters ch6 uses for the noise-free response give the sample-by-sample
    loop's numbers (labkit.design.rst.simulate_rst), and the clamp falls back to that loop."""
    from labkit.design.rst import simulate_rst
    res = ch6.update(s6, aux1=0.3, hr_order=1, beta=0.5)
    r = np.full(res.t.size, s6.r_step)
    loop = simulate_rst(res.design, r, u_limits=s6.u_limits)
    fast = ch6._ideal_response(res.design, r, s6.u_limits)
    np.testing.assert_allclose(fast["y"], loop["y"], atol=1e-9)
    np.testing.assert_allclose(fast["u"], loop["u"], atol=1e-9)
    tight = (-0.2, 0.2)
    clamped = ch6._ideal_response(res.design, r, tight)
    assert np.max(clamped["u"]) == pytest.approx(0.2)
    np.testing.assert_allclose(clamped["y"], simulate_rst(res.design, r, u_limits=tight)["y"])
