"""``python -m labkit course release OUT`` / ``autograde SUBMISSIONS`` / ``audit NOTEBOOK`` /
``list``: the instructor's workflow with nbgrader (labkit/course/)."""

from __future__ import annotations

import argparse
import json
from labkit.i18n import N_, _

HELP = N_("release student versions of the notebooks and autograde submissions (nbgrader)")


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("action", choices=["release", "autograde", "audit", "list", "catalogs",
                                     "translate"],
                   help=_(
                           "release OUT: student versions into OUT; autograde DIR: grade the "
                           "notebooks in DIR (with --roster: DIR/<id>/ for each student); audit "
                           "NOTEBOOK: what the grader's audit finds in a notebook's own code; "
                           "list: the graded notebooks and their points; catalogs LANG: update the "
                           "translation catalogs of LANG from the English sources; translate LANG: "
                           "write and execute the LANG edition (notebooks/LANG/, README.LANG.md)"))
    p.add_argument("folder", nargs="?", default=None,
                   help=_(
                           "release: output folder; autograde: folder of submitted notebooks; "
                           "audit: a notebook"))
    p.add_argument("--notebook", action="append", default=None, metavar="NAME",
                   help=_("only this notebook (file name or stem; repeatable)"))
    p.add_argument("--source", default=None,
                   help=_(
                           "folder of the instructor notebooks (default: the project's notebooks/)"))
    p.add_argument("--roster", default=None, metavar="CSV",
                   help=_("a roster (id[,name][,seed]): one folder and one bench per student"))
    p.add_argument("--class-seed", type=int, default=None,
                   help=_(
                           "with --roster: the seed the students' seeds are drawn from (default: "
                           "the shipped data's)"))
    p.add_argument("--jobs", type=int, default=None,
                   help=_(
                           "autograde --roster: students graded side by side (default: the cores)"))
    p.add_argument("--edition", default=None, metavar="LANG",
                   help=_("release/autograde/list: the notebooks of the LANG edition "
                          "(notebooks/LANG/, e.g. pt_BR) instead of the English ones"))
    p.add_argument("--no-execute", action="store_true",
                   help=_("translate: write the notebooks without executing them"))
    p.add_argument("--json", action="store_true", help=_("autograde: print one JSON object"))


def run(args) -> int:
    from pathlib import Path

    from labkit import course
    from labkit.course import audit, roster

    if args.action in ("catalogs", "translate"):
        return _translation(args)
    if args.edition and args.source:
        raise course.CourseError(_("give --edition or --source, not both"))
    source = Path(args.source) if args.source else course.NOTEBOOKS
    if args.edition:
        from labkit.course import catalogs
        catalogs.sources(args.edition)           # refuses a language the kit lacks
        source = course.NOTEBOOKS / args.edition
        # the report speaks the edition's language (and so do the graders of a class, which
        # are other processes)
        import os
        os.environ["LABKIT_LANG"] = args.edition
        if not any(source.glob("*.ipynb")):
            raise course.CourseError(_(
                "--edition {lang}: {folder} holds no notebooks (run: python -m labkit course "
                "translate {lang})").format(lang=args.edition, folder=source))
    if args.action == "list":
        for p in course.graded_notebooks(source, args.notebook):
            cells = course.graded_cells(p)
            print(_(
                    "{p_name}: {len_cells} graded cells, {sum_c_points_for_c_in_cells:g} points").format(
                    p_name=p.name, len_cells=len(cells), sum_c_points_for_c_in_cells=sum(c['points'] for c in cells)))
        return 0
    if args.folder is None:
        raise course.CourseError(_(
                "'course {args_action}' needs a folder argument").format(args_action=args.action))
    if args.jobs is not None and args.jobs < 1:
        raise course.CourseError(_(
                "--jobs {args_jobs}: give at least 1").format(args_jobs=args.jobs))
    students = None
    if args.roster:
        seed = args.class_seed if args.class_seed is not None else roster.DEFAULT_SEED
        students = roster.read_roster(args.roster, seed)
    elif args.class_seed is not None or args.jobs is not None:
        raise course.CourseError(_("--class-seed and --jobs apply with --roster only"))
    if args.action == "audit":
        path = Path(args.folder)
        inst = source / path.name
        if not path.is_file() or not inst.is_file():
            raise course.CourseError(_(
                    "{path}: not a notebook with an instructor version in {source}").format(
                    path=path, source=source))
        found = audit.audit(path, inst)
        for line in found.lines():
            print(line)
        print(_("nothing found") if found.clean else _(
                "{len_found_lines} finding(s)").format(len_found_lines=len(found.lines())))
        return 0
    if args.action == "release":
        for path in course.release(args.folder, args.notebook, source, students):
            print(_("wrote {path}").format(path=path))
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


def _translation(args) -> int:
    from pathlib import Path

    from labkit.course import catalogs, editions
    lang = args.folder or catalogs.EDITIONS[0]
    srcs = catalogs.sources(lang)
    if args.action == "catalogs":
        if args.notebook:
            names = set(args.notebook)
            srcs = [s for s in srcs if s.name in names or Path(s.name).stem in names]
            if not srcs:
                raise catalogs.CatalogError(_(
                    "--notebook {names}: no such source (the sources: labkit, README.md, "
                    "docs/instructor.md and the notebooks)").format(names=", ".join(names)))
        left = 0
        for src in srcs:
            print(catalogs.update(src, lang).line())
            found = catalogs.problems(src, lang)
            left += len(found)
            if args.notebook:
                for line in found:
                    print("  " + line)
        print(_("{n} problem(s) stop the {lang} edition").format(n=left, lang=lang)
              if left else _("every catalog is complete"))
        return 0
    for path in editions.build(lang, args.notebook, execute=not args.no_execute):
        print(_("wrote {path}").format(path=path))
    return 0
