"""Slider panels of the design chapters (4: lead-lag, 5: state feedback + observer, 6: RST).

Each chapter module keeps its callback logic in a plain function that tests call without a
browser (e.g. :func:`labkit.ui.sliders.ch4.update`), and builds its widget with
:class:`Panel`, the thin ipywidgets layer shared by all chapters:

- one slider (any ipywidgets value widget) per design parameter, in a column;
- an ``Image`` widget showing a :class:`labkit.ui.zplane.DesignExplorer` figure, refreshed in
  place (PNG re-encoded; no axes re-created);
- an ``HTML`` readout (``<pre>``) of the figures of merit against the specs.

A chapter passes ``render(values) -> (png_bytes, readout_text)``; :class:`Panel` calls it
once at start and at every slider change. CSS classes make the parts easy to find in a
browser test: ``lk-panel`` on the whole panel, ``lk-readout`` on the readout and
``lk-slider-<name>`` on each slider.

ipywidgets is imported inside :class:`Panel`, so ``import labkit.ui.sliders`` stays light.
"""

from __future__ import annotations

import html
from dataclasses import dataclass
from typing import Callable, Mapping

import ipywidgets as w

from labkit import LabkitError
from labkit.ui.zplane import ExplorerView
from labkit.i18n import _


class SliderError(LabkitError):
    """Bad slider arguments (value outside the slider's range, unknown name...)."""


@dataclass(kw_only=True)
class SliderResult:
    """What every chapter's ``update`` returns beside its own numbers: whether a design exists
    (``ok``; ``error`` says why not), the readout against the specs (``figures``, ``readout``,
    ``passed``), the step response ``t, y, u`` with the extremes of u, and the poles and zeros
    the z-plane draws (dicts of group -> array). ``view(state)`` is what
    :class:`labkit.ui.zplane.DesignExplorer` draws; the step reference is ``state.r_step`` unless
    a chapter overrides :meth:`reference`."""

    ok: bool
    error: str
    u_max: float
    u_min: float
    passed: bool
    figures: list
    readout: str
    t: object
    y: object
    u: object
    poles: dict
    zeros: dict
    design: object = None

    def reference(self, state) -> float:
        return state.r_step

    def view(self, state):
        return ExplorerView(poles=self.poles, zeros=self.zeros, t=self.t, y=self.y,
                            r=self.reference(state), u=self.u, u_limits=state.u_limits,
                            figures=self.figures, title=self.readout.splitlines()[0])


def check_range(name: str, value: float, lo: float, hi: float) -> float:
    """``value`` as a float if ``lo <= value <= hi`` (and finite); a clear error otherwise."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise SliderError(_(
                "{name} must be a number, got {value!r}").format(name=name, value=value)) from None
    if not (lo <= v <= hi):
        raise SliderError(_(
                "{name} = {v!r} is outside [{lo:g}, {hi:g}]").format(name=name, v=v, lo=lo, hi=hi))
    return v


def readout_html(text: str) -> str:
    """The readout text as the HTML the panel shows (monospace, escaped)."""
    # white-space:pre: a line never wraps (the notebook's CSS may set pre-wrap); a line wider
    # than the column scrolls instead
    return ('<pre class="lk-readout-text" style="font-size:11px;line-height:1.25;margin:0;'
            'white-space:pre;overflow-x:auto">' + html.escape(text) + "</pre>")


class Panel:
    """Sliders + figure + readout, wired to a ``render`` callback.

    Parameters
    ----------
    controls : mapping name -> ipywidgets value widget (FloatSlider, SelectionSlider...).
    render : ``render(values: dict) -> (png: bytes, readout: str)``.
    title : optional HTML shown above the sliders.

    Attributes: ``widget`` (the VBox to display), ``image``, ``readout`` (HTML widget),
    ``controls``, ``renders`` (number of refreshes), ``error`` (last callback error text).
    """

    def __init__(self, controls: Mapping[str, object],
                 render: Callable[[dict], tuple[bytes, str]], title: str | None = None):
        self.controls = dict(controls)
        self._render = render
        self.renders = 0
        self.error = ""
        self.image = w.Image(format="png", layout=w.Layout(max_width="100%"))
        self.readout = w.HTML(value="")
        self.readout.add_class("lk-readout")
        for name, ctl in self.controls.items():
            ctl.add_class(f"lk-slider-{name}")
            ctl.observe(self._changed, names="value")
        column = list(self.controls.values())
        if title:
            column.insert(0, w.HTML(value=title))
        left = w.VBox(column + [self.readout], layout=w.Layout(min_width="360px"))
        self.widget = w.HBox([left, self.image])
        self.widget.add_class("lk-panel")
        self.refresh()

    def values(self) -> dict:
        return {name: ctl.value for name, ctl in self.controls.items()}

    def refresh(self) -> None:
        """Recompute and redraw from the current slider values."""
        try:
            png, text = self._render(self.values())
        except LabkitError as exc:   # a user-reachable design failure: show it, keep going
            self.error = str(exc)
            self.readout.value = readout_html(_("no design: {exc}").format(exc=exc))
            return
        self.error = ""
        self.image.value = png
        self.readout.value = readout_html(text)
        self.renders += 1

    def _changed(self, change) -> None:
        self.refresh()
