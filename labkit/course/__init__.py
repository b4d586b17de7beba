"""The instructor's workflow with nbgrader: release student versions, autograde submissions.

The notebooks in ``notebooks/`` are the **instructor versions**: every exercise's solution is
filled in between ``### BEGIN SOLUTION`` / ``### END SOLUTION`` in a cell with nbgrader
metadata ``"solution": true``, and each exercise has a locked graded check cell
(``"grade": true, "points": N``) that computes the expected answer from the notebook's own data.

- :func:`release` (``python -m labkit course release OUT``) runs nbgrader's
  ``generate_assignment`` in a temporary course folder (its preprocessors: ``LockCells``,
  ``ClearSolutions``, ``ClearOutput``, ``ComputeChecksums``, ``ClearHiddenTests``...) and
  copies the student notebooks into ``OUT``: solutions replaced by
  ``raise NotImplementedError()``, outputs cleared, checks kept and locked.
- :func:`autograde` (``python -m labkit course autograde SUBMISSIONS``) runs nbgrader's own
  ``autograde`` offline in a temporary course folder: it restores the graded cells from the
  instructor versions (a student cannot edit a check), executes each notebook and records the
  points of every graded cell in a temporary sqlite gradebook, which is read back into a
  :class:`GradeReport`. Cells outside the exercises that raise are listed as ``crashes``.

Nothing is kept between calls: no course database to set up. Per-class variation: regenerate
the benches with a class seed (``python -m labkit data regenerate --seed N --out DIR``), point
``LABKIT_DATA`` at ``DIR`` and autograde the instructor versions: the checks compute their
answers from the data, so they still give full marks (``tests/test_course.py`` does this).
"""

from __future__ import annotations

import contextlib
import io
import json
import logging
import math
import os
import shutil
import sys
import sysconfig
import tempfile
import warnings
from dataclasses import dataclass, field
from pathlib import Path

from labkit import LabkitError
from labkit.io.paths import PROJECT_ROOT

#: The instructor notebooks.
NOTEBOOKS = PROJECT_ROOT / "notebooks"
#: nbgrader's names for the temporary course and its one assignment.
COURSE_ID, ASSIGNMENT, STUDENT = "labkit", "lab", "student"
#: Seconds a single cell may run during autograding (the slowest chapter cells take ~20 s).
CELL_TIMEOUT = 600


class CourseError(LabkitError, RuntimeError):
    """A release or autograde that cannot be done (names the notebook or folder)."""


# -- exercise cells ---------------------------------------------------------------------------
def _nbgrader_meta(cell) -> dict:
    return (cell.get("metadata") or {}).get("nbgrader") or {}


def graded_cells(path) -> list[dict]:
    """The graded cells of a notebook: ``[{"index", "grade_id", "points"}, ...]``."""
    path = Path(path)
    try:
        nb = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CourseError(f"{path}: not a readable notebook ({exc})") from None
    out = []
    for i, cell in enumerate(nb.get("cells", [])):
        meta = _nbgrader_meta(cell)
        if meta.get("grade"):
            out.append({"index": i, "grade_id": meta.get("grade_id"),
                        "points": float(meta.get("points", 0))})
    return out


def graded_notebooks(folder=NOTEBOOKS, names=None) -> list[Path]:
    """The notebooks of ``folder`` that hold graded cells (sorted), optionally only those
    whose file name (or stem) is in ``names``."""
    folder = Path(folder)
    if not folder.is_dir():
        raise CourseError(f"{folder} is not a folder of notebooks")
    found = [p for p in sorted(folder.glob("*.ipynb")) if graded_cells(p)]
    if names:
        wanted = {Path(n).stem for n in names}
        unknown = wanted - {p.stem for p in sorted(folder.glob("*.ipynb"))}
        if unknown:
            raise CourseError(f"no notebook {', '.join(sorted(unknown))} in {folder}")
        found = [p for p in found if p.stem in wanted]
    return found


# -- the temporary nbgrader course --------------------------------------------------------------
def _nbgrader():
    try:
        from nbgrader.apps import NbGraderAPI
        from traitlets.config import Config
    except ImportError as exc:
        raise CourseError(f"nbgrader is not installed ({exc}); pip install -r environment.txt "
                          "(or pip install 'labkit[course]')") from None
    return NbGraderAPI, Config


def _api(root: Path, timeout: float):
    NbGraderAPI, Config = _nbgrader()

    c = Config()
    c.CourseDirectory.root = str(root)
    c.CourseDirectory.course_id = COURSE_ID
    c.CourseDirectory.db_url = f"sqlite:///{root / 'gradebook.db'}"
    c.Execute.timeout = int(timeout)
    c.ClearSolutions.code_stub = {"python": "# YOUR CODE HERE\nraise NotImplementedError()"}
    return NbGraderAPI(config=c), c.CourseDirectory.db_url


def interpreter_path(path: str | None = None) -> str:
    """``PATH`` with the scripts folder of the running interpreter first: the tools nbgrader
    starts by name (``alembic``, and Jupyter's kernels) come from the environment labkit runs
    in, whether or not that environment is activated (an IDE, cron, or a venv's python called
    by its full path leave its ``bin/`` off ``PATH``)."""
    path = os.environ.get("PATH", "") if path is None else path
    first = [sysconfig.get_path("scripts"), str(Path(sys.executable).parent)]
    rest = [p for p in path.split(os.pathsep) if p and p not in first]
    return os.pathsep.join(dict.fromkeys(first + rest))


@contextlib.contextmanager
def _nbgrader_run():
    """Around every nbgrader call: its tools found from this interpreter
    (:func:`interpreter_path`), and its SQLAlchemy warnings and INFO log lines, which are not
    the user's business, silenced."""
    saved = os.environ.get("PATH")
    os.environ["PATH"] = interpreter_path()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            logging.getLogger("traitlets").setLevel(logging.WARNING)
            yield
    finally:
        if saved is None:
            os.environ.pop("PATH", None)
        else:
            os.environ["PATH"] = saved


def _check(result: dict, what: str) -> None:
    if not result.get("success"):
        log = (result.get("error") or "") + "\n" + (result.get("log") or "")
        lines = [ln for ln in log.splitlines() if ln.strip()]
        raise CourseError(f"nbgrader {what} failed: " + " | ".join(lines[-6:]))


def _generate(root: Path, sources: list[Path], timeout: float):
    src = root / "source" / ASSIGNMENT
    src.mkdir(parents=True)
    for p in sources:
        shutil.copy2(p, src / p.name)
    api, db = _api(root, timeout)
    with _nbgrader_run():
        _check(api.generate_assignment(ASSIGNMENT), "generate_assignment")
    return api, db


def release(out, notebooks=None, source=NOTEBOOKS) -> list[Path]:
    """Write the student versions of the graded notebooks of ``source`` into ``out``
    (``notebooks``: limit to these names). Returns the written paths."""
    sources = graded_notebooks(source, notebooks)
    if not sources:
        raise CourseError(f"no notebook with graded cells in {source}"
                          + (f" among {', '.join(notebooks)}" if notebooks else ""))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    with tempfile.TemporaryDirectory(prefix="labkit-course-") as tmp:
        root = Path(tmp)
        _generate(root, sources, CELL_TIMEOUT)
        for p in sources:
            dest = out / p.name
            shutil.copyfile(root / "release" / ASSIGNMENT / p.name, dest)
            written.append(dest)
    return written


# -- grades -----------------------------------------------------------------------------------
@dataclass
class NotebookGrade:
    """One notebook's grade: points per graded cell (``cells``: grade_id -> (score, max)),
    and the cells outside the exercises that raised (``crashes``: (index, "Error: message"), so
    the instructor sees why, e.g. a board file outside the chapter's class)."""

    name: str
    score: float
    max_score: float
    cells: dict = field(default_factory=dict)
    crashes: list = field(default_factory=list)
    feedback: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"name": self.name, "score": self.score, "max_score": self.max_score,
                "cells": {k: list(v) for k, v in self.cells.items()},
                "crashes": [list(c) for c in self.crashes], "feedback": self.feedback}


@dataclass
class GradeReport:
    notebooks: list

    @property
    def score(self) -> float:
        return sum(n.score for n in self.notebooks)

    @property
    def max_score(self) -> float:
        return sum(n.max_score for n in self.notebooks)

    def to_dict(self) -> dict:
        return {"score": self.score, "max_score": self.max_score,
                "notebooks": [n.to_dict() for n in self.notebooks]}

    def text(self) -> str:
        lines = []
        for n in self.notebooks:
            lines.append(f"{n.name}: {n.score:g} / {n.max_score:g}")
            for gid, (s, m) in n.cells.items():
                hint = n.feedback.get(gid, "")
                lines.append(f"  {gid:<24s} {s:g} / {m:g}" + (f"   {hint}" if hint else ""))
            for idx, err in n.crashes:
                lines.append(f"  cell {idx} (not an exercise) raised {err}")
        lines.append(f"total: {self.score:g} / {self.max_score:g}")
        return "\n".join(lines)


def _last_error_line(cell) -> str:
    for o in cell.get("outputs", []):
        if o.get("output_type") == "error":
            return f"{o.get('ename')}: {o.get('evalue')}"[:300]
    return ""


def _read_autograded(path: Path, name: str, gb_notebook) -> NotebookGrade:
    nb = json.loads(path.read_text(encoding="utf-8"))
    cells, feedback, crashes = {}, {}, []
    for grade in gb_notebook.grades:
        score = grade.score if grade.score is not None else 0.0
        cells[grade.name] = (float(score), float(grade.max_score))
    for i, cell in enumerate(nb.get("cells", [])):
        meta = _nbgrader_meta(cell)
        err = _last_error_line(cell)
        if not err:
            continue
        if meta.get("grade"):
            feedback[meta.get("grade_id")] = err
        elif not meta.get("solution"):
            crashes.append((i, err))
    score = float(gb_notebook.score or 0.0)
    return NotebookGrade(name, score, float(gb_notebook.max_score), cells, crashes, feedback)


#: what is not the student's work in a submission folder
_NOT_STUDENT_FILES = shutil.ignore_patterns(".ipynb_checkpoints", "__pycache__", "*.ipynb")


def _copy_student_files(submission: Path, dest: Path) -> None:
    """The student's other files (a board file beside the notebook, ``my_boards/``, their
    own captures) go beside their notebooks, where the graded kernels run: a relative
    ``board = "BOARD.json"`` is graded on that file, and what a chapter writes stays in the
    grading folder, never in the instructor's checkout."""
    for item in sorted(submission.iterdir()):
        if _NOT_STUDENT_FILES(str(submission), [item.name]):
            continue
        target = dest / item.name
        if item.is_dir():
            shutil.copytree(item, target, ignore=_NOT_STUDENT_FILES, symlinks=True)
        elif item.is_file():
            shutil.copy2(item, target)


def autograde(submission, source=NOTEBOOKS, notebooks=None,
              timeout: float = CELL_TIMEOUT) -> GradeReport:
    """Grade the notebooks in the folder ``submission`` (student versions, possibly filled
    in) against the instructor versions of the same name in ``source``, with nbgrader's
    ``autograde``. ``notebooks`` limits the set. Returns a :class:`GradeReport`."""
    submission = Path(submission)
    if not submission.is_dir():
        raise CourseError(f"submission folder {submission} does not exist")
    submitted = sorted(submission.glob("*.ipynb"))
    if notebooks:
        wanted = {Path(n).stem for n in notebooks}
        submitted = [p for p in submitted if p.stem in wanted]
    graded = {p.name: p for p in graded_notebooks(source)}
    missing = [p.name for p in submitted if p.name not in graded]
    if missing:
        raise CourseError(f"{submission}: {', '.join(missing)} has no instructor version "
                          f"with graded cells in {source}")
    if not submitted:
        raise CourseError(f"{submission}: no notebook to grade")
    _nbgrader()
    from nbgrader.api import Gradebook

    with tempfile.TemporaryDirectory(prefix="labkit-grade-") as tmp:
        root = Path(tmp)
        api, db = _generate(root, [graded[p.name] for p in submitted], timeout)
        dest = root / "submitted" / STUDENT / ASSIGNMENT
        dest.mkdir(parents=True)
        for p in submitted:
            shutil.copy2(p, dest / p.name)
        _copy_student_files(submission, dest)
        with _nbgrader_run(), contextlib.redirect_stderr(io.StringIO()):
            _check(api.autograde(ASSIGNMENT, STUDENT, create=True), "autograde")
        report = []
        with _nbgrader_run(), Gradebook(db) as gb:
            sub = gb.find_submission(ASSIGNMENT, STUDENT)
            for nb in sorted(sub.notebooks, key=lambda n: n.name):
                path = root / "autograded" / STUDENT / ASSIGNMENT / f"{nb.name}.ipynb"
                report.append(_read_autograded(path, nb.name, nb))
    for n in report:
        if not math.isfinite(n.score):
            raise CourseError(f"{n.name}: nbgrader returned no score")
    return GradeReport(report)


# -- checks used by the notebooks' graded cells --------------------------------------------------
def check(what: str, value, expected: float, *, rtol: float = 0.01, atol: float = 0.0,
          unit: str = "", hint: str = "") -> None:
    """An exercise check: ``value`` (the student's) against ``expected`` (computed by the
    check cell from the notebook's data). Prints ``ok: ...`` when within ``atol + rtol *
    |expected|``; else raises ``AssertionError`` saying by how much it is off and ``hint``
    (what to look at), which nbgrader scores as zero for the cell."""
    try:
        if isinstance(value, (bool, str, bytes)):
            raise TypeError
        v = float(value)
    except (TypeError, ValueError):
        raise AssertionError(f"{what}: expected one number, got {type(value).__name__} "
                             f"({str(value)[:60]}). {hint}".strip()) from None
    e = float(expected)
    tol = atol + rtol * abs(e)
    if not math.isfinite(v) or abs(v - e) > tol:
        rel = f" ({100 * (v - e) / e:+.1f} %)" if e != 0 and math.isfinite(v) else ""
        raise AssertionError(f"{what}: yours is {v:.6g}{unit}, the data give {e:.6g}{unit}"
                             f"{rel}, beyond the tolerance of {tol:.3g}{unit}. {hint}".strip())
    print(f"ok: {what} = {v:.6g}{unit} (expected {e:.6g}{unit})")
