"""``python -m labkit metrics PATH``: step figures of merit of a capture (seed 000 eqs 4-5).

PATH is a Tektronix ``FnnnnCHx.CSV``, an ``ALLnnnn`` folder, a plain CSV with a header row
or a labkit log (read by the one strict reader, ``labkit.io.load``: time units are honoured).
The channel: ``--channel``, else the default one, always named with the reason it was
chosen: ``y`` for tables, ``CH1`` for Tektronix captures (which channel carries the plant
output depends on how the probes were connected: say ``--channel``), the only channel of a
one-channel record. The scope's trigger source (its settings say ``TRIGGER:MAIN:EDGE:SOURCE
CH2``) carries the step, not the response, and is refused as the output channel.
Only numpy is imported (fast start; matplotlib only with ``--plot``).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from labkit import LabkitError
from labkit.io.tektronix import is_scope_capture, trigger_reason, trigger_source
from labkit.i18n import N_, _
from labkit.i18n import _

HELP = N_("step figures of merit (rise, delay, peak, overshoot, settling) of a capture")


class ChannelError(LabkitError, ValueError):
    """The output channel asked for (or the default one) cannot be used."""


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("path", help=_("FnnnnCHx.CSV, ALLnnnn folder, plain CSV or labkit log"))
    p.add_argument("--channel", default=None,
                   help=_(
                           "channel of the step response (default: y for tables, CH1 for "
                           "Tektronix, the only channel of a one-channel record)"))
    p.add_argument("--t0", type=float, default=0.0,
                   help=_("step time [s] (0: the trigger; a negative value is allowed)"))
    p.add_argument("--band", type=float, default=0.05, help=_("settling band (0.05 for 5 %%)"))
    p.add_argument("--y0", type=float, default=None,
                   help=_("initial level instead of the pre-step mean (the seed uses 1.00 V)"))
    p.add_argument("--plot", default=None, metavar="FILE.png",
                   help=_(
                           "also save a figure of the response and its figures to this file (its "
                           "folder must exist)"))
    p.add_argument("--json", action="store_true", help=_("print one JSON object"))


def pick_channel(cap, channel: str | None) -> tuple[str, str]:
    """``(channel, why)``: the requested channel, or the default one with the reason it was
    chosen; a ChannelError listing the channels otherwise. The trigger of a Tektronix
    capture (its settings' trigger source, or a logic edge:
    :func:`labkit.io.tektronix.trigger_reason`) is never the default; the trigger source is
    refused even when asked for (a logic edge asked for by name is measured: its rise)."""
    names = cap.names
    triggers = {n: trigger_reason(cap, n) for n in names}
    usable = [n for n in names if not triggers[n]]
    if channel is not None:
        if channel not in names:
            raise ChannelError(_(
                    "{cap_source}: no channel {channel!r}; channels: {join_names}").format(
                    cap_source=cap.source, channel=channel, join_names=', '.join(names)))
        if channel == trigger_source(cap):     # a logic edge asked for by name is measured
            raise ChannelError(
                _(
                        "{cap_source}: channel {channel} cannot be the output: "
                        "{triggers_channel}; ").format(
                        cap_source=cap.source, channel=channel, triggers_channel=triggers[channel])
                + (_(
                        "choose the output among: {join_usable}").format(
                        join_usable=', '.join(usable)) if usable else
                   _("the capture has no other channel (is the output's file missing?)")))
        return channel, _("asked for with --channel")
    skipped = "; ".join(f"{n}: {why}" for n, why in triggers.items() if why)
    if not usable:
        raise ChannelError(_(
                "{cap_source}: no output channel: {skipped} (is the output's file missing?)").format(
                cap_source=cap.source, skipped=skipped))
    if not is_scope_capture(cap) and "y" in names:
        return "y", _("the default of a table (column y)")
    if "CH1" in usable:
        why = _("the default of a Tektronix capture") if is_scope_capture(cap) else _(
                "the default (CH1)")
        return "CH1", why + (f"; not {skipped}" if skipped else "")
    if len(usable) == 1:
        why = _("the only channel") if len(names) == 1 else (
            _("the only channel that is not the trigger; not {skipped}").format(skipped=skipped))
        return usable[0], why
    hint = f" (not {skipped})" if skipped else ""
    raise ChannelError(_(
            "{cap_source}: no default output channel (y for tables, CH1 for Tektronix){hint}; "
            "choose one with --channel among: {join_usable_or_none}").format(
            cap_source=cap.source, hint=hint, join_usable_or_none=', '.join(usable) or 'none'))


def load_record(path, channel: str | None):
    """Load a capture and choose its channel: ``(capture, channel name)``; the reason the
    channel was chosen is in ``capture.meta["channel_choice"]`` (printed by :func:`emit`)."""
    from labkit.io import load

    cap = load(path)
    ch, why = pick_channel(cap, channel)
    cap.meta["channel_choice"] = why
    return cap, ch


def default_channel_hint(cap, requested: str | None, channel: str, exc: LabkitError):
    """``exc`` re-raised with a hint when the channel was picked by default and the capture
    has other channels that could be the output (not an input column, not the trigger): on
    the seed-000 bench the output is often on CH2."""
    from labkit.io.capture import INPUT_NAMES

    others = [n for n in cap.names if n != channel and n not in INPUT_NAMES
              and not trigger_reason(cap, n)]
    if requested is not None or not others:
        return exc
    return type(exc)(_(
            "{exc} [channel {channel} was used by default; this capture also has {join_others}: "
            "choose with --channel]").format(
            exc=exc, channel=channel, join_others=', '.join(others)))


def emit(as_json: bool, cap, channel: str, fields: dict, text: str) -> None:
    """Print the result: one JSON object (fields + channel + why) or a text summary."""
    why = cap.meta.get("channel_choice", "")
    notes = []
    tu = cap.meta.get("time_unit") or next(
        (cap.meta[n].get("time_unit") for n in cap.names
         if isinstance(cap.meta.get(n), dict) and cap.meta[n].get("time_unit")), None)
    if tu:
        notes.append(_("time read in {tu_file}, converted to s").format(tu_file=tu['file']))
    torn = cap.meta.get("torn_last_row")
    if torn:
        notes.append(_("torn last row (line {torn_line}) dropped").format(torn_line=torn['line']))
    if as_json:
        extra = {"channel": channel, "channel_choice": why}
        if notes:
            extra["notes"] = notes
        print(json.dumps({**fields, **extra}))
    else:
        print(_(
                "{cap_source}  channel {channel} ({why})").format(
                cap_source=cap.source, channel=channel, why=why))
        for n in notes:
            print(_("note: {n}").format(n=n))
        print(text)


def _check_plot_path(path) -> Path:
    from labkit.io.output import output_problem

    p = Path(path)
    if p.is_dir():
        raise LabkitError(_(
                "--plot {p}: is a folder; give a file name such as {p_step_png}").format(
                p=p, p_step_png=p / 'step.png'))
    problem = output_problem(p)
    if problem:
        raise LabkitError(_("--plot {p}: {problem}").format(p=p, problem=problem))
    if not p.parent.is_dir():
        raise LabkitError(_(
                "--plot {p}: the folder {p_parent} does not exist").format(p=p, p_parent=p.parent))
    if p.suffix.lower() not in (".png", ".pdf", ".svg", ".jpg", ".jpeg"):
        raise LabkitError(_("--plot {p}: give a .png, .pdf, .svg or .jpg file name").format(p=p))
    return p


def _plot(path: Path, cap, ch: str, m) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(cap.t, cap[ch], lw=1, label=ch)
    for level, name in ((m.y0, "y0"), (m.yinf, "yinf")):
        ax.axhline(level, ls="--", lw=0.8, color="gray")
        ax.annotate(name, (cap.t[0], level), fontsize=8)
    ax.axvline(m.t0, ls=":", color="k", lw=0.8)
    ax.set_xlabel("t [s]")
    ax.set_ylabel(f"{ch} [{cap.units.get(ch, '')}]")
    ax.set_title(f"rise {m.rise_time:.4g} s, overshoot {m.overshoot:.3g} %", fontsize=9)
    fig.tight_layout()
    try:
        fig.savefig(path, dpi=90)
    except OSError as exc:
        raise LabkitError(_(
                "--plot {path}: cannot write: {exc_strerror_or_exc}").format(
                path=path, exc_strerror_or_exc=exc.strerror or exc)) from None
    finally:
        plt.close(fig)


def run(args) -> int:
    from labkit.metrics import MetricsError, step_metrics

    plot = _check_plot_path(args.plot) if args.plot else None   # before the work
    cap, ch = load_record(args.path, args.channel)
    try:
        m = step_metrics(cap.t, cap[ch], t0=args.t0, band=args.band, y0=args.y0)
    except MetricsError as exc:
        raise default_channel_hint(cap, args.channel, ch, exc) from None
    if plot is not None:
        _plot(plot, cap, ch, m)
    emit(args.json, cap, ch, m.as_dict(), m.summary(cap.units.get(ch, "")))
    return 0
