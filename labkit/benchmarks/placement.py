"""Design-panel benchmarks: ``slider_update_ms_ch4`` (and ch5, ch6) and ``drag_update_ms_ch4``.

Median wall time of one slider move of the chapter-4 widget: design (ZOH plant from the
cache, lead-lag by cancellation), simulate (discrete recursion of the closed loop and the
control effort, figures of merit) and redraw (artists' data, blitted Agg render and the PNG
the Image widget receives). Goal < 50 ms, ideally < 20 ms.
"""

from __future__ import annotations

import time

import numpy as np

from labkit.ui import drag
from labkit.ui.sliders import ch5, ch6
from labkit.ui.sliders.ch4 import Ch4Explorer, default_state


#: slider moves timed by ``run()``
MOVES = 41


def measure_slider_update(moves: int = MOVES) -> dict:
    """Time ``moves`` successive zeta moves (after one warm-up at each Ts). Returns a dict
    with the median and 90th percentile [ms] and how many moves needed a full redraw."""
    ex = Ch4Explorer()
    ex.move(zeta=0.6257, wn=209.41, Ts=1e-3)          # build the background once
    zetas = 0.55 + 0.15 * (np.arange(moves) % 21) / 20
    times = []
    for z in zetas:
        t0 = time.perf_counter()
        ex.move(zeta=float(z), wn=209.41, Ts=1e-3)
        times.append(time.perf_counter() - t0)
    ms = np.asarray(times) * 1e3
    return {"median_ms": float(np.median(ms)), "p90_ms": float(np.percentile(ms, 90)),
            "moves": moves, "full_redraws": ex.explorer.full_draws - 1}


def run():
    m = measure_slider_update(MOVES)
    yield {"name": "slider_update_ms_ch4", "value": round(m["median_ms"], 3), "unit": "ms",
           "detail": (f"median of {m['moves']} zeta moves (design + simulate + redraw + PNG); "
                      f"p90 {m['p90_ms']:.2f} ms; {m['full_redraws']} full redraws; "
                      "goal < 50 ms, ideally < 20 ms")}


def measure_panel_update(explorer, moves) -> dict:
    """CPU time per slider move of a chapter-5/6 explorer (design + simulation + redraw + PNG),
    after one full draw."""
    explorer.move()
    times = []
    for kw in moves:
        t0 = time.process_time()
        explorer.move(**kw)
        times.append(time.process_time() - t0)
    ms = np.asarray(times) * 1e3
    return {"median_ms": float(np.median(ms)), "p90_ms": float(np.percentile(ms, 90)),
            "moves": len(moves), "full_redraws": explorer.explorer.full_draws - 1}


def measure_drag_update(widget: bool = False, moves: int = 60) -> dict:
    """Per mouse move of :class:`labkit.ui.drag.PoleDragger` (re-design + simulation +
    redraw; with ``widget`` on the ipympl canvas, including the frame pushed to the front end),
    median over a sweep across the z-plane after 10 warm-up moves."""
    d = drag.PoleDragger(default_state(), zeta=0.6257, wn=209.41, Ts=1e-3)
    if widget:
        d.widget()
    for k in range(moves):
        d.drag_to(0.80 + 0.002 * k, 0.18 - 0.001 * k)
    ms = np.asarray(d.timings_ms[10:])
    return {"median_ms": float(np.median(ms)), "p90_ms": float(np.percentile(ms, 90)),
            "moves": len(ms)}


def run():
    m = measure_slider_update(MOVES)
    yield {"name": "slider_update_ms_ch4", "value": round(m["median_ms"], 3), "unit": "ms",
           "detail": (f"median of {m['moves']} zeta moves (design + simulate + redraw + PNG); "
                      f"p90 {m['p90_ms']:.2f} ms; {m['full_redraws']} full redraws; "
                      "goal < 50 ms, ideally < 20 ms")}
    for name, ex, moves in (
            ("slider_update_ms_ch5", ch5.Ch5Explorer(),
             [dict(obs=o) for o in (0.5, 0.6, 0.7, 0.8, 0.9)] * 3),
            ("slider_update_ms_ch6", ch6.Ch6Explorer(),
             [dict(aux1=a) for a in (0.0, 0.1, 0.2, 0.3, 0.4)] * 3)):
        m = measure_panel_update(ex, moves)
        yield {"name": name, "value": round(m["median_ms"], 3), "unit": "ms",
               "detail": (f"median CPU time of {m['moves']} slider moves; p90 "
                          f"{m['p90_ms']:.2f} ms; {m['full_redraws']} full redraws; goal < 20 ms")}
    for name, widget in (("drag_update_ms_ch4", False), ("drag_update_ms_ch4_ipympl", True)):
        m = measure_drag_update(widget)
        yield {"name": name, "value": round(m["median_ms"], 3), "unit": "ms",
               "detail": (f"median of {m['moves']} pole drags (re-design + simulate + redraw"
                          f"{' + ipympl frame' if widget else ''}); p90 {m['p90_ms']:.2f} ms; "
                          "goal < 20 ms")}
