"""The shipped board files (``data/boards/*.json``), written by labkit code.

Two kinds, each a :class:`labkit.plant.IdentifiedPlant` saved as JSON:

- the handouts' plants (:mod:`labkit.handouts`), one file per constant
  (``seed000_eq13.json``, ``seed001_motor_first_order.json``, ...);
- the plants identified from the shipped captures with :mod:`labkit.identify` and
  :mod:`labkit.motor_ident`: ``ch1_block1.json`` / ``ch1_block2.json`` / ``ch1_plant.json``
  (``data/ch1``), ``motor_identified.json`` (``data/motor``, with the parameters of (4.18)),
  ``thermal_step.json`` (``data/thermal/step.csv``).

Which board each chapter's ``parameters`` cell names by default: :data:`CHAPTER_DEFAULTS`.
``write_all(folder, data)`` writes them from the captures in ``data``; ``generate_data(outdir,
seed)`` is the ``python -m labkit data regenerate`` generator (it draws the captures with the
benches' own generators in a temporary folder, so it needs no other part written first).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from labkit.i18n import _
from labkit import handouts
from labkit import motor_ident
from labkit.identify import board_from_fit, capture_units, identify_capture
from labkit.io import load
from labkit.io.paths import PROJECT_ROOT, data_dir
from labkit.plant import IdentifiedPlant
from labkit.virtual import circuit, motor, spread, thermal

__all__ = ["BOARDS_DIR", "CHAPTER_DEFAULTS", "identified", "write_all", "generate_data"]

BOARDS_DIR = PROJECT_ROOT / "data" / "boards"

#: the board each chapter designs on unless its ``parameters`` cell names another (chapter 3:
#: the folder of the motor's three records it identifies, its ``records`` parameter)
CHAPTER_DEFAULTS = {
    "02": "data/boards/seed001_motor_first_order.json",
    "03": "data/motor",
    "04": "data/boards/seed000_eq13.json",
    "05": "data/boards/motor_identified.json",
    "06": "data/boards/seed002_sallen_key.json",
}

#: captures identified into board files: file name -> (capture in data/, model, name, target)
CAPTURES = {
    "ch1_block1.json": ("ch1/block1/ALL0000", "first", "G1", "f28335"),
    "ch1_block2.json": ("ch1/block2/ALL0000", "second", "G2", "f28335"),
    "ch1_plant.json": ("ch1/plant/ALL0000", "third", "G", "f28335"),
    "thermal_step.json": ("thermal/step.csv", "fopdt", "G", "arduino-uno"),
}


def identified(capture: str, model: str, name: str = "G", target: str | None = None,
               data=None) -> IdentifiedPlant:
    """Identify ``model`` on one capture (path inside the ``data`` folder, default the
    project's data/) into a board file whose source is ``data/<capture>``."""
    cap = load(Path(data if data is not None else data_dir()) / capture)
    rep, ch, notes = identify_capture(cap, model)
    return board_from_fit(rep, source=f"data/{capture}", name=name, target=target,
                          notes="; ".join(notes), units=capture_units(cap, ch), channel=ch,
                          u1=rep.u1, t0=rep.t0)


def handout_board(key: str, seed: int = spread.DEFAULT_SEED) -> IdentifiedPlant:
    """The handout's plant ``key`` (:data:`labkit.handouts.ALL`) as the unit of ``seed``:
    the handout's constant for the shipped seed, else its gain and time scale moved 5-15 %
    (:mod:`labkit.virtual.spread`), so each class or student designs on a board of their own."""
    plant = handouts.ALL[key]
    k = spread.factors(seed, ("gain", "speed"), key)
    if k["gain"] == k["speed"] == 1.0:
        return plant
    return spread.scaled_plant(plant, k["gain"], k["speed"],
                               _("the unit of seed {seed}: gain x{gain:.4f}, time scale /{speed:.4f}").format(
                                   seed=seed, gain=k["gain"], speed=k["speed"]))


def write_all(folder=BOARDS_DIR, data=None, seed: int = spread.DEFAULT_SEED) -> list[Path]:
    """Write every shipped board file into ``folder`` from the captures in ``data``
    (default: the project's data/), the handouts' plants as the unit of ``seed``
    (:func:`handout_board`); returns the paths."""
    folder = Path(folder)
    data = Path(data if data is not None else data_dir())
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for key in handouts.ALL:
        out.append(handout_board(key, seed).save(folder / f"{key}.json"))
    for fname, (capture, model, name, target) in CAPTURES.items():
        out.append(identified(capture, model, name, target, data).save(folder / fname))
    ident = motor_ident.identify(data / "motor")
    out.append(motor_ident.board(ident, source="data/motor").save(folder /
                                                                  "motor_identified.json"))
    return out


def generate_data(outdir, seed: int) -> list[Path]:
    """The ``data regenerate`` generator: ``outdir/boards/*.json`` from the captures the
    benches draw with ``seed`` (in a temporary folder: the same captures as data/ holds for
    the same seed)."""
    with tempfile.TemporaryDirectory(prefix="labkit-boards-") as tmp:
        for gen in (circuit.generate_data, thermal.generate_data, motor.generate_data):
            gen(tmp, seed)
        return write_all(Path(outdir) / "boards", data=tmp, seed=seed)


if __name__ == "__main__":      # python -m labkit.boardfiles
    for p in write_all():
        print(p)
