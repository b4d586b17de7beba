"""Chapter 4 on a rotating few of its board zoo (labkit.boardzoo): two boards inside its class
run to the end with every check holding (a design point the board cannot take is moved to the
nearest feasible one, and the notebook says so), one outside stops in the first cell after
``parameters`` naming the board file.

The rotation is the day (``LABKIT_ZOO_ROTATION`` overrides it; it is in every test id and
message, so ``LABKIT_ZOO_ROTATION=N pytest tests/test_zoo_ch04.py`` reproduces a failure). It
picks the zoo's seed (the default 2027 or 11, a seed the chapter was not tuned on) and the
boards. The three runs go side by side, each in a process of its own (papermill changes the
working directory of the process that runs it, so threads would mix their folders).
"""

from __future__ import annotations

from pathlib import Path
from concurrent.futures import ProcessPoolExecutor

import nbformat
import pytest

from labkit import boardzoo

pytest.importorskip("papermill")

ROTATION = boardzoo.rotation()
SEEDS = (2027, 11)
# one board inside the class per run: a drawn one, or (odd rotations) a corner of the class
PICKS = (("inside", 0) if ROTATION % 2 == 0 else ("corner", 0), ("outside", 0))


def _pick(boards, kind: str, k: int):
    if kind == "corner":                      # the rotation's corner of the class
        group = boardzoo.corners("04", boards[0].path.parent.parent / "corners")
        return group[(ROTATION // 2) % len(group)]
    group = [b for b in boards if b.inside == (kind == "inside")]
    base = (ROTATION // len(SEEDS)) * (2 if kind == "inside" else 1)
    return group[(base + k) % len(group)]


def _run(job):
    pick, board, out = job
    out = Path(out)
    out.parent.mkdir(parents=True)
    return pick, (out, boardzoo.run_chapter("04", board, out))


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("zoo04")
    seed = SEEDS[ROTATION % len(SEEDS)]
    boards = boardzoo.zoo("04", root / "boards", seed=seed)
    chosen = {pick: _pick(boards, *pick) for pick in PICKS}

    jobs = [(pick, str(chosen[pick].path), str(root / f"{pick[0]}{pick[1]}" / "out.ipynb"))
            for pick in PICKS]
    with ProcessPoolExecutor(len(PICKS)) as ex:
        done = dict(ex.map(_run, jobs))
    return seed, chosen, done


def _printed(path) -> str:
    nb = nbformat.read(str(path), as_version=4)
    return "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                   for o in c.get("outputs", []))


@pytest.mark.parametrize("pick", PICKS, ids=[f"rotation{ROTATION}-{k}{i}" for k, i in PICKS])
def test_chapter_4_on_its_zoo(pick, runs):
    seed, chosen, done = runs
    board = chosen[pick]
    out, outcome = done[pick]
    where = (f"LABKIT_ZOO_ROTATION={ROTATION}: zoo seed {seed}, board {board.path.name} "
             f"({board.drawn}): {outcome.status} {outcome.error[:600]}")
    if pick[0] == "outside":
        assert outcome.status == "refused", where
        assert str(board.path) in outcome.error, where
        return
    assert outcome.status == "completed", where
    shown = _printed(out)
    # the design point is judged on the board; a moved one is said so and used
    assert "requested: zeta = " in shown, where
    if "INFEASIBLE" in shown:
        assert "nearest feasible target" in shown and "goes on with it" in shown, where
    else:
        assert "feasible on this board" in shown, where
    assert "the designed pole is at P" in shown, where
    assert (out.parent / "my_boards" / "ch04_design.json").is_file(), where
