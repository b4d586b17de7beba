"""Chapter 6 sliders: auxiliary poles, the H_R order and the ADC resolution of the RST loop.

The callback logic is :func:`update`, a plain function: the desired dominant pair ``P_D``
(seed 002 eqs 13-15, from the continuous model ``185953/(s^2 + 596.3 s + 185953)`` sampled
at ``Ts = 50 us``) times the two auxiliary poles ``P_F`` (eq 33) gives ``P``; the Bezout
equation (eqs 37-38) is solved with ``H_S = 1 - z^-1`` and ``H_R = (1 + beta z^-1)^n``
(eq 39; the extra poles an ``H_R`` of order n needs are left at the origin);
``T = R(1)`` (eq 29). The loop is simulated sample by sample with the N-bit ADC in the
feedback path (the PSIM experiment of section IX) and the readout compares the figures of
merit with the specs (eqs 11-12: rise 5 ms, overshoot 5 %), the control effort with the
actuator range and the noise gain ``|U/N|`` (eq 28, corrected form of the errata) with a
noise budget. :func:`make_widget` wires ipywidgets sliders to it.

Example::

    from labkit.ui.sliders import ch6
    state = ch6.default_state()
    res = ch6.update(state, aux1=0.1, aux2=0.0, hr_order=0, adc_bits=12)
    print(res.readout)
"""

from __future__ import annotations

from dataclasses import dataclass, field

import control
import ipywidgets as w
import numpy as np
from scipy.signal import lfilter

from labkit import LabkitError
from labkit.design.rst_targets import EQ13_DEN, EQ13_NUM
from labkit.design.rst import adc_board, poly_from_poles, rst_place, simulate_rst
from labkit.ui.sliders import Panel, SliderError, SliderResult, check_range
from labkit.ui.sliders.ch5 import ChapterExplorer
from labkit.ui.zplane import FigureOfMerit, readout, step_figures
from labkit.i18n import _

#: Sallen-Key filter of seed 002 (eqs 1-4 and the appendix code)
SALLEN_KEY = dict(R1=1e3, R2=1.5e3, R3=1e3, R4=1.45e3, C1=0.5e-6, C2=0.5e-6)
#: desired closed loop of seed 002 eq 13 (the appendix value of 186e3)
DESIRED_NUM, DESIRED_DEN = EQ13_NUM, EQ13_DEN
ADC_BITS = (10, 12, 16)


def sallen_key_tf(R1, R2, R3, R4, C1, C2, name: str = "Gsk"):
    """Continuous Sallen-Key low-pass of seed 002 eqs 1-4 (K_G wn^2 / (s^2 + 2 zeta wn s +
    wn^2))."""
    wn = np.sqrt(1 / (C1 * C2 * R1 * R2))
    kg = 1 + R4 / R3
    zeta = (1 / (C2 * R2) + 1 / (C2 * R1) + (1 - kg) / (C1 * R1)) / (2 * wn)
    return control.tf([kg * wn**2], [1, 2 * zeta * wn, wn**2], name=name)


def sampled_plant(Ts: float = 50e-6, **components):
    """``(A, B)`` in powers of z^-1 of the ZOH-sampled Sallen-Key filter (seed 002 eq 8)."""
    Gd = control.c2d(sallen_key_tf(**{**SALLEN_KEY, **components}), Ts, "zoh")
    A = np.asarray(Gd.den[0][0], float)
    B = np.concatenate([np.zeros(len(A) - len(Gd.num[0][0])), Gd.num[0][0]])
    return A, B


def desired_pair(Ts: float = 50e-6) -> np.ndarray:
    """The dominant poles of seed 002 eq 15 (0.9851 +/- 0.0153j at 50 us)."""
    return np.roots(control.c2d(control.tf(list(DESIRED_NUM), list(DESIRED_DEN)), Ts,
                                "zoh").den[0][0])


@dataclass
class Ch6State:
    """What stays fixed while the sliders move.

    ``Ts`` [s]; ``r_step`` [V]; ``horizon`` [s]; ``adc_range`` of the converter in the loop
    (F28335: 0..3 V); ``u_limits`` of the actuator; ``noise_rms`` [V] analogue noise at the
    ADC input (seeded, so the quantiser sees a dithered signal, as on a bench); specs:
    ``rise_max`` [s], ``overshoot_max`` [%], ``noise_gain_max`` [dB] budget on ``max |U/N|``.
    The plant is the handout's (:func:`sampled_plant`) unless ``A`` and ``B`` (powers of
    z^-1, eq 8: a board's identified model) are given; the dominant pair is eq 15's unless
    ``pair`` is (e.g. :meth:`labkit.design.rst_targets.DesiredLoop.pair` of another target).
    """

    Ts: float = 50e-6
    r_step: float = 1.0
    horizon: float = 0.02
    adc_range: tuple = (0.0, 3.0)
    u_limits: tuple = (-3.3, 3.3)
    noise_rms: float = 0.2e-3
    seed: int = 1
    rise_max: float = 5e-3
    overshoot_max: float = 5.0
    noise_gain_max: float = 40.0
    zlimits: tuple = (-1.1, 1.1, -0.6, 0.6)
    zoom: tuple = (0.88, 1.03, -0.1, 0.1)
    A: tuple | None = None
    B: tuple | None = None
    pair: tuple | None = None
    _cache: dict = field(default_factory=dict, repr=False)

    def plant(self):
        if "plant" not in self._cache:
            if (self.A is None) != (self.B is None):
                raise SliderError(_("Ch6State: give both A and B (the sampled plant) or neither"))
            self._cache["plant"] = (sampled_plant(self.Ts) if self.A is None else
                                    (np.asarray(self.A, float), np.asarray(self.B, float)))
            self._cache["pd"] = (desired_pair(self.Ts) if self.pair is None else
                                 np.asarray(self.pair, complex))
            n = int(round(self.horizon / self.Ts)) + 1
            self._cache["noise"] = np.random.default_rng(self.seed).normal(0, self.noise_rms, n)
        return self._cache["plant"], self._cache["pd"], self._cache["noise"]


def default_state(**kw) -> Ch6State:
    return Ch6State(**kw)


@dataclass
class Ch6Result(SliderResult):
    """Numbers of one slider position (times in s, overshoot in %, gains in dB); the common
    fields are those of :class:`labkit.ui.sliders.SliderResult`."""

    R: np.ndarray
    S: np.ndarray
    T: np.ndarray
    overshoot: float
    rise_time: float
    un_max_db: float
    un_3000_db: float
    u_noise_rms: float


def noise_gain_db(design, w=None) -> tuple[float, float]:
    """``(max over frequency, value at 3000 rad/s)`` of ``|U/N|`` in dB (eq 28)."""
    Ts = design.Ts
    H = design.noise_to_control()
    if w is None:
        w = np.linspace(1.0, np.pi / Ts, 2000)
    mag = np.abs(H(np.exp(1j * np.asarray(w) * Ts)))
    return float(20 * np.log10(np.max(mag))), float(20 * np.log10(abs(H(np.exp(3000j * Ts)))))


def _figures(state, ov, tr, un_max, un3k, unoise, umax, umin):
    return [
        FigureOfMerit(_("overshoot"), ov, "%", limit=state.overshoot_max),
        FigureOfMerit(_("rise 10-90"), tr, "ms", limit=state.rise_max, scale=1e3),
        FigureOfMerit("max |U/N|", un_max, "dB", limit=state.noise_gain_max, fmt=".1f"),
        FigureOfMerit("|U/N| 3000", un3k, "dB", fmt=".1f"),
        FigureOfMerit(_("u noise rms"), unoise, "mV", scale=1e3, fmt=".2f"),
        FigureOfMerit("u max", umax, "V", limit=state.u_limits[1]),
        FigureOfMerit("u min", umin, "V", limit=state.u_limits[0], sense=">="),
    ]


def update(state: Ch6State, aux1: float = 0.1, aux2: float = 0.0, hr_order: int = 0,
           beta: float = 1.0, adc_bits: int = 12) -> Ch6Result:
    """Design + simulate for one slider position (see the module docstring)."""
    aux1 = check_range("aux1", aux1, -0.95, 0.95)
    aux2 = check_range("aux2", aux2, -0.95, 0.95)
    beta = check_range("beta", beta, 0.0, 1.0)
    if hr_order not in (0, 1, 2):
        raise SliderError(_(
                "hr_order must be 0, 1 or 2, got {hr_order!r}").format(hr_order=hr_order))
    if adc_bits not in ADC_BITS:
        raise SliderError(_(
                "adc_bits must be one of {ADC_BITS}, got {adc_bits!r}").format(
                ADC_BITS=ADC_BITS, adc_bits=adc_bits))
    (A, B), pd, noise = state.plant()
    Hr = np.array([1.0])
    for _unused in range(int(hr_order)):
        Hr = np.convolve(Hr, [1.0, beta])
    title = (_(
            "aux=({aux1:.2f}, {aux2:.2f}) H_R=(1+{beta:.2f}z^-1)^{hr_order} ADC {adc_bits} bits").format(
            aux1=aux1, aux2=aux2, beta=beta, hr_order=hr_order, adc_bits=adc_bits))
    nan = float("nan")
    plant_poles = np.roots(A)
    plant_zeros = np.roots(B[np.flatnonzero(B)[0]:])
    try:
        d = rst_place(A, B, poly_from_poles(list(pd) + [aux1, aux2]), Hr=Hr, Ts=state.Ts)
    except LabkitError as exc:
        figs = _figures(state, *([nan] * 7))
        e = np.array([])
        return Ch6Result(e, e, e, nan, nan, nan, nan, nan, ok=False, error=str(exc),
                         u_max=nan, u_min=nan, passed=False, figures=figs,
                         readout=readout(figs, title=title) + "\n"
                         + _("no design: {exc}").format(exc=exc),
                         t=e, y=e, u=e, poles={"plant": plant_poles},
                         zeros={"plant": plant_zeros})
    n = noise.size
    r = np.full(n, state.r_step)
    ideal = _ideal_response(d, r, state.u_limits)
    sim = simulate_rst(d, r, n=noise, board=adc_board(adc_bits, *state.adc_range),
                       u_limits=state.u_limits)
    t = sim["t"]
    fm = step_figures(t, ideal["y"] / state.r_step, yfinal=1.0)
    un_max, un3k = noise_gain_db(d)
    unoise = float(np.sqrt(np.mean((sim["u"] - ideal["u"]) ** 2)))
    figs = _figures(state, fm["overshoot"], fm["rise_time"], un_max, un3k, unoise,
                    float(np.max(sim["u"])), float(np.min(sim["u"])))
    passed = all(f.passed for f in figs if f.passed is not None)
    poles = {"plant": plant_poles, "controller": d.controller_poles(),
             "closed loop": d.poles()}
    zeros = {"plant": plant_zeros,
             "controller": np.roots(d.R) if d.R.size > 1 else np.array([])}
    return Ch6Result(d.R, d.S, d.T, fm["overshoot"], fm["rise_time"], un_max, un3k, unoise,
                     ok=True, error="", u_max=float(np.max(sim["u"])),
                     u_min=float(np.min(sim["u"])), passed=bool(passed), figures=figs,
                     readout=readout(figs, title=title), t=t, y=sim["y"], u=sim["u"],
                     poles=poles, zeros=zeros, design=d)


def _zinv_add(a, b) -> np.ndarray:
    out = np.zeros(max(a.size, b.size))
    out[:a.size] += a
    out[:b.size] += b
    return out


def _ideal_response(d, r, u_limits) -> dict:
    """The noise-free, unquantised loop: the linear filters y = z^-d B T / P r and
    u = A T / P r with P = A S + z^-d B R (eq 22; the same numbers as
    :func:`labkit.design.rst.simulate_rst` to rounding, at a fraction of its cost); when u
    leaves ``u_limits`` the clamp acts and the sample-by-sample loop is run instead."""
    Bd = np.concatenate([np.zeros(d.d), d.B])
    P = _zinv_add(np.convolve(d.A, d.S), np.convolve(Bd, d.R))
    u = lfilter(np.convolve(d.A, d.T), P, r)
    if u_limits is not None and (u.max() > u_limits[1] or u.min() < u_limits[0]):
        return simulate_rst(d, r, u_limits=u_limits)
    return {"y": lfilter(np.convolve(Bd, d.T), P, r), "u": u}


class Ch6Explorer(ChapterExplorer):
    """Slider logic + the reused :class:`labkit.ui.zplane.DesignExplorer` figure."""

    update_fn = staticmethod(update)
    groups = ("plant", "controller", "closed loop")

    def __init__(self, state: Ch6State | None = None):
        super().__init__(state, default_state)


def make_widget(state: Ch6State | None = None, aux1: float = 0.1, aux2: float = 0.0,
                hr_order: int = 0, beta: float = 1.0, adc_bits: int = 12):
    """The chapter-6 slider panel: auxiliary poles, H_R order and beta, ADC bits."""
    ex = Ch6Explorer(state)
    style = {"description_width": "90px"}
    layout = w.Layout(width="340px")
    fs = dict(continuous_update=False, style=style, layout=layout)
    controls = {
        "aux1": w.FloatSlider(value=aux1, min=-0.9, max=0.9, step=0.05,
                              readout_format=".2f", description=_("aux pole 1"), **fs),
        "aux2": w.FloatSlider(value=aux2, min=-0.9, max=0.9, step=0.05,
                              readout_format=".2f", description=_("aux pole 2"), **fs),
        "hr_order": w.SelectionSlider(options=[0, 1, 2], value=hr_order,
                                      description=_("H_R order"), **fs),
        "beta": w.FloatSlider(value=beta, min=0.0, max=1.0, step=0.05,
                              readout_format=".2f", description=_("beta"), **fs),
        "adc_bits": w.SelectionSlider(options=list(ADC_BITS), value=adc_bits,
                                      description=_("ADC bits"), **fs),
    }

    def render(v):
        return ex.move(**v)

    panel = Panel(controls, render,
                  title=_("<b>Chapter 6</b>: auxiliary poles, H_R and ADC resolution"))
    panel.explorer = ex
    return panel
