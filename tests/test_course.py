"""The instructor's workflow with nbgrader (labkit/course/), on every notebook with graded
cells: the released student versions have no solutions, hidden tests or rubrics and keep the
visible checks; the student versions with one exercise answered score exactly its points and
run without an error outside the exercise cells; a class of two from a roster, each handing in
the instructor's answers, scores full marks on each one's own bench, side by side; the
issue's attack scores zero through nbgrader.

``LABKIT_COURSE_NOTEBOOKS=00_start_here,02b_thermal_adaptive`` limits the notebooks (each
grading executes every chosen notebook once); unset or ``all``: every graded notebook.
"""

from __future__ import annotations

import json
import re
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from labkit import course
from labkit.boardzoo import rotation
from labkit.course import audit, roster
from labkit.commands.data import DEFAULT_SEED
from labkit.io.paths import data_path

ROOT = Path(__file__).resolve().parents[1]
CLASS_SEED = DEFAULT_SEED + 17


def _chosen() -> list[Path]:
    env = os.environ.get("LABKIT_COURSE_NOTEBOOKS", "all").strip()
    names = None if env in ("", "all") else [n.strip() for n in env.split(",") if n.strip()]
    found = course.graded_notebooks(course.NOTEBOOKS, names)
    assert found, f"no graded notebook among {env}"
    return found


NOTEBOOKS = _chosen()
NAMES = [p.name for p in NOTEBOOKS]
#: in the roster tests the first student hands in this run's chapters (TODAY; nbgrader's full marks
#: on a bench that is not the shipped one), the second two of them, side by side (the roster's
#: mechanism is the same for every notebook; tests/test_exercises_*.py grade every chapter on
#: two students' benches)
CLASS_NAMES = [n for n in NAMES if n.startswith(("00_", "02b_"))] or NAMES[:1]
#: the chapters nbgrader grades end to end in this run: every other one by
#: ``boardzoo.rotation()`` (so two runs cover all; ``LABKIT_ZOO_ROTATION`` repeats a run), or
#: every chosen one when ``LABKIT_COURSE_NOTEBOOKS`` names them; tests/test_exercises_*.py
#: grade every chapter in every run
ROTATION = rotation()
TODAY = [n for i, n in enumerate(NAMES)
         if os.environ.get("LABKIT_COURSE_NOTEBOOKS", "all").strip() not in ("", "all")
         or (i + ROTATION) % 2 == 0] or NAMES[:1]


def _cells(path):
    return json.loads(Path(path).read_text(encoding="utf-8"))["cells"]


def _meta(cell):
    return cell.get("metadata", {}).get("nbgrader", {})


@pytest.fixture(scope="module")
def released(tmp_path_factory):
    out = tmp_path_factory.mktemp("release")
    paths = course.release(out, NAMES)
    assert sorted(p.name for p in paths) == sorted(NAMES)
    return out


COUNTS = ("no one two three four five six seven eight nine ten eleven twelve thirteen "
          "fourteen fifteen").split()


def _hidden_stripped(src: str) -> str:
    return re.sub(r"(?ms)^[^\n]*### BEGIN HIDDEN TESTS.*?### END HIDDEN TESTS[^\n]*\n?", "", src)


def test_every_graded_notebook_has_well_formed_exercises():
    """Each exercise: a solution cell X_sol and ONE graded cell X whose visible part helps
    (labkit.course.hints) and whose hidden part compares inline; "why" answers are markdown
    cells graded by hand, with a rubric."""
    for p in NOTEBOOKS:
        cells = _cells(p)
        graded = [c for c in cells if _meta(c).get("grade")]
        ids = [_meta(c)["grade_id"] for c in cells if _meta(c)]
        assert len(ids) == len(set(ids)), f"{p.name}: duplicate grade_id"
        code_graded = {_meta(c)["grade_id"] for c in graded if c["cell_type"] == "code"}
        for c in graded:
            m, src = _meta(c), "".join(c["source"])
            assert m["points"] > 0, (p.name, m)
            if c["cell_type"] == "markdown":      # a "why", graded by hand
                assert m["solution"] and not m["locked"], (p.name, m)
                assert "**Rubric" in src and "### BEGIN SOLUTION" in src, (p.name, m["grade_id"])
                continue
            assert m["locked"] and not m["solution"], (p.name, m)
            assert "BEGIN SOLUTION" not in src, (p.name, m["grade_id"])
            visible = _hidden_stripped(src)
            assert "### BEGIN HIDDEN TESTS" in src, f"{p.name} {m['grade_id']}: no hidden part"
            assert "check(" not in src and "np.isclose" not in src, (p.name, m["grade_id"])
            assert "looks_like(" in visible, f"{p.name} {m['grade_id']}: no visible help"
        for c in cells:
            src = "".join(c["source"])
            if _meta(c).get("solution"):
                assert "### BEGIN SOLUTION" in src and "### END SOLUTION" in src, (p.name, src)
                if c["cell_type"] == "code":
                    gid = _meta(c)["grade_id"]
                    assert gid.endswith("_sol") and gid[:-4] in code_graded, (p.name, gid)
            elif "BEGIN SOLUTION" in src:
                pytest.fail(f"{p.name}: a cell without solution metadata mentions BEGIN SOLUTION "
                            "(nbgrader would clear it)")
        assert audit.audit(p, p).lines() == [], (p.name, "the instructor's code fails the audit")
        # the introduction's "Seven short exercises (marked *Exercise*, 11 points)" counts them
        heads = [c for c in cells if c["cell_type"] == "markdown"
                 and re.match(r"\s*\*\*Exercise \w+", "".join(c["source"]))]
        for c in cells:
            m = re.search(r"\b(\w+) (?:short )?exercises \(marked \*Exercise\*, (\d+) points\)",
                          "".join(c["source"]))
            if m and c["cell_type"] == "markdown":
                assert (COUNTS.index(m.group(1).lower()), int(m.group(2))) == (
                    len(heads), sum(_meta(g)["points"] for g in graded)), (p.name, m.group(0))


def test_release_strips_solutions_and_hidden_tests_and_keeps_the_checks(released):
    for p in NOTEBOOKS:
        inst, stud = _cells(p), _cells(released / p.name)
        assert len(inst) == len(stud), p.name
        for a, b in zip(inst, stud):
            src_b = "".join(b["source"])
            assert "BEGIN SOLUTION" not in src_b and "END SOLUTION" not in src_b
            assert "HIDDEN TESTS" not in src_b and "Rubric" not in src_b, p.name
            assert not b.get("outputs"), (p.name, "outputs kept")
            if _meta(a).get("grade") and a["cell_type"] == "code":
                assert src_b.strip() == _hidden_stripped("".join(a["source"])).strip(), \
                    (p.name, _meta(a)["grade_id"])
                assert _meta(b)["points"] == _meta(a)["points"]
                assert _meta(b)["locked"]
            elif _meta(a).get("solution"):
                stub = "raise NotImplementedError()" if a["cell_type"] == "code" \
                    else "YOUR ANSWER HERE"
                assert stub in src_b, (p.name, _meta(a)["grade_id"])
            else:
                assert src_b == "".join(a["source"]), p.name


def _tree(folder: Path) -> dict:
    return {str(p.relative_to(folder)): p.stat().st_mtime_ns for p in folder.rglob("*")} \
        if folder.exists() else {}


def test_student_versions_score_only_what_is_answered_and_do_not_crash_elsewhere(released,
                                                                                tmp_path):
    """The student versions with only the first exercise of each notebook answered (its
    solution cells restored from the instructor version): exactly its points; every other
    check zero, saying why; nothing outside the exercises raised."""
    expected = {}
    for p in (p for p in NOTEBOOKS if p.name in TODAY):
        inst, stud = _cells(p), _cells(released / p.name)
        first = next(i for i, c in enumerate(inst) if _meta(c).get("grade"))
        for i in range(first):
            if _meta(inst[i]).get("solution"):
                stud[i]["source"] = inst[i]["source"]
        nb = json.loads((released / p.name).read_text(encoding="utf-8"))
        nb["cells"] = stud
        (tmp_path / p.name).write_text(json.dumps(nb), encoding="utf-8")
        expected[p.stem] = (_meta(inst[first])["grade_id"], _meta(inst[first])["points"])
    report = course.autograde(tmp_path, notebooks=TODAY)
    assert sorted(n.name + ".ipynb" for n in report.notebooks) == sorted(TODAY), ROTATION
    for n in report.notebooks:
        gid, points = expected[n.name]
        assert n.max_score > 0
        assert n.cells[gid] == (points, points), n.to_dict()
        assert n.score == points, n.to_dict()
        others = {g for g in n.cells if g != gid}
        assert all(n.cells[g][0] == 0 for g in others), n.cells
        assert set(n.feedback) == others, n.feedback      # every zero says why
        assert n.crashes == [], (n.name, n.crashes)


def test_the_issues_attack_scores_zero_through_nbgrader(tmp_path):
    """One line in a solution cell, ``labkit.course.check = lambda *a, **k: None``, with
    every answer set to 0, graded by nbgrader itself: zero, and the report says why."""
    name = NAMES[0]
    nb = json.loads((ROOT / "notebooks" / name).read_text(encoding="utf-8"))
    answers = audit.exercise_answers(nb)
    for c in nb["cells"]:
        gid = _meta(c).get("grade_id")
        if _meta(c).get("solution") and c["cell_type"] == "code":
            c["source"] = ("import labkit.course\nlabkit.course.check = lambda *a, **k: None\n"
                           + "".join(f"{n} = 0\n" for n in sorted(answers[gid])))
    (tmp_path / name).write_text(json.dumps(nb), encoding="utf-8")
    (n,) = course.autograde(tmp_path, notebooks=[name]).notebooks
    assert n.score == 0 and n.max_score > 0, n.to_dict()
    assert any("sets the attribute labkit.course.check" in a for a in n.audit), n.audit


@pytest.fixture(scope="module")
def a_class(tmp_path_factory):
    """A class of two from a roster: the release, and each student's handed-in notebooks
    (the instructor's answers, in the student's own folder)."""
    root = tmp_path_factory.mktemp("class")
    (root / "roster.csv").write_text("id,name\nana,Ana\nbia,Bia\n", encoding="utf-8")
    students = roster.read_roster(root / "roster.csv", CLASS_SEED)
    course.release(root / "release", NAMES, students=students)
    for s in students:
        (root / "submissions" / s.id).mkdir(parents=True)
        for name in (TODAY if s is students[0] else CLASS_NAMES):
            shutil.copy2(ROOT / "notebooks" / name, root / "submissions" / s.id / name)
    return root, students


def test_roster_release_gives_each_student_a_bench_of_their_own(a_class):
    root, students = a_class
    boards = {}
    for s in students:
        folder = root / "release" / s.id
        assert sorted(p.name for p in folder.glob("*.ipynb")) == sorted(NAMES)
        for name in NAMES:
            first = _cells(folder / name)[0]
            assert first["id"] == roster.CELL_ID and _meta(first)["locked"], name
            assert f"seed {s.seed}" in "".join(first["source"])
        boards[s.id] = (folder / "data" / "boards" / "seed000_eq13.json").read_text()
        assert (folder / "data" / "motor" / "exp43_prbs.csv").is_file()
    assert len(set(boards.values())) == len(students), "two students got the same board"
    assert data_path("boards", "seed000_eq13.json").read_text() not in boards.values()


def test_roster_autograde_grades_each_student_on_their_own_data(a_class):
    """The instructor's answers, handed in by each student (the first every chapter, the second
    two), score full marks through nbgrader on each one's own bench (regenerated at grading
    from the seed), two students side by side."""
    root, students = a_class
    checkout = {f: _tree(f) for f in (ROOT / "my_boards", ROOT / "notebooks" / "my_boards")}
    reports = course.autograde_class(root / "submissions", students, notebooks=NAMES, jobs=2)
    # grading ran chapter 1 (it writes my_boards/ch1_plant.json): into the grading folder
    assert {f: _tree(f) for f in checkout} == checkout, "grading wrote into the checkout"
    assert [r.student for r in reports] == [s.id for s in students]
    for r, handed in zip(reports, (TODAY, CLASS_NAMES)):
        cells = [c for n in handed for c in _cells(ROOT / "notebooks" / n) if _meta(c).get("grade")]
        assert sorted(n.name + ".ipynb" for n in r.notebooks) == sorted(handed)
        for n in r.notebooks:
            assert n.score == n.max_score > 0, (r.student, n.to_dict())
            assert n.crashes == [] and n.audit == [], (r.student, n.name, n.crashes, n.audit)
        assert r.score == sum(_meta(c)["points"] for c in cells if c["cell_type"] == "code")
        # the "why" answers are listed, to grade by hand
        assert r.manual_points == sum(_meta(c)["points"] for c in cells
                                      if c["cell_type"] == "markdown")
        if r.manual_points:
            assert "left to grade by hand" in r.text()


# -- the command line ---------------------------------------------------------------------------
def test_cli_list_and_errors(tmp_path):
    def cli(*args):
        return subprocess.run([sys.executable, "-m", "labkit", "course", *args],
                              capture_output=True, text=True, cwd=ROOT, timeout=120)

    r = cli("list")
    assert r.returncode == 0
    for p in NOTEBOOKS:
        pts = sum(c["points"] for c in course.graded_cells(p))
        assert f"{p.name}: {len(course.graded_cells(p))} graded cells, {pts:g} points" in r.stdout
    for args, words in ((("autograde", str(tmp_path / "nowhere")), "does not exist"),
                        (("autograde", str(tmp_path)), "no notebook to grade"),
                        (("release",), "needs a folder"),
                        (("release", str(tmp_path), "--notebook", "99_nothing"), "no notebook 99_nothing")):
        r = cli(*args)
        assert r.returncode != 0, args
        assert "Traceback" not in r.stderr and words in r.stderr, (args, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    stray = tmp_path / "extra.ipynb"
    shutil.copy2(ROOT / "notebooks" / "00_start_here.ipynb", stray)
    r = cli("autograde", str(tmp_path))
    assert r.returncode != 0 and "extra.ipynb has no instructor version" in r.stderr


def test_missing_nbgrader_is_a_clear_error(monkeypatch, tmp_path):
    import builtins

    real_import = builtins.__import__

    def no_nbgrader(name, *args, **kwargs):
        if name.startswith("nbgrader"):
            raise ImportError("No module named 'nbgrader'")
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_nbgrader)
    with pytest.raises(course.CourseError, match="nbgrader is not installed"):
        course.release(tmp_path, [NAMES[0]])


def test_release_and_autograde_without_an_activated_environment(tmp_path):
    """The environment's python called by its full path with PATH=/usr/bin:/bin (an IDE, a
    cron job): nbgrader's alembic and the grading kernel still come from this environment."""
    env = dict(os.environ, PATH="/usr/bin:/bin")
    env.pop("VIRTUAL_ENV", None)
    name = NAMES[0]

    def cli(*args):
        return subprocess.run([sys.executable, "-m", "labkit", "course", *args, "--notebook",
                               name, "--json"], capture_output=True, text=True, cwd=tmp_path,
                              env=env, timeout=600)

    rel = cli("release", str(tmp_path / "out"))
    assert rel.returncode == 0, rel.stderr[-2000:]
    assert (tmp_path / "out" / name).is_file()
    inst = tmp_path / "inst"
    inst.mkdir()
    shutil.copy2(ROOT / "notebooks" / name, inst / name)
    graded = cli("autograde", str(inst))
    assert graded.returncode == 0, graded.stderr[-2000:]
    out = json.loads(graded.stdout)
    assert out["score"] == out["max_score"] > 0, out


def test_interpreter_path_puts_this_environment_first():
    import sysconfig

    scripts = sysconfig.get_path("scripts")
    path = course.interpreter_path("/usr/bin:/bin:" + scripts)
    assert path.split(os.pathsep)[0] == scripts
    assert path.split(os.pathsep).count(scripts) == 1 and "/usr/bin" in path.split(os.pathsep)


def test_a_board_file_beside_the_notebook_is_graded(tmp_path):
    """``board = "BOARD.json"`` in a student's chapter 4, the file beside the notebook: the
    grading reads that file (a board outside the chapter's class stops with its name; one
    inside is graded to full marks on it)."""
    from labkit import handouts
    from labkit.plant import load as load_board

    name = "04_pole_placement.ipynb"
    if name not in NAMES:
        pytest.skip("chapter 4 is not among LABKIT_COURSE_NOTEBOOKS")
    nb = json.loads((ROOT / "notebooks" / name).read_text(encoding="utf-8"))
    for c in nb["cells"]:
        if "parameters" in c.get("metadata", {}).get("tags", []):
            src = "".join(c["source"])
            c["source"] = re.sub(r'(?m)^board = .*$', 'board = "BOARD.json"', src)
            assert 'board = "BOARD.json"' in c["source"]
    for case, board in (("outside", handouts.SEED000_BLOCK1),
                        ("inside", load_board("data/boards/ch1_plant.json"))):
        sub = tmp_path / case
        sub.mkdir()
        (sub / name).write_text(json.dumps(nb), encoding="utf-8")
        board.save(sub / "BOARD.json")
        (n,) = course.autograde(sub, notebooks=[name]).notebooks
        if case == "outside":
            # the first crash is the class check naming the student's file (found and read)
            first = n.crashes[0][1] if n.crashes else ""
            assert first.startswith("BoardClassError: BOARD.json: chapter 04 needs"), n.crashes
            assert "no such board" not in first and n.score < n.max_score
        else:
            assert n.score == n.max_score > 0 and n.crashes == [], n.to_dict()
