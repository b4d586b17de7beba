"""z-plane plots and the reusable "design explorer" figure of chapters 4-6.

Two things live here:

- :func:`zplane`: draw the unit circle and labelled groups of poles (x) and zeros (o) on an
  axes, for static plots in a notebook.
- :class:`DesignExplorer`: one figure with four panels that a slider callback refreshes:
  the z-plane (unit circle; plant, controller and closed-loop poles and zeros, any groups you
  name), the step response with its reference, the control effort with the actuator limits,
  and a readout of figures of merit against specs (pass/fail). The figure is built once;
  :meth:`DesignExplorer.update` only changes artists' data (no new axes), so one redraw costs a
  few milliseconds. It knows nothing about the design method: chapter 4 (lead-lag), chapter 5
  (state feedback + observer) and chapter 6 (RST) feed it an :class:`ExplorerView`.

Figures of merit are :class:`FigureOfMerit` rows; :func:`readout` formats them as a
fixed-width table (the same text the sliders show in their HTML readout and the browser test
reads). :func:`step_figures` computes them from a sampled step response on the sample
instants (python-control ``step_info`` definitions: 10-90 % rise, settling band, peak),
which is the convention the seed-000 closed-loop numbers use.

matplotlib is imported inside the functions that draw, so importing this module is light.

Example (what :mod:`labkit.ui.sliders.ch4` does)::

    ex = DesignExplorer(groups=("plant", "controller", "closed loop"))
    ex.update(ExplorerView(poles={"plant": Gz.poles(), ...}, zeros={...},
                           t=t, y=y, r=1.0, u=u, u_limits=(0, 3.3),
                           figures=[FigureOfMerit("overshoot", 7.7, "%", limit=8.05)]))
    png = ex.png()          # or display(ex.figure)
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import control as ct
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from labkit import LabkitError
from labkit.verdicts import below
from labkit.i18n import N_, _


class ExplorerError(LabkitError):
    """Bad data given to the design explorer (wrong lengths, unknown group...)."""


#: colours of the usual groups (others cycle through the matplotlib default cycle)
GROUP_COLORS = {
    N_("plant"): "k",
    N_("controller"): "tab:blue",
    N_("closed loop"): "tab:red",
    N_("observer"): "tab:green",
    N_("desired"): "tab:orange",
}


@dataclass(frozen=True)
class FigureOfMerit:
    """One readout row: ``value`` in ``unit`` against an optional ``limit``.

    ``sense`` is ``"<="`` (value must not exceed the limit, e.g. overshoot) or ``">="``.
    ``scale`` multiplies value and limit for display (e.g. 1e3 to show seconds in ms) and
    ``fmt`` formats them. ``passed`` is None when there is no limit.
    """

    name: str
    value: float
    unit: str = ""
    limit: float | None = None
    sense: str = "<="
    scale: float = 1.0
    fmt: str = ".2f"
    #: a residual that should be zero (no spec): printed as ``< tol`` (its round-off is not
    #: the reader's business, and changes with the machine), or its value when above ``tol``
    tol: float | None = None

    def __post_init__(self):
        if self.sense not in ("<=", ">="):
            raise ExplorerError(_(
                    "FigureOfMerit {name!r}: sense must be '<=' or '>=', got {sense!r}").format(
                    name=self.name, sense=self.sense))

    @property
    def passed(self) -> bool | None:
        if self.limit is None:
            return None
        if not np.isfinite(self.value):
            return False
        return self.value <= self.limit if self.sense == "<=" else self.value >= self.limit

    def line(self, width: int = 16) -> str:
        v = self.value * self.scale
        if self.tol is not None:
            return f"{self.name:<{width}} {below(v, self.tol * self.scale)} {self.unit}".rstrip()
        val = f"{v:{self.fmt}}" if np.isfinite(v) else "n/a"
        text = f"{self.name:<{width}} {val:>9} {self.unit:<3}"
        if self.limit is not None:
            lim = f"{self.limit * self.scale:{self.fmt}}"
            text += f" {self.sense} {lim:>8} {self.unit:<3} {'PASS' if self.passed else 'FAIL'}"
        return text.rstrip()


def readout(figures: Sequence[FigureOfMerit], title: str | None = None) -> str:
    """Fixed-width text table of figures of merit against their specs (one row each) and,
    when any row has a limit, a last line ``all specs: PASS`` or ``... FAIL (names)``."""
    width = max([len(f.name) for f in figures] + [8])
    lines = [title] if title else []
    lines += [f.line(width) for f in figures]
    judged = [f for f in figures if f.passed is not None]
    if judged:
        failed = [f.name for f in judged if not f.passed]
        lines.append(_("all specs: PASS") if not failed else _(
                "all specs: FAIL ({join_failed})").format(join_failed=', '.join(failed)))
    return "\n".join(lines)


def step_figures(t, y, band: float = 0.05, yfinal: float | None = None) -> dict:
    """Figures of merit of a sampled step response from rest, on the sample instants.

    Returns a dict with ``overshoot`` [%], ``rise_time`` (10-90 %), ``settling_time``
    (``band``), ``peak_time`` [s], ``peak`` and ``final``: python-control ``step_info``
    definitions, the convention of the seed-000 closed-loop figures (7.7 %, 26 ms, 9 ms,
    21 ms). ``yfinal`` defaults to the last sample. Non-finite data give NaNs; a record
    that never reaches 90 % of ``yfinal`` gives NaN rise and settling times (specs FAIL).
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    if t.shape != y.shape or t.ndim != 1 or t.size < 3:
        raise ExplorerError(_("step_figures needs 1-D t and y of the same length (>= 3)"))
    nan = float("nan")
    if not np.all(np.isfinite(y)):
        return dict(overshoot=nan, rise_time=nan, settling_time=nan, peak_time=nan,
                    peak=nan, final=nan)
    try:
        info = ct.step_info(y, T=t, yfinal=yfinal, SettlingTimeThreshold=band)
    except IndexError:
        # step_info cannot place the 10-90 % rise: the record never reaches 90 % of yfinal
        # (e.g. an actuator clamp too tight for the step). Nothing rose or settled.
        k = int(np.argmax(np.abs(y)))
        final = float(y[-1] if yfinal is None else yfinal)
        return dict(overshoot=0.0, rise_time=nan, settling_time=nan, peak_time=float(t[k]),
                    peak=float(y[k]), final=final)
    return dict(overshoot=float(info["Overshoot"]), rise_time=float(info["RiseTime"]),
                settling_time=float(info["SettlingTime"]), peak_time=float(info["PeakTime"]),
                peak=float(info["Peak"]), final=float(info["SteadyStateValue"]))


def _as_complex(values, what):
    arr = np.atleast_1d(np.asarray(values if values is not None else [], dtype=complex))
    if arr.ndim != 1:
        raise ExplorerError(_("{what} must be a 1-D list of complex numbers").format(what=what))
    return arr


#: pole markers (default "x"): the desired poles are a large "+", so closed-loop poles that
#: land on them stay visible
GROUP_POLE_MARKERS = {N_("desired"): ("+", 14)}


def _in_either_language(table: dict, label: str, default):
    """``table``'s entry for a group named in English or in the language labkit speaks."""
    return table.get(label, {_(k): v for k, v in table.items()}.get(label, default))


def _pole_marker(label: str):
    return _in_either_language(GROUP_POLE_MARKERS, label, ("x", 8))


def _color(label: str, index: int) -> str:
    return _in_either_language(GROUP_COLORS, label, f"C{(index + 3) % 10}")


def zplane(ax=None, poles: Mapping[str, Sequence] | None = None,
           zeros: Mapping[str, Sequence] | None = None, *, limits=None, title: str = N_("z-plane"),
           legend_loc: str = "best"):
    """Draw the unit circle and labelled groups of poles (x) and zeros (o) on ``ax``.

    ``poles``/``zeros``: dict label -> values, e.g. ``{"plant": Gz.poles()}``.
    ``limits``: ``(xmin, xmax, ymin, ymax)`` (default: the whole unit disc); ``legend_loc``:
    a matplotlib legend location. Returns ``ax``.
    """
    if ax is None:
        _unused, ax = plt.subplots(figsize=(4, 4))
    th = np.linspace(0, 2 * np.pi, 361)
    ax.plot(np.cos(th), np.sin(th), color="0.6", lw=0.8)
    ax.axhline(0, color="0.85", lw=0.6)
    ax.axvline(0, color="0.85", lw=0.6)
    labels = list(dict.fromkeys(list(poles or {}) + list(zeros or {})))
    for i, label in enumerate(labels):
        c = _color(label, i)
        pv = _as_complex((poles or {}).get(label), f"poles[{label!r}]")
        zv = _as_complex((zeros or {}).get(label), f"zeros[{label!r}]")
        if pv.size:
            m, ms = _pole_marker(label)
            ax.plot(pv.real, pv.imag, m, color=c, ms=ms, mew=1.8,
                    label=_("{group} poles").format(group=_(label)))
        if zv.size:
            ax.plot(zv.real, zv.imag, "o", color=c, ms=7, mfc="none", mew=1.4,
                    label=_("{group} zeros").format(group=_(label)))
    if limits is not None:
        ax.set_xlim(limits[0], limits[1])
        ax.set_ylim(limits[2], limits[3])
    else:
        ax.set_xlim(-1.15, 1.15)
        ax.set_ylim(-1.15, 1.15)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("Re z")
    ax.set_ylabel("Im z")
    ax.set_title(_(title))
    if labels:
        ax.legend(fontsize=7, loc=legend_loc)
    return ax


@dataclass
class ExplorerView:
    """What one refresh of the :class:`DesignExplorer` shows.

    ``poles``/``zeros``: dict group label -> complex values (groups not given are emptied);
    ``t``, ``y``: the step response and ``r`` its reference (scalar or array like ``t``);
    ``u``: the control effort (same length as ``t``) and ``u_limits`` ``(umin, umax)`` or
    None; ``figures``: the readout rows; ``title``: a line above the readout.
    """

    poles: Mapping[str, Sequence] = field(default_factory=dict)
    zeros: Mapping[str, Sequence] = field(default_factory=dict)
    t: Sequence[float] = ()
    y: Sequence[float] = ()
    r: float | Sequence[float] = 1.0
    u: Sequence[float] = ()
    u_limits: tuple[float, float] | None = None
    figures: Sequence[FigureOfMerit] = ()
    title: str = ""


class DesignExplorer:
    """A four-panel figure refreshed in place by a slider callback.

    Parameters
    ----------
    groups : the pole/zero group labels, in legend order (e.g. ``("plant", "controller",
        "closed loop")``; chapter 5 adds ``"observer"``).
    zlimits : ``(xmin, xmax, ymin, ymax)`` of the z-plane panel (default: unit disc).
    figsize, dpi : of the figure (small by default: notebooks stay light).
    time_unit : ``"ms"`` (default) or ``"s"`` for the time axes.
    show_readout : draw the readout table in the figure's lower-left panel (default). A
        slider panel that shows the readout as HTML beside the figure passes False: the
        z-plane then takes the whole left column, and a refresh is ~5x cheaper (rendering
        the table's glyphs is what costs most).
    zoom : ``(xmin, xmax, ymin, ymax)`` of a second z-plane panel (a close-up, typically
        around z = 1 where a fast sample rate stacks the slow poles), drawn below the main
        one in the left column (needs ``show_readout=False``); the main panel outlines the
        zoomed box. Default None: no close-up.
    pole_markers : dict group -> ``(marker, size)`` or ``(marker, size, "hollow")``
        overriding the default markers (e.g. hollow squares for the closed loop, so that
        closed-loop poles that coincide with controller or observer poles do not hide them).

    Speed: the axes, ticks, labels and legends are rendered once into a background; a refresh
    only re-draws the data artists over it (blitting) unless the data left the current axis
    limits (or shrank to a small part of them), in which case the limits change and the next
    draw is a full one. ``png()`` encodes the canvas buffer directly. ``display(ex.figure)``
    or ``savefig`` always draw everything.
    """

    def __init__(self, groups: Sequence[str] = ("plant", "controller", "closed loop"),
                 zlimits=None, figsize=(8.0, 5.6), dpi: float = 72, time_unit: str = "ms",
                 show_readout: bool = True, zoom=None, pole_markers=None):
        if time_unit not in ("ms", "s"):
            raise ExplorerError(_(
                    "time_unit must be 'ms' or 's', got {time_unit!r}").format(time_unit=time_unit))
        if zoom is not None:
            if show_readout:
                raise ExplorerError(_(
                        "zoom needs show_readout=False (the close-up takes the readout's panel)"))
            zoom = tuple(float(v) for v in zoom)
            if len(zoom) != 4 or not (zoom[0] < zoom[1] and zoom[2] < zoom[3]):
                raise ExplorerError(_(
                        "zoom must be (xmin, xmax, ymin, ymax) with min < max, got {zoom!r}").format(
                        zoom=zoom))
        markers = dict(pole_markers or {})
        self.groups = tuple(groups)
        self._tscale = 1e3 if time_unit == "ms" else 1.0
        self.figure = Figure(figsize=figsize, dpi=dpi)
        FigureCanvasAgg(self.figure)
        gs = self.figure.add_gridspec(2, 2, width_ratios=(1.0, 1.35) if show_readout
                                      else (1.1, 1.0))
        self.ax_z = self.figure.add_subplot(gs[0, 0] if (show_readout or zoom) else gs[:, 0])
        self.ax_y = self.figure.add_subplot(gs[0, 1])
        self.ax_text = self.figure.add_subplot(gs[1, 0]) if show_readout else None
        self.ax_zoom = self.figure.add_subplot(gs[1, 0]) if zoom is not None else None
        self.ax_u = self.figure.add_subplot(gs[1, 1], sharex=self.ax_y)

        zplane(self.ax_z, limits=zlimits)
        self._zbase = (*self.ax_z.get_xlim(), *self.ax_z.get_ylim())
        self._pole_lines, self._zero_lines = {}, {}
        self._zoom_lines = []
        for i, label in enumerate(self.groups):
            c = _color(label, i)
            m, ms, *style = markers.get(label, _pole_marker(label))
            fill = {"mfc": "none"} if "hollow" in style else {}
            (self._pole_lines[label],) = self.ax_z.plot([], [], m, color=c, ms=ms, mew=1.8,
                                                       label=_(label), **fill)
            (self._zero_lines[label],) = self.ax_z.plot([], [], "o", color=c, ms=7,
                                                       mfc="none", mew=1.4)
            if zoom is not None:
                pz = self.ax_zoom.plot([], [], m, color=c, ms=ms, mew=1.8, **fill)[0]
                zz = self.ax_zoom.plot([], [], "o", color=c, ms=7, mfc="none", mew=1.4)[0]
                self._zoom_lines += [(label, pz, zz)]
        self.ax_z.legend(fontsize=7, loc="lower left")
        if zoom is not None:
            zplane(self.ax_zoom, limits=zoom, title=_("close-up near z = 1"))
            self.ax_zoom.set_xlabel("")
            self.ax_zoom.tick_params(labelsize=7)
            self.ax_zoom.grid(True, color="0.9", lw=0.5)
            x0, x1, y0, y1 = zoom
            self.ax_z.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="0.5", lw=0.8,
                           ls=":")

        (self._y_line,) = self.ax_y.plot([], [], color="tab:red", lw=1.4, label="y")
        (self._r_line,) = self.ax_y.plot([], [], color="0.4", lw=1.0, ls="--", label="r")
        self.ax_y.set_title(_("step response"))
        self.ax_y.legend(fontsize=7, loc="lower right")
        self.ax_y.grid(True, color="0.85", lw=0.6)

        (self._u_line,) = self.ax_u.plot([], [], color="tab:blue", lw=1.2, label="u")
        self._u_hi = self.ax_u.axhline(np.nan, color="tab:purple", ls=":", lw=1.2, label=_("limits"))
        self._u_lo = self.ax_u.axhline(np.nan, color="tab:purple", ls=":", lw=1.2)
        self.ax_u.set_title(_("control effort"))
        self.ax_u.set_xlabel(f"t [{time_unit}]")
        self.ax_u.legend(fontsize=7, loc="upper right")
        self.ax_u.grid(True, color="0.85", lw=0.6)

        self._text = None
        if show_readout:
            self.ax_text.axis("off")
            self._text = self.ax_text.text(0.0, 1.0, "", family="monospace", fontsize=8,
                                           va="top", ha="left",
                                           transform=self.ax_text.transAxes)
        self.figure.subplots_adjust(left=0.09, right=0.98, top=0.94, bottom=0.11,
                                    wspace=0.22, hspace=0.38)
        self._dynamic = ([*self._pole_lines.values(), *self._zero_lines.values(),
                          *[a for _unused, pz, zz in self._zoom_lines for a in (pz, zz)],
                          self._y_line, self._r_line, self._u_line, self._u_hi, self._u_lo]
                         + ([self._text] if show_readout else []))
        self._background = None
        #: colours of the palette PNG ``png()`` returns
        self.png_colors = 96
        self.text = ""
        self.updates = 0
        self.full_draws = 0

    def update(self, view: ExplorerView) -> str:
        """Refresh every panel from ``view`` (artists' data only); returns the readout text."""
        unknown = set(view.poles) | set(view.zeros)
        unknown -= set(self.groups)
        if unknown:
            raise ExplorerError(_(
                    "unknown pole/zero group(s) {sorted_unknown}; this explorer has "
                    "{list_self_groups}").format(
                    sorted_unknown=sorted(unknown), list_self_groups=list(self.groups)))
        all_poles = []
        for label in self.groups:
            pv = _as_complex(view.poles.get(label), f"poles[{label!r}]")
            zv = _as_complex(view.zeros.get(label), f"zeros[{label!r}]")
            self._pole_lines[label].set_data(pv.real, pv.imag)
            self._zero_lines[label].set_data(zv.real, zv.imag)
            all_poles.append(pv)
        for label, pz, zz in self._zoom_lines:
            pz.set_data(*self._pole_lines[label].get_data())
            zz.set_data(*self._zero_lines[label].get_data())
        self._fit_zlim(np.concatenate(all_poles) if all_poles else np.array([]))

        t = np.asarray(view.t, float) * self._tscale
        y = np.asarray(view.y, float)
        u = np.asarray(view.u, float)
        if t.ndim != 1 or y.shape != t.shape or (u.size and u.shape != t.shape):
            raise ExplorerError(_(
                    "t, y and u must be 1-D of the same length, got {t_shape}, {y_shape}, "
                    "{u_shape}").format(t_shape=t.shape, y_shape=y.shape, u_shape=u.shape))
        r = np.broadcast_to(np.asarray(view.r, float), t.shape)
        self._y_line.set_data(t, y)
        self._r_line.set_data(t, r)
        self._u_line.set_data(t, u)
        if t.size and tuple(self.ax_y.get_xlim()) != (t[0], t[-1]):
            self.ax_y.set_xlim(t[0], t[-1])
            self._background = None
        self._fit_ylim(self.ax_y, np.concatenate([y, r]))
        lo, hi = view.u_limits if view.u_limits is not None else (np.nan, np.nan)
        if self._u_lo.get_ydata()[0] != lo or self._u_hi.get_ydata()[0] != hi:
            self._u_lo.set_ydata([lo, lo])
            self._u_hi.set_ydata([hi, hi])
        extra = [v for v in (lo, hi) if np.isfinite(v)]
        self._fit_ylim(self.ax_u, np.concatenate([u, extra]))

        self.text = readout(list(view.figures), title=view.title or None)
        if self._text is not None:
            self._text.set_text(self.text)
        self.updates += 1
        return self.text

    def _fit_zlim(self, poles) -> None:
        """The z-plane keeps its zoom (``zlimits``) unless a pole lies outside it (an unstable
        closed loop or controller pole): then it widens to show every pole, and goes back to
        the zoom when they return. Zeros outside the zoom (sampling zeros) do not widen it."""
        x0, x1, y0, y1 = self._zbase
        p = poles[np.isfinite(poles)]
        if p.size and (p.real.min() < x0 or p.real.max() > x1 or p.imag.min() < y0
                       or p.imag.max() > y1):
            m = 0.1 * max(p.real.max() - p.real.min(), p.imag.max() - p.imag.min(), 0.5)
            x0, x1 = min(x0, p.real.min() - m), max(x1, p.real.max() + m)
            y0, y1 = min(y0, p.imag.min() - m), max(y1, p.imag.max() + m)
            # keep the panel's shape (equal aspect): grow the shorter side about its centre
            bx, by = self._zbase[1] - self._zbase[0], self._zbase[3] - self._zbase[2]
            if (y1 - y0) * bx < (x1 - x0) * by:
                c, h = 0.5 * (y0 + y1), 0.5 * (x1 - x0) * by / bx
                y0, y1 = c - h, c + h
            else:
                c, h = 0.5 * (x0 + x1), 0.5 * (y1 - y0) * bx / by
                x0, x1 = c - h, c + h
        if (*self.ax_z.get_xlim(), *self.ax_z.get_ylim()) != (x0, x1, y0, y1):
            self.ax_z.set_xlim(x0, x1)
            self.ax_z.set_ylim(y0, y1)
            self._background = None

    def _fit_ylim(self, ax, values):
        """Keep the y limits while the data fill them reasonably; else refit (full redraw)."""
        v = values[np.isfinite(values)]
        if v.size == 0:
            return
        lo, hi = float(v.min()), float(v.max())
        span = hi - lo if hi > lo else 1.0
        cur_lo, cur_hi = ax.get_ylim()
        inside = cur_lo <= lo and hi <= cur_hi
        if inside and (hi - lo) >= 0.4 * (cur_hi - cur_lo):
            return
        ax.set_ylim(lo - 0.12 * span, hi + 0.12 * span)
        self._background = None

    def draw(self, full: bool = False) -> None:
        """Render the figure into the Agg buffer: a full draw when the layout changed (or
        ``full=True``), else the background plus the data artists (blitting)."""
        canvas = self.figure.canvas
        if full or self._background is None:
            for a in self._dynamic:
                a.set_animated(True)
            canvas.draw()
            self._background = canvas.copy_from_bbox(self.figure.bbox)
            for a in self._dynamic:
                a.set_animated(False)
            self.full_draws += 1
        else:
            canvas.restore_region(self._background)
        renderer = canvas.get_renderer()
        for a in self._dynamic:
            a.axes.draw_artist(a) if a.axes is not None else a.draw(renderer)

    def png(self) -> bytes:
        """The figure as PNG bytes (what the slider widget shows in an Image widget)."""
        self.draw()
        canvas = self.figure.canvas
        w, h = canvas.get_width_height(physical=True)
        img = Image.frombuffer("RGBA", (w, h), canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
        buf = io.BytesIO()
        # a palette image (plots use few colours) encodes ~2.5x faster and 3x smaller
        img = img.convert("RGB").quantize(self.png_colors, method=Image.Quantize.FASTOCTREE)
        img.save(buf, format="png", compress_level=1)
        return buf.getvalue()
