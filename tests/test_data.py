"""The shipped data/: what the seeded virtual benches regenerate, the real captures in
data/real with their licences, the samples the README's examples use, and no dependence on a
folder outside the repository."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest
from datafiles import first_difference

from labkit.commands.data import GENERATORS
from labkit.io import load
from labkit.io.paths import DataNotFoundError, PROJECT_ROOT, data_dir, real_data_dir, real_data_path


def test_regenerate_reproduces_shipped_data(tmp_path):
    out = tmp_path / "data"
    proc = subprocess.run([sys.executable, "-m", "labkit", "data", "regenerate", "--out",
                           str(out)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    shipped = data_dir()
    regenerated = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    assert regenerated, "the generators wrote nothing"
    for rel in regenerated:
        assert (shipped / rel).is_file(), f"data/{rel} is generated but not shipped"
        diff = first_difference((shipped / rel).read_bytes(), (out / rel).read_bytes())
        assert diff is None, (
            f"data/{rel} differs from what 'python -m labkit data regenerate' writes: {diff}")
    # every shipped file (but the README) comes from a generator
    # (data/real/ holds the real captures: not generated, checked below)
    shipped_files = sorted(p.relative_to(shipped) for p in shipped.rglob("*")
                           if p.is_file() and p.name != "README.md"
                           and p.relative_to(shipped).parts[0] != "real")
    assert shipped_files == regenerated
    # each generator's folder is described in data/README.md
    readme = (shipped / "README.md").read_text()
    for name in GENERATORS:
        assert f"{name}/" in readme, f"data/README.md says nothing about data/{name}/"


# -- the real captures ---------------------------------------------------------------------------
REAL = PROJECT_ROOT / "data" / "real"


def test_real_captures_are_in_the_repository_with_their_licences(monkeypatch):
    monkeypatch.delenv("LABKIT_REAL_DATA", raising=False)
    assert real_data_dir() == REAL
    gpl = (REAL / "sct2_projeto1" / "LICENSE").read_text(encoding="utf-8")
    assert "GNU GENERAL PUBLIC LICENSE" in gpl and "Version 3" in gpl
    bsd = (REAL / "tclab" / "LICENSE").read_text(encoding="utf-8")
    assert "BSD 3-Clause" in bsd and "Copyright (c) 2024, Alexander Dowling" in bsd
    readme = (REAL / "README.md").read_text(encoding="utf-8")
    for words in ("GNU GPL v3", "BSD 3-Clause", "joaoantoniodcardoso/sct2_projeto1",
                  "Alexander Dowling"):
        assert words in readme, words
    # every capture folder is listed in the README's table, and every listed folder exists
    folders = sorted({p.parent.parent.name for p in (REAL / "sct2_projeto1").rglob("*.CSV")})
    assert folders == ["SCT2_bloco1", "SCT2_bloco2", "SCT_bloco1ord", "SCT_bloco2ord"]
    for name in folders:
        listed = re.search(rf"`{name}/ALL0000-(\d{{4}})`", readme)
        assert listed, f"data/real/README.md does not list {name}"
        last = int(listed.group(1))
        assert sorted(p.name for p in (REAL / "sct2_projeto1" / name).iterdir()) == [
            f"ALL{i:04d}" for i in range(last + 1)], name
    assert len(list(REAL.rglob("*.CSV"))) >= 30
    cap = load(real_data_path("tclab", "tclab_step_test.csv"))
    assert {"T1", "Q1"} <= set(cap.names) and len(cap) > 800


def test_real_data_override_and_missing_paths(monkeypatch, tmp_path):
    monkeypatch.setenv("LABKIT_REAL_DATA", str(tmp_path))
    assert real_data_dir() == tmp_path
    with pytest.raises(DataNotFoundError, match="tclab_step_test.csv does not exist"):
        real_data_path("tclab", "tclab_step_test.csv")
    assert real_data_path("tclab", must_exist=False) == tmp_path / "tclab"
    monkeypatch.setenv("LABKIT_REAL_DATA", str(tmp_path / "nowhere"))
    with pytest.raises(DataNotFoundError, match="LABKIT_REAL_DATA"):
        real_data_dir()
    with pytest.raises(FileNotFoundError):        # also the builtin
        real_data_path("tclab")


def test_nothing_reads_a_folder_outside_the_repository():
    """No code (labkit/, tests/, notebook code cells) points at ../shared any more."""
    needles = ("../shared", "shared/data")
    offenders = []
    for path in list((PROJECT_ROOT / "labkit").rglob("*.py")) + list(
            (PROJECT_ROOT / "tests").rglob("*.py")):
        if path.name == "test_data.py":
            continue
        text = path.read_text(encoding="utf-8")
        offenders += [f"{path.relative_to(PROJECT_ROOT)}: {n}" for n in needles if n in text]
    for nb in sorted((PROJECT_ROOT / "notebooks").glob("*.ipynb")):
        for i, cell in enumerate(json.loads(nb.read_text(encoding="utf-8"))["cells"]):
            if cell["cell_type"] == "code":
                src = "".join(cell["source"])
                offenders += [f"{nb.name} cell {i}: {n}" for n in needles if n in src]
    assert offenders == []


# -- the samples the README's command-line examples use ------------------------------------------
def _labkit(*args, cwd):
    return subprocess.run([sys.executable, "-m", "labkit", *args], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def test_readme_examples_run_on_the_shipped_samples(tmp_path):
    design = data_dir() / "samples" / "DESIGN.json"
    r = _labkit("export", str(design), "--target", "arduino", "-o", str(tmp_path / "p.h"),
                cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "p.h").read_text()
    d = json.loads(design.read_text())
    assert d["type"] == "SOS" and d["Ts"] == 1e-3 and "#define LK_PARAMS_N 9" in text
    r = _labkit("diagnose", str(data_dir() / "thermal" / "step.csv"), "--model",
                str(data_dir() / "samples" / "MODEL.json"), "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["gap_after"] < out["gap_before"] / 5
    # own captures: the output channel (CH1 on the bench's captures, CH2 is the trigger)
    r = _labkit("metrics", str(data_dir() / "ch1" / "plant" / "ALL0000"), "--channel", "CH1",
                "--json", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout)
    assert 1.3 < m["yinf"] < 1.7 and m["rise_time"] > 1e-3        # the 1.0 -> 1.5 V plant step
    r = _labkit("metrics", str(data_dir() / "ch1" / "plant" / "ALL0000"), "--channel", "CH2",
                "--json", cwd=tmp_path)
    trig = json.loads(r.stdout)
    assert trig["rise_time"] < 1e-3        # CH2 is the trigger edge: a step in microseconds
