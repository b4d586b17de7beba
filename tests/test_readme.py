"""The README's command-line examples run as written, from the repository root."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

#: commands of the README's "Command line" block that read shipped files and write, at most,
#: one output file (the others: doctor probes the machine, data/course/bench rewrite or run long)
RUN = ("metrics", "identify", "export", "diagnose")


def _examples() -> list[list[str]]:
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split("## Command line", 1)[1].split("```bash", 1)[1].split("```", 1)[0]
    out = []
    for line in block.splitlines():
        line = line.split("#", 1)[0].strip()
        if line.startswith("python -m labkit ") and line.split()[3] in RUN:
            out.append(shlex.split(line))
    return out


def test_the_readme_lists_every_file_command():
    assert sorted({argv[3] for argv in _examples()}) == sorted(RUN)


@pytest.mark.parametrize("argv", _examples(), ids=lambda a: a[3])
def test_readme_example_runs_as_written(argv, tmp_path):
    # outputs the example names go to a temporary folder; inputs are the shipped files
    argv = [str(tmp_path / a) if re.fullmatch(r"[\w.]+\.(h|json)", a) and not Path(ROOT, a).exists()
            else a for a in argv]
    for a in argv:
        if a.startswith("data/"):
            assert (ROOT / a).exists(), f"the README names {a}, which is not shipped"
    proc = subprocess.run([sys.executable, *argv[1:]], cwd=ROOT, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip()
