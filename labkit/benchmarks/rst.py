"""``rst_solve_ms``: median wall time of one :func:`labkit.design.rst_place` (seed 002 case:
Sallen-Key model of eq 8, dominant pair of eq 15, auxiliary poles {0.1, 0}, T = R(1))."""

from __future__ import annotations

import statistics
import time

from labkit.design.rst import poly_from_poles, rst_place
from labkit.ui.sliders.ch6 import desired_pair, sampled_plant


def run(repeats: int = 200):
    Ts = 50e-6
    A, B = sampled_plant(Ts)
    P = poly_from_poles(list(desired_pair(Ts)) + [0.1, 0.0])
    rst_place(A, B, P, Ts=Ts)                  # warm-up (imports, caches)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        rst_place(A, B, P, Ts=Ts)
        times.append(time.perf_counter() - t0)
    yield {"name": "rst_solve_ms", "value": round(statistics.median(times) * 1e3, 4),
           "unit": "ms", "detail": f"median of {repeats}, seed 002 eq 26 case"}
