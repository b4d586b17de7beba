"""``python -m labkit bench``: run the benchmarks, one JSON object per line.

Each module in BENCHMARK_MODULES defines ``run() -> Iterable[dict]`` yielding
``{"name": ..., "value": ..., "unit": ...}`` (extra keys allowed, e.g. "detail").
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys

from labkit.toolchain import ToolMissingError
from labkit.i18n import N_, _

HELP = N_("run the benchmarks and print one JSON object per line")

BENCHMARK_MODULES = [
    "labkit.benchmarks.ch1",
    "labkit.benchmarks.firmware",
    "labkit.benchmarks.pid_motor",
    "labkit.benchmarks.placement",
    "labkit.benchmarks.rst",
    "labkit.benchmarks.discrepancy",
    "labkit.benchmarks.chapters",
    "labkit.benchmarks.link_probe",
    "labkit.benchmarks.cli_probe",
    "labkit.benchmarks.course",
]


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("--only", action="append", default=None,
                   help=_("run only benchmarks whose module name contains this text"))


def run(args) -> int:
    """Exit 0; 2 when a benchmark cannot run on this machine (a missing tool, named with its
    Debian packages); 1 when a benchmark is broken (a bug)."""
    failures = unavailable = 0
    for modname in BENCHMARK_MODULES:
        if args.only and not any(o in modname for o in args.only):
            continue
        try:
            module = importlib.import_module(modname)
            for row in module.run():
                print(json.dumps(row), flush=True)
        except ToolMissingError as exc:
            unavailable += 1
            print(json.dumps({"name": modname, "skipped": str(exc)}), flush=True)
            print(_("labkit bench: {exc}").format(exc=exc), file=sys.stderr)
        except Exception as exc:  # a broken benchmark must not hide the others
            failures += 1
            print(json.dumps({"name": modname, "error": f"{type(exc).__name__}: {exc}"}),
                  flush=True)
            print(_("labkit bench: {modname} failed: {exc}").format(modname=modname, exc=exc), file=sys.stderr)
    return 1 if failures else 2 if unavailable else 0
