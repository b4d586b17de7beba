"""Chapter 5 sliders: controller and observer poles of the discrete robust tracking loop.

The callback logic is :func:`update`, a plain function: it maps the slider values to z-plane
poles (dominant pair ``exp(s Ts)`` from ``zeta``, ``wn``; a third, real controller pole for
the integrator; two real observer poles), designs ``K, ki, L``
(:func:`labkit.design.statefeedback.robust_tracking`, the discrete counterpart of seed 001
eq 5.13 and eqs 5.22-5.35), simulates the PROTOCOL.md ``SS`` loop on the linear motor model
(seed 001 eq 4.18, ``labkit.virtual.motor.MotorParams.linear_model``) with the actuator
clamp, a reference step and a load-torque step, and compares the figures of merit with the
specs. :func:`make_widget` wires ipywidgets sliders to it through :class:`labkit.ui.sliders.Panel`
and the reusable :class:`labkit.ui.zplane.DesignExplorer` figure.

Example::

    from labkit.ui.sliders import ch5
    state = ch5.default_state()
    res = ch5.update(state, zeta=0.8, wn=30.0, p3=0.95, obs=0.7)
    print(res.readout)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import ipywidgets as w
import numpy as np

from labkit import LabkitError
from labkit.design.statefeedback import robust_tracking, simulate_ss
from labkit.ui.sliders import Panel, SliderResult, check_range
from labkit.ui.zplane import DesignExplorer, FigureOfMerit, readout, step_figures
from labkit.virtual.motor import MotorParams
from labkit.i18n import _


@dataclass
class Ch5State:
    """What stays fixed while the sliders move.

    ``params``: ``labkit.virtual.motor.MotorParams`` (default: the bench's motor); ``Ts``
    [s]; the model is (4.18) with the amplifier (input: board output u [V], gain -5) and the
    load torque as a second input; output: the tachometer voltage vt [V].
    ``r_step`` [V of vt], ``load`` [N m] applied at ``t_load`` [s]; ``horizon`` [s];
    ``u_limits``: board output range inside which the amplifier (+/-15 V, gain -5) is linear;
    specs: ``overshoot_max`` [%], ``settling_max`` [s] (5 % band).
    """

    params: object = None
    Ts: float = 1e-3
    r_step: float = 2.0
    load: float = 0.01
    t_load: float = 0.6
    horizon: float = 1.0
    u_limits: tuple = (-3.0, 3.0)
    overshoot_max: float = 5.0
    settling_max: float = 0.25
    band: float = 0.05
    zlimits: tuple = (-0.1, 1.1, -0.45, 0.45)
    zoom: tuple = (0.88, 1.01, -0.065, 0.065)
    _model: tuple | None = field(default=None, repr=False)

    def __post_init__(self):
        if self.params is None:
            self.params = MotorParams()
        check_range("Ts", self.Ts, 1e-5, 0.1)

    def model(self):
        """(Ad, Bd, Cd, Ed) of the ZOH-sampled model: u -> vt, load torque column Ed."""
        if self._model is None:
            m = self.params.linear_model(torque_input=True, amplifier=True)
            md = control.c2d(m, self.Ts, "zoh")
            C = np.asarray(md.C)[list(m.output_labels).index("vt")]
            self._model = (np.asarray(md.A), np.asarray(md.B)[:, 0].copy(), C.copy(),
                           np.asarray(md.B)[:, 1].copy())
        return self._model


def default_state(**kw) -> Ch5State:
    """The motor bench of chapter 3 at 1 kHz, step of 2 V of tachometer voltage."""
    return Ch5State(**kw)


@dataclass
class Ch5Result(SliderResult):
    """Numbers of one slider position (times in s, overshoot in %, u in V).

    ``ok`` is False when no design exists (``error`` says why; figures are NaN). The common
    fields are those of :class:`labkit.ui.sliders.SliderResult`; ``obs_error`` is |x - xh|."""

    ctrl_poles: np.ndarray
    obs_poles: np.ndarray
    K: np.ndarray
    ki: float
    L: np.ndarray
    separation_error: float
    overshoot: float
    settling_time: float
    rise_time: float
    load_dip: float
    obs_error: np.ndarray


def poles_from_sliders(zeta: float, wn: float, p3: float, obs: float, Ts: float):
    """Controller poles ``exp(s Ts)`` (s = -zeta wn +/- j wn sqrt(1 - zeta^2)) plus ``p3``;
    observer poles ``obs`` and ``0.8 obs`` (distinct, so that ``control.place`` applies)."""
    zeta = check_range("zeta", zeta, 0.05, 1.0)
    wn = check_range("wn", wn, 1e-3, math.pi / Ts)
    p3 = check_range("p3", p3, 0.0, 0.999)
    obs = check_range("obs", obs, 0.0, 0.999)
    if zeta < 1.0:
        s = complex(-zeta * wn, wn * math.sqrt(1 - zeta**2))
        pair = [np.exp(s * Ts), np.exp(s.conjugate() * Ts)]
    else:                                   # critically damped: two distinct real poles
        pair = [math.exp(-wn * Ts), math.exp(-1.05 * wn * Ts)]
    return np.array(pair + [p3], dtype=complex), np.array([obs, 0.8 * obs], dtype=complex)


def _figures(state, ov, ts, tr, dip, umax, umin, sep):
    return [
        FigureOfMerit(_("overshoot"), ov, "%", limit=state.overshoot_max),
        FigureOfMerit(_("settling 5%"), ts, "ms", limit=state.settling_max, scale=1e3,
                      fmt=".1f"),
        FigureOfMerit(_("rise 10-90"), tr, "ms", scale=1e3, fmt=".1f"),
        FigureOfMerit(_("load dip"), dip, "V", fmt=".4f"),
        FigureOfMerit("u max", umax, "V", limit=state.u_limits[1]),
        FigureOfMerit("u min", umin, "V", limit=state.u_limits[0], sense=">="),
        FigureOfMerit(_("separation"), sep, "", tol=1e-9),
    ]


def update(state: Ch5State, zeta: float = 0.8, wn: float = 30.0, p3: float = 0.95,
           obs: float = 0.7) -> Ch5Result:
    """Design + simulate for one slider position (see the module docstring)."""
    Ts = state.Ts
    cp, op = poles_from_sliders(zeta, wn, p3, obs, Ts)
    Ad, Bd, Cd, Ed = state.model()
    title = f"zeta {zeta:.2f}  wn {wn:.0f}/s  p3 {p3:.3f}  obs {obs:.2f}"
    plant_poles = np.linalg.eigvals(Ad)
    poles = {"plant": plant_poles, "controller": cp, "observer": op}
    nan = float("nan")
    try:
        d = robust_tracking(Ad, Bd, Cd, cp, op, Ts=Ts)
    except LabkitError as exc:
        figs = _figures(state, nan, nan, nan, nan, nan, nan, nan)
        text = readout(figs, title=title) + "\n" + _("no design: {exc}").format(exc=exc)
        e = np.array([])
        return Ch5Result(cp, op, np.full(2, nan), nan, np.full(2, nan), nan, nan, nan, nan, nan,
                         e, ok=False, error=str(exc), u_max=nan, u_min=nan, passed=False,
                         figures=figs, readout=text, t=e, y=e, u=e, poles=poles, zeros={})
    n = int(round(state.horizon / Ts)) + 1
    k_load = int(round(state.t_load / Ts))
    r = np.full(n, state.r_step)
    td = np.where(np.arange(n) >= k_load, state.load, 0.0)
    sim = simulate_ss(d, r, plant=(Ad, Bd, Cd, Ed), dist=td, u_limits=state.u_limits)
    t = sim["k"] * Ts
    y, u = sim["y"], sim["u"]
    fm = step_figures(t[:k_load], y[:k_load] / state.r_step, band=state.band, yfinal=1.0)
    dip = float(state.r_step - np.min(y[k_load:])) if k_load < n else nan
    sep = d.separation_error()
    umax, umin = float(np.max(u)) + 0.0, float(np.min(u)) + 0.0     # no "-0.00" readout
    figs = _figures(state, fm["overshoot"], fm["settling_time"], fm["rise_time"], dip,
                    umax, umin, sep)
    passed = all(f.passed for f in figs if f.passed is not None)
    text = readout(figs, title=title)
    poles["closed loop"] = d.closed_loop_eigs()
    return Ch5Result(cp, op, d.K, d.ki, d.L, sep, fm["overshoot"], fm["settling_time"],
                     fm["rise_time"], dip, np.linalg.norm(sim["x"] - sim["xh"], axis=1),
                     ok=True, error="", u_max=umax, u_min=umin, passed=bool(passed),
                     figures=figs, readout=text, t=t, y=y, u=u, poles=poles, zeros={},
                     design=d)


class ChapterExplorer:
    """Slider logic + the reused :class:`labkit.ui.zplane.DesignExplorer` figure.

    ``update(state, **values) -> result`` is the chapter's plain callback; the result has
    ``view(state)`` and ``readout``. Chapters 5 and 6 subclass it (``Ch5Explorer``...).
    """

    update_fn = None
    groups: tuple = ()
    time_unit = "ms"

    def __init__(self, state=None, default_state_fn=None):
        self.state = state or (default_state_fn or default_state)()
        # the readout is the panel's HTML (not repeated in the figure); the left column is
        # the z-plane and a close-up around z = 1, where a fast sample rate stacks the slow
        # poles; closed-loop poles are hollow squares, so that the controller and observer
        # poles they coincide with (separation principle) stay visible
        self.explorer = DesignExplorer(groups=self.groups, zlimits=self.state.zlimits,
                                       time_unit=self.time_unit, show_readout=False,
                                       zoom=self.state.zoom,
                                       pole_markers={"closed loop": ("s", 10, "hollow")})
        self.result = None

    def move(self, encode: bool = True, **values):
        """One slider move: design, simulate, redraw. Returns (png bytes or None, readout)."""
        self.result = type(self).update_fn(self.state, **values)
        self.explorer.update(self.result.view(self.state))
        if encode:
            return self.explorer.png(), self.result.readout
        self.explorer.draw()
        return None, self.result.readout


class Ch5Explorer(ChapterExplorer):
    update_fn = staticmethod(update)
    groups = ("plant", "controller", "observer", "closed loop")
    time_unit = "s"


def make_widget(state: Ch5State | None = None, zeta: float = 0.8, wn: float = 30.0,
                p3: float = 0.95, obs: float = 0.7):
    """The chapter-5 slider panel: zeta, wn [rad/s], p3 and the observer pole ``obs``.

    Returns a :class:`labkit.ui.sliders.Panel` (display ``panel.widget``); ``panel.explorer`` is
    the :class:`Ch5Explorer` (``panel.explorer.result`` holds the numbers).
    """
    ex = Ch5Explorer(state)
    style = {"description_width": "90px"}
    layout = w.Layout(width="340px")

    def slider(name, value, lo, hi, step, fmt, desc):
        return w.FloatSlider(value=value, min=lo, max=hi, step=step, readout_format=fmt,
                             description=desc, continuous_update=False, style=style,
                             layout=layout)

    controls = {
        "zeta": slider("zeta", zeta, 0.3, 1.0, 0.01, ".2f", "zeta"),
        "wn": slider("wn", wn, 5.0, 120.0, 1.0, ".0f", "wn [rad/s]"),
        "p3": slider("p3", p3, 0.5, 0.995, 0.005, ".3f", _("3rd pole (z)")),
        "obs": slider("obs", obs, 0.0, 0.98, 0.01, ".2f", _("observer (z)")),
    }

    def render(v):
        return ex.move(**v)

    panel = Panel(controls, render,
                  title=_("<b>Chapter 5</b>: controller and observer poles"))
    panel.explorer = ex
    return panel
