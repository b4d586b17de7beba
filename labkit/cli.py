"""``python -m labkit COMMAND ...``: one small module per command in labkit/commands/.

Only the chosen command's module is imported, so ``python -m labkit metrics`` starts fast.
Each command module defines ``HELP`` (one line), ``register(parser)`` and ``run(args) -> int``.

Exit status (the contract of every command):

- 0: done;
- 2: bad input (a file that cannot be read, a bad argument, a design that cannot be
  exported): one line on stderr, ``labkit COMMAND: error: ...``, naming the file (and line)
  or the argument; never a traceback;
- 1: the unexpected (a bug in labkit): one line on stderr asking for a bug report.

Every number given on the command line must be finite (``--u1 nan`` is refused), and
negative numbers can follow their option (``--t0 -1e-3`` as well as ``--t0=-1e-3``).
"""

from __future__ import annotations

import argparse
import importlib
import math
import os
import re
import sys
import warnings

from labkit import LabkitError, __version__
from labkit.i18n import N_, _, ngettext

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

#: Largest magnitude of a number given on the command line.
MAX_ARG = 1e12
BUG_REPORT = N_("this is a bug in labkit, not in your input: please report it with the command "
              "line and this message")
_NUMBER = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$|^-(inf|infinity|nan)$", re.I)


class UsageError(Exception):
    """A bad command line (argparse's message)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):            # one line, no usage block; main() prints it
        raise UsageError(message)


class _HelpFormatter(argparse.HelpFormatter):
    """Shows each option's default, unless its help already states it."""

    def _get_help_string(self, action):
        text = action.help or ""
        said = _("default").lower()
        if ("default" not in text.lower() and said not in text.lower()
                and action.default is not None
                and action.default is not False
                and action.default is not argparse.SUPPRESS and action.option_strings
                and action.nargs != 0):
            text += _(" (default: %(default)s)")
        return text


def _usage() -> str:
    lines = [f"labkit {__version__}", _("usage: python -m labkit COMMAND [options]"), "",
             _("commands:")]
    for name, modname in COMMANDS.items():
        try:
            helptext = _(importlib.import_module(modname).HELP)
        except ImportError:  # a command whose module is not there yet
            helptext = _("(not available)")
        lines.append(f"  {name:<10} {helptext}")
    lines.append("")
    lines.append(_("python -m labkit COMMAND --help shows the options of one command."))
    return "\n".join(lines)


def _join_negative_numbers(parser: argparse.ArgumentParser, argv: list[str]) -> list[str]:
    """``--t0 -1e-3`` -> ``--t0=-1e-3`` for options that take one value (argparse takes
    ``-1e-3`` for an option otherwise)."""
    out, i = [], 0
    while i < len(argv):
        a = argv[i]
        action = parser._option_string_actions.get(a) if a.startswith("-") else None
        if (action is not None and action.nargs is None and i + 1 < len(argv)
                and _NUMBER.match(argv[i + 1])):
            out.append(f"{a}={argv[i + 1]}")
            i += 2
            continue
        if a == "--":
            out.extend(argv[i:])
            break
        out.append(a)
        i += 1
    return out


def _check_numbers(parser: argparse.ArgumentParser, args) -> None:
    """Every float/int option must be finite and of sane magnitude."""
    for action in parser._actions:
        if action.type not in (float, int) or not hasattr(args, action.dest):
            continue
        values = getattr(args, action.dest)
        for v in values if isinstance(values, list) else [values]:
            if v is None or v is action.default:
                continue
            if not math.isfinite(v) or abs(v) > MAX_ARG:
                name = "/".join(action.option_strings) or action.dest
                raise UsageError(_(
                        "argument {name}: {v!r} is not a finite number of magnitude <= {MAX_ARG:g}").format(
                        name=name, v=v, MAX_ARG=MAX_ARG))


def _one_line(text) -> str:
    return " ".join(str(text).split())


def _printable_stdout() -> None:
    """Text that cannot be encoded on stdout (a file name with a non-UTF-8 byte, printed
    under a strict UTF-8 locale) is printed escaped (``\\udcff``), not a crash."""
    reconfigure = getattr(sys.stdout, "reconfigure", None)
    if reconfigure is not None and getattr(sys.stdout, "errors", None) == "strict":
        reconfigure(errors="backslashreplace")


#: argparse's own messages that a user can meet: argparse looks them up through the name
#: ``_`` of its module, which :func:`_speak_argparse` points at labkit's catalog.
ARGPARSE_MESSAGES = (
    N_("usage: "), N_("positional arguments"), N_("options"),
    N_("show this help message and exit"), N_("argument %(argument_name)s: %(message)s"),
    N_("unrecognized arguments: %s"), N_("the following arguments are required: %s"),
    N_("one of the arguments %s is required"), N_("expected one argument"),
    N_("expected at most one argument"), N_("expected at least one argument"),
    N_("ambiguous option: %(option)s could match %(matches)s"),
    N_("invalid %(type)s value: %(value)r"),
    N_("invalid choice: %(value)r (choose from %(choices)s)"),
    N_("not allowed with argument %s"), N_("ignored explicit argument %r"),
    N_("expected %s argument"), N_("expected %s arguments"),
    N_("can't open '%(filename)s': %(error)s"),
)


def _speak_argparse() -> None:
    """argparse's messages (usage, errors, help headings) in labkit's language."""
    argparse._ = _
    argparse.ngettext = ngettext


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    _speak_argparse()
    _printable_stdout()
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    if argv[0] == "--version":
        print(__version__)
        return 0
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(_(
                "labkit: error: unknown command {command!r}; choose one of: "
                "{commands}").format(
                command=_one_line(name)[:40], commands=', '.join(COMMANDS)), file=sys.stderr)
        return 2
    prog = f"labkit {name}"
    try:
        module = importlib.import_module(COMMANDS[name])
        parser = _Parser(prog=f"python -m labkit {name}", description=_(module.HELP),
                         formatter_class=_HelpFormatter)
        module.register(parser)
        try:
            args = parser.parse_args(_join_negative_numbers(parser, rest))
            _check_numbers(parser, args)
        except UsageError as exc:
            print(_(
                    "{prog}: error: {message} (python -m labkit {name} --help)").format(
                    prog=prog, message=_one_line(exc), name=name),
                  file=sys.stderr)
            return 2
        except SystemExit as exc:          # --help
            return int(exc.code or 0)
        with warnings.catch_warnings():
            warnings.simplefilter("default")
            warnings.showwarning = _show_warning(prog)
            return int(module.run(args) or 0)
    except LabkitError as exc:
        print(_("{prog}: error: {message}").format(prog=prog, message=_one_line(exc)), file=sys.stderr)
        return 2
    except BrokenPipeError:                # `... | head` closed our stdout: not an error
        _silence_stdout()
        return 0
    except OSError as exc:                 # a file the user named (folder missing, no permission)
        where = f" {exc.filename}" if exc.filename else ""
        print(_(
                "{prog}: error: cannot use{where}: {reason}").format(
                prog=prog, where=where, reason=_one_line(exc.strerror or exc)),
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(_("{prog}: interrupted").format(prog=prog), file=sys.stderr)
        return 130
    except Exception as exc:               # noqa: BLE001 - the contract: never a traceback
        print(_(
                "{prog}: internal error: {kind}: {message} -- {bug_report}").format(
                prog=prog, kind=type(exc).__name__, message=_one_line(exc)[:300], bug_report=_(BUG_REPORT)), file=sys.stderr)
        return 1


def _silence_stdout() -> None:
    """After a broken pipe, point stdout at /dev/null so the interpreter's final flush does
    not print 'Exception ignored ... BrokenPipeError'."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def _show_warning(prog: str):
    def show(message, category, filename, lineno, file=None, line=None):
        print(_(
                "{prog}: warning: {message}").format(
                prog=prog, message=_one_line(message)), file=file or sys.stderr)
    return show
