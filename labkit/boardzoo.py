"""A zoo of boards around each chapter's class, and each chapter run on them with papermill.

:func:`zoo` draws board files inside a chapter's class (each parameter of the handout's plant
scaled by 0.5x-2x, damping 0.2-0.7: :mod:`labkit.chapters`) and outside it (wrong order,
unstable, far out of range), from a seed of its own. :func:`run_chapter` executes the chapter's
notebook on one board (``-p board FILE``) and says how it ended: ``completed`` (every cell ran,
every check in it held), ``refused`` (it stopped in the first cell after ``parameters`` with a
:class:`labkit.chapters.BoardClassError` naming the board file) or ``crashed`` (anything else).
The tests run a rotating few; ``python -m labkit bench`` runs them all (``chapters_on_zoo``).
"""

from __future__ import annotations

import datetime
import math
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from labkit import chapters, handouts, motor_ident
from labkit.io.paths import PROJECT_ROOT
from labkit.plant import IdentifiedPlant
from labkit.virtual import motor

__all__ = ["ZooBoard", "rotation", "zoo", "corners", "run_chapter", "NOTEBOOKS", "PARAMETER", "Outcome"]

#: chapter -> notebook
NOTEBOOKS = {"02": "02_discrete_pid.ipynb", "03": "03_motor_parameters.ipynb",
             "04": "04_pole_placement.ipynb", "05": "05_robust_tracking_observer.ipynb",
             "06": "06_rst.ipynb"}
#: the name of the parameter a chapter starts from (chapter 3: the folder of the records)
PARAMETER = {"03": "records"}


def rotation() -> int:
    """Which few zoo boards the tests run today: ``$LABKIT_ZOO_ROTATION``, else today's date
    (its ordinal), so every day draws others and a failure is repeated with the number."""
    return int(os.environ.get("LABKIT_ZOO_ROTATION", datetime.date.today().toordinal()))


@dataclass(frozen=True)
class ZooBoard:
    """One board file of the zoo: where it is, whether it is inside the chapter's class,
    and what was drawn (for the report)."""

    path: Path
    inside: bool
    drawn: str


def _scale(rng) -> float:
    """A factor in 0.55x-1.8x (log-uniform): inside 0.5x-2x with a margin for identification."""
    return float(math.exp(rng.uniform(math.log(0.55), math.log(1.8))))


def _plant(num, den, u0, y0, source, model, target) -> IdentifiedPlant:
    return IdentifiedPlant(tuple(float(c) for c in num), tuple(float(c) for c in den), u0=u0,
                           y0=y0, source=source, model=model, name="G", target=target)


def _first(K, tau, note, target="arduino-uno"):
    return _plant([K], [tau, 1.0], 0.0, 0.0, note, "first", target)


def _second(K, wn, zeta, note, u0=0.0, y0=0.0, target="f28335"):
    return _plant([K * wn**2], [1.0, 2 * zeta * wn, wn**2], u0, y0, note, "second", target)


def _third(K, wn, zeta, p3, note):
    den = np.polymul([1.0, 2 * zeta * wn, wn**2], [1.0, p3])
    return _plant([K * wn**2 * p3], den, 1.0, 1.0, note, "third", "f28335")


def _pair(plant):
    p = np.roots(plant.den)
    p = p[np.argmax(np.abs(p.imag))]
    return abs(p), -p.real / abs(p)


def _motor_records(root: Path, n: int, rng) -> list[tuple[Path, motor.MotorParams, str]]:
    """``n`` motor benches drawn within 0.55x-1.8x of each parameter, their three records
    (experiments 4.1-4.3) written to ``root/motorI/motor``."""
    out = []
    base = motor.MotorParams()
    for i in range(n):
        ch = {k: getattr(base, k) * _scale(rng) for k in ("Ra", "La", "J", "f", "Tc")}
        kg = base.Kg * _scale(rng)
        params = base.replace(Kg=kg, Ka=kg, **ch)
        folder = root / f"motor{i}"
        motor.generate_data(folder, int(rng.integers(1 << 30)), params=params)
        note = ", ".join(f"{k} x{getattr(params, k) / getattr(base, k):.2f}"
                         for k in ("Ra", "La", "J", "f", "Kg"))
        out.append((folder / "motor", params, note))
    return out


def _motor_boards(root: Path, n: int, rng) -> list[ZooBoard]:
    """Motor board files as chapter 3 writes them, identified from drawn benches' records
    (a bench whose records chapter 3 cannot identify is drawn again: chapter 5 starts from
    an identified board)."""
    out, k = [], 0
    while len(out) < n and k < 3 * n:
        (folder, _params, note), = _motor_records(root / f"b{k}", 1, rng)
        k += 1
        try:
            ident = motor_ident.identify(folder)
        except motor_ident.MotorIdentError:
            continue
        path = motor_ident.board(ident, source=str(folder)).save(root / f"m{len(out)}.json")
        out.append(ZooBoard(path, True, note))
    return out


def zoo(chapter: str, root, n: int = 10, seed: int = 2027) -> list[ZooBoard]:
    """``n`` boards inside chapter ``chapter``'s class and a few outside, written into the
    folder ``root`` (drawn with ``seed``); every path is inside ``root``, so a run's notebook
    can go beside its board."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng([seed, int(chapter[:2])])
    boards: list[tuple[IdentifiedPlant, bool, str]] = []
    if chapter == "02":
        h = handouts.SEED001_MOTOR_FIRST_ORDER
        for _ in range(n):
            k, t = _scale(rng), _scale(rng)
            boards.append((_first(h.dc_gain * k, 0.21 * t, f"K x{k:.2f}, tau x{t:.2f}"), True,
                           f"K x{k:.2f}, tau x{t:.2f}"))
        boards += [(_first(1.26, 0.011, "tau 11 ms"), False, "tau 11 ms"),
                   (_second(1.0, 40.0, 0.5, "second order"), False, "second order"),
                   (_first(-1.26, -0.21, "unstable"), False, "unstable pole")]
    elif chapter == "04":
        h = handouts.SEED000_EQ13
        wn, _ = _pair(h)
        for _ in range(n):
            k, w, p3 = _scale(rng), _scale(rng), _scale(rng)
            z = float(rng.uniform(0.22, 0.68))
            note = f"K x{k:.2f}, wn x{w:.2f}, zeta {z:.2f}, p3 x{p3:.2f}"
            boards.append((_third(h.dc_gain * k, wn * w, z, 614 * p3, note), True, note))
        boards += [(_first(1.0, 1.0 / 614, "first order"), False, "real pole only"),
                   (_third(0.92, wn, 0.5, -614, "unstable"), False, "unstable third pole"),
                   (_second(1.0, 300.0, 1.5, "overdamped"), False, "real dominant poles")]
    elif chapter == "06":
        h = handouts.SEED002_SALLEN_KEY
        wn, zeta = _pair(h)
        for _ in range(n):
            k, w = _scale(rng), _scale(rng)
            z = float(rng.uniform(max(0.6 * zeta, 0.07), 0.68))
            note = f"K x{k:.2f}, wn x{w:.2f}, zeta {z:.3f}"
            boards.append((_second(h.dc_gain * k, wn * w, z, note), True, note))
        boards += [(_third(1.0, wn, zeta, 3 * wn, "third order"), False, "third order"),
                   (_second(2.45, 110.0, 0.4, "slow"), False, "wn 110 rad/s"),
                   (_second(2.45, wn, 2.0, "overdamped"), False, "overdamped")]
    elif chapter == "03":
        out = [ZooBoard(folder, True, note) for folder, _p, note in _motor_records(root, n, rng)]
        (root / "empty").mkdir(exist_ok=True)
        out.append(ZooBoard(root / "empty", False, "a folder without the records"))
        scope = root / "ALL0000"                   # a copy: nothing is written beside data/
        if not scope.exists():
            shutil.copytree(PROJECT_ROOT / "data" / "ch1" / "plant" / "ALL0000", scope)
        out.append(ZooBoard(scope, False, "a scope capture folder"))
        return out
    elif chapter == "05":
        out = _motor_boards(root, n, rng)
        wrong = [(handouts.SEED000_EQ13, "a third-order circuit"),
                 (handouts.SEED001_MOTOR_FIRST_ORDER, "a first-order fit")]
        for i, (p, note) in enumerate(wrong):
            out.append(ZooBoard(p.save(root / f"out{i}.json"), False, note))
        return out
    else:
        raise ValueError(f"chapter {chapter!r}: a zoo exists for {', '.join(NOTEBOOKS)}")
    out = []
    for i, (p, inside, note) in enumerate(boards):
        assert (chapters.CLASSES[chapter].problem(p) is None) == inside, note
        out.append(ZooBoard(p.save(root / f"{'in' if inside else 'out'}{i}.json"), inside,
                            note))
    return out


#: the corners of the class, a hair inside so that a board identified from a record (chapters
#: 3 and 5) or rounded in a file stays in: 0.5x -> 0.502x, 2x -> 1.99x
LOW, HIGH = 0.502, 1.99


#: the motor's corners (chapters 3 and 5 identify the motor from its records, so a margin of
#: 10 % keeps the identified values inside 0.5x-2x): each a factor per parameter
MOTOR_CORNERS = (
    {"Ra": 1.8, "La": 1.8, "J": 0.55, "f": 0.55, "K": 0.55, "Tc": 1.8},
    {"Ra": 0.55, "La": 0.55, "J": 1.8, "f": 1.8, "K": 1.8, "Tc": 0.55},
    {"Ra": 0.55, "La": 1.8, "J": 0.55, "f": 1.8, "K": 0.55, "Tc": 0.55},
    {"Ra": 1.8, "La": 0.55, "J": 1.8, "f": 0.55, "K": 1.8, "Tc": 1.8},
)


def _motor_corner(root: Path, name: str, k: dict) -> tuple[Path, str]:
    """The motor's three records with each parameter at ``k[name]`` x the handout's."""
    base = motor.MotorParams()
    params = base.replace(Ra=base.Ra * k["Ra"], La=base.La * k["La"], J=base.J * k["J"],
                          f=base.f * k["f"], Kg=base.Kg * k["K"], Ka=base.Ka * k["K"],
                          Tc=base.Tc * k["Tc"])
    motor.generate_data(root / name, 2027, params=params)
    return root / name / "motor", ", ".join(f"{n} x{v:g}" for n, v in k.items())


def corners(chapter: str, root) -> list[ZooBoard]:
    """The corners of chapter ``chapter``'s class (every parameter at 0.5x or 2x the
    handout's, damping at the ends of its range), written into ``root``: what a random zoo
    draws only by luck."""
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    lo, hi = LOW, HIGH
    boards: list[tuple[IdentifiedPlant, str]] = []
    if chapter == "02":
        h = handouts.SEED001_MOTOR_FIRST_ORDER
        for k in (lo, hi):
            for t in (lo, hi):
                boards.append((_first(h.dc_gain * k, 0.21 * t, f"K x{k:g}, tau x{t:g}"),
                               f"K x{k:g}, tau x{t:g}"))
    elif chapter == "04":
        h = handouts.SEED000_EQ13
        wn, _ = _pair(h)
        for k, w, z in ((lo, lo, 0.201), (hi, hi, 0.699), (lo, hi, 0.201), (hi, lo, 0.699)):
            note = f"K x{k:g}, wn x{w:g}, zeta {z:g}"
            boards.append((_third(h.dc_gain * k, wn * w, z, 614.0, note), note))
    elif chapter == "06":
        h = handouts.SEED002_SALLEN_KEY
        wn, _ = _pair(h)
        for k, w, z in ((lo, lo, 0.0665), (hi, hi, 0.699), (lo, hi, 0.699), (hi, lo, 0.0665)):
            note = f"K x{k:g}, wn x{w:g}, zeta {z:g}"
            boards.append((_second(h.dc_gain * k, wn * w, z, note), note))
    elif chapter == "03":
        out = []
        for i, k in enumerate(MOTOR_CORNERS):
            folder, note = _motor_corner(root, f"corner{i}", k)
            out.append(ZooBoard(folder, True, note))
        return out
    elif chapter == "05":
        out = []
        for i, k in enumerate(MOTOR_CORNERS):
            folder, note = _motor_corner(root, f"corner{i}", k)
            ident = motor_ident.identify(folder)
            out.append(ZooBoard(motor_ident.board(ident, source=str(folder))
                                .save(root / f"corner{i}.json"), True, note))
        return out
    else:
        raise ValueError(f"chapter {chapter!r}: corners exist for {', '.join(NOTEBOOKS)}")
    out = []
    for i, (p, note) in enumerate(boards):
        problem = chapters.CLASSES[chapter].problem(p)
        assert problem is None, (note, problem)
        out.append(ZooBoard(p.save(root / f"corner{i}.json"), True, note))
    return out


@dataclass(frozen=True)
class Outcome:
    """How a chapter ended on one board: ``completed``, ``refused`` or ``crashed``, the
    error (``ename: evalue``) and the index of the cell that raised."""

    status: str
    error: str = ""
    cell: int | None = None


def run_chapter(chapter: str, board, out, timeout: float = 600.0, cwd=None) -> Outcome:
    """Execute chapter ``chapter``'s notebook on ``board`` with papermill (the notebook
    written to ``out``) and classify the result."""
    import papermill as pm
    from papermill.exceptions import PapermillExecutionError

    src = PROJECT_ROOT / "notebooks" / NOTEBOOKS[chapter]
    try:
        pm.execute_notebook(str(src), str(out),
                            parameters={PARAMETER.get(chapter, "board"): str(board)},
                            kernel_name="python3", progress_bar=False, log_output=False,
                            cwd=str(cwd or Path(out).parent), execution_timeout=timeout)
    except PapermillExecutionError as exc:
        err = f"{exc.ename}: {exc.evalue}"
        refused = (exc.ename == "BoardClassError" and str(board) in exc.evalue
                   and _first_after_parameters(out) == exc.exec_count)
        return Outcome("refused" if refused else "crashed", err, exc.exec_count)
    return Outcome("completed")


def _first_after_parameters(path) -> int | None:
    """The execution count of the first code cell after the injected parameters."""
    import nbformat

    nb = nbformat.read(str(path), as_version=4)
    seen = False
    for c in nb.cells:
        if c.cell_type != "code":
            continue
        if seen:
            return c.get("execution_count")
        seen = "injected-parameters" in c.get("metadata", {}).get("tags", [])
    return None
