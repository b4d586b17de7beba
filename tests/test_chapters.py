"""Each chapter says what board it needs: a zoo of boards inside and outside each chapter's
class, drawn around the handouts' plants (0.5x-2x of each parameter) with seeds of its own;
outside, :func:`labkit.chapters.require` stops with a message naming the board file, what the
chapter needs and what the board has."""

from __future__ import annotations

import numpy as np
import pytest

from labkit import chapters, handouts
from labkit.plant import IdentifiedPlant, load as load_board

RNG_SEED = 4711


def _first(K, tau):
    return IdentifiedPlant((K,), (tau, 1.0), u0=0.0, y0=0.0, name="G")


def _second(K, wn, zeta):
    return IdentifiedPlant((K * wn**2,), (1.0, 2 * zeta * wn, wn**2), u0=0.0, y0=0.0, name="G")


def _third(K, wn, zeta, p3):
    den = np.polymul([1.0, 2 * zeta * wn, wn**2], [1.0, p3])
    return IdentifiedPlant((K * wn**2 * p3,), tuple(den), u0=0.0, y0=0.0, name="G")


def _zoo():
    rng = np.random.default_rng(RNG_SEED)
    f = lambda: float(np.exp(rng.uniform(np.log(0.55), np.log(1.8))))   # inside 0.5x-2x
    h1 = handouts.SEED001_MOTOR_FIRST_ORDER
    h3 = handouts.SEED000_EQ13
    wn2 = float(np.sqrt(handouts.SEED002_SALLEN_KEY.den[2]))
    inside = {"02": [_first(h1.dc_gain * f(), 0.21 * f()) for _ in range(10)],
              "04": [_third(h3.dc_gain * f(), 108.6 * f(), rng.uniform(0.22, 0.68), 614 * f())
                     for _ in range(10)],
              "06": [_second(handouts.SEED002_SALLEN_KEY.dc_gain * f(), wn2 * f(),
                             rng.uniform(0.08, 0.68)) for _ in range(10)]}
    outside = {"02": [_first(1.26, 0.011), _first(1.26, -0.2), _second(1, 50, 0.5),
                      _first(30.0, 0.21)],
               "04": [_first(1, 0.01), _third(1, 108.6, 0.5, -614), _second(1, 100, 1.5),
                      _third(0.92, 20.0, 0.5, 614), _third(0.92, 108.6, 0.05, 614)],
               "06": [_third(1, 1633, 0.13, 5000), _second(1, 110, 0.4), _second(1, 1633, 2.0),
                      IdentifiedPlant((1.0, 1.0), (1.0, 400.0, 2.6e6), name="G")]}
    return inside, outside


INSIDE, OUTSIDE = _zoo()


@pytest.mark.parametrize("chapter", sorted(INSIDE))
def test_boards_inside_the_class_are_accepted(chapter, tmp_path):
    for i, b in enumerate(INSIDE[chapter]):
        path = b.save(tmp_path / f"in{i}.json")
        assert chapters.require(chapter, path) == load_board(path)


@pytest.mark.parametrize("chapter", sorted(OUTSIDE))
def test_boards_outside_stop_naming_the_file_the_need_and_what_it_has(chapter, tmp_path):
    need = chapters.CLASSES[chapter].needs
    for i, b in enumerate(OUTSIDE[chapter]):
        path = b.save(tmp_path / f"BOARD{i}.json")
        with pytest.raises(chapters.BoardClassError) as exc:
            chapters.require(chapter, path)
        msg = str(exc.value)
        assert msg.startswith(f"{path}: chapter {chapter} ") and need in msg, msg
        assert any(w in msg for w in ("poles", "pole", "order", "outside", "stable")), msg


def test_the_shipped_default_of_each_chapter_is_in_its_class():
    from labkit.boardfiles import CHAPTER_DEFAULTS

    for chapter, rel in CHAPTER_DEFAULTS.items():
        if chapter in chapters.CLASSES:
            chapters.require(chapter, rel)


def test_each_notebooks_parameters_cell_defaults_to_chapter_defaults():
    """One source for a chapter's default board: the notebook's ``parameters`` cell names
    exactly boardfiles.CHAPTER_DEFAULTS (chapter 3 its ``records`` folder)."""
    import json
    import re

    from labkit import boardzoo
    from labkit.boardfiles import CHAPTER_DEFAULTS
    from labkit.io.paths import PROJECT_ROOT

    for chapter, rel in CHAPTER_DEFAULTS.items():
        nb = json.loads((PROJECT_ROOT / "notebooks" / boardzoo.NOTEBOOKS[chapter])
                        .read_text(encoding="utf-8"))
        (cell,) = [c for c in nb["cells"] if "parameters" in c["metadata"].get("tags", [])]
        name = boardzoo.PARAMETER.get(chapter, "board")
        found = re.findall(rf'(?m)^{name} = "([^"]*)"', "".join(cell["source"]))
        assert found == [rel], (chapter, found, rel)


def test_motor_chapters_need_a_motor_board_and_its_records(tmp_path):
    with pytest.raises(chapters.BoardClassError, match="holds no identified motor parameters"):
        chapters.require("05", "data/boards/ch1_plant.json")
    m = load_board("data/boards/motor_identified.json")
    moved = IdentifiedPlant(m.num, m.den, u0=m.u0, y0=m.y0, source=str(tmp_path),
                            model=m.model, name=m.name, extra=m.extra)
    with pytest.raises(chapters.BoardClassError, match="lacks exp41_dc_levels.csv"):
        chapters.require("03", moved.save(tmp_path / "m.json"))
    with pytest.raises(chapters.BoardClassError, match="a folder, not a board file"):
        chapters.require("05", "data/motor")
    assert "real poles -3.2 and -40" == chapters.poles_text([-40.0, -3.2])
    assert "poles -51.7 +/- 89.5j and -120" == chapters.poles_text(
        [-120.0, -51.7 + 89.5j, -51.7 - 89.5j])


def test_a_design_is_written_beside_the_notebook_with_its_commands(tmp_path, monkeypatch):
    from labkit.design import pid_controller

    monkeypatch.chdir(tmp_path)
    c = pid_controller(Kp=0.3335, Ti=0.21, Ts=1e-3)
    lines = chapters.write_design("02", c, handouts.SEED001_MOTOR_FIRST_ORDER, "arduino")
    assert (tmp_path / "my_boards" / "ch02_design.json").is_file()
    assert lines[1] == ("its header:     python -m labkit export my_boards/ch02_design.json "
                        "--target arduino -o labkit_params_ch02.h")
    assert "make -C" in lines[2] and "arduino PARAMS=labkit_params_ch02.h" in lines[2]


def test_every_zoo_path_is_inside_its_folder(tmp_path):
    """A run writes its notebook beside the board: nothing may land beside data/."""
    from labkit.boardzoo import zoo

    for chapter in ("02", "03", "04", "06"):
        root = tmp_path / chapter
        boards = zoo(chapter, root, n=1)
        assert any(b.inside for b in boards) and any(not b.inside for b in boards)
        for b in boards:
            assert b.path.resolve().is_relative_to(root.resolve()), (chapter, b.path)
