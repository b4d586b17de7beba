"""Students for the exercise harness (``tests/test_exercises_06.py``, ``_07.py``): a student's
folder with data of their own, the driver run on a kernel already started, and student A's
answers handed in on student B's data.

Until ``labkit.course.roster`` is on main, a student is the benches regenerated with their
seed (``python -m labkit data regenerate``) and, for the chapters whose board is a handout
file, that board moved by 5-15 % per parameter, as the roster's spread does.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path
from unittest import mock

import numpy as np

import exercise_cases


def student(folder: Path, seed: int, second_order_board: str | None = None) -> dict:
    """Make ``folder`` a student's (seed ``seed``); returns the kernel's environment."""
    try:
        from labkit.course.roster import prepare       # the lead's spread, once on main
    except ImportError:
        prepare = None
    if prepare is not None:
        return prepare(folder, f"s{seed}", seed)
    subprocess.run([sys.executable, "-m", "labkit", "data", "regenerate", "--seed", str(seed),
                    "--out", str(folder / "data")], check=True, capture_output=True)
    if second_order_board:
        from labkit.plant import load
        path = folder / "data" / "boards" / second_order_board
        p = load(path)
        rng = np.random.default_rng(seed)
        k, w, z = (1 + s * rng.uniform(0.05, 0.15) for s in rng.choice([-1.0, 1.0], 3))
        r = np.roots(p.den)[0]
        wn, zeta = abs(r) * w, -r.real / abs(r) * z
        dataclasses.replace(p, num=(p.dc_gain * k * wn**2,),
                            den=(1.0, 2 * zeta * wn, wn**2)).save(path)
    return {"LABKIT_DATA": str(folder / "data")}


class _Reuse:
    def __init__(self, h):
        self.h = h

    def __call__(self, *a, **k):
        return self

    def __enter__(self):
        return self.h

    def __exit__(self, *exc):
        return False


def run_cases_on(h, notebook: str, cases: dict) -> dict:
    """:func:`exercise_cases.run_cases` on the running harness ``h`` (one kernel per notebook
    per data set)."""
    with mock.patch.object(exercise_cases, "Harness", _Reuse(h)):
        return exercise_cases.run_cases(notebook, cases)


def points(h) -> dict:
    return {gid: h.graded[gid].metadata["nbgrader"]["points"] for gid in h.graded}


def instructor_failures(h) -> dict:
    """{grade_id: why} for every exercise whose instructor answer fails on ``h``'s data."""
    out = {}
    for gid in h.graded:
        v = h.grade(gid)
        if not v.passed:
            out[gid] = v.why
    return out


def a_on_b(h_a, h_b) -> tuple[int, int]:
    """(points, of points) that student A's answers (``Harness.answers``, as ``name = value``
    lines) score handed in on student B's data."""
    pts, got = points(h_b), 0
    for gid in h_b.graded:
        code = "\n".join(f"{n} = {v}" for n, v in h_a.answers(gid).items() if v is not None)
        if h_b.grade(gid, code).passed:
            got += pts[gid]
    return got, sum(pts.values())
