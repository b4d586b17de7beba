"""``python -m labkit export DESIGN.json --target arduino|f28335 -o FILE.h``."""

from __future__ import annotations

import argparse

HELP = "write the C header of a saved design (DESIGN.json) for the Arduino or the F28335"


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("design", help="DESIGN.json written by labkit.export.save_design "
                                  "(format: firmware/EXPORT.md)")
    p.add_argument("--target", choices=["arduino", "f28335"], required=True)
    p.add_argument("-o", "--output", default="labkit_params.h",
                   help="header to write (default: labkit_params.h)")


def run(args) -> int:
    from labkit.export import export_design_file, load_design

    path = export_design_file(args.design, args.target, args.output)
    c, _ = load_design(args.design)
    print(f"wrote {path} ({c.TYPE} controller, {c.vector().size} parameters, "
          f"target {args.target})")
    return 0
