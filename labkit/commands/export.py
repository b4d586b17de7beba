"""``python -m labkit export DESIGN.json --target arduino|f28335 -o FILE.h``.

The period is the design's ``Ts`` (no option sets it: discrete coefficients belong to their
period) and must be one the target runs (firmware/EXPORT.md section 1). The closed loop is
checked with the design's ``plant``; a design without one is refused unless
``--no-plant-check``. The header is written atomically: a refused or failed export leaves an
existing FILE.h as it was.
"""

from __future__ import annotations

import argparse
from labkit.i18n import N_, _
from labkit.i18n import _

HELP = N_("write the C header of a saved design (DESIGN.json) for the Arduino or the F28335")


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("design", help=_(
            "DESIGN.json written by labkit.export.save_design (format: firmware/EXPORT.md)"))
    from labkit.export import TARGET_RATES

    rates = "; ".join(f"{k} {lo:g} Hz..{hi:g} Hz" for k, (lo, hi, _unused) in TARGET_RATES.items())
    p.add_argument("--target", choices=list(TARGET_RATES), required=True,
                   help=_(
                           "board to export for; the design's Ts must be one it runs ({rates})").format(
                           rates=rates))
    p.add_argument("-o", "--output", default="labkit_params.h", help=_("header to write"))
    p.add_argument("--fixed-point", action="store_true",
                   help=_(
                           "write the Q15 fixed-point header (firmware/core/lk_q15.h, arduino "
                           "only) instead of the float one; refused, with the reason, when the "
                           "quantised coefficients move a closed-loop pole too far (needs the "
                           "design's plant)"))
    p.add_argument("--no-plant-check", action="store_true",
                   help=_(
                           "export even though DESIGN.json has no plant (the closed loop is then "
                           "not checked)"))


def run(args) -> int:
    from labkit.export import export_design_file, export_fixed_design_file, load_design

    if args.fixed_point:
        path = export_fixed_design_file(args.design, args.target, args.output)
        c, d = load_design(args.design)
        print(_(
                "wrote {path} (Q15 {c_TYPE} controller, target {args_target}, Ts {d_Ts:g} s, "
                "quantisation checked against the closed loop)").format(
                path=path, c_TYPE=c.TYPE, args_target=args.target, d_Ts=d['Ts']))
        return 0

    path = export_design_file(args.design, args.target, args.output,
                              plant_check=not args.no_plant_check)
    c, d = load_design(args.design)
    plant = d.get("plant")
    checked = (_("closed loop NOT checked") if not plant else
               _(
                       "closed loop checked with the plant's dead time of {plant_delay:g} s").format(
                       plant_delay=plant['delay'])
               if plant.get("delay") else _("closed loop checked"))
    print(_(
            "wrote {path} ({c_TYPE} controller, {c_vector_size} parameters, target {args_target}, "
            "Ts {d_Ts:g} s, {checked})").format(
            path=path, c_TYPE=c.TYPE, c_vector_size=c.vector().size, args_target=args.target, d_Ts=d['Ts'], checked=checked))
    return 0
