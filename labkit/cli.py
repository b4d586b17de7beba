"""``python -m labkit COMMAND ...``: one small module per command in labkit/commands/.

Only the chosen command's module is imported, so ``python -m labkit metrics`` starts fast.
Each command module defines ``HELP`` (one line), ``register(parser)`` and ``run(args) -> int``.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from labkit import LabkitError, __version__

COMMANDS = {
    "metrics": "labkit.commands.metrics",
    "identify": "labkit.commands.identify",
    "data": "labkit.commands.data",
    "export": "labkit.commands.export",
    "doctor": "labkit.commands.doctor",
    "diagnose": "labkit.commands.diagnose",
    "bench": "labkit.commands.bench",
    "course": "labkit.commands.course",
}


def _usage() -> str:
    lines = [f"labkit {__version__}", "usage: python -m labkit COMMAND [options]", "", "commands:"]
    for name, modname in COMMANDS.items():
        try:
            helptext = importlib.import_module(modname).HELP
        except ImportError:  # a command whose module is not there yet
            helptext = "(not available)"
        lines.append(f"  {name:<10} {helptext}")
    lines.append("")
    lines.append("python -m labkit COMMAND --help shows the options of one command.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    if argv[0] == "--version":
        print(__version__)
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"labkit: unknown command {name!r}; choose one of: {', '.join(COMMANDS)}",
              file=sys.stderr)
        return 2
    module = importlib.import_module(COMMANDS[name])
    parser = argparse.ArgumentParser(prog=f"python -m labkit {name}", description=module.HELP)
    module.register(parser)
    args = parser.parse_args(rest)
    try:
        return int(module.run(args) or 0)
    except LabkitError as exc:
        print(f"labkit {name}: error: {exc}", file=sys.stderr)
        return 1
