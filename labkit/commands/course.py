"""``python -m labkit course release OUT`` / ``autograde SUBMISSIONS`` / ``audit NOTEBOOK`` /
``list``: the instructor's workflow with nbgrader (labkit/course/)."""

from __future__ import annotations

import argparse
import json

HELP = "release student versions of the notebooks and autograde submissions (nbgrader)"


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("action", choices=["release", "autograde", "audit", "list"],
                   help="release OUT: student versions into OUT; autograde DIR: grade the "
                        "notebooks in DIR (with --roster: DIR/<id>/ for each student); audit "
                        "NOTEBOOK: what the grader's audit finds in a notebook's own code; "
                        "list: the graded notebooks and their points")
    p.add_argument("folder", nargs="?", default=None,
                   help="release: output folder; autograde: folder of submitted notebooks; "
                        "audit: a notebook")
    p.add_argument("--notebook", action="append", default=None, metavar="NAME",
                   help="only this notebook (file name or stem; repeatable)")
    p.add_argument("--source", default=None,
                   help="folder of the instructor notebooks (default: the project's notebooks/)")
    p.add_argument("--roster", default=None, metavar="CSV",
                   help="a roster (id[,name][,seed]): one folder and one bench per student")
    p.add_argument("--class-seed", type=int, default=None,
                   help="with --roster: the seed the students' seeds are drawn from "
                        "(default: the shipped data's)")
    p.add_argument("--jobs", type=int, default=None,
                   help="autograde --roster: students graded side by side (default: the cores)")
    p.add_argument("--json", action="store_true", help="autograde: print one JSON object")


def run(args) -> int:
    from pathlib import Path

    from labkit import course
    from labkit.course import audit, roster

    source = Path(args.source) if args.source else course.NOTEBOOKS
    if args.action == "list":
        for p in course.graded_notebooks(source, args.notebook):
            cells = course.graded_cells(p)
            print(f"{p.name}: {len(cells)} graded cells, "
                  f"{sum(c['points'] for c in cells):g} points")
        return 0
    if args.folder is None:
        raise course.CourseError(f"'course {args.action}' needs a folder argument")
    if args.jobs is not None and args.jobs < 1:
        raise course.CourseError(f"--jobs {args.jobs}: give at least 1")
    students = None
    if args.roster:
        seed = args.class_seed if args.class_seed is not None else roster.DEFAULT_SEED
        students = roster.read_roster(args.roster, seed)
    elif args.class_seed is not None or args.jobs is not None:
        raise course.CourseError("--class-seed and --jobs apply with --roster only")
    if args.action == "audit":
        path = Path(args.folder)
        inst = source / path.name
        if not path.is_file() or not inst.is_file():
            raise course.CourseError(f"{path}: not a notebook with an instructor version in "
                                     f"{source}")
        found = audit.audit(path, inst)
        for line in found.lines():
            print(line)
        print("nothing found" if found.clean else f"{len(found.lines())} finding(s)")
        return 0
    if args.action == "release":
        for path in course.release(args.folder, args.notebook, source, students):
            print(f"wrote {path}")
        return 0
    if students is None:
        reports = [course.autograde(args.folder, source, args.notebook)]
    else:
        reports = course.autograde_class(args.folder, students, source, args.notebook,
                                         jobs=args.jobs)
    if args.json:
        out = reports[0].to_dict() if students is None else [r.to_dict() for r in reports]
        print(json.dumps(out))
    else:
        print("\n\n".join(r.text() for r in reports))
    return 0
