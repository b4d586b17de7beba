"""Chapter-4 slider logic, the design explorer figure and the widget wiring (no browser)."""

from __future__ import annotations

import cmath

import numpy as np
import pytest

import control as ct

from labkit.design import leadlag_cancel
from labkit.ui.sliders import SliderError, readout_html
from labkit.ui.sliders import ch4
from labkit.ui.zplane import (DesignExplorer, ExplorerError, ExplorerView, FigureOfMerit,
                           readout, step_figures)

ZETA, WN = 0.625736, 209.409          # errata 000: p = 0.8655106 + 0.1426490j at 1 ms


@pytest.fixture(scope="module")
def state():
    return ch4.default_state()


def test_update_seed_design_point(state):
    res = ch4.update(state, zeta=ZETA, wn=WN, Ts=1e-3)
    assert res.ok and res.error == ""
    assert res.p == pytest.approx(0.8655106 + 0.1426490j, abs=2e-7)
    assert res.K == pytest.approx(4.1486, abs=1e-4)
    assert res.beta == pytest.approx(0.641194, abs=2e-6)
    assert res.overshoot == pytest.approx(7.70, rel=0.01)
    assert res.settling_time == pytest.approx(0.026, rel=0.01)
    assert res.rise_time == pytest.approx(0.009, rel=0.01)
    assert res.peak_time == pytest.approx(0.021, rel=0.01)
    # minimal closed loop: p, p* and the third pole 0.447218 (errata 000)
    cl = np.sort_complex(res.poles["closed loop"])
    np.testing.assert_allclose(cl, np.sort_complex([res.p, np.conj(res.p), 0.447218]), atol=2e-6)
    # u starts at the operating point input (1 V) plus K times the 0.5 V step
    assert res.u[0] == pytest.approx(1.0 + 0.5 * res.K)
    assert res.u_max == pytest.approx(1.0 + 0.5 * res.K)
    # readout: overshoot passes (<= 8.05 %), the 5 % settling time fails (26 ms > 25.4 ms)
    lines = res.readout.splitlines()
    assert lines[0].startswith("zeta=0.6257 wn=209.41 rad/s Ts=1.000 ms")
    assert any(line.split()[:3] == ["overshoot", "7.70", "%"] and line.endswith("PASS")
               for line in lines)
    assert any(line.startswith("settling 5%") and "26.00 ms" in line and line.endswith("FAIL")
               for line in lines)
    assert lines[-1] == "all specs: FAIL (settling 5%)"
    assert res.passed is False


def test_update_matches_python_control(state):
    res = ch4.update(state, zeta=0.7, wn=180.0, Ts=2e-3)
    Gz = ct.c2d(state.plant, 2e-3, "zoh")
    d = leadlag_cancel(Gz, cmath.exp(2e-3 * complex(-0.7 * 180, 180 * np.sqrt(1 - 0.49))))
    assert res.K == pytest.approx(d.K, rel=1e-12)
    _, y = ct.step_response(d.closed_loop(), T=res.t)
    _, u = ct.step_response(d.effort(), T=res.t)
    np.testing.assert_allclose(res.y, 1.0 + 0.5 * np.squeeze(y), atol=1e-10)
    np.testing.assert_allclose(res.u, 1.0 + 0.5 * np.squeeze(u), atol=1e-9)
    info = ct.step_info(d.closed_loop(), T=res.t, SettlingTimeThreshold=0.05)
    assert res.overshoot == pytest.approx(info["Overshoot"], rel=1e-6)
    assert res.settling_time == pytest.approx(info["SettlingTime"])


def test_more_damping_less_overshoot(state):
    ovs = [ch4.update(state, zeta=z, wn=WN, Ts=1e-3).overshoot for z in (0.5, 0.6, 0.7, 0.8)]
    assert all(a > b for a, b in zip(ovs, ovs[1:]))
    # a more damped design at the same wn meets both specs within the actuator range
    good = ch4.update(state, zeta=0.70, wn=WN, Ts=1e-3)
    assert good.overshoot <= 8.05 and good.settling_time <= 0.0254
    assert good.passed and good.readout.endswith("all specs: PASS")
    # a faster one saturates the actuator: u(0) = 1 V + K * 0.5 V > 3.3 V
    fast = ch4.update(state, zeta=0.75, wn=260.0, Ts=1e-3)
    assert fast.u_max > 3.3 and not fast.passed
    assert fast.readout.endswith("all specs: FAIL (u max)")


def test_radius_angle_equals_zeta_wn(state):
    a = ch4.update(state, zeta=ZETA, wn=WN, Ts=1e-3)
    b = ch4.update(state, radius=abs(a.p), angle=cmath.phase(a.p), Ts=1e-3)
    assert b.zeta == pytest.approx(ZETA, rel=1e-9)
    assert b.wn == pytest.approx(WN, rel=1e-9)
    assert b.K == pytest.approx(a.K, rel=1e-9)
    assert b.readout == a.readout


def test_sampling_rate_changes_the_design(state):
    r1 = ch4.update(state, zeta=ZETA, wn=WN, Ts=1e-3)
    r2 = ch4.update(state, zeta=ZETA, wn=WN, Ts=0.5e-3)
    assert r2.t[1] == pytest.approx(0.5e-3)
    assert r2.K != pytest.approx(r1.K, rel=1e-3)
    assert "Ts=0.500 ms" in r2.readout


def test_no_design_is_reported_not_raised(state):
    res = ch4.update(state, radius=0.3, angle=0.2, Ts=1e-3)
    assert not res.ok and "angle condition" in res.error
    assert "no design: angle condition" in res.readout
    assert np.isnan(res.overshoot) and res.passed is False


def test_unstable_design_is_flagged_in_the_readout(state):
    """At 500 Hz a fast pole still satisfies the angle condition but the third closed-loop
    pole leaves the unit circle: the readout says so (it used to show only FAIL numbers)."""
    res = ch4.update(state, zeta=0.8, wn=340.0, Ts=2e-3)
    assert res.ok and res.passed is False
    assert np.max(np.abs(ct.poles(res.design.closed_loop()))) > 1.0
    assert "warning: closed loop UNSTABLE" in res.readout
    stable = ch4.update(state, zeta=0.8, wn=200.0, Ts=2e-3)
    assert np.max(np.abs(ct.poles(stable.design.closed_loop()))) < 1.0
    assert "warning" not in stable.readout
    # the z-plane panel widens to show the poles outside its zoom, and zooms back
    ex = ch4.Ch4Explorer(state)
    base = ex.explorer.ax_z.get_xlim()
    ex.move(zeta=0.8, wn=340.0, Ts=2e-3, encode=False)
    beta = res.design.beta
    assert beta < -2.0 and ex.explorer.ax_z.get_xlim()[0] < beta < base[0]
    ex.move(zeta=0.8, wn=200.0, Ts=2e-3, encode=False)
    assert ex.explorer.ax_z.get_xlim() == base


@pytest.mark.parametrize("kw, msg", [
    (dict(zeta=1.2, wn=200), "zeta"),
    (dict(zeta=0.6, wn=-1), "wn"),
    (dict(zeta=0.6, wn=200, Ts=0), "Ts"),
    (dict(zeta=0.6), "give zeta and wn"),
    (dict(radius=0.9), "both radius and angle"),
    (dict(zeta="x", wn=200), "must be a number"),
])
def test_bad_arguments(state, kw, msg):
    with pytest.raises(SliderError, match=msg):
        ch4.update(state, **kw)


def test_figure_of_merit_and_readout():
    rows = [FigureOfMerit("overshoot", 7.7, "%", limit=8.05),
            FigureOfMerit("settling", 0.026, "ms", limit=0.0254, scale=1e3),
            FigureOfMerit("u min", -0.1, "V", limit=0.0, sense=">="),
            FigureOfMerit("K", 4.148568, fmt=".6f"),
            FigureOfMerit("bad", float("nan"), "x", limit=1.0)]
    assert [r.passed for r in rows] == [True, False, False, None, False]
    text = readout(rows, title="T")
    assert text.splitlines()[0] == "T"
    assert "7.70 %   <=     8.05 %   PASS" in text
    assert "26.00 ms  <=    25.40 ms  FAIL" in text
    assert "n/a" in text
    assert text.splitlines()[-1] == "all specs: FAIL (settling, u min, bad)"
    assert readout([FigureOfMerit("K", 1.0)]) .splitlines()[-1].startswith("K")
    with pytest.raises(ExplorerError, match="sense"):
        FigureOfMerit("x", 1.0, sense="<")
    assert "&lt;=" in readout_html(text)


def test_step_figures_second_order():
    zeta, wn, Ts = 0.5, 100.0, 1e-4
    G = ct.c2d(ct.tf([wn ** 2], [1, 2 * zeta * wn, wn ** 2]), Ts, "zoh")
    t = np.arange(0, 0.2, Ts)
    _, y = ct.step_response(G, T=t)
    f = step_figures(t, np.squeeze(y))
    assert f["overshoot"] == pytest.approx(100 * np.exp(-np.pi * zeta / np.sqrt(1 - zeta ** 2)),
                                           rel=2e-3)
    assert f["peak_time"] == pytest.approx(np.pi / (wn * np.sqrt(1 - zeta ** 2)), abs=2 * Ts)
    assert np.isnan(step_figures(t, np.full(t.size, np.nan))["overshoot"])
    with pytest.raises(ExplorerError):
        step_figures(t, y[:10])


def test_static_zplane():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from labkit.ui.zplane import zplane

    ax = zplane(poles={"plant": [0.9 + 0.1j, 0.9 - 0.1j], "desired": [0.8 + 0.2j]},
                zeros={"plant": [-0.5]}, limits=(0, 1, -0.5, 0.5), legend_loc="lower left")
    marks = {ln.get_label(): ln for ln in ax.get_lines()}
    np.testing.assert_allclose(marks["plant poles"].get_xydata(), [[0.9, 0.1], [0.9, -0.1]])
    assert marks["desired poles"].get_marker() == "+"
    assert marks["plant zeros"].get_marker() == "o"
    assert ax.get_xlim() == (0, 1) and ax.get_legend() is not None
    plt.close(ax.figure)


def _view(state, **kw):
    return ch4.update(state, **kw).view(state)


def test_explorer_blit_equals_full_draw(state):
    ex = DesignExplorer(groups=("plant", "controller", "closed loop", "desired"),
                        zlimits=state.zlimits, show_readout=False)
    ex.update(_view(state, zeta=ZETA, wn=WN))
    png = ex.png()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert ex.full_draws == 1
    ex.update(_view(state, zeta=0.64, wn=WN))
    ex.draw()
    assert ex.full_draws == 1                  # a small move only blits
    blitted = np.array(ex.figure.canvas.buffer_rgba()).copy()
    ex.draw(full=True)
    full = np.array(ex.figure.canvas.buffer_rgba())
    assert np.mean(np.any(blitted != full, axis=-1)) < 1e-3
    # a big move outside the current limits triggers one full redraw
    ex.update(_view(state, zeta=0.35, wn=80.0))
    ex.draw()
    assert ex.full_draws == 3


def test_explorer_with_readout_and_errors(state):
    ex = DesignExplorer(groups=("plant", "closed loop"))
    view = ExplorerView(poles={"plant": [0.5 + 0.5j, 0.5 - 0.5j]}, zeros={"plant": [-0.5]},
                        t=np.arange(5) * 1e-3, y=np.linspace(0, 1, 5), u=np.ones(5),
                        u_limits=(0, 2), figures=[FigureOfMerit("overshoot", 1.0, "%", 5.0)],
                        title="demo")
    text = ex.update(view)
    assert text.startswith("demo") and text.endswith("all specs: PASS")
    assert ex.png()[:4] == b"\x89PNG"
    with pytest.raises(ExplorerError, match="unknown pole/zero group"):
        ex.update(ExplorerView(poles={"observer": [0.1]}, t=[0, 1], y=[0, 1], u=[0, 1]))
    with pytest.raises(ExplorerError, match="same length"):
        ex.update(ExplorerView(t=[0, 1, 2], y=[0, 1], u=[0, 1]))
    with pytest.raises(ExplorerError, match="time_unit"):
        DesignExplorer(time_unit="min")


def test_widget_wiring_without_browser():
    pytest.importorskip("ipywidgets")
    panel = ch4.make_widget()
    assert panel.renders == 1
    first = panel.readout.value
    assert "overshoot" in first and panel.image.value[:4] == b"\x89PNG"
    panel.controls["zeta"].value = 0.75
    assert panel.renders == 2
    assert panel.controls["wn"].value == 209.5           # snapped to the 0.5 rad/s grid
    expected = ch4.update(panel.explorer.state, zeta=0.75, wn=209.5, Ts=1e-3)
    assert panel.readout.value == readout_html(expected.readout)
    panel.controls["rate"].value = 2000
    assert "Ts=0.500 ms" in panel.readout.value
    with pytest.raises(SliderError, match="rate_hz"):
        ch4.make_widget(rate_hz=123)


def test_widget_polar_mode():
    pytest.importorskip("ipywidgets")
    panel = ch4.make_widget(polar=True)
    assert set(panel.controls) == {"radius", "angle", "rate"}
    r0, a0 = panel.controls["radius"].value, panel.controls["angle"].value
    # the seed pole 0.8655 + 0.1426j: |p| = 0.877, angle 9.4 deg (snapped to the grids)
    assert r0 == pytest.approx(0.877) and a0 == pytest.approx(9.4)
    panel.controls["radius"].value = 0.85
    expected = ch4.update(panel.explorer.state, radius=0.85, angle=np.radians(a0), Ts=1e-3)
    assert panel.readout.value == readout_html(expected.readout)
    # a slower rate keeps the z-plane pole: the same radius/angle is a slower (zeta, wn)
    panel.controls["rate"].value = 500
    res = panel.explorer.result
    assert res.p == pytest.approx(expected.p) and res.wn == pytest.approx(expected.wn / 2)


def test_benchmark_runs(monkeypatch):
    from labkit.benchmarks import placement

    m = placement.measure_slider_update(moves=5)
    assert m["median_ms"] > 0 and m["moves"] == 5
    assert m["full_redraws"] == 0            # zeta moves at a fixed wn only blit
    monkeypatch.setattr(placement, "MOVES", 3)
    rows = list(placement.run())
    assert rows[0]["name"] == "slider_update_ms_ch4" and rows[0]["unit"] == "ms"


# ---- dragging the desired pole (labkit.ui.drag) ------------------------------------------

def _mouse(fig, name, x, y, button=1):
    """Send one matplotlib mouse event at figure pixel (x, y) (origin bottom left)."""
    from matplotlib.backend_bases import MouseEvent
    ev = MouseEvent(name, fig.canvas, x, y, button=button)
    fig.canvas.callbacks.process(name, ev)


def test_pole_from_xy_mirrors_and_clips():
    from labkit.ui import drag
    assert drag.pole_from_xy(0.8, -0.1) == pytest.approx(0.8 + 0.1j)
    p = drag.pole_from_xy(1.5, 0.2)
    assert abs(p) == pytest.approx(drag.R_MAX) and p.imag > 0
    assert cmath.phase(drag.pole_from_xy(0.5, 0.0)) == pytest.approx(drag.ANGLE_MIN)
    with pytest.raises(SliderError, match="finite"):
        drag.pole_from_xy(float("nan"), 0.1)


def test_drag_to_redesigns_like_the_sliders(state):
    from labkit.ui import drag
    d = drag.PoleDragger(state, zeta=ZETA, wn=WN, Ts=1e-3)
    assert d.result.p == pytest.approx(ch4.update(state, zeta=ZETA, wn=WN, Ts=1e-3).p)
    y0 = d.result.y.copy()
    res = d.drag_to(0.85, 0.12)
    exp = ch4.update(state, Ts=1e-3, radius=abs(0.85 + 0.12j), angle=cmath.phase(0.85 + 0.12j))
    assert res.p == pytest.approx(0.85 + 0.12j)
    assert res.K == pytest.approx(exp.K) and res.beta == pytest.approx(exp.beta)
    assert res.readout == exp.readout
    np.testing.assert_allclose(res.y, exp.y)
    assert np.max(np.abs(res.y - y0)) > 1e-3               # the step response changed
    line = d.explorer._y_line.get_ydata()
    np.testing.assert_allclose(line, exp.y)                 # and the figure shows it
    # the closed loop has its pole where the mouse left it
    assert min(abs(q - res.p) for q in res.poles["closed loop"]) < 1e-6


def test_mouse_events_drag_the_pole(state):
    """Press on the desired pole, move, release: the design follows; a press away from the
    pole does not grab it."""
    from labkit.ui import drag
    d = drag.PoleDragger(state, zeta=ZETA, wn=WN, Ts=1e-3)
    fig, ax = d.figure, d.explorer.ax_z
    px, py = ax.transData.transform((d.pole.real, d.pole.imag))
    target = ax.transData.transform((0.80, 0.20))
    _mouse(fig, "button_press_event", px + 40, py + 40)     # not on the pole
    _mouse(fig, "motion_notify_event", *target)
    assert not d.dragging and d.pole == pytest.approx(d.result.p)
    assert abs(d.pole - (0.80 + 0.20j)) > 1e-2
    _mouse(fig, "button_press_event", px + 3, py - 3)       # on it (within pick_px)
    assert d.dragging
    _mouse(fig, "motion_notify_event", *target)
    _mouse(fig, "button_release_event", *target)
    assert not d.dragging
    assert d.pole == pytest.approx(0.80 + 0.20j, abs=1e-9)
    # the conjugate is a handle too
    cx, cy = ax.transData.transform((d.pole.real, -d.pole.imag))
    _mouse(fig, "button_press_event", cx, cy)
    _mouse(fig, "motion_notify_event", *ax.transData.transform((0.9, -0.1)))
    _mouse(fig, "button_release_event", 0, 0)
    assert d.pole == pytest.approx(0.9 + 0.1j, abs=1e-9)


def test_drag_updates_are_timed_for_the_benchmark(state):
    """Every mouse move records its update time (re-design + simulation + redraw), on the Agg
    canvas and on the ipympl one; the figures are benchmarks (``drag_update_ms_ch4``, goal
    < 20 ms), not assertions here."""
    from labkit.benchmarks import placement
    for widget in (False, True):
        m = placement.measure_drag_update(widget, moves=15)
        assert m["moves"] == 5 and m["median_ms"] > 0


def test_drag_widget_on_ipympl(state):
    from labkit.ui import drag
    d = drag.PoleDragger(state, zeta=ZETA, wn=WN, Ts=1e-3)
    box = d.widget()
    assert "lk-drag" in box._dom_classes
    canvas, out = box.children
    assert type(canvas).__module__.startswith("ipympl")
    assert "lk-drag-readout" in out._dom_classes
    px, py = d.pole_pixels()
    assert f'data-px="{px:.1f}"' in out.value and "overshoot" in out.value
    d.drag_to(0.85, 0.12)                                  # a move refreshes the readout
    assert out.value == d.readout_html() and "p=0.850000+0.120000j" in out.value
