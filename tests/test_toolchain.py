"""Missing system tools are a clear answer: the tool, what it is for, its Debian packages;
``bench --only firmware`` without them exits 2 with that one line; ``doctor`` lists them."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from labkit import toolchain
from labkit.commands import doctor


def test_missing_tools_name_their_debian_packages(monkeypatch):
    monkeypatch.setenv("PATH", "")
    assert toolchain.missing(["make", "avr-gcc"]) == ["make", "avr-gcc"]
    with pytest.raises(toolchain.ToolMissingError) as exc:
        toolchain.require(toolchain.FIRMWARE, "the firmware benchmarks")
    msg = str(exc.value)
    assert "avr-gcc" in msg and "gcc-avr avr-libc binutils-avr" in msg and "libsimavr-dev" in msg
    assert msg.count("binutils-avr") == 1                 # each package once
    with pytest.raises(ValueError, match="unknown tools"):
        toolchain.missing(["avrdude-9"])


def test_bench_without_the_avr_tool_chain_exits_2_with_one_line(tmp_path):
    env = dict(os.environ, PATH=str(tmp_path))           # no make, gcc, avr-gcc, simavr
    p = subprocess.run([sys.executable, "-m", "labkit", "bench", "--only", "firmware"],
                       capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in p.stderr
    assert "avr-gcc" in lines[0] and "sudo apt-get install" in lines[0] and "gcc-avr" in lines[0]
    assert '"skipped"' in p.stdout


def test_doctor_lists_every_tool_and_compares_with_the_pins(capsys, monkeypatch, tmp_path):
    rep = doctor._Report()
    monkeypatch.setenv("PATH", str(tmp_path))
    doctor.check_tools(rep)
    out = capsys.readouterr().out
    for tool, (_what, pkgs) in toolchain.TOOLS.items():
        assert f"{tool} not found" in out and pkgs.split()[0] in out, tool
    assert rep.failures == 0 and rep.warnings == len(toolchain.TOOLS)   # optional parts
    lock = tmp_path / "environment.txt"
    lock.write_text("-e .\nnumpy==0.0.1\n    # via labkit\n"
                    "pywin32==1 ; sys_platform == 'nowhere'\nnot-a-package-xyz==1.0\n")
    assert doctor.pins(lock) == {"numpy": "0.0.1", "not-a-package-xyz": "1.0"}
    rep = doctor._Report()
    doctor.check_pins(rep, lock)
    out = capsys.readouterr().out
    assert "not the pinned environment" in out and "(pinned 0.0.1)" in out
    assert "not-a-package-xyz" in out and "pip install -r environment.txt" in out
    assert rep.warnings == 1 and rep.failures == 0
