"""Chapter 6 (RST) on a rotating few of its zoo (:mod:`labkit.boardzoo`): two boards inside
its class must complete (every cell, every check in them), one outside must be refused in the
first cell after ``parameters``, naming the board file.

The boards are chosen by ``LABKIT_ZOO_ROTATION`` (default: today's ordinal), shown in each
test id, so a failure is reproduced with ``LABKIT_ZOO_ROTATION=<n> pytest tests/test_zoo_ch06.py``.
"""

from __future__ import annotations


import pytest

from labkit import boardzoo

pytest.importorskip("papermill")

ROTATION = boardzoo.rotation()
SEED = 2027
N_INSIDE = 10                         # boardzoo.zoo(..., n=10): 10 inside, then 3 outside
N_OUTSIDE = 3
# one board inside the class per run: a drawn one, or (odd rotations) a corner of the class
PICKS = [("inside", (2 * ROTATION) % N_INSIDE) if ROTATION % 2 == 0 else
         ("corner", (ROTATION // 2) % 4), ("outside", N_INSIDE + ROTATION % N_OUTSIDE)]


@pytest.fixture(scope="module")
def boards(tmp_path_factory):
    """The zoo, then the corners of the class (labkit.boardzoo.corners)."""
    return (boardzoo.zoo("06", tmp_path_factory.mktemp("zoo06"), n=N_INSIDE, seed=SEED),
            boardzoo.corners("06", tmp_path_factory.mktemp("corners06")))


@pytest.mark.parametrize("kind,index", PICKS,
                         ids=[f"rotation{ROTATION}-{k}{i}" for k, i in PICKS])
def test_chapter_6_on_the_zoo(kind, index, boards, tmp_path):
    zoo, corners = boards
    assert len(zoo) == N_INSIDE + N_OUTSIDE
    b = corners[index] if kind == "corner" else zoo[index]
    assert b.inside is (kind != "outside"), b
    out = boardzoo.run_chapter("06", b.path, tmp_path / "06_rst.ipynb")
    where = (f"LABKIT_ZOO_ROTATION={ROTATION}, zoo seed {SEED}, board {index} ({b.drawn}): "
             f"{out.status} in cell {out.cell}: {out.error[:600]}")
    assert out.status == ("completed" if b.inside else "refused"), where
