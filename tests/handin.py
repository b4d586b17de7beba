"""Student A's answers handed in on student B's data (issue 18, item 5), for the
``tests/test_exercises_NN.py`` files: two students of a class, their data regenerated from
their seeds by ``labkit.course.roster.prepare``, one live harness each
(:func:`harnesses_fixture`); :func:`handed_in` grades on B's harness the values A's harness
holds, written as ``name = value`` lines."""

from __future__ import annotations

from contextlib import ExitStack

import pytest

from labkit.course import roster
from labkit.course.harness import Harness


def as_code(values: dict) -> str | None:
    """``name = value`` lines of :meth:`Harness.answers` (``None``: a value it cannot write;
    a transfer function comes with the import its source needs)."""
    if any(v is None for v in values.values()):
        return None
    lines = "".join(f"{n} = {v}\n" for n, v in sorted(values.items()))
    return ("import control as _lk_ctl\n" if "_lk_ctl." in lines else "") + lines


def handed_in(a: Harness, b: Harness) -> tuple[float, float, dict]:
    """(points scored on B, points of B's graded cells, {grade_id: Verdict}) for A's answers,
    handed in all at once as a copied notebook would be (so a check that builds on an earlier
    answer meets A's own earlier values); B's answers are restored afterwards. An exercise
    whose answer cannot be written out counts as copied."""
    codes = {gid: as_code(a.answers(gid)) for gid in b.graded}
    copied = "".join(c for c in codes.values() if c)
    got, total, verdicts = 0.0, 0.0, {}
    try:
        for gid, cell in b.graded.items():
            points = float(cell.metadata["nbgrader"]["points"])
            total += points
            if codes[gid] is None:
                got += points
                continue
            # A's answers of this exercise last, so that its own names are A's
            verdicts[gid] = v = b.grade(gid, copied + codes[gid], restore=False)
            got += points if v.passed else 0.0
    finally:
        for gid in b.graded:
            b.restore(gid)
    return got, total, verdicts


#: two students of a class, with their bench seeds
STUDENTS = (roster.Student("ana", 11), roster.Student("bia", 12))


def harnesses_fixture(notebook, students=STUDENTS):
    """A module-scoped fixture: the live harnesses of ``notebook`` for two students (default
    :data:`STUDENTS`), each folder's ``data/`` regenerated from the student's seed (the
    benches and the handouts' boards 5-15 % away from the shipped ones)."""
    @pytest.fixture(scope="module")
    def harnesses(tmp_path_factory):
        root = tmp_path_factory.mktemp("class")
        with ExitStack() as stack:
            yield [stack.enter_context(Harness(notebook, folder=root / s.id,
                                               env=roster.prepare(root / s.id, s)))
                   for s in students]
    return harnesses


def on_b(a: Harness, b: Harness) -> Harness:
    """B's harness, once the instructor's answers have full marks on B's data and A's
    answers handed in on B's data have scored at most 20 % of the points."""
    for gid in b.graded:
        v = b.grade(gid)
        assert v.passed, (gid, v.why)
    got, total, verdicts = handed_in(a, b)
    assert got <= 0.2 * total, (got, total, {g: v.passed for g, v in verdicts.items()})
    return b
