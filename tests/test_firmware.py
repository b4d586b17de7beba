"""``make -C firmware test``: host tests of the C core (bit-exact golden vectors exported by
labkit), the Arduino ELF/HEX and its size, the F28335 control path on the host, and the real
AVR ELF in simavr. Its last line must be ``N passed, 0 failed`` with N > 0."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

FIRMWARE = Path(__file__).resolve().parent.parent / "firmware"
TOOLS = ("make", "gcc", "avr-gcc", "avr-size", "simavr")


def need_tools():
    missing = [t for t in TOOLS if shutil.which(t) is None]
    if missing:
        msg = f"firmware tools missing: {', '.join(missing)}"
        if os.environ.get("CI"):
            pytest.fail(msg + " (CI installs them: .ci/run)")
        pytest.skip(msg)


def test_make_firmware_test():
    need_tools()
    proc = subprocess.run(["make", "-C", str(FIRMWARE), "test", f"PYTHON={sys.executable}"],
                          capture_output=True, text=True, timeout=600)
    # make's own "make: Leaving directory" (printed by -C after the recipe) is not the test's
    lines = [ln for ln in proc.stdout.splitlines()
             if ln.strip() and not re.match(r"make(\[\d+\])?: (Entering|Leaving) directory", ln)]
    assert lines, proc.stderr[-3000:]
    m = re.fullmatch(r"(\d+) passed, (\d+) failed", lines[-1])
    assert m, f"last line {lines[-1]!r}\n" + "\n".join(lines[-40:]) + proc.stderr[-2000:]
    failures = [ln for ln in lines if "FAIL" in ln]
    assert int(m.group(2)) == 0, "\n".join(failures[:40])
    assert int(m.group(1)) > 100
    assert proc.returncode == 0
    out = proc.stdout
    # the golden vectors of every controller type were replayed bit for bit
    for name in ("pid_cond", "pid_back", "sos_leadlag", "rst_sk", "ss_motor"):
        assert re.search(rf"golden {name}\s+32 samples bit-exact: yes", out), name
    # 10 s at 1 kHz in simavr without a lost frame, within the cycle budget
    assert "METRIC stream_loss_frames 0 frames" in out
    cycles = {k: float(v) for k, v in re.findall(r"METRIC avr_cycles_(\w+) (\S+) cycles", out)}
    assert {"pid", "sos2", "rst4", "ss_observer", "rst8_max", "ss4_max"} <= set(cycles)
    assert all(0 < c < 16000 for c in cycles.values()), cycles
