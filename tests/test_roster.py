"""Rosters (labkit/course/roster.py): seeds per student, clear errors for a bad file, the
locked student cell, and the command line's errors."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from labkit.course import roster

ROOT = Path(__file__).resolve().parents[1]


def test_seeds_are_per_student_reproducible_and_never_the_shipped_one(tmp_path):
    f = tmp_path / "r.csv"
    f.write_text("name,id,seed\nAna,ana,\nBia,bia,77\n", encoding="utf-8")
    a, b = roster.read_roster(f, 2031)
    assert (a.id, a.name, b.seed) == ("ana", "Ana", 77)
    assert a.seed == roster.student_seed(2031, "ana") != roster.student_seed(2032, "ana")
    assert a.seed != roster.DEFAULT_SEED
    assert roster.read_roster(f, 2031) == [a, b]


@pytest.mark.parametrize("text, words", [
    ("name\nAna\n", "no 'id' column"),
    ("id\n", "no student"),
    ("id\nana\nana\n", "line 3: id 'ana' again (first on line 2)"),
    ("id\nan a\n", "line 2: id 'an a' is not a folder name"),
    ("id\n../x\n", "is not a folder name"),
    ("id,seed\nana,x1\n", "line 2: seed 'x1' is not an integer"),
])
def test_bad_rosters_say_what_is_wrong(tmp_path, text, words):
    f = tmp_path / "r.csv"
    f.write_text(text, encoding="utf-8")
    with pytest.raises(roster.RosterError) as exc:
        roster.read_roster(f)
    assert str(f) in str(exc.value) and words in str(exc.value)


def test_the_student_cell_is_first_locked_and_replaced(tmp_path):
    nb = tmp_path / "n.ipynb"
    nb.write_text((ROOT / "notebooks" / "00_start_here.ipynb").read_text(encoding="utf-8"))
    s = roster.Student("ana", 5, "Ana")
    roster.personalise(nb, s)
    roster.personalise(nb, s)
    cells = json.loads(nb.read_text())["cells"]
    assert [c.get("id") for c in cells].count(roster.CELL_ID) == 1
    assert cells[0]["metadata"]["nbgrader"]["locked"] and "seed 5" in "".join(cells[0]["source"])


def test_cli_roster_errors_are_one_line(tmp_path):
    def cli(*args):
        return subprocess.run([sys.executable, "-m", "labkit", "course", *args],
                              capture_output=True, text=True, cwd=ROOT, timeout=120)

    bad = tmp_path / "r.csv"
    bad.write_text("name\nAna\n", encoding="utf-8")
    for args, words in ((("release", str(tmp_path / "o"), "--roster", str(bad)), "no 'id' column"),
                        (("release", str(tmp_path / "o"), "--roster", str(tmp_path / "no.csv")),
                         "cannot read the roster"),
                        (("autograde", str(tmp_path), "--jobs", "2"), "--roster only"),
                        (("autograde", str(tmp_path), "--roster", str(bad), "--jobs", "0"),
                         "--jobs 0")):
        r = cli(*args)
        assert r.returncode == 2, (args, r.returncode, r.stderr)
        assert "Traceback" not in r.stderr and words in r.stderr, (args, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_a_folder_of_no_student_is_an_error(tmp_path):
    from labkit import course

    (tmp_path / "zed").mkdir()
    with pytest.raises(course.CourseError, match="zed is not on the roster"):
        course.autograde_class(tmp_path, [roster.Student("ana", 1)])
