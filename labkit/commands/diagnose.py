"""``python -m labkit diagnose DATA.csv --model MODEL.json [--json]``: chapter 7's workflow.

DATA.csv: a header row with columns ``t,u,y`` (seconds, input, output; other columns are
ignored; ``--u``/``--y`` pick other column names, e.g. ``--u Q1 --y T1`` for a TCLab file).
MODEL.json: ``{"num": [...], "den": [...], "u0": 0.0, "y0": 0.0}``, a continuous-time transfer
function with ``y - y0 = G(s)(u - u0)``; an optional ``"dt"`` makes it discrete-time
(coefficients in powers of z). Prints the diagnosis (``--json``: one JSON object with
effect, params, gap_before, gap_after, ranking, explanation). Bad files -> exit 1.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from labkit import LabkitError

HELP = "name the effect a model misses in a measured record (chapter 7)"


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("data", help="CSV with a header row and columns t,u,y (or a labkit log)")
    p.add_argument("--model", required=True, help="MODEL.json: num, den, u0, y0 [, dt]")
    p.add_argument("--u", default="u", help="input column (default u)")
    p.add_argument("--y", default="y", help="output column (default y)")
    p.add_argument("--gain-tol", type=float, default=0.10,
                   help="re-calibration tolerance of the gain (default 0.10 = +/-10 %%)")
    p.add_argument("--time-tol", type=float, default=0.20,
                   help="re-calibration tolerance of the time scale (default 0.20)")
    p.add_argument("--only", action="append", default=None, metavar="EFFECT",
                   help="try only this candidate effect (repeatable; default: all)")
    p.add_argument("--one-effect", action="store_true",
                   help="do not look for a second effect on top of the first")
    p.add_argument("--plot", default=None, help="also save the report figure to this file")
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _read_model(path: Path) -> dict:
    from labkit.io import read_json     # strict: depth, huge numbers, NaN, long integers

    if not path.is_file():
        raise LabkitError(f"model file {path} does not exist")
    return read_json(path, "model file")


def _load_columns(path: Path, ucol: str, ycol: str):
    """A plain CSV whose *other* columns do not parse as numbers (a note, a timestamp): read
    only the time column (``t``, else the first) and the ``ucol``/``ycol`` columns, as the
    contract says other columns are ignored. None when the file is not such a table."""
    from labkit.io.capture import Capture

    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except (OSError, UnicodeDecodeError):
        return None
    rows = [(i + 1, ln) for i, ln in enumerate(lines)
            if ln.strip() and not ln.lstrip().startswith("#")]
    if not rows or rows[0][1].startswith("Record Length"):
        return None
    names = [f.strip() for f in rows[0][1].split(",")]
    if ucol not in names or ycol not in names:
        return None
    cols = {"t": names.index("t") if "t" in names else 0,
            ucol: names.index(ucol), ycol: names.index(ycol)}
    data = {k: [] for k in cols}
    for line, text in rows[1:]:
        fields = text.split(",")
        for k, j in cols.items():
            if j >= len(fields):
                raise LabkitError(f"{path}, line {line}: truncated row: no column {names[j]!r}")
            try:
                data[k].append(float(fields[j]))
            except ValueError:
                raise LabkitError(f"{path}, line {line}: column {names[j]!r}: "
                                  f"{fields[j].strip() or '(empty)'!r} is not a number") from None
    if not data["t"]:
        return None
    return Capture.from_arrays(data["t"], {ucol: data[ucol], ycol: data[ycol]},
                               units={"t": "s"}, source=str(path))


def run(args) -> int:
    from labkit.io import CaptureFormatError, load
    from labkit.discrepancy import NominalModel, diagnose

    model = NominalModel.from_dict(_read_model(Path(args.model)), source=str(args.model))
    try:
        cap = load(args.data)
    except CaptureFormatError:
        cap = _load_columns(Path(args.data), args.u, args.y) if Path(args.data).is_file() else None
        if cap is None:
            raise
    for col in (args.u, args.y):
        if col not in cap:
            raise LabkitError(f"{args.data}: no column {col!r} (columns: "
                              f"{', '.join(['t'] + cap.names)})")
    units = {"t": "s", "u": cap.units.get(args.u, ""), "y": cap.units.get(args.y, "")}
    kw = {"candidates": tuple(args.only)} if args.only else {}
    d = diagnose(model, cap.t, cap[args.u], cap[args.y], gain_tol=args.gain_tol,
                 time_tol=args.time_tol, units=units, second_effect=not args.one_effect, **kw)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        d.plot().savefig(args.plot, dpi=90)
    if args.json:
        print(json.dumps(d.to_dict()))
        return 0
    print(f"effect: {d.effect}  params: "
          + (", ".join(f"{k}={v:.5g}" for k, v in d.params.items()) or "-"))
    print(f"gap before: {d.gap_before:.5g}  gap after: {d.gap_after:.5g}  "
          f"noise floor: {d.noise_floor:.5g}")
    print("ranking (held-out RMS, score):")
    for r in d.ranking:
        star = "*" if r["significant"] else " "
        print(f"  {star} {r['effect']:<16} {r['gap_after']:.5g}  {r['score']:.3f}")
    print(d.explanation)
    return 0
