"""Each student's own bench: a seed per student, a data folder regenerated from it, and the
locked first cell that points their notebooks at it.

``python -m labkit course release OUT --roster ROSTER.csv`` writes ``OUT/<id>/`` for every
student of the roster: the student versions of the notebooks, each with the locked cell
:data:`CELL_ID` first, and ``data/`` regenerated with the student's seed
(:func:`labkit.datagen.regenerate`). With a seed other than the shipped one every bench is
another unit (:mod:`labkit.virtual.spread`: the motor's, the heater's and the handouts' boards'
parameters 5-15 % away, the circuit's parts drawn within their tolerances), so a neighbour's
answers do not fit. ``course autograde SUBMISSIONS --roster ROSTER.csv`` grades
``SUBMISSIONS/<id>/`` on the data regenerated from the same seed, never on the data the
student handed in, with that locked cell restored from the instructor's side.

The roster is a CSV file with a header: an ``id`` column (letters, digits, ``._-``), and
optional ``name`` and ``seed`` columns (a seed typed by the instructor; else it is drawn from
the class seed and the id, so the same roster and class seed give the same benches).
"""

from __future__ import annotations

import csv
import hashlib
import re
from dataclasses import dataclass
from pathlib import Path

from labkit import LabkitError
from labkit.virtual.spread import DEFAULT_SEED
from labkit.i18n import _

#: the id of the locked first cell of a student's notebooks
CELL_ID = "labkit-student"
_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


class RosterError(LabkitError, ValueError):
    """A roster file that cannot be used (names the file, the line and what is wrong)."""


@dataclass(frozen=True)
class Student:
    id: str
    seed: int
    name: str = ""


def student_seed(class_seed: int, student_id: str) -> int:
    """The seed of a student's bench: drawn from the class seed and the id (never the
    shipped data's seed, whose benches are the handouts' own)."""
    h = hashlib.sha256(f"{int(class_seed)}:{student_id}".encode("utf-8")).digest()
    seed = int.from_bytes(h[:4], "little") & 0x7FFFFFFF
    return seed + 1 if seed == DEFAULT_SEED else seed


def read_roster(path, class_seed: int = DEFAULT_SEED) -> list[Student]:
    """The students of a roster CSV (see the module's docstring)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as exc:
        raise RosterError(_("{path}: cannot read the roster ({exc})").format(path=path, exc=exc)) from None
    rows = list(csv.DictReader(text.splitlines()))
    if not rows:
        raise RosterError(_(
                "{path}: no student (a CSV with a header line and an 'id' column)").format(
                path=path))
    header = {(k or "").strip().lower(): k for k in rows[0].keys()}
    if "id" not in header:
        raise RosterError(_(
                "{path}: no 'id' column (the header has {value1})").format(
                path=path, value1=', '.join(repr(k) for k in rows[0].keys())))
    students, seen = [], {}
    for line, row in enumerate(rows, start=2):
        sid = (row.get(header["id"]) or "").strip()
        if not _ID.match(sid):
            raise RosterError(_(
                    "{path}, line {line}: id {sid!r} is not a folder name (letters, digits, '.', "
                    "'_', '-')").format(path=path, line=line, sid=sid))
        if sid in seen:
            raise RosterError(_(
                    "{path}, line {line}: id {sid!r} again (first on line {seen_sid})").format(
                    path=path, line=line, sid=sid, seen_sid=seen[sid]))
        seen[sid] = line
        raw = (row.get(header["seed"]) or "").strip() if "seed" in header else ""
        try:
            seed = int(raw) if raw else student_seed(class_seed, sid)
        except ValueError:
            raise RosterError(_(
                    "{path}, line {line}: seed {raw!r} is not an integer").format(
                    path=path, line=line, raw=raw)) from None
        name = (row.get(header["name"]) or "").strip() if "name" in header else ""
        students.append(Student(sid, seed, name))
    return students


def prepare(folder, student: Student) -> dict:
    """Regenerate ``student``'s data into ``folder/data``; returns the environment a kernel
    needs to run on it (``LABKIT_DATA``)."""
    from labkit.datagen import regenerate

    folder = Path(folder)
    regenerate(folder / "data", student.seed)
    return {"LABKIT_DATA": str((folder / "data").resolve())}


def cell_source(student: Student) -> str:
    who = f"{student.id}" + (f" ({student.name})" if student.name else "")
    return (f"# Your own bench: student {who}, seed {student.seed} (course release --roster).\n"
            "# Grading runs this notebook on the same data, regenerated from the seed.\n"
            "import os\n"
            "os.environ[\"LABKIT_DATA\"] = os.path.abspath(\"data\")\n")


def personalise(notebook_path, student: Student) -> None:
    """Put the locked student cell first in a notebook (replacing one already there)."""
    import nbformat

    nb = nbformat.read(notebook_path, as_version=4)
    nb.cells = [c for c in nb.cells if c.get("id") != CELL_ID]
    cell = nbformat.v4.new_code_cell(cell_source(student))
    cell["id"] = CELL_ID
    cell.metadata["nbgrader"] = {"grade": False, "solution": False, "locked": True,
                                 "task": False, "grade_id": CELL_ID, "schema_version": 3}
    cell.metadata["deletable"] = False
    cell.metadata["editable"] = False
    nb.cells.insert(0, cell)
    nbformat.write(nb, notebook_path)
