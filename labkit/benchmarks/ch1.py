"""Chapter-1 benchmark: ``metrics_cli_s``, the wall time of ``python -m labkit metrics`` on a
2500-point capture in a fresh interpreter (start-up and imports included; median of 5 runs).

Goal: under 1 s, which keeps ``labkit.metrics``, ``labkit.io.capture`` and ``labkit.io.tektronix``
on numpy alone.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from labkit.io.paths import data_path
from labkit.virtual.circuit import CAPTURES, CircuitParams, bench_capture

RUNS = 5


def _capture(tmp: Path) -> Path:
    """The shipped bench capture when present, else a freshly simulated one."""
    shipped = data_path("ch1", "plant", "ALL0000", must_exist=False)
    if shipped.is_dir():
        return shipped
    cfg = CAPTURES["plant"]
    scope, chans = bench_capture(CircuitParams(), cfg["section"], cfg["horizontal_scale"],
                                 cfg["vertical_scale"], np.random.default_rng(0))
    return scope.write(tmp, 0, chans)


def metrics_cli_seconds(path, runs: int = RUNS) -> list[float]:
    """Wall times of ``runs`` invocations of the metrics CLI on ``path``."""
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-m", "labkit", "metrics", str(path), "--json"],
                           capture_output=True, text=True)
        times.append(time.perf_counter() - t0)
        if p.returncode != 0:
            raise RuntimeError(f"labkit metrics failed: {p.stderr.strip()}")
    return times


def run():
    with tempfile.TemporaryDirectory() as tmp:
        path = _capture(Path(tmp))
        times = metrics_cli_seconds(path)
    yield {"name": "metrics_cli_s", "value": round(statistics.median(times), 4), "unit": "s",
           "detail": f"median of {len(times)} runs on {Path(path).name} (2500 points); "
                     f"min {min(times):.3f} s, max {max(times):.3f} s; goal < 1 s"}
