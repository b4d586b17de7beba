"""Everything in data/ regenerated from the seeded virtual benches: the generators and
:func:`regenerate` (``python -m labkit data regenerate``, and ``course release --roster``,
which gives each student a data folder of their own)."""

from __future__ import annotations

import importlib
from pathlib import Path

from labkit import LabkitError
from labkit.virtual.spread import DEFAULT_SEED
from labkit.i18n import _

__all__ = ["DEFAULT_SEED", "GENERATORS", "regenerate"]

#: Each generator is ``generate_data(outdir: Path, seed: int) -> list[Path]`` and writes only
#: inside ``outdir / <its subfolder>``. Order does not matter.
GENERATORS = {
    "ch1": "labkit.virtual.circuit:generate_data",
    "thermal": "labkit.virtual.thermal:generate_data",
    "motor": "labkit.virtual.motor:generate_data",
    "boards": "labkit.boardfiles:generate_data",
    "samples": "labkit.commands.data:generate_samples",
    "bench": "labkit.benchmarks.avr_cycles:generate_data",
}


def _load(spec: str):
    modname, func = spec.split(":")
    try:
        return getattr(importlib.import_module(modname), func)
    except (ImportError, AttributeError) as exc:
        raise LabkitError(_(
                "data generator {spec!r} is not available: {exc}").format(spec=spec, exc=exc)) from exc


def regenerate(out, seed: int = DEFAULT_SEED, names=None) -> list[tuple[str, Path]]:
    """Run the generators ``names`` (default all) into the folder ``out`` with ``seed``;
    returns (generator, path) for every file written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for name in names or sorted(GENERATORS):
        if name not in GENERATORS:
            raise LabkitError(_(
                    "no data generator {name!r} (one of {join_sorted_GENERATORS})").format(
                    name=name, join_sorted_GENERATORS=', '.join(sorted(GENERATORS))))
        written += [(name, Path(p)) for p in _load(GENERATORS[name])(out, int(seed))]
    return written
