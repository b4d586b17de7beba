"""Notebooks 02-06 follow the board: each runs under papermill with ``-p board FILE.json``
drawn from another bench seed (capture -> identify -> board file, as a student would), runs to
the end with every check in it holding, and its design numbers change with the board.

One test per notebook (``pytest -n 2`` with pytest-xdist runs them side by side); the boards
are drawn once per session (a few seconds) in a temporary folder.
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import nbformat
import numpy as np
import pytest

from labkit import motor_ident
from labkit.boardzoo import PARAMETER
from labkit.identify import board_from_fit, identify_capture, record_step
from labkit.io import load
from labkit.io.paths import PROJECT_ROOT
from labkit.plant import IdentifiedPlant, load as load_board
from labkit.ui.sliders import ch6
from labkit.virtual import circuit, motor
from labkit.virtual.lti import LTIPlant

pytest.importorskip("papermill")

SEED = 11   # a bench seed the shipped data never used


def _motor_params(seed: int) -> motor.MotorParams:
    """A motor bench drawn with ``seed``: the default parameters, each within +/-15 %."""
    rng = np.random.default_rng(seed)
    base = motor.MotorParams()
    changes = {k: getattr(base, k) * float(rng.uniform(0.85, 1.15))
               for k in ("Ra", "La", "J", "f", "Tc")}
    kg = base.Kg * float(rng.uniform(0.9, 1.1))
    return base.replace(Kg=kg, Ka=kg, **changes)


@pytest.fixture(scope="session")
def boards(tmp_path_factory):
    root = tmp_path_factory.mktemp("boards")
    out = {}
    # chapter 4: another manufactured seed-000 circuit, its plant capture identified
    circuit.generate_data(root, SEED)
    cap = load(root / "ch1" / "plant" / "ALL0000")
    rep, ch, used = identify_capture(cap, "third")
    out["04"] = board_from_fit(rep, source=str(cap.source), notes="; ".join(used)).save(
        root / "ch4.json")
    # chapters 3 and 5: the motor records of another bench, identified (seed 001 chapter 4)
    params = _motor_params(SEED)
    motor.generate_data(root, SEED, params=params)
    ident = motor_ident.identify(root / "motor")
    out["05"] = motor_ident.board(ident, source=str(root / "motor")).save(root / "motor.json")
    out["03"] = root / "motor"      # chapter 3 starts from the records themselves
    # chapter 2: a first-order fit (u = va -> vt) to a step of that motor's linear model
    lin = LTIPlant(params.speed_model(amplifier=False, name="va_to_vt"), name="motor-va",
                   noise_std=2e-3, seed=SEED)
    rec = record_step(lin, 1e-3, 3.0, 5.0, t_step=0.1, duration=2.0, settle=2.0)
    rep, _, used = identify_capture(rec, "first")
    out["02"] = board_from_fit(rep, source="step record", notes="; ".join(used)).save(
        root / "ch2.json")
    # chapter 6: a Sallen-Key filter built from parts of 5 % tolerance
    rng = np.random.default_rng(SEED)
    parts = {k: v * float(rng.uniform(0.95, 1.05)) for k, v in ch6.SALLEN_KEY.items()}
    out["06"] = IdentifiedPlant.from_tf(ch6.sallen_key_tf(**parts), source=f"parts {parts}",
                                        model="second").save(root / "ch6.json")
    return out


NOTEBOOKS = {  # notebook -> the design cell whose numbers must follow the board
    "02": ("02_discrete_pid.ipynb", "d = pid.pi_matching(K, tau"),
    "03": ("03_motor_parameters.ipynb", "design = pid_design.pi_cancellation("),
    "04": ("04_pole_placement.ipynb", "d = leadlag_cancel(Gz, p)"),
    "05": ("05_robust_tracking_observer.ipynb", "design = robust_tracking(Ad, Bd, Cd, ctrl_poles"),
    "06": ("06_rst.ipynb", "d01 = rst_place(A, B"),
}


def _text(cell) -> str:
    return "".join(o.get("text", "") for o in cell.get("outputs", []) if o.get("name") != "stderr")


def _cell(nb, marker: str):
    hits = [c for c in nb.cells if c.cell_type == "code" and marker in c.source]
    assert len(hits) == 1, marker
    return hits[0]


@pytest.mark.parametrize("chapter", sorted(NOTEBOOKS))
def test_notebook_runs_on_another_board(chapter, boards, tmp_path):
    name, marker = NOTEBOOKS[chapter]
    src = PROJECT_ROOT / "notebooks" / name
    nb0 = nbformat.read(src, as_version=4)
    params = [c for c in nb0.cells if "parameters" in c.get("metadata", {}).get("tags", [])]
    name_ = PARAMETER.get(chapter, "board")       # chapter 3: the folder of the records
    assert len(params) == 1 and params[0].cell_type == "code" and f"{name_} = " in params[0].source
    board = boards[chapter]
    if chapter != "03":
        load_board(board)
    out = tmp_path / name
    # PATH=/usr/bin:/bin and this environment's python by its full path (not activated): the
    # kernel papermill starts must still be this environment's
    env = dict(os.environ, PYTHONPATH=str(PROJECT_ROOT) + os.pathsep + os.environ.get(
        "PYTHONPATH", ""), MPLBACKEND="Agg", PATH="/usr/bin:/bin")
    env.pop("VIRTUAL_ENV", None)
    p = subprocess.run([sys.executable, "-m", "papermill", str(src), str(out), "-p", name_,
                        str(board), "-k", "python3", "--cwd", str(tmp_path),
                        "--no-progress-bar"],
                       cwd=PROJECT_ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr[-3000:]
    nb = nbformat.read(out, as_version=4)
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert errors == []
    injected = [c for c in nb.cells if "injected-parameters" in c.get("metadata", {}).get("tags", [])]
    assert len(injected) == 1 and str(board) in injected[0].source
    # the design numbers follow the board: the design cell prints other numbers than on the
    # default board (the committed notebook's outputs)
    new, old = _text(_cell(nb, marker)), _text(_cell(nb0, marker))
    assert new and old and new != old, (new, old)
