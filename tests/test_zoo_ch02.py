"""Chapter 2 on a rotating few of its zoo (labkit.boardzoo): two boards inside its class (a
first-order board within 0.5x-2x the handout's K and tau) must complete, every check in the
notebook holding, with the design targets moved where the board needs it; one outside must be
refused in the first cell after ``parameters``, naming the board file.

Which boards run changes every day; ``LABKIT_ZOO_ROTATION=N`` (shown in each test's id)
reproduces a failure. ``python -m labkit bench --only chapters`` runs the whole zoo.
"""

from __future__ import annotations


import pytest

from labkit import boardzoo

pytest.importorskip("papermill")

ROTATION = boardzoo.rotation()
N_INSIDE = 10          # boardzoo.zoo's default n
SLOTS = {f"rotation{ROTATION}-outside": ("outside", ROTATION)}
# one board inside the class per run: a drawn one, or (odd rotations) a corner of the class
SLOTS.update({f"rotation{ROTATION}-inside{ROTATION % N_INSIDE}": ("inside", ROTATION % N_INSIDE)}
             if ROTATION % 2 == 0 else
             {f"rotation{ROTATION}-corner{(ROTATION // 2) % 4}": ("corner", (ROTATION // 2) % 4)})


@pytest.fixture(scope="module")
def zoo02(tmp_path_factory):
    boards = boardzoo.zoo("02", tmp_path_factory.mktemp("zoo02"), n=N_INSIDE)
    return ([b for b in boards if b.inside], [b for b in boards if not b.inside],
            boardzoo.corners("02", tmp_path_factory.mktemp("corners02")))


@pytest.mark.parametrize("slot", sorted(SLOTS))
def test_chapter2_on_its_zoo(slot, zoo02, tmp_path):
    kind, k = SLOTS[slot]
    inside, outside, corners = zoo02
    board = (inside[k] if kind == "inside" else corners[k] if kind == "corner"
             else outside[k % len(outside)])
    run = boardzoo.run_chapter("02", board.path, tmp_path / "02.ipynb", timeout=300)
    where = (f"LABKIT_ZOO_ROTATION={ROTATION}: board {board.path.name} ({board.drawn}) -> "
             f"{run.status}, cell {run.cell}: {run.error}")
    if kind != "outside":
        assert run.status == "completed", where
    else:
        assert run.status == "refused", where
        assert str(board.path) in run.error, where
