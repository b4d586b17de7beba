"""The shipped data/ is exactly what the seeded virtual benches regenerate."""

from __future__ import annotations

import subprocess
import sys

from labkit.commands.data import GENERATORS
from labkit.io.paths import data_dir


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
        assert (shipped / rel).read_bytes() == (out / rel).read_bytes(), (
            f"data/{rel} differs from what 'python -m labkit data regenerate' writes")
    # every shipped file (but the README) comes from a generator
    shipped_files = sorted(p.relative_to(shipped) for p in shipped.rglob("*")
                           if p.is_file() and p.name != "README.md")
    assert shipped_files == regenerated
    # each generator's folder is described in data/README.md
    readme = (shipped / "README.md").read_text()
    for name in GENERATORS:
        assert f"{name}/" in readme, f"data/README.md says nothing about data/{name}/"
