"""``python -m labkit identify PATH --model first|fopdt|second|third``: least-squares fit of
a step u0 -> u1 at t0 (seed 000 section 2.2; models in ``labkit.identify``).

Prints the continuous-time transfer function (seconds) as ``num``/``den`` coefficient lists
(highest power first), the dead time, the RMS residual and the fit percentage.
"""

from __future__ import annotations

import argparse
import json

HELP = "fit a first/FOPDT/second/third-order model to a step capture"


def register(p: argparse.ArgumentParser) -> None:
    from labkit.identify import MODELS

    p.add_argument("path", help="FnnnnCHx.CSV, ALLnnnn folder, plain CSV or labkit log")
    p.add_argument("--model", required=True, choices=MODELS)
    p.add_argument("--channel", default=None,
                   help="output channel (default: CH1 for Tektronix, y for CSV)")
    p.add_argument("--u0", type=float, default=1.0, help="input level before the step")
    p.add_argument("--u1", type=float, default=1.5, help="input level after the step")
    p.add_argument("--t0", type=float, default=0.0, help="step time [s]")
    p.add_argument("--delay", action="store_true",
                   help="also fit a dead time (second, third; always on for fopdt)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def run(args) -> int:
    from labkit.commands.metrics import default_channel_hint, emit, load_record
    from labkit.identify import IdentifyError, fit_step

    cap, ch = load_record(args.path, args.channel)
    try:
        rep = fit_step(cap.t, cap[ch], model=args.model, u0=args.u0, u1=args.u1, t0=args.t0,
                       delay=args.delay or None)
    except IdentifyError as exc:
        raise default_channel_hint(cap, args.channel, ch, exc) from None
    text = (rep.summary(cap.units.get(ch, "")) +
            f"\nnum {rep.num}\nden {rep.den}\ndelay {rep.delay:.6g} s")
    emit(args.json, cap, ch, rep.as_dict(), text)
    return 0
