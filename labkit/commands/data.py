"""``python -m labkit data regenerate``: rebuild everything in data/ from the virtual benches."""

from __future__ import annotations

import argparse

from labkit.datagen import DEFAULT_SEED, GENERATORS, regenerate
from labkit.io.paths import data_dir
from labkit.i18n import N_, _

HELP = N_("regenerate the shipped data/ from the seeded virtual benches")

__all__ = ["DEFAULT_SEED", "GENERATORS", "generate_samples", "register", "run"]


#: The sample design's pole: seed 000's design point (zeta 0.625736, wn 209.409 rad/s, section
#: 2.5.2, recomputed in docs/errata.md), Ts = 1 ms (section 2.5.1).
SAMPLE_ZETA, SAMPLE_WN, SAMPLE_TS = 0.625736, 209.409, 1e-3


def generate_samples(outdir, seed: int) -> list:
    """Write ``outdir/samples/DESIGN.json`` and ``MODEL.json``, the files the README's
    command-line examples use:

    - DESIGN.json: the chapter-4 lead-lag of seed 000 (eqs 16-20: C(z) cancelling the
      Sallen-Key pole pair of the ZOH plant, eq 13 = 15, Ts = 1 ms), as the F28335's SOS
      controller, saved by :func:`labkit.export.save_design`;
    - MODEL.json: seed 003's nominal heater model 6/(189 s + 1) (section II; the dead time
      is what ``labkit diagnose`` is asked to find) from u0 = 0 V at the thermal bench's ambient
      temperature, in the format of ``python -m labkit diagnose --model``.

    Neither depends on ``seed`` except through the thermal bench's ambient."""
    import json
    from pathlib import Path

    import control as ct
    import numpy as np

    from labkit import export, specs
    from labkit.boards import F28335
    from labkit.controllers import SOS
    from labkit.design.leadlag import leadlag_cancel
    from labkit.handouts import SEED000_EQ13, SEED003_THERMAL
    from labkit.virtual.thermal import ThermalPlant

    folder = Path(outdir) / "samples"
    folder.mkdir(parents=True, exist_ok=True)
    G = SEED000_EQ13.tf(name="G")
    wd = specs.damped_frequency(SAMPLE_ZETA, SAMPLE_WN)
    p = np.exp(SAMPLE_TS * complex(-SAMPLE_ZETA * SAMPLE_WN, wd))
    d = leadlag_cancel(ct.c2d(G, SAMPLE_TS, "zoh"), p)
    sos = SOS.from_tf(d.C, umin=F28335.u_min, umax=F28335.u_max, Ts=SAMPLE_TS)
    design = export.save_design(
        sos, folder / "DESIGN.json", plant=G,
        notes=f"seed 000 chapter 4: lead-lag by cancellation (eqs 16-20), pole {p:.6f}, "
              f"K = {d.K:.6f}, beta = {d.beta:.7f}; written by 'python -m labkit data "
              f"regenerate --only samples'")
    plant = ThermalPlant(seed=int(seed))
    model = {"num": [float(v) for v in SEED003_THERMAL.num],
             "den": [float(v) for v in SEED003_THERMAL.den],
             "u0": 0.0, "y0": float(plant.ambient), "name": "G_seed003"}
    model_path = folder / "MODEL.json"
    model_path.write_text(json.dumps(model, indent=1) + "\n", encoding="utf-8")
    return [design, model_path]


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("action", choices=["regenerate", "list"])
    p.add_argument("--only", choices=sorted(GENERATORS), action="append",
                   help=_("regenerate only this part (repeatable)"))
    p.add_argument("--seed", type=int, default=DEFAULT_SEED)
    p.add_argument("--out", default=None, help=_("output folder (default: the project's data/)"))


def run(args) -> int:
    from pathlib import Path

    out = Path(args.out) if args.out else data_dir()
    names = args.only or sorted(GENERATORS)
    if args.action == "list":
        for name in names:
            print(f"{name}: {GENERATORS[name]}")
        return 0
    for name, path in regenerate(out, args.seed, names):
        print(_(
                "{name}: wrote {Path_path_relative_to_out}").format(
                name=name, Path_path_relative_to_out=Path(path).relative_to(out)))
    return 0
