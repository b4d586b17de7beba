"""``python -m labkit identify PATH --model first|fopdt|second|third``: least-squares fit of
a step u0 -> u1 at t0 (seed 000 section 2.2; models in ``labkit.identify``).

Prints the continuous-time transfer function (seconds) as ``num``/``den`` coefficient lists
(highest power first), the dead time, the RMS residual, the fit percentage, and which output
channel and input levels were used (and why). ``--save BOARD.json`` also writes the board file
(``labkit.plant``) that chapters 2-6 read.
"""

from __future__ import annotations

import argparse
import json
import re
import sys

from labkit import LabkitError
from labkit.commands.metrics import default_channel_hint
from labkit.identify import (MODELS, SEED000_STEP, IdentifyError, board_from_fit,
                             board_findings, capture_units, identify_capture,
                             pick_output)
from labkit.io import load
from labkit.io.output import output_problem
from labkit.i18n import N_, _

HELP = N_("fit a first/FOPDT/second/third-order model to a step capture (--save: board file)")

_U0, _U1, _T0 = SEED000_STEP


def register(p: argparse.ArgumentParser) -> None:
    # accept "--t0 -1e-3" (argparse alone takes "-1e-3" for an option)
    p._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")
    p.add_argument("path", help=_("FnnnnCHx.CSV, ALLnnnn folder, plain CSV or labkit log"))
    p.add_argument("--model", required=True, choices=MODELS, help=_("model to fit (required)"))
    p.add_argument("--channel", default=None,
                   help=_(
                           "output channel (None: y for tables; for scope captures the first "
                           "channel that is not the trigger, said in the output)"))
    p.add_argument("--input", default=None, dest="input_channel",
                   help=_("input column (None: u, Q1 or va when the file has one)"))
    p.add_argument("--u0", type=float, default=None,
                   help=_(
                           "input level before the step (None: from the input column, else {U0})").format(
                           U0=_U0))
    p.add_argument("--u1", type=float, default=None,
                   help=_(
                           "input level after the step (None: from the input column, else {U1})").format(
                           U1=_U1))
    p.add_argument("--t0", type=float, default=None,
                   help=_(
                           "step time [s] (None: from the input column, else {T0}: the trigger)").format(
                           T0=_T0))
    p.add_argument("--delay", action="store_true",
                   help=_("also fit a dead time (second, third; always on for fopdt)"))
    p.add_argument("--save", default=None, metavar="BOARD.json",
                   help=_(
                           "also write the board file (num, den, delay, u0, y0, source, model, "
                           "fit_percent, residual_rms)"))
    p.add_argument("--name", default="G", help=_(
            "name of the plant in the board file (default G)"))
    p.add_argument("--allow-unstable", action="store_true",
                   help=_("--save an identified plant that is unstable (refused otherwise)"))
    p.add_argument("--json", action="store_true", help=_("print one JSON object"))


def run(args) -> int:
    if args.save:                                       # before the work
        problem = output_problem(args.save)
        if problem:
            raise LabkitError(_(
                    "--save {args_save}: {problem}").format(args_save=args.save, problem=problem))
    cap = load(args.path)
    chosen, _unused = pick_output(cap, args.channel)
    try:
        rep, ch, notes = identify_capture(cap, args.model, channel=args.channel, u0=args.u0,
                                          u1=args.u1, t0=args.t0, delay=args.delay or None,
                                          input_channel=args.input_channel)
    except IdentifyError as exc:
        raise default_channel_hint(cap, args.channel, chosen, exc) from None
    fields = {**rep.as_dict(), "u0": rep.u0, "u1": rep.u1, "t0": rep.t0, "channel": ch,
              "used": notes}
    if rep.levels == "assumed":
        print(_(
                "labkit identify: warning: {cap_source} records no input and no --u0/--u1 were "
                "given: assumed seed 000's step u0 = {rep_u0:g} -> u1 = {rep_u1:g} V at t0 = "
                "{rep_t0:g} s (the board file records them as assumed)").format(
                cap_source=cap.source, rep_u0=rep.u0, rep_u1=rep.u1, rep_t0=rep.t0), file=sys.stderr)
    if args.save:
        found = [(kind, why) for kind, why in board_findings(rep)
                 if not (args.allow_unstable and kind == "unstable")]
        if found:
            raise LabkitError(_(
                    "{path}: not saved to {save}: ").format(path=args.path, save=args.save)
                              + "; ".join(why for _kind, why in found)
                              + ("" if found[-1][0] != "unstable"
                                 else _(" (--allow-unstable saves it anyway)")))
        board = board_from_fit(rep, source=str(args.path), name=args.name,
                               notes="; ".join(notes),
                               units=capture_units(cap, ch, args.input_channel),
                               channel=ch, u1=rep.u1,
                               t0=rep.t0)
        fields["saved"] = str(board.save(args.save))
    if args.json:
        print(json.dumps(fields))
        return 0
    unit = cap.units.get(ch, "")
    print(_("{cap_source}  channel {ch}").format(cap_source=cap.source, ch=ch))
    for n in notes:
        print(n)
    print(rep.summary(unit))
    print(_(
            "num {rep_num}\nden {rep_den}\ndelay {rep_delay:.6g} s").format(
            rep_num=rep.num, rep_den=rep.den, rep_delay=rep.delay))
    if args.save:
        print(_("board file written: {fields_saved}").format(fields_saved=fields['saved']))
    return 0

