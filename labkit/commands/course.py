"""``python -m labkit course release OUT`` / ``autograde SUBMISSIONS`` / ``list``: the
instructor's workflow with nbgrader (labkit/course.py)."""

from __future__ import annotations

import argparse
import json

HELP = "release student versions of the notebooks and autograde submissions (nbgrader)"


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("action", choices=["release", "autograde", "list"],
                   help="release OUT: student versions into OUT; autograde DIR: grade the "
                        "notebooks in DIR; list: the graded notebooks and their points")
    p.add_argument("folder", nargs="?", default=None,
                   help="release: output folder; autograde: folder of submitted notebooks")
    p.add_argument("--notebook", action="append", default=None, metavar="NAME",
                   help="only this notebook (file name or stem; repeatable)")
    p.add_argument("--source", default=None,
                   help="folder of the instructor notebooks (default: the project's notebooks/)")
    p.add_argument("--json", action="store_true", help="autograde: print one JSON object")


def run(args) -> int:
    from labkit import course

    source = args.source or course.NOTEBOOKS
    if args.action == "list":
        for p in course.graded_notebooks(source, args.notebook):
            cells = course.graded_cells(p)
            print(f"{p.name}: {len(cells)} graded cells, "
                  f"{sum(c['points'] for c in cells):g} points")
        return 0
    if args.folder is None:
        raise course.CourseError(f"'course {args.action}' needs a folder argument")
    if args.action == "release":
        for path in course.release(args.folder, args.notebook, source):
            print(f"wrote {path}")
        return 0
    report = course.autograde(args.folder, source, args.notebook)
    print(json.dumps(report.to_dict()) if args.json else report.text())
    return 0
