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
                             board_problems, capture_units, identify_capture,
                             pick_output)
from labkit.io import load
from labkit.io.output import output_problem

HELP = "fit a first/FOPDT/second/third-order model to a step capture (--save: board file)"

_U0, _U1, _T0 = SEED000_STEP


def register(p: argparse.ArgumentParser) -> None:
    # accept "--t0 -1e-3" (argparse alone takes "-1e-3" for an option)
    p._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")
    p.add_argument("path", help="FnnnnCHx.CSV, ALLnnnn folder, plain CSV or labkit log")
    p.add_argument("--model", required=True, choices=MODELS, help="model to fit (required)")
    p.add_argument("--channel", default=None,
                   help="output channel (None: y for tables; for scope captures the first "
                        "channel that is not the trigger, said in the output)")
    p.add_argument("--input", default=None, dest="input_channel",
                   help="input column (None: u, Q1 or va when the file has one)")
    p.add_argument("--u0", type=float, default=None,
                   help=f"input level before the step (None: from the input column, else {_U0})")
    p.add_argument("--u1", type=float, default=None,
                   help=f"input level after the step (None: from the input column, else {_U1})")
    p.add_argument("--t0", type=float, default=None,
                   help=f"step time [s] (None: from the input column, else {_T0}: the trigger)")
    p.add_argument("--delay", action="store_true",
                   help="also fit a dead time (second, third; always on for fopdt)")
    p.add_argument("--save", default=None, metavar="BOARD.json",
                   help="also write the board file (num, den, delay, u0, y0, source, model, "
                        "fit_percent, residual_rms)")
    p.add_argument("--name", default="G", help="name of the plant in the board file (default G)")
    p.add_argument("--allow-unstable", action="store_true",
                   help="--save an identified plant that is unstable (refused otherwise)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    if args.save:                                       # before the work
        problem = output_problem(args.save)
        if problem:
            raise LabkitError(f"--save {args.save}: {problem}")
    cap = load(args.path)
    chosen, _ = pick_output(cap, args.channel)
    try:
        rep, ch, notes = identify_capture(cap, args.model, channel=args.channel, u0=args.u0,
                                          u1=args.u1, t0=args.t0, delay=args.delay or None,
                                          input_channel=args.input_channel)
    except IdentifyError as exc:
        raise default_channel_hint(cap, args.channel, chosen, exc) from None
    fields = {**rep.as_dict(), "u0": rep.u0, "u1": rep.u1, "t0": rep.t0, "channel": ch,
              "used": notes}
    if rep.levels == "assumed":
        print(f"labkit identify: warning: {cap.source} records no input and no --u0/--u1 "
              f"were given: assumed seed 000's step u0 = {rep.u0:g} -> u1 = {rep.u1:g} V at "
              f"t0 = {rep.t0:g} s (the board file records them as assumed)", file=sys.stderr)
    if args.save:
        problems = [m for m in board_problems(rep)
                    if not (args.allow_unstable and m.startswith("the identified plant is "
                                                                 "unstable"))]
        if problems:
            raise LabkitError(f"{args.path}: not saved to {args.save}: "
                              + "; ".join(problems)
                              + ("" if args.allow_unstable or "unstable" not in problems[-1]
                                 else " (--allow-unstable saves it anyway)"))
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
    print(f"{cap.source}  channel {ch}")
    for n in notes:
        print(n)
    print(rep.summary(unit))
    print(f"num {rep.num}\nden {rep.den}\ndelay {rep.delay:.6g} s")
    if args.save:
        print(f"board file written: {fields['saved']}")
    return 0

