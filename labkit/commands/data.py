"""``python -m labkit data regenerate``: rebuild everything in data/ from the virtual benches."""

from __future__ import annotations

import argparse
import importlib

from labkit import LabkitError
from labkit.io.paths import data_dir

HELP = "regenerate the shipped data/ from the seeded virtual benches"

#: Each generator is ``generate_data(outdir: Path, seed: int) -> list[Path]`` and writes only
#: inside ``outdir / <its subfolder>``. Order does not matter.
GENERATORS = {
    "ch1": "labkit.virtual.circuit:generate_data",
    "thermal": "labkit.virtual.thermal:generate_data",
    "motor": "labkit.virtual.motor:generate_data",
    "boards": "labkit.boardfiles:generate_data",
}

DEFAULT_SEED = 2019


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("action", choices=["regenerate", "list"])
    p.add_argument("--only", choices=sorted(GENERATORS), action="append",
                   help="regenerate only this part (repeatable)")
    p.add_argument("--seed", type=int, default=DEFAULT_SEED)
    p.add_argument("--out", default=None, help="output folder (default: the project's data/)")


def _load(spec: str):
    modname, func = spec.split(":")
    return getattr(importlib.import_module(modname), func)


def run(args) -> int:
    from pathlib import Path

    out = Path(args.out) if args.out else data_dir()
    names = args.only or sorted(GENERATORS)
    if args.action == "list":
        for name in names:
            print(f"{name}: {GENERATORS[name]}")
        return 0
    out.mkdir(parents=True, exist_ok=True)
    for name in names:
        try:
            gen = _load(GENERATORS[name])
        except (ImportError, AttributeError) as exc:
            raise LabkitError(f"data generator {name!r} is not available: {exc}") from exc
        written = gen(out, args.seed)
        for path in written:
            print(f"{name}: wrote {Path(path).relative_to(out)}")
    return 0
