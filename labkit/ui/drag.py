"""Chapter 4: drag the desired closed-loop pole on the z-plane (as in MATLAB's Control System
Designer) and watch the lead-lag re-design and the step response follow the mouse.

The figure is the chapter-4 :class:`labkit.ui.zplane.DesignExplorer` (z-plane, step response,
control effort); the desired pole pair (``desired`` group) is the handle. Pressing the mouse
within ``pick_px`` pixels of the desired pole (or of its conjugate) grabs it; every mouse move
while it is held calls :meth:`PoleDragger.drag_to`, which

1. turns the mouse position into the upper-half-plane pole ``p`` (mirrored when the mouse is
   below the real axis, the radius kept inside the unit circle);
2. re-designs the lead-lag by cancellation and simulates the step with
   :func:`labkit.ui.sliders.ch4.update` (radius/angle form, seed 000 eqs 17-25): the same
   numbers the sliders give;
3. refreshes the figure's data (blitting over a cached background) and the readout.

:meth:`drag_to` is a plain method: tests call it (or feed matplotlib mouse events to the
figure) without a browser, and it records how long each update took (``timings_ms``: design,
simulation and the Agg redraw of the changed artists). In a notebook, :meth:`widget` puts the
figure on an ipympl canvas (``pip install ipympl``) so the mouse drives it::

    from labkit.ui import drag
    dragger = drag.PoleDragger(zeta=0.6257, wn=209.41, Ts=1e-3)
    dragger.widget()              # drag the orange + on the z-plane
    dragger.result.K, dragger.result.overshoot

CSS classes for browser tests: ``lk-drag`` on the panel, ``lk-drag-readout`` on the readout,
whose ``<pre>`` carries the desired pole's position in figure pixels (``data-px``, ``data-py``,
origin at the top left) and the figure size (``data-w``, ``data-h``).
"""

from __future__ import annotations

import base64
import cmath
import html
import math
import time

import ipywidgets as w
import matplotlib
import numpy as np
from IPython.display import display

from labkit.ui.sliders import SliderError, ch4
from labkit.i18n import _

_BACKEND = matplotlib.get_backend()
from ipympl.backend_nbagg import Canvas, FigureManager  # noqa: E402  (selects ipympl...)
matplotlib.use(_BACKEND)                                 # (...: keep the user's backend)

#: largest radius the dragged pole may take (stays inside the unit circle)
R_MAX = 0.999
#: smallest angle [rad] of the dragged pole (stays off the real axis: a complex pair)
ANGLE_MIN = 1e-3


def pole_from_xy(x: float, y: float) -> complex:
    """The desired pole (upper half plane) for a mouse position (x, y) in z-plane units: the
    point mirrored above the real axis, its radius clipped to ``R_MAX``, its angle to
    ``[ANGLE_MIN, pi - ANGLE_MIN]``."""
    if not (math.isfinite(x) and math.isfinite(y)):
        raise SliderError(_("pole position must be finite, got ({x!r}, {y!r})").format(x=x, y=y))
    r, a = cmath.polar(complex(x, abs(y)))
    r = min(max(r, 1e-6), R_MAX)
    a = min(max(a, ANGLE_MIN), math.pi - ANGLE_MIN)
    return cmath.rect(r, a)


class PoleDragger:
    """The draggable chapter-4 design: ``state`` (:class:`labkit.ui.sliders.ch4.Ch4State`,
    default seed 000 eq 15 and its specs), the starting pole from ``zeta``, ``wn`` at the
    sampling period ``Ts`` [s]. ``result`` is the :class:`~labkit.ui.sliders.ch4.Ch4Result`
    of the current pole; ``timings_ms`` the duration of every :meth:`drag_to`."""

    def __init__(self, state: ch4.Ch4State | None = None, zeta: float = 0.6257,
                 wn: float = 209.41, Ts: float = 1e-3, pick_px: float = 12.0,
                 zlimits=(0.3, 1.05, -0.375, 0.375)):
        self.state = state or ch4.default_state()
        self.Ts = float(Ts)
        self.pick_px = float(pick_px)
        self.explorer = ch4.Ch4Explorer(self.state).explorer
        if zlimits is not None:          # zoom on the poles near z = 1
            self.explorer.ax_z.set_xlim(zlimits[0], zlimits[1])
            self.explorer.ax_z.set_ylim(zlimits[2], zlimits[3])
            self.explorer._zbase = tuple(zlimits)
        self.explorer.ax_z.set_title(_("drag the desired pole (+)"), fontsize=9)
        self.figure = self.explorer.figure
        self.timings_ms: list[float] = []
        self.dragging = False
        self._readout = None
        self._cids = []
        self.result = None
        self._apply(ch4.update(self.state, zeta=zeta, wn=wn, Ts=self.Ts))
        self.explorer.draw(full=True)
        self._connect()

    # -- the logic (no browser needed) ------------------------------------------------------
    @property
    def pole(self) -> complex:
        """The current desired pole (upper half plane)."""
        return complex(self.result.p)

    def _apply(self, res) -> None:
        self.result = res
        self.explorer.update(res.view(self.state))

    def drag_to(self, x: float, y: float) -> ch4.Ch4Result:
        """Move the desired pole to (x, y) in z-plane units: re-design, re-simulate, redraw
        the changed artists (and, on the ipympl canvas, send the new frame and readout). Returns
        the new result; appends the time taken, all of it, to ``timings_ms``."""
        t0 = time.perf_counter()
        p = pole_from_xy(x, y)
        self._apply(ch4.update(self.state, Ts=self.Ts, radius=abs(p), angle=cmath.phase(p)))
        self.explorer.draw()
        self._push()
        self.timings_ms.append((time.perf_counter() - t0) * 1e3)
        return self.result

    def pole_pixels(self) -> tuple[float, float]:
        """The desired pole's position in figure pixels, origin at the top left (as a browser
        sees the canvas)."""
        x, y = self.explorer.ax_z.transData.transform((self.pole.real, self.pole.imag))
        return float(x), float(self.figure.bbox.height - y)

    def readout_html(self) -> str:
        px, py = self.pole_pixels()
        return (_(
                "<pre data-px=\"{px:.1f}\" data-py=\"{py:.1f}\" "
                "data-w=\"{figure_bbox_width:.0f}\" data-h=\"{figure_bbox_height:.0f}\" "
                "style=\"font-size:11px;line-height:1.25\">{value4}</pre>").format(
                px=px, py=py, figure_bbox_width=self.figure.bbox.width, figure_bbox_height=self.figure.bbox.height, value4=html.escape(self.result.readout)))

    # -- mouse events -----------------------------------------------------------------------
    def _connect(self) -> None:
        for cid in self._cids:
            self.figure.canvas.mpl_disconnect(cid)
        c = self.figure.canvas
        self._cids = [c.mpl_connect("button_press_event", self._on_press),
                      c.mpl_connect("motion_notify_event", self._on_motion),
                      c.mpl_connect("button_release_event", self._on_release)]

    def _near_pole(self, event) -> bool:
        ax = self.explorer.ax_z
        for q in (self.pole, self.pole.conjugate()):
            qx, qy = ax.transData.transform((q.real, q.imag))
            if math.hypot(event.x - qx, event.y - qy) <= self.pick_px:
                return True
        return False

    def _on_press(self, event) -> None:
        if event.inaxes is self.explorer.ax_z and event.button == 1 and self._near_pole(event):
            self.dragging = True

    def _on_motion(self, event) -> None:
        if self.dragging and event.inaxes is self.explorer.ax_z and event.xdata is not None:
            self.drag_to(event.xdata, event.ydata)

    def _on_release(self, event) -> None:
        if self.dragging:
            self.dragging = False
            self.explorer.draw(full=True)
            self._push(full=True)

    def _push(self, full: bool = False) -> None:
        """Show the new frame and readout on the ipympl canvas (no-op without a widget)."""
        if self._readout is None:
            return
        if full:
            self.figure.canvas.draw_idle()
        else:
            self.figure.canvas.blit(self.figure.bbox)
        self._readout.value = self.readout_html()

    # -- the notebook widget ----------------------------------------------------------------
    def widget(self):
        """The panel: the figure on an ipympl canvas (drag the pole with the mouse) above the
        readout. Needs a Jupyter front end with ipympl (JupyterLab, Notebook 7, VS Code).
        ``first_frame`` is then the PNG of the starting design (for :func:`show`)."""
        # the first frame, rendered on the Agg canvas before the ipympl canvas takes over:
        # the canvas' embedded picture (the front end shows it until the kernel's frames
        # arrive; a saved widget state shows it in static views). Nothing is drawn on the
        # ipympl canvas before its front end says it is ready (frames sent earlier are lost
        # and leave the view blank).
        first = self.first_frame = self.explorer.png()
        canvas = Canvas(self.figure)
        FigureManager(canvas, 0)
        canvas.header_visible = False
        canvas.toolbar_visible = False
        canvas.resizable = False
        canvas._data_url = "data:image/png;base64," + base64.b64encode(first).decode("ascii")
        canvas._closed = False
        self._connect()
        self.explorer._background = None      # the cached background was the Agg canvas'
        self._readout = w.HTML(self.readout_html())
        self._readout.add_class("lk-drag-readout")
        box = w.VBox([canvas, self._readout])
        box.add_class("lk-drag")
        self.canvas = canvas
        return box


def show(widget, png: bytes, text: str = "") -> None:
    """Display ``widget`` with a static PNG beside it in the same output: a live front end
    (JupyterLab, Notebook, VS Code) renders the widget, a static view (GitHub, nbviewer
    without the widget state, a PDF) shows the picture instead of ``VBox(children=...)``."""
    bundle = {"application/vnd.jupyter.widget-view+json":
              {"version_major": 2, "version_minor": 0, "model_id": widget.model_id},
              "image/png": base64.b64encode(png).decode("ascii"),
              "text/plain": text or _(
                      "{type_widget___name} (open in Jupyter to interact)").format(
                      type_widget___name=type(widget).__name__)}
    display(bundle, raw=True)
