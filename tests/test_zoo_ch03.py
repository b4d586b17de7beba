"""Chapter 3 on the zoo: the notebook runs to the end, every check in it holding, on the
records of motor benches drawn inside the class (each parameter 0.55x-1.8x the handout's
motor), and stops in the first cell after ``parameters`` on a folder without the records.

A rotating few: the zoo is drawn with the seed ``ROTATION`` (today's date unless
``LABKIT_ZOO_ROTATION`` says otherwise; the test id shows it, so a failure is reproduced with
``LABKIT_ZOO_ROTATION=<id> pytest tests/test_zoo_ch03.py``): its 2 in-class benches and one of
the folders outside. ``python -m labkit bench --only chapters`` runs the whole zoo.
"""

from __future__ import annotations


import pytest

from labkit import boardzoo, chapters, motor_ident
from labkit.plant import load as load_board

pytest.importorskip("papermill")

ROTATION = boardzoo.rotation()


@pytest.fixture(scope="module")
def zoo(tmp_path_factory):
    """One drawn motor and the rotation's corner of the class (labkit.boardzoo.corners)."""
    drawn = boardzoo.zoo("03", tmp_path_factory.mktemp("zoo03"), n=1, seed=ROTATION)
    corners = boardzoo.corners("03", tmp_path_factory.mktemp("corners03"))
    return drawn[:1] + [corners[(ROTATION // 2) % len(corners)]] + drawn[1:]


def _run(board, tmp_path):
    out = tmp_path / "run" / "03.ipynb"
    out.parent.mkdir()
    return boardzoo.run_chapter("03", board.path, out), out.parent


# one board inside the class per run: the drawn one, or (odd rotations) the corner
@pytest.mark.parametrize("k", [ROTATION % 2], ids=lambda k: f"rotation{ROTATION}-"
                         + ("drawn" if k == 0 else "corner"))
def test_chapter_3_identifies_an_in_class_motor(zoo, k, tmp_path):
    board = [z for z in zoo if z.inside][k]
    outcome, where = _run(board, tmp_path)
    assert outcome.status == "completed", (ROTATION, board.drawn, outcome)
    # the board chapter 5 reads, written beside the notebook, identified from these records
    written = load_board(where / chapters.WORK / "motor_identified.json")
    assert written.source == str(board.path)
    assert chapters.CLASSES["05"].problem(written) is None, board.drawn
    # and close to the bench the records came from
    truth, note = motor_ident.bench_params(written)
    assert "virtual motor" in note
    mine = motor_ident.params_from_board(written)
    for k in ("Ra", "La", "J", "Kg", "Kt"):
        assert abs(getattr(mine, k) / getattr(truth, k) - 1) < 0.05, (ROTATION, board.drawn, k)


@pytest.mark.parametrize("k", [0], ids=lambda k: f"rotation{ROTATION}-out")
def test_chapter_3_refuses_a_folder_without_the_records(zoo, k, tmp_path):
    outside = [z for z in zoo if not z.inside]
    board = outside[ROTATION % len(outside)]
    outcome, _ = _run(board, tmp_path)
    assert outcome.status == "refused", (ROTATION, board.drawn, outcome)
    assert "exp41_dc_levels.csv" in outcome.error
