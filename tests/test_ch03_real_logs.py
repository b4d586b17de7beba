"""Chapter 3 on a student's own logs: records that carry no bench parameters.

A virtual bench writes its true parameters into every record's metadata (``meta['params']``,
``labkit.virtual.motor.MotorPlant.record``); a real motor's logs do not. Here a unit of
another seed (not the default 2019, not a roster seed the exercises are tuned on) is
recorded, and its three records are written again two ways a real bench's would be:

- ``stripped``: labkit logs, every other metadata kept, ``params`` removed;
- ``plain``: CSV files in the same format written with the ``csv`` module, a header
  ``t [s],u [V],...`` and no metadata at all (no operating point, no PRBS start).

On both the chapter runs to the end (its hidden tests included: they recompute from the
records), writes ``my_boards/motor_identified.json``, says that the records carry no true
values instead of comparing with a truth, and identifies the motor close to the one the
records came from (which the test knows and the notebook does not).
"""

from __future__ import annotations

import csv

import pytest

from labkit import boardzoo, chapters, motor_ident
from labkit.io import load
from labkit.plant import load as load_board
from labkit.virtual.motor import generate_data

pytest.importorskip("papermill")

SEED = 4242          # another unit of the motor (labkit.virtual.spread): 5-15 % off nominal


def _strip(src, dst):
    dst.mkdir()
    for p in sorted(src.glob("*.csv")):
        cap = load(p)
        cap.meta = {k: v for k, v in cap.meta.items() if k != "params"}
        cap.save(dst / p.name)


def _plain(src, dst):
    dst.mkdir()
    for p in sorted(src.glob("*.csv")):
        cap = load(p)
        with open(dst / p.name, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t [s]"] + [f"{n} [{cap.units[n]}]" for n in cap.names])
            for k in range(len(cap)):
                w.writerow([f"{cap.t[k]:.6f}"] + [f"{cap[n][k]:.6g}" for n in cap.names])


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    root = tmp_path_factory.mktemp("reallogs03")
    generate_data(root / "bench", SEED)
    src = root / "bench" / "motor"
    truth = motor_ident.records_params(*(load(src / f) for f in chapters.MOTOR_RECORDS))
    assert truth is not None            # the virtual bench's records do carry it
    _strip(src, root / "stripped")
    _plain(src, root / "plain")
    return root, truth


def _text(nb_path) -> str:
    import nbformat

    nb = nbformat.read(str(nb_path), as_version=4)
    return "\n".join(o.get("text", "") for c in nb.cells if c.cell_type == "code"
                     for o in c.get("outputs", []) if isinstance(o.get("text", ""), str))


@pytest.mark.parametrize("way", ["stripped", "plain"])
def test_chapter_3_on_records_without_truth(records, way, tmp_path):
    root, truth = records
    folder = root / way
    for f in chapters.MOTOR_RECORDS:          # what the chapter reads has no truth in it
        assert "params" not in load(folder / f).meta
    assert motor_ident.records_params(*(load(folder / f) for f in chapters.MOTOR_RECORDS)) is None
    out = tmp_path / "run" / "03.ipynb"
    out.parent.mkdir()
    outcome = boardzoo.run_chapter("03", folder, out)
    assert outcome.status == "completed", outcome
    text = _text(out)
    assert motor_ident.NO_TRUTH in text                 # said, where it compared with truth
    assert "errors vs bench" not in text
    written = load_board(out.parent / chapters.WORK / "motor_identified.json")
    assert written.source == str(folder)
    assert chapters.CLASSES["05"].problem(written) is None
    mine = motor_ident.params_from_board(written)
    for k in ("Ra", "La", "J", "Kg", "Kt"):             # the unit the logs came from
        assert abs(getattr(mine, k) / getattr(truth, k) - 1) < 0.05, (way, k)
    # chapter 5's "bench" of this board is the identified model, and says so
    _, note = motor_ident.bench_params(written)
    assert "identified model stands for the bench" in note


def test_records_params_refuses_records_of_two_benches(records):
    root, truth = records
    other = root / "other"
    generate_data(other, SEED + 1)
    a = load(root / "bench" / "motor" / "exp42_operating_point.csv")
    b = load(other / "motor" / "exp43_prbs.csv")
    assert motor_ident.records_params(a) == truth
    with pytest.raises(motor_ident.MotorIdentError, match="different benches"):
        motor_ident.records_params(a, b)
    b.meta["params"] = "2.6 ohm"
    with pytest.raises(motor_ident.MotorIdentError, match="not the bench's parameters"):
        motor_ident.records_params(b)
