"""``python -m labkit diagnose DATA.csv --model MODEL.json [--json]``: chapter 7's workflow.

DATA.csv: a header row with columns ``t,u,y`` (seconds, input, output; other numeric columns
are ignored; ``--u``/``--y`` pick other column names, e.g. ``--u Q1 --y T1`` for a TCLab file).
MODEL.json: ``{"num": [...], "den": [...], "u0": 0.0, "y0": 0.0}``, a continuous-time transfer
function with ``y - y0 = G(s)(u - u0)``; an optional ``"dt"`` makes it discrete-time
(coefficients in powers of z). Prints the diagnosis (``--json``: one JSON object with
effect (null when candidates tie: then ``undecided`` lists them), explained (fully | partly
| no), params, gap_before, gap_after, ranking, explanation, effects, indistinguishable,
next_experiment, ...). The record is read by the strict reader ``labkit.io.load``; its own
time base is used (jitter and missing samples are simulated over each actual interval).
Bad files or arguments -> exit 2 and one line on stderr.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from labkit import LabkitError
from labkit.i18n import N_, _

HELP = N_("name the effect a model misses in a measured record (chapter 7)")


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", help=_("CSV with a header row and columns t,u,y (or a labkit log)"))
    p.add_argument("--model", required=True, help=_("MODEL.json: num, den, u0, y0 [, dt]"))
    p.add_argument("--u", default="u", help=_("input column (default u)"))
    p.add_argument("--y", default="y", help=_("output column (default y)"))
    p.add_argument("--gain-tol", type=float, default=0.10,
                   help=_("re-calibration tolerance of the gain (default 0.10 = +/-10 %%)"))
    p.add_argument("--time-tol", type=float, default=0.20,
                   help=_("re-calibration tolerance of the time scale (default 0.20)"))
    p.add_argument("--only", action="append", default=None, metavar="EFFECT",
                   help=_("try only this candidate effect (repeatable; default: all)"))
    p.add_argument("--one-effect", action="store_true",
                   help=_("do not look for a second effect on top of the first"))
    p.add_argument("--plot", default=None, help=_("also save the report figure to this file"))
    p.add_argument("--json", action="store_true", help=_("print one JSON object"))


def _read_model(path: Path) -> dict:
    from labkit.io import read_json     # strict: depth, huge numbers, NaN, long integers

    return read_json(path, _("model file"))   # says what a path that is no file is


def run(args) -> int:
    """Bad input (a file the strict reader refuses, a bad model, a bad argument): exit 2 and
    one line on stderr naming it."""
    try:
        return _run(args)
    except LabkitError as exc:
        msg = " ".join(str(exc).split())
        print(_("labkit diagnose: error: {msg}").format(msg=msg), file=sys.stderr)
        return 2


def _run(args) -> int:
    from labkit.io import load
    from labkit.discrepancy import NominalModel, diagnose

    from labkit.commands.metrics import _check_plot_path

    plot = _check_plot_path(args.plot) if args.plot else None     # before the work
    model = NominalModel.from_dict(_read_model(Path(args.model)), source=str(args.model))
    cap = load(args.data)          # the one strict reader: what it refuses, diagnose refuses
    for col in (args.u, args.y):
        if col not in cap:
            raise LabkitError(_(
                    "{args_data}: no column {col!r} (columns: {join_t_cap_names})").format(
                    args_data=args.data, col=col, join_t_cap_names=', '.join(['t'] + cap.names)))
    units = {"t": "s", "u": cap.units.get(args.u, ""), "y": cap.units.get(args.y, "")}
    kw = {"candidates": tuple(args.only)} if args.only else {}
    d = diagnose(model, cap.t, cap[args.u], cap[args.y], gain_tol=args.gain_tol,
                 time_tol=args.time_tol, units=units, second_effect=not args.one_effect, **kw)
    if plot is not None:
        import matplotlib

        matplotlib.use("Agg")
        try:
            d.plot().savefig(plot, dpi=90)
        except OSError as exc:
            raise LabkitError(_(
                    "--plot {plot}: cannot write: {exc_strerror_or_exc}").format(
                    plot=plot, exc_strerror_or_exc=exc.strerror or exc)) from None
    if args.json:
        print(json.dumps(d.to_dict()))
        return 0
    if d.headline is None:
        names = d.undecided
        print(_("effect: undecided between ") + ", ".join(names[:-1]) + _(" and ") + names[-1]
              + _("  (leading: {d_effect}, params: ").format(d_effect=d.effect)
              + (", ".join(f"{k}={v:.5g}" for k, v in d.params.items()) or "-") + ")")
    else:
        print(_("effect: {d_effect}  params: ").format(d_effect=d.effect)
              + (", ".join(f"{k}={v:.5g}" for k, v in d.params.items()) or "-"))
    print(_("explained: {d_explained}").format(d_explained=d.explained))
    print(_(
            "gap before: {d_gap_before:.5g}  gap after: {d_gap_after:.5g}  noise floor: "
            "{d_noise_floor:.5g}").format(
            d_gap_before=d.gap_before, d_gap_after=d.gap_after, d_noise_floor=d.noise_floor))
    print(_("ranking (held-out RMS, score):"))
    for r in d.ranking:
        star = "*" if r["significant"] else " "
        print(f"  {star} {r['effect']:<16} {r['gap_after']:.5g}  {r['score']:.3f}")
    if d.indistinguishable:
        print(_("indistinguishable from ") + d.effect + ": " + ", ".join(d.indistinguishable))
        print(_("next experiment: ") + d.next_experiment)
    print(d.explanation)
    return 0
