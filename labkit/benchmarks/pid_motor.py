"""Benchmarks of chapter 3: wall time of the motor identification pipeline."""

from __future__ import annotations

import time

from labkit import motor_ident


def run():
    """Yield ``motor_ident_s``: wall time of ``labkit.motor_ident.identify()`` (experiments
    4.1-4.3, bias correction and validation) on the shipped records in data/motor; the best
    of 3 runs, with the identified parameters as detail."""
    best = float("inf")
    result = None
    for _ in range(3):
        t0 = time.perf_counter()
        result = motor_ident.identify()
        best = min(best, time.perf_counter() - t0)
    p = result.params
    yield {"name": "motor_ident_s", "value": round(best, 4), "unit": "s",
           "detail": {"Ra": p.Ra, "La": p.La, "J": p.J, "f": p.f, "Kg": p.Kg,
                      "dead_zone_V": result.region.dead_zone,
                      "fit_ia_pct": result.validation.fit_ia,
                      "fit_vt_pct": result.validation.fit_vt, "iterations": p.iterations}}
