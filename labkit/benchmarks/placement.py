"""Chapter-4 benchmark: ``slider_update_ms_ch4``.

Median wall time of one slider move of the chapter-4 widget: design (ZOH plant from the
cache, lead-lag by cancellation), simulate (discrete recursion of the closed loop and the
control effort, figures of merit) and redraw (artists' data, blitted Agg render and the PNG
the Image widget receives). Goal < 50 ms, ideally < 20 ms.
"""

from __future__ import annotations

import time

import numpy as np

from labkit.ui.sliders.ch4 import Ch4Explorer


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
