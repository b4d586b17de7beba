"""Chapter 2 sliders: the PI by second-order matching of seed 001 section 3.2.2 on the motor
(zeta, wn, the reference step, the anti-windup mode)."""

from __future__ import annotations

import io

import ipywidgets as w
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from labkit.design.pid import pi_explore
from labkit.ui.sliders import Panel, check_range
from labkit.i18n import _

__all__ = ["pi_explorer_widget"]


def pi_explorer_widget(zeta: float = 0.5912, wn: float = 10.0, step: float = 2.0,
                       aw: str = "none", K: float = 1.2592, tau: float = 0.21,
                       ylabel: str = "tach [V]"):
    """Slider panel (``labkit.ui.sliders.Panel``): zeta, wn, the reference step and the
    anti-windup mode, with the loop's response and control signal, on the board
    ``K/(tau s + 1)`` (default: the handout's; ``ylabel`` names its output). The wn slider
    spans 5-40 rad/s, widened to include ``wn``. Display ``panel.widget``."""
    wn_lo, wn_hi = min(5.0, float(wn)), max(40.0, float(wn))
    style = {"description_width": "110px"}
    layout = w.Layout(width="340px")
    controls = {
        "zeta": w.FloatSlider(value=check_range("zeta", zeta, 0.3, 1.5), min=0.3, max=1.5,
                              step=0.01, description=_("zeta"), continuous_update=False,
                              style=style, layout=layout),
        "wn": w.FloatSlider(value=check_range("wn", wn, wn_lo, wn_hi), min=wn_lo, max=wn_hi,
                            step=0.5, description=_("wn [rad/s]"), continuous_update=False,
                            style=style, layout=layout),
        "step": w.FloatSlider(value=check_range("step", step, 0.5, 12.0), min=0.5, max=12.0,
                              step=0.5, description=_("step of r [V]"), continuous_update=False,
                              style=style, layout=layout),
        "aw": w.Dropdown(options=["none", "clamp", "backcalc"], value=aw,
                         description=_("anti-windup"), style=style, layout=layout),
    }

    def render(v):
        res = pi_explore(v["zeta"], v["wn"], step=v["step"], aw=v["aw"], K=K, tau=tau)
        fig = Figure(figsize=(5.5, 3.6), dpi=72)
        FigureCanvasAgg(fig)
        a1, a2 = fig.subplots(2, 1, sharex=True)
        lp = res.loop
        a1.plot(lp.t, lp.y, label="y")
        a1.plot(lp.t, lp.r, ":", color="gray", label="r")
        a2.plot(lp.t, lp.u, label="u (clamped)")
        a2.plot(lp.t, lp.v, "--", lw=0.8, label="v (PI output)")
        a1.set_ylabel(ylabel)
        a2.set_ylabel("u [V]")
        a2.set_xlabel("t [s]")
        a1.legend(fontsize=7)
        a2.legend(fontsize=7)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png")
        return buf.getvalue(), res.readout

    return Panel(controls, render, title=_("<b>Chapter 2</b>: PI by matching, amplifier +/-15 V"))
