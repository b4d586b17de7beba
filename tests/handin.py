"""Student A's answers handed in on student B's data (issue 18, item 5), for the
``tests/test_exercises_NN.py`` files: :func:`handed_in` grades, on B's harness, the values A's
harness holds, written as ``name = value`` lines, and returns the points they score."""

from __future__ import annotations

from labkit.course.harness import Harness


def as_code(values: dict) -> str | None:
    """``name = value`` lines of :meth:`Harness.answers` (``None``: a value it cannot write)."""
    if any(v is None for v in values.values()):
        return None
    return "".join(f"{n} = {v}\n" for n, v in sorted(values.items()))


def handed_in(a: Harness, b: Harness) -> tuple[float, float, dict]:
    """(points scored on B, points of B's graded cells, {grade_id: Verdict}) for A's answers."""
    got, total, verdicts = 0.0, 0.0, {}
    for gid, cell in b.graded.items():
        points = float(cell.metadata["nbgrader"]["points"])
        total += points
        code = as_code(a.answers(gid))
        if code is None:
            continue
        verdicts[gid] = v = b.grade(gid, code)
        got += points if v.passed else 0.0
    return got, total, verdicts
