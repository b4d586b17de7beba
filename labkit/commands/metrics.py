"""``python -m labkit metrics PATH``: step figures of merit of a capture (seed 000 eqs 4-5).

PATH is a Tektronix ``FnnnnCHx.CSV``, an ``ALLnnnn`` folder, a plain CSV with a header row
or a labkit log. Default channel: CH1 for Tektronix captures (which channel carries the
plant output depends on how the probes were connected: say ``--channel``), ``y`` for
tables. Only numpy is imported (fast start).
"""

from __future__ import annotations

import argparse
import json

from labkit import LabkitError

HELP = "step figures of merit (rise, delay, peak, overshoot, settling) of a capture"


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("path", help="FnnnnCHx.CSV, ALLnnnn folder, plain CSV or labkit log")
    p.add_argument("--channel", default=None,
                   help="channel of the step response (default: CH1 for Tektronix, y for CSV)")
    p.add_argument("--t0", type=float, default=0.0, help="step time [s] (default 0: trigger)")
    p.add_argument("--band", type=float, default=0.05, help="settling band (default 0.05)")
    p.add_argument("--y0", type=float, default=None,
                   help="initial level instead of the pre-step mean (the seed uses 1.00 V)")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def pick_channel(cap, channel: str | None) -> str:
    """The requested channel, or the default one (CH1 / y / the only channel); a clear
    error listing the channels otherwise. Shared with ``labkit identify``."""
    names = cap.names
    if channel is None:
        for cand in ("CH1", "y"):
            if cand in names:
                return cand
        if len(names) == 1:
            return names[0]
        raise LabkitError(f"{cap.source}: no default channel (CH1 or y); choose one with "
                          f"--channel among: {', '.join(names)}")
    if channel not in names:
        raise LabkitError(f"{cap.source}: no channel {channel!r}; channels: {', '.join(names)}")
    return channel


def load_record(path, channel: str | None):
    """Load a capture and choose its channel: ``(capture, channel name)``."""
    from labkit.io import load

    cap = load(path)
    return cap, pick_channel(cap, channel)


def default_channel_hint(cap, requested: str | None, channel: str, exc: LabkitError):
    """``exc`` re-raised with a hint when the channel was picked by default and the capture
    has others (on the seed-000 bench the output is often on CH2)."""
    others = [n for n in cap.names if n != channel]
    if requested is not None or not others:
        return exc
    return type(exc)(f"{exc} [channel {channel} was used by default; this capture also has "
                     f"{', '.join(others)}: choose with --channel]")


def emit(as_json: bool, cap, channel: str, fields: dict, text: str) -> None:
    """Print the result: one JSON object (fields + channel) or a text summary."""
    if as_json:
        print(json.dumps({**fields, "channel": channel}))
    else:
        print(f"{cap.source}  channel {channel}")
        print(text)


def run(args) -> int:
    from labkit.metrics import step_metrics

    from labkit.metrics import MetricsError

    cap, ch = load_record(args.path, args.channel)
    try:
        m = step_metrics(cap.t, cap[ch], t0=args.t0, band=args.band, y0=args.y0)
    except MetricsError as exc:
        raise default_channel_hint(cap, args.channel, ch, exc) from None
    emit(args.json, cap, ch, m.as_dict(), m.summary(cap.units.get(ch, "")))
    return 0
