"""The instructor's workflow with nbgrader: release student versions, autograde submissions.

The notebooks in ``notebooks/`` are the **instructor versions**: each exercise's solution sits
between ``### BEGIN SOLUTION`` / ``### END SOLUTION`` in a cell with nbgrader metadata
``"solution": true`` (grade_id ``X_sol``), and its locked graded cell ``X`` has a visible part
(:mod:`labkit.course.hints`) and a hidden part (``### BEGIN HIDDEN TESTS``) that recomputes
the answer from the student's board or data and compares it inline (``docs/instructor.md``).

- :func:`release` (``python -m labkit course release OUT [--roster CSV]``) runs nbgrader's
  ``generate_assignment`` in a temporary course folder (``ClearSolutions``,
  ``ClearHiddenTests``, ``ClearMarkScheme``, ``ClearOutput``, ``LockCells``...) and copies the
  student notebooks into ``OUT``; with a roster (:mod:`labkit.course.roster`), one folder and
  one bench per student.
- :func:`autograde` / :func:`autograde_class` (``course autograde DIR [--roster CSV --jobs N]``)
  run nbgrader's own ``autograde`` offline in a temporary course folder: the graded and locked
  cells are restored from the instructor versions, each notebook is executed, the points are
  read back from a temporary gradebook, and then the static audit of the student's own code
  (:mod:`labkit.course.audit`) and the answer cells that raised decide what nbgrader cannot
  see. The "why" answers are listed to grade by hand; cells outside the exercises that raise
  are listed as ``crashes``.

Nothing is kept between calls: no course database to set up.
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
from labkit.course import audit as _audit
from labkit.course import roster
from labkit.io.paths import PROJECT_ROOT
from labkit.i18n import _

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
        raise CourseError(_("{path}: not a readable notebook ({exc})").format(path=path, exc=exc)) from None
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
        raise CourseError(_("{folder} is not a folder of notebooks").format(folder=folder))
    found = [p for p in sorted(folder.glob("*.ipynb")) if graded_cells(p)]
    if names:
        wanted = {Path(n).stem for n in names}
        unknown = wanted - {p.stem for p in sorted(folder.glob("*.ipynb"))}
        if unknown:
            raise CourseError(_(
                    "no notebook {join_sorted_unknown} in {folder}").format(
                    join_sorted_unknown=', '.join(sorted(unknown)), folder=folder))
        found = [p for p in found if p.stem in wanted]
    return found


# -- the temporary nbgrader course --------------------------------------------------------------
def _nbgrader():
    try:
        from nbgrader.apps import NbGraderAPI
        from traitlets.config import Config
    except ImportError as exc:
        raise CourseError(_(
                "nbgrader is not installed ({exc}); pip install -r environment.txt (or pip "
                "install 'labkit[course]')").format(exc=exc)) from None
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


#: the thread pools of the numerical libraries a grading kernel may start
_ONE_THREAD = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextlib.contextmanager
def _nbgrader_run():
    """Around every nbgrader call: its tools found from this interpreter
    (:func:`interpreter_path`), and its SQLAlchemy warnings and INFO log lines, which are not
    the user's business, silenced."""
    saved = {k: os.environ.get(k) for k in ("PATH", *_ONE_THREAD)}
    os.environ["PATH"] = interpreter_path()
    # one BLAS thread per grading kernel: the notebooks' matrices are small, and idle BLAS
    # threads spinning on every core slow down the students graded side by side (--jobs)
    os.environ.update({k: "1" for k in _ONE_THREAD})
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            logging.getLogger("traitlets").setLevel(logging.WARNING)
            yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _check(result: dict, what: str) -> None:
    if not result.get("success"):
        log = (result.get("error") or "") + "\n" + (result.get("log") or "")
        lines = [ln for ln in log.splitlines() if ln.strip()]
        raise CourseError(_("nbgrader {what} failed: ").format(what=what) + " | ".join(lines[-6:]))


def _generate(root: Path, sources: list[Path], timeout: float):
    src = root / "source" / ASSIGNMENT
    src.mkdir(parents=True)
    for p in sources:
        shutil.copy2(p, src / p.name)
    api, db = _api(root, timeout)
    with _nbgrader_run():
        _check(api.generate_assignment(ASSIGNMENT), "generate_assignment")
    return api, db


def _personalised(sources: list[Path], folder: Path, student) -> list[Path]:
    """Copies of ``sources`` in ``folder`` with ``student``'s locked first cell."""
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for p in sources:
        shutil.copy2(p, folder / p.name)
        roster.personalise(folder / p.name, student)
        out.append(folder / p.name)
    return out


def release(out, notebooks=None, source=NOTEBOOKS, students=None) -> list[Path]:
    """Write the student versions of the graded notebooks of ``source`` into ``out``
    (``notebooks``: limit to these names). With ``students`` (from
    :func:`labkit.course.roster.read_roster`), one folder ``out/<id>/`` per student: their
    notebooks, with the locked cell that points them at their own ``data/``, and that data,
    regenerated from their seed. Returns the written notebook paths."""
    sources = graded_notebooks(source, notebooks)
    if not sources:
        raise CourseError(_("no notebook with graded cells in {source}").format(source=source)
                          + (_(
                                  " among {join_notebooks}").format(
                                  join_notebooks=', '.join(notebooks)) if notebooks else ""))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for student in (students or [None]):
        dest = out / student.id if student is not None else out
        dest.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix="labkit-course-") as tmp:
            root = Path(tmp)
            srcs = sources if student is None else \
                _personalised(sources, root / "personal", student)
            _generate(root / "course", srcs, CELL_TIMEOUT)
            for p in srcs:
                shutil.copyfile(root / "course" / "release" / ASSIGNMENT / p.name, dest / p.name)
                written.append(dest / p.name)
        if student is not None:
            roster.prepare(dest, student)
    return written


# -- grades -----------------------------------------------------------------------------------
@dataclass
class NotebookGrade:
    """One notebook's grade.

    - ``cells``: grade_id -> (score, max) of every automatically graded cell;
    - ``manual``: grade_id -> points of the answers left to grade by hand (the "why"
      questions; nbgrader's formgrader, or the rubric in the instructor version);
    - ``feedback``: grade_id -> why a cell scored zero (the check's message, the audit's
      finding, or "your answer cell raised ...");
    - ``crashes``: (index, "Error: message") of cells outside the exercises that raised, so
      the instructor sees why (e.g. a board file outside the chapter's class);
    - ``audit``: what the static audit found in the student's code (:mod:`labkit.course.audit`);
      tampering scores the notebook zero."""

    name: str
    score: float
    max_score: float
    cells: dict = field(default_factory=dict)
    crashes: list = field(default_factory=list)
    feedback: dict = field(default_factory=dict)
    manual: dict = field(default_factory=dict)
    audit: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return {"name": self.name, "score": self.score, "max_score": self.max_score,
                "cells": {k: list(v) for k, v in self.cells.items()},
                "manual": dict(self.manual), "crashes": [list(c) for c in self.crashes],
                "feedback": self.feedback, "audit": list(self.audit)}


@dataclass
class GradeReport:
    """The grade of one submission: the automatic points of its notebooks (``score`` out of
    ``max_score``) and the points left to grade by hand (``manual_points``)."""

    notebooks: list
    student: str = ""

    @property
    def score(self) -> float:
        return sum(n.score for n in self.notebooks)

    @property
    def max_score(self) -> float:
        return sum(n.max_score for n in self.notebooks)

    @property
    def manual_points(self) -> float:
        return sum(sum(n.manual.values()) for n in self.notebooks)

    def to_dict(self) -> dict:
        return {"student": self.student, "score": self.score, "max_score": self.max_score,
                "manual_points": self.manual_points,
                "notebooks": [n.to_dict() for n in self.notebooks]}

    def text(self) -> str:
        lines = [_("student {student}").format(student=self.student)] if self.student else []
        for n in self.notebooks:
            lines.append(f"{n.name}: {n.score:g} / {n.max_score:g}")
            for finding in n.audit:
                lines.append(_("  audit: {finding}").format(finding=finding))
            for gid, (s, m) in n.cells.items():
                hint = n.feedback.get(gid, "")
                lines.append(f"  {gid:<24s} {s:g} / {m:g}" + (f"   {hint}" if hint else ""))
            for gid, pts in n.manual.items():
                lines.append(_(
                        "  {gid:<24s} - / {pts:g}   left to grade by hand").format(
                        gid=gid, pts=pts))
            for idx, err in n.crashes:
                lines.append(_(
                        "  cell {idx} (not an exercise) raised {err}").format(idx=idx, err=err))
        lines.append(_(
                "total: {score:g} / {max_score:g}").format(
                score=self.score, max_score=self.max_score)
                     + (_(
                             ", and {manual_points:g} points to grade by hand").format(
                             manual_points=self.manual_points)
                        if self.manual_points else ""))
        return "\n".join(lines)


def _last_error_line(cell) -> str:
    for o in cell.get("outputs", []):
        if o.get("output_type") == "error":
            return f"{o.get('ename')}: {o.get('evalue')}"[:300]
    return ""


def _read_autograded(path: Path, name: str, gb_notebook, instructor: Path) -> NotebookGrade:
    """The grade of one autograded notebook: nbgrader's points, then what nbgrader cannot
    see: the audit of the student's code (read outside the kernel, so nothing the student ran
    changes it) and the answer cells that raised (their checks score zero, whatever the check
    cell found in the kernel)."""
    nb = json.loads(path.read_text(encoding="utf-8"))
    cells, feedback, crashes, manual = {}, {}, [], {}
    kinds = {_nbgrader_meta(c).get("grade_id"): c.get("cell_type") for c in nb.get("cells", [])}
    for grade in gb_notebook.grades:
        if kinds.get(grade.name) == "markdown":
            manual[grade.name] = float(grade.max_score)
            continue
        score = grade.auto_score if grade.auto_score is not None else 0.0
        cells[grade.name] = (float(score), float(grade.max_score))
    for i, cell in enumerate(nb.get("cells", [])):
        meta = _nbgrader_meta(cell)
        err = _last_error_line(cell)
        if not err:
            continue
        gid = meta.get("grade_id")
        if meta.get("grade") and gid in cells:
            feedback[gid] = err
        elif meta.get("solution") and cell.get("cell_type") == "code":
            graded = _audit.graded_for(gid)
            if graded in cells:
                cells[graded] = (0.0, cells[graded][1])
                feedback[graded] = _("your answer cell raised {err}").format(err=err)
        elif not meta.get("solution"):
            crashes.append((i, err))
    found = _audit.audit(nb, instructor, name)
    for gid, why in found.misplaced.items():
        graded = _audit.graded_for(gid)
        if graded in cells:
            cells[graded] = (0.0, cells[graded][1])
            feedback[graded] = _("audit: {why}").format(why=why)
    if found.tampering:
        for gid in cells:
            cells[gid] = (0.0, cells[gid][1])
            feedback[gid] = _("audit: the notebook's code reaches outside its own names")
    score = sum(s for s, _unused in cells.values())
    max_score = sum(m for _unused, m in cells.values())
    return NotebookGrade(name, score, max_score, cells, crashes, feedback, manual,
                         found.lines())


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
              timeout: float = CELL_TIMEOUT, student=None) -> GradeReport:
    """Grade the notebooks in the folder ``submission`` (student versions, possibly filled
    in) against the instructor versions of the same name in ``source``, with nbgrader's
    ``autograde``, then the audit (:func:`_read_autograded`). ``notebooks`` limits the set.
    With ``student`` (a :class:`labkit.course.roster.Student`), the notebooks run on that
    student's data, regenerated from their seed in the grading folder (the ``data/`` they
    handed in is not used), behind their locked first cell. Returns a :class:`GradeReport`."""
    submission = Path(submission)
    if not submission.is_dir():
        raise CourseError(_(
                "submission folder {submission} does not exist").format(submission=submission))
    submitted = sorted(submission.glob("*.ipynb"))
    if notebooks:
        wanted = {Path(n).stem for n in notebooks}
        submitted = [p for p in submitted if p.stem in wanted]
    graded = {p.name: p for p in graded_notebooks(source)}
    missing = [p.name for p in submitted if p.name not in graded]
    if missing:
        raise CourseError(_(
                "{submission}: {join_missing} has no instructor version with graded cells in "
                "{source}").format(
                submission=submission, join_missing=', '.join(missing), source=source))
    if not submitted:
        raise CourseError(_("{submission}: no notebook to grade").format(submission=submission))
    _nbgrader()
    from nbgrader.api import Gradebook

    with tempfile.TemporaryDirectory(prefix="labkit-grade-") as tmp:
        root = Path(tmp)
        sources = [graded[p.name] for p in submitted]
        if student is not None:
            sources = _personalised(sources, root / "personal", student)
        api, db = _generate(root / "course", sources, timeout)
        dest = root / "course" / "submitted" / STUDENT / ASSIGNMENT
        dest.mkdir(parents=True)
        for p in submitted:
            shutil.copy2(p, dest / p.name)
            if student is not None:   # a deleted or edited student cell comes back
                roster.personalise(dest / p.name, student)
        _copy_student_files(submission, dest)
        if student is not None:
            shutil.rmtree(dest / "data", ignore_errors=True)
            roster.prepare(dest, student)
        with _nbgrader_run(), contextlib.redirect_stderr(io.StringIO()):
            _check(api.autograde(ASSIGNMENT, STUDENT, create=True), "autograde")
        report = []
        by_name = {p.stem: p for p in sources}
        with _nbgrader_run(), Gradebook(db) as gb:
            sub = gb.find_submission(ASSIGNMENT, STUDENT)
            for nb in sorted(sub.notebooks, key=lambda n: n.name):
                path = root / "course" / "autograded" / STUDENT / ASSIGNMENT / f"{nb.name}.ipynb"
                report.append(_read_autograded(path, nb.name, nb, by_name[nb.name]))
    for n in report:
        if not math.isfinite(n.score):
            raise CourseError(_("{n_name}: nbgrader returned no score").format(n_name=n.name))
    return GradeReport(report, student.id if student is not None else "")


def _grade_one(args):
    folder, source, notebooks, timeout, student = args
    if not Path(folder).is_dir():
        return GradeReport([], student.id)
    return autograde(folder, source, notebooks, timeout, student)


def autograde_class(submissions, students, source=NOTEBOOKS, notebooks=None,
                    timeout: float = CELL_TIMEOUT, jobs: int | None = None) -> list[GradeReport]:
    """Grade ``submissions/<id>/`` for every student of ``students`` on their own data
    (:func:`autograde` with ``student``), ``jobs`` students side by side (default: the
    machine's cores). A student without a folder gets an empty report (nothing handed in);
    a folder of no student on the roster is an error, never silently skipped."""
    submissions = Path(submissions)
    if not submissions.is_dir():
        raise CourseError(_(
                "submissions folder {submissions} does not exist").format(submissions=submissions))
    ids = {s.id for s in students}
    strays = sorted(p.name for p in submissions.iterdir() if p.is_dir() and p.name not in ids
                    and not p.name.startswith("."))
    if strays:
        raise CourseError(_(
                "{submissions}: {join_strays} is not on the roster").format(
                submissions=submissions, join_strays=', '.join(strays)))
    jobs = max(1, int(jobs or os.cpu_count() or 1))
    work = [(submissions / s.id, source, notebooks, timeout, s) for s in students]
    if jobs == 1 or len(work) == 1:
        return [_grade_one(w) for w in work]
    import concurrent.futures
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")   # no forked kernels or sqlite handles
    with concurrent.futures.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        return list(pool.map(_grade_one, work))
