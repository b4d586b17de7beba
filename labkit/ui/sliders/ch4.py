"""Chapter 4 sliders: desired closed-loop pole (zeta, wn or radius, angle) and sampling rate.

The callback logic is :func:`update`, a plain function: it samples the plant (ZOH, seed 000
eq 16; cached per Ts), designs the lead-lag controller by cancellation
(:func:`labkit.design.leadlag_cancel`, eqs 17-20), simulates the linear closed loop with a
cheap discrete recursion (``simulate_recursive``: the kit's one sampled loop, eqs 21-25),
computes the figures of merit on the sample instants (python-control ``step_info``
definitions) and compares them with the specs (seed 000, section 2.4: ts5% <= 25.4 ms,
Mp <= 8.05 %) and the actuator limits. :func:`make_widget` wires sliders to it.

Example::

    from labkit.ui.sliders import ch4
    state = ch4.default_state()
    res = ch4.update(state, zeta=0.6257, wn=209.41, Ts=1e-3)
    print(res.readout)          # what the widget shows
    res.overshoot, res.settling_time, res.K, res.beta
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass, field

import control as ct
import ipywidgets as w
import numpy as np

from labkit.design.leadlag import LeadLagError, leadlag_cancel, simulate_recursive
from labkit.specs import z_poles
from labkit.ui.sliders import Panel, SliderError, SliderResult, check_range
from labkit.ui.zplane import DesignExplorer, FigureOfMerit, readout, step_figures
from labkit.i18n import _

#: seed 000 eq 13 = eq 15 (the product of the two identified blocks)
SEED000_NUM = (7239000.0,)
SEED000_DEN = (1.0, 722.4, 78410.0, 7239000.0)

#: sampling rates the widget offers [Hz]
RATES_HZ = (250, 500, 1000, 2000, 5000)


@dataclass
class Ch4State:
    """What stays fixed while the sliders move.

    ``plant``: continuous python-control TransferFunction (default: seed 000 eq 15);
    ``overshoot_max`` [%], ``settling_max`` [s] and ``band``: the specs (seed 000 sec. 2.4:
    halves of the open-loop values); ``u_limits``: actuator range [V] (F28335 PWM 0..3.3 V);
    ``r0``, ``step``: the operating point and step of the experiment (1.0 -> 1.5 V, as in the
    seed); ``horizon`` [s] of the simulated step; ``zlimits`` of the z-plane panel.
    """

    plant: object = None
    overshoot_max: float = 8.05
    settling_max: float = 0.0254
    band: float = 0.05
    u_limits: tuple = (0.0, 3.3)
    r0: float = 1.0
    step: float = 0.5
    horizon: float = 0.08
    zlimits: tuple = (-0.3, 1.1, -0.6, 0.6)
    _gz: dict = field(default_factory=dict, repr=False)

    def __post_init__(self):
        if self.plant is None:
            self.plant = ct.tf(list(SEED000_NUM), list(SEED000_DEN), name="G")
        if not ct.isctime(self.plant, strict=True):
            raise SliderError(_("Ch4State.plant must be a continuous-time transfer function"))

    def plant_z(self, Ts: float):
        """ZOH-sampled plant at Ts (seed 000 eq 16), cached."""
        key = round(Ts, 12)
        if key not in self._gz:
            self._gz[key] = ct.c2d(self.plant, Ts, "zoh", name="Gz")
        return self._gz[key]


def default_state(**kw) -> Ch4State:
    """The seed-000 bench: plant eq 15, specs ts5% <= 25.4 ms, Mp <= 8.05 %."""
    return Ch4State(**kw)


@dataclass
class Ch4Result(SliderResult):
    """Numbers of one slider position. ``ok`` is False when no design exists (``error``
    says why; the figures are NaN). Times in seconds, overshoot in percent, u in volts.
    The common fields (readout, step response, poles and zeros) are those of
    :class:`labkit.ui.sliders.SliderResult`."""

    zeta: float
    wn: float
    Ts: float
    p: complex
    K: float
    alpha: complex
    beta: float
    overshoot: float
    settling_time: float
    rise_time: float
    peak_time: float

    def reference(self, state: Ch4State) -> float:
        return state.r0 + state.step if self.t.size else 1.0


def _pole(zeta, wn, Ts, radius, angle):
    if radius is not None or angle is not None:
        if radius is None or angle is None:
            raise SliderError(_("give both radius and angle (or zeta and wn)"))
        r = check_range("radius", radius, 1e-6, 1.0 - 1e-9)
        a = check_range("angle", angle, 1e-9, math.pi - 1e-9)
        p = cmath.rect(r, a)
        s = cmath.log(p) / Ts
        return p, -s.real / abs(s), abs(s)
    if zeta is None or wn is None:
        raise SliderError(_("give zeta and wn (or radius and angle)"))
    zeta = check_range("zeta", zeta, 1e-6, 1.0 - 1e-9)
    wn = check_range("wn", wn, 1e-9, math.inf)
    return complex(z_poles(zeta, wn, Ts)), zeta, wn


def _figures(state, ov, ts, tr, tp, umax, umin, K, beta):
    nan = float("nan")
    return [
        FigureOfMerit("K", K, "", fmt=".6f"),
        FigureOfMerit("beta", beta, "", fmt=".6f"),
        FigureOfMerit(_("overshoot"), ov, "%", limit=state.overshoot_max),
        FigureOfMerit(_("settling 5%"), ts, "ms", limit=state.settling_max, scale=1e3),
        FigureOfMerit(_("rise 10-90"), tr, "ms", scale=1e3),
        FigureOfMerit(_("peak time"), tp, "ms", scale=1e3),
        FigureOfMerit("u max", umax if np.isfinite(umax) else nan, "V",
                      limit=state.u_limits[1]),
        FigureOfMerit("u min", umin if np.isfinite(umin) else nan, "V", sense=">=",
                      limit=state.u_limits[0]),
    ]


def update(state: Ch4State, zeta: float | None = None, wn: float | None = None,
           Ts: float = 1e-3, *, radius: float | None = None,
           angle: float | None = None) -> Ch4Result:
    """Design + simulate for one slider position; returns a :class:`Ch4Result`.

    The desired pole is ``labkit.specs.z_poles(zeta, wn, Ts)`` (seed 000 eq 17, with wd) or
    ``radius * exp(j angle)``. The step is ``state.step`` volts from ``state.r0``; u includes
    the operating-point input ``r0 / G(0)``. A design that does not exist (angle condition
    not met with K > 0...) gives ``ok=False`` and a readout that says why.
    """
    Ts = check_range("Ts", Ts, 1e-6, 1.0)
    p, zeta, wn = _pole(zeta, wn, Ts, radius, angle)
    Gz = state.plant_z(Ts)
    gnum = np.asarray(Gz.num[0][0], float)
    gden = np.asarray(Gz.den[0][0], float)
    title = (f"zeta={zeta:.4f} wn={wn:.2f} rad/s Ts={Ts * 1e3:.3f} ms "
             f"p={p.real:.6f}{p.imag:+.6f}j")
    plant_poles = np.roots(gden)
    plant_zeros = np.roots(gnum) if gnum.size > 1 else np.array([])
    try:
        d = leadlag_cancel(Gz, p)
    except LeadLagError as exc:
        nan = float("nan")
        figs = _figures(state, nan, nan, nan, nan, nan, nan, nan, nan)
        text = readout(figs, title=title) + "\n" + _("no design: {exc}").format(exc=exc)
        e = np.array([])
        return Ch4Result(zeta, wn, Ts, p, nan, complex(nan), nan, nan, nan, nan, nan,
                         ok=False, error=str(exc), u_max=nan, u_min=nan, passed=False,
                         figures=figs, readout=text, t=e, y=e, u=e,
                         poles={"plant": plant_poles, "desired": [p, np.conj(p)]},
                         zeros={"plant": plant_zeros})
    cnum, cden = d.controller_coefficients()
    numL = np.convolve(cnum, gnum)
    denL = np.convolve(cden, gden)
    char = np.zeros(max(numL.size, denL.size))          # 1 + C G = 0
    char[char.size - denL.size:] += denL
    char[char.size - numL.size:] += numL
    n = int(round(state.horizon / Ts)) + 1
    # the unit step through the kit's one sampled loop (deviation from the operating point;
    # linear: no converter, no clamp -- the limits are judged on the result)
    rec = simulate_recursive(Gz, d.C, np.ones(n))
    t, y = rec.t, rec.y
    u_op = state.r0 / (np.sum(gnum) / np.sum(gden))
    u = u_op + state.step * rec.u
    yv = state.r0 + state.step * y
    fm = step_figures(t, y, band=state.band, yfinal=1.0)
    umax, umin = float(np.max(u)), float(np.min(u))
    figs = _figures(state, fm["overshoot"], fm["settling_time"], fm["rise_time"],
                    fm["peak_time"], umax, umin, d.K, d.beta)
    judged = [f.passed for f in figs if f.passed is not None]
    passed = bool(all(judged))
    text = readout(figs, title=title)
    if d.warnings:
        text += "".join(f"\nwarning: {w}" for w in d.warnings)
    cl = np.roots(char)
    # the minimal closed loop: drop the roots the controller zeros cancel
    keep = np.array([min(abs(q - d.alpha), abs(q - np.conj(d.alpha))) > 1e-6 for q in cl])
    poles = {"plant": plant_poles, "controller": np.array([1.0, d.beta]),
             "closed loop": cl[keep], "desired": np.array([p, np.conj(p)])}
    zeros = {"plant": plant_zeros, "controller": np.array([d.alpha, np.conj(d.alpha)])}
    return Ch4Result(zeta, wn, Ts, p, d.K, d.alpha, d.beta, fm["overshoot"],
                     fm["settling_time"], fm["rise_time"], fm["peak_time"],
                     ok=True, error="", u_max=umax, u_min=umin, passed=passed, figures=figs,
                     readout=text, t=t, y=yv, u=u, poles=poles, zeros=zeros, design=d)


class Ch4Explorer:
    """Slider logic + the reused :class:`labkit.ui.zplane.DesignExplorer` figure."""

    def __init__(self, state: Ch4State | None = None):
        self.state = state or default_state()
        self.explorer = DesignExplorer(groups=("plant", "controller", "closed loop", "desired"),
                                       zlimits=self.state.zlimits, figsize=(8.0, 4.4),
                                       show_readout=False)
        self.result: Ch4Result | None = None

    def move(self, zeta=None, wn=None, Ts=1e-3, *, radius=None, angle=None,
             encode: bool = True):
        """One slider move: design, simulate, redraw. Returns (png bytes or None, readout)."""
        self.result = update(self.state, zeta, wn, Ts, radius=radius, angle=angle)
        self.explorer.update(self.result.view(self.state))
        if encode:
            return self.explorer.png(), self.result.readout
        self.explorer.draw()
        return None, self.result.readout


def _snap(value: float, lo: float, step: float) -> float:
    return round(lo + round((value - lo) / step) * step, 10)


def make_widget(state: Ch4State | None = None, zeta: float = 0.6257, wn: float = 209.41,
                rate_hz: int = 1000, polar: bool = False):
    """The chapter-4 slider panel (ipywidgets): zeta, wn [rad/s], sampling rate [Hz].

    With ``polar=True`` the desired pole is set by its radius and angle [deg] in the z-plane
    instead (starting at the pole of ``zeta``, ``wn`` at ``rate_hz``): moving the rate then
    keeps the z-plane pole and changes the (zeta, wn) it stands for.

    Returns a :class:`labkit.ui.sliders.Panel`; display ``panel.widget``. Its ``explorer``
    attribute is the :class:`Ch4Explorer` (``panel.explorer.result`` holds the numbers).
    Initial values are snapped to the sliders' grids (zeta 0.005, wn 0.5 rad/s, radius
    0.001, angle 0.1 deg), so a slider shows exactly the value the design uses.
    """
    if rate_hz not in RATES_HZ:
        raise SliderError(_(
                "rate_hz must be one of {RATES_HZ}, got {rate_hz!r}").format(
                RATES_HZ=RATES_HZ, rate_hz=rate_hz))
    zeta = _snap(check_range("zeta", zeta, 0.30, 0.95), 0.30, 0.005)
    wn = _snap(check_range("wn", wn, 60.0, 400.0), 60.0, 0.5)
    ex = Ch4Explorer(state)
    style = {"description_width": "90px"}
    layout = w.Layout(width="340px")

    def slider(name, value, lo, hi, step, fmt, label):
        return w.FloatSlider(value=value, min=lo, max=hi, step=step, readout_format=fmt,
                             description=label, continuous_update=False, style=style,
                             layout=layout)

    if polar:
        p0 = complex(z_poles(zeta, wn, 1.0 / rate_hz))
        controls = {
            "radius": slider("radius", _snap(min(max(abs(p0), 0.5), 0.995), 0.5, 0.001),
                             0.5, 0.995, 0.001, ".3f", "radius |p|"),
            "angle": slider("angle", _snap(min(max(math.degrees(cmath.phase(p0)), 0.5), 45.0),
                                           0.5, 0.1), 0.5, 45.0, 0.1, ".1f", "angle [deg]"),
        }
    else:
        controls = {
            "zeta": slider("zeta", zeta, 0.30, 0.95, 0.005, ".3f", "zeta"),
            "wn": slider("wn", wn, 60.0, 400.0, 0.5, ".1f", "wn [rad/s]"),
        }
    controls["rate"] = w.SelectionSlider(options=list(RATES_HZ), value=rate_hz,
                                         description=_("rate [Hz]"), continuous_update=False,
                                         style=style, layout=layout)

    def render(v):
        Ts = 1.0 / v["rate"]
        if polar:
            return ex.move(Ts=Ts, radius=v["radius"], angle=math.radians(v["angle"]))
        return ex.move(zeta=v["zeta"], wn=v["wn"], Ts=Ts)

    panel = Panel(controls, render,
                  title=_("<b>Chapter 4</b>: desired closed-loop poles and sampling rate"))
    panel.explorer = ex
    return panel
