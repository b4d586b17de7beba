"""Chapter 5 on the zoo: the notebook runs to the end, every check in it holding, on motor
boards identified (as chapter 3 does) from benches drawn inside the class, and stops in the
first cell after ``parameters``, naming the board file, on boards that are not motor boards.

A rotating few: the zoo is drawn with the seed ``ROTATION`` (today's date unless
``LABKIT_ZOO_ROTATION`` says otherwise; the test id shows it, so a failure is reproduced with
``LABKIT_ZOO_ROTATION=<id> pytest tests/test_zoo_ch05.py``): its 2 in-class boards and one of
the boards outside. ``python -m labkit bench --only chapters`` runs the whole zoo.
"""

from __future__ import annotations


import pytest

from labkit import boardzoo, chapters

pytest.importorskip("papermill")

ROTATION = boardzoo.rotation()


@pytest.fixture(scope="module")
def zoo(tmp_path_factory):
    """One drawn motor and the rotation's corner of the class (labkit.boardzoo.corners)."""
    drawn = boardzoo.zoo("05", tmp_path_factory.mktemp("zoo05"), n=1, seed=ROTATION)
    corners = boardzoo.corners("05", tmp_path_factory.mktemp("corners05"))
    return drawn[:1] + [corners[(ROTATION // 2) % len(corners)]] + drawn[1:]


def _run(board, tmp_path):
    out = tmp_path / "run" / "05.ipynb"
    out.parent.mkdir()
    return boardzoo.run_chapter("05", board.path, out), out.parent


# one board inside the class per run: the drawn one, or (odd rotations) the corner
@pytest.mark.parametrize("k", [ROTATION % 2], ids=lambda k: f"rotation{ROTATION}-"
                         + ("drawn" if k == 0 else "corner"))
def test_chapter_5_designs_on_an_in_class_motor(zoo, k, tmp_path):
    board = [z for z in zoo if z.inside][k]
    outcome, where = _run(board, tmp_path)
    assert outcome.status == "completed", (ROTATION, board.drawn, outcome)
    assert (where / chapters.WORK / "ch05_design.json").is_file()


@pytest.mark.parametrize("k", [0], ids=lambda k: f"rotation{ROTATION}-out")
def test_chapter_5_refuses_a_board_that_is_no_motor(zoo, k, tmp_path):
    outside = [z for z in zoo if not z.inside]
    board = outside[ROTATION % len(outside)]
    outcome, _ = _run(board, tmp_path)
    assert outcome.status == "refused", (ROTATION, board.drawn, outcome)
    assert str(board.path) in outcome.error
