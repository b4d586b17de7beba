"""The shipped board files (``data/boards/*.json``), written by labkit code.

Two kinds, each a :class:`labkit.plant.IdentifiedPlant` saved as JSON:

- the handouts' plants (:mod:`labkit.handouts`), one file per constant
  (``seed000_eq13.json``, ``seed001_motor_first_order.json``, ...);
- the plants identified from the shipped captures with :mod:`labkit.identify` and
  :mod:`labkit.motor_ident`: ``ch1_block1.json`` / ``ch1_block2.json`` / ``ch1_plant.json``
  (``data/ch1``), ``motor_identified.json`` (``data/motor``, with the parameters of (4.18)),
  ``thermal_step.json`` (``data/thermal/step.csv``).

Which board each chapter's ``parameters`` cell names by default: :data:`CHAPTER_DEFAULTS`.
``write_all(folder)`` regenerates them (``tests/test_plant.py`` checks the shipped ones are
what it writes).
"""

from __future__ import annotations

from pathlib import Path

from labkit import handouts
from labkit import motor_ident
from labkit.identify import board_from_fit, identify_capture
from labkit.io import load
from labkit.io.paths import PROJECT_ROOT
from labkit.plant import IdentifiedPlant

__all__ = ["BOARDS_DIR", "CHAPTER_DEFAULTS", "identified", "write_all"]

BOARDS_DIR = PROJECT_ROOT / "data" / "boards"

#: the board each chapter designs on unless its ``parameters`` cell names another
CHAPTER_DEFAULTS = {
    "02": "data/boards/seed001_motor_first_order.json",
    "03": "data/boards/motor_identified.json",
    "04": "data/boards/seed000_eq13.json",
    "05": "data/boards/motor_identified.json",
    "06": "data/boards/seed002_sallen_key.json",
}

#: captures identified into board files: file name -> (capture, model, plant name, target)
CAPTURES = {
    "ch1_block1.json": ("data/ch1/block1/ALL0000", "first", "G1", "f28335"),
    "ch1_block2.json": ("data/ch1/block2/ALL0000", "second", "G2", "f28335"),
    "ch1_plant.json": ("data/ch1/plant/ALL0000", "third", "G", "f28335"),
    "thermal_step.json": ("data/thermal/step.csv", "fopdt", "G", "arduino-uno"),
}


def identified(capture: str, model: str, name: str = "G", target: str | None = None,
               root: Path = PROJECT_ROOT) -> IdentifiedPlant:
    """Identify ``model`` on one capture (path relative to ``root``) into a board file."""
    cap = load(Path(root) / capture)
    rep, ch, notes = identify_capture(cap, model)
    return board_from_fit(rep, source=capture, name=name, target=target,
                          notes="; ".join(notes), channel=ch, u1=rep.u1, t0=rep.t0)


def write_all(folder=BOARDS_DIR, root: Path = PROJECT_ROOT) -> list[Path]:
    """Write every shipped board file into ``folder``; returns the paths."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for key, plant in handouts.ALL.items():
        out.append(plant.save(folder / f"{key}.json"))
    for fname, (capture, model, name, target) in CAPTURES.items():
        out.append(identified(capture, model, name, target, root).save(folder / fname))
    ident = motor_ident.identify(Path(root) / "data" / "motor")
    out.append(motor_ident.board(ident, source="data/motor").save(folder /
                                                                  "motor_identified.json"))
    return out


if __name__ == "__main__":      # python -m labkit.boardfiles
    for p in write_all():
        print(p)
