"""Two students of a class for the exercise harness (``tests/test_exercises_06.py``,
``_07.py``): each on their own bench (:func:`labkit.course.roster.prepare`), each with the
notebook run once in a live kernel; and student A's answers handed in on student B's bench.
"""

from __future__ import annotations

import pytest

from labkit.course import roster
from labkit.course.harness import Harness

from exercise_cases import NOTEBOOKS

#: a python-control system crosses kernels as the call that rebuilds it (name included)
_TF = r"""
def _lk_tf(n):
    import control
    v = globals().get(n, None)
    if isinstance(v, control.TransferFunction) and v.ninputs == v.noutputs == 1:
        print(f"control.tf({v.num[0][0].tolist()!r}, {v.den[0][0].tolist()!r}, "
              f"{'' if v.dt in (0, None) else repr(v.dt) + ', '}name={v.name!r})")
    else:
        print("None")
"""


def class_of_two(root, notebook: str, seeds=(11, 12)) -> list[Harness]:
    """Students "ana" and "bia" (``seeds``), each a folder under ``root`` with their data and
    ``notebook`` running in a kernel there. Close them when done."""
    out = []
    try:
        for sid, seed in zip(("ana", "bia"), seeds):
            env = roster.prepare(root / sid, roster.Student(sid, seed))
            out.append(Harness(NOTEBOOKS / notebook, folder=root / sid, env=env))
    except BaseException:
        for h in out:
            h.close()
        raise
    return out


def benches_fixture(notebook: str):
    """A module-scoped pytest fixture ``benches``: :func:`class_of_two` for ``notebook``."""

    @pytest.fixture(scope="module")
    def benches(tmp_path_factory):
        hs = class_of_two(tmp_path_factory.mktemp("class"), notebook)
        yield hs
        for h in hs:
            h.close()

    return benches


def points(h) -> dict:
    return {gid: h.graded[gid].metadata["nbgrader"]["points"] for gid in h.graded}


def instructor_failures(h) -> dict:
    """{grade_id: why} for every exercise whose instructor answer fails on ``h``'s bench."""
    out = {}
    for gid in h.graded:
        v = h.grade(gid)
        if not v.passed:
            out[gid] = v.why
    return out


def a_on_b(h_a, h_b) -> tuple[float, int]:
    """(points, of points) that student A's answers score handed in on student B's bench:
    each answer as its value (``Harness.answers``; a transfer function as the ``control.tf``
    call that rebuilds it); an answer that cannot cross counts as copied (full points)."""
    h_a.run(_TF)
    pts, got = points(h_b), 0.0
    for gid in h_b.graded:
        values = h_a.answers(gid)
        for n, v in values.items():
            if v is None:
                values[n] = h_a.output(f"_lk_tf({n!r})").strip().splitlines()[-1]
        if any(v == "None" for v in values.values()):
            got += pts[gid]
            continue
        code = "".join(f"{n} = {v}\n" for n, v in values.items())
        got += pts[gid] * h_b.grade(gid, code).passed
    return got, sum(pts.values())
