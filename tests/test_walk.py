"""The README's walk, capture -> board file -> chapter 4's design -> header -> firmware, runs as
written: each command of its block, in order, in a folder of its own (the shipped data,
notebooks and firmware linked in), so nothing is written into the checkout but the firmware's
own build folder."""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
from needs import need_tools

ROOT = Path(__file__).resolve().parents[1]


def _walk() -> list[str]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    part = text.split("**From design to header.**", 1)[1]
    block = part.split("```bash", 1)[1].split("```", 1)[0]
    return [ln.strip() for ln in block.splitlines() if ln.strip()]


def test_the_walk_from_a_capture_to_the_firmware_runs_as_written(tmp_path):
    pytest.importorskip("papermill")
    need_tools("make", "avr-gcc")
    for name in ("data", "notebooks", "firmware"):
        (tmp_path / name).symlink_to(ROOT / name)
    env = dict(os.environ, MPLBACKEND="Agg", PWD=str(tmp_path))     # as a shell in that folder
    lines = _walk()
    assert lines[1].split()[:4] == ["python", "-m", "labkit", "identify"]
    for line in lines:
        argv = shlex.split(line)
        if argv[0] == "python":
            argv[0] = sys.executable
        p = subprocess.run(argv, cwd=tmp_path, env=env, capture_output=True, text=True,
                           timeout=900)
        assert p.returncode == 0, f"{line}\n{p.stdout[-1500:]}\n{p.stderr[-3000:]}"
    board = json.loads((tmp_path / "my_boards" / "ch1_plant.json").read_text())
    design = json.loads((tmp_path / "my_boards" / "ch04_design.json").read_text())
    # the design is chapter 4's on the identified board, not on the handout's default
    assert design["plant"] is not None and design["type"] == "SOS"
    assert board["source"].endswith("ALL0000") and board["model"] == "third"
    nb = json.loads((tmp_path / "my_boards" / "ch04.ipynb").read_text())
    shown = "".join("".join(o.get("text", "")) for c in nb["cells"] for o in c.get("outputs", [])
                    if c["cell_type"] == "code")
    assert "my_boards/ch1_plant.json" in "".join("".join(c["source"]) for c in nb["cells"])
    assert "design written: my_boards/ch04_design.json" in shown
    header = (tmp_path / "my_boards" / "labkit_params.h").read_text()
    assert "#define LK_CTRL" in header
    assert (ROOT / "firmware" / "build" / "params" / "labkit_params" / "avr" /
            "labkit_fw.elf").is_file()
