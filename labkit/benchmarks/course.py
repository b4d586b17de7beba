"""``autograde_s_per_student``: the seconds ``course autograde --roster`` takes per student
for every graded chapter, one student at a time and ``--jobs 2`` side by side, in the same run
(the ratio is the figure: ``--jobs 2`` should take at most 60 % of the serial time).

The class is a roster of two students; each hands in the instructor's answers (full marks
on their own bench, so the whole of every notebook runs, as for a class that did the work)."""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

from labkit import course
from labkit.course import roster

STUDENTS = 2


def measure(students: int = STUDENTS, notebooks=None) -> dict:
    """``{"serial_s", "jobs2_s", "students", "notebooks", "full_marks"}`` (per student)."""
    sources = course.graded_notebooks(course.NOTEBOOKS, notebooks)
    names = [p.name for p in sources]
    with tempfile.TemporaryDirectory(prefix="labkit-bench-course-") as tmp:
        root = Path(tmp)
        klass = [roster.Student(f"s{i:02d}", roster.student_seed(2031, f"s{i:02d}"))
                 for i in range(students)]
        for s in klass:
            (root / s.id).mkdir()
            for p in sources:
                shutil.copy2(p, root / s.id / p.name)
        times, full = {}, True
        for jobs in (1, 2):
            t0 = time.perf_counter()
            reports = course.autograde_class(root, klass, notebooks=names, jobs=jobs)
            times[jobs] = (time.perf_counter() - t0) / students
            full &= all(r.score == r.max_score > 0 for r in reports)
    return {"serial_s": times[1], "jobs2_s": times[2], "students": students,
            "notebooks": len(names), "full_marks": full}


def run():
    m = measure()
    yield {"name": "autograde_s_per_student", "value": round(m["serial_s"], 1), "unit": "s",
           "detail": f"{m['notebooks']} notebooks per student, {m['students']} students, "
                     f"one at a time"}
    yield {"name": "autograde_s_per_student_jobs2", "value": round(m["jobs2_s"], 1),
           "unit": "s", "detail": "the same class, --jobs 2"}
    yield {"name": "autograde_jobs2_over_serial", "value": round(m["jobs2_s"] / m["serial_s"], 3),
           "unit": "ratio", "detail": f"goal <= 0.6; every student full marks: {m['full_marks']}"}
