"""``make -C firmware test``: host tests of the C core (bit-exact golden vectors exported by
labkit), the Arduino ELF/HEX and its size, the F28335 control path on the host, and the real
AVR ELF in simavr. Its last line must be ``N passed, 0 failed`` with N > 0."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from needs import need_tools as need

FIRMWARE = Path(__file__).resolve().parent.parent / "firmware"
TOOLS = ("make", "gcc", "avr-gcc", "avr-size", "simavr")


def need_tools():
    need(*TOOLS)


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
    # protocol 2: every single-bit flip of the command lines refused (host and simavr)
    m = re.search(r"bit flips: (\d+) single-bit flips .*: (\d+) refused, (\d+) committed "
                  r"exactly, (\d+) wrong", out)
    assert m and int(m.group(4)) == 0 and int(m.group(2)) + int(m.group(3)) == int(m.group(1))
    assert re.search(r"\[simavr\] ok +\d+ of \d+ single-bit flips of a P line refused", out)
    # the core's host tests ran under ASan + UBSan, and the bounded parser fuzz with them
    assert re.search(r"\[fuzz\] fuzz: 1000000 lines \(seed 1\).*0 sanitizer findings", out)
    assert "[skip]" not in out                      # everything was there: nothing skipped
    # the F28335 timer follows the header's rate; a header for another rate stops the build
    assert "f28335 host at 20000 Hz: timer period 7499" in out
    assert "[rate] f28335: a 20 kHz header on a 1 kHz board stops the build" in out
    assert "[rate] avr: a 20 kHz header on a 1 kHz board stops the build" in out


def _make_arduino(params: str, build: Path):
    root = FIRMWARE.parent
    env = {**os.environ, "PWD": str(root)}           # as a shell started in the repository
    return subprocess.run(["make", "-C", "firmware", "arduino", f"PARAMS={params}",
                           f"B={build}"], cwd=root, env=env, capture_output=True, text=True,
                          timeout=300)


def test_make_arduino_with_params_builds_that_header(tmp_path):
    """``make -C firmware arduino PARAMS=FILE.h`` (a path relative to where make starts):
    the sketch built with that header, which the ELF then carries."""
    need_tools()
    proc = _make_arduino("firmware/tests/golden/sos_leadlag.h", tmp_path / "b")
    assert proc.returncode == 0, proc.stderr[-3000:]
    elf = tmp_path / "b" / "avr" / "labkit_fw.elf"
    assert elf.is_file() and (tmp_path / "b" / "avr" / "labkit_fw.hex").is_file()
    # the header's controller type is the one compiled in (SOS = 2 in the defaults struct):
    # the build used it, not the sketch's PID header
    syms = subprocess.run(["avr-nm", "-S", str(elf)], capture_output=True, text=True).stdout
    sizes = {ln.split()[-1]: int(ln.split()[1], 16) for ln in syms.splitlines()
             if len(ln.split()) == 4}
    header = (FIRMWARE / "tests" / "golden" / "sos_leadlag.h").read_text()
    n = int(re.search(r"#define LK_PARAMS_N (\d+)", header).group(1))
    assert sizes.get("_ZL9LK_PARAMS", sizes.get("LK_PARAMS")) == 4 * n, sizes


def test_make_arduino_refuses_a_header_exported_for_another_rate(tmp_path):
    need_tools()
    header = FIRMWARE / "tests" / "golden" / "rst_sk.h"
    assert "#define LK_RATE_HZ 20000" in header.read_text()      # labkit exported it at 20 kHz
    proc = _make_arduino(str(header), tmp_path / "b")
    assert proc.returncode != 0
    err = proc.stderr
    assert "#error" in err and "LK_RATE_HZ" in err
    assert "LK_RATE_HZ = 20000 Hz" in err and "runs at 1000 Hz" in err   # both rates named
    assert not (tmp_path / "b" / "avr" / "labkit_fw.elf").exists()
    proc = _make_arduino("no/such/header.h", tmp_path / "c")
    assert proc.returncode != 0 and "PARAMS=no/such/header.h: no such header" in proc.stderr


def test_make_firmware_test_without_the_avr_toolchain(tmp_path):
    """Issue 16: without avr-gcc (here: AVRCC pointing nowhere) and simavr, ``make test``
    still builds and runs the host tests, names what it skipped with the Debian packages
    that bring it and ends with its "N passed, 0 failed" line; under CI a skip fails."""
    need("make", "gcc")
    args = ["make", "-s", "-C", str(FIRMWARE), "test", f"PYTHON={sys.executable}",
            "AVRCC=/nonexistent/avr-gcc", "HAVE_SIMAVR=", f"B={tmp_path / 'b'}",
            "FUZZ_LINES=20000"]
    env = {k: v for k, v in os.environ.items() if k != "CI"}
    proc = subprocess.run(args, capture_output=True, text=True, timeout=600, env=env)
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    m = re.fullmatch(r"(\d+) passed, 0 failed", lines[-1])
    assert m and int(m.group(1)) > 100, lines[-1]
    out = proc.stdout
    assert "apt-get install gcc-avr avr-libc binutils-avr" in out
    assert "apt-get install simavr libsimavr-dev libelf-dev" in out
    assert "[skip] skipped: AVR ELF (size, rate check); simavr runs" in out
    assert "core: " in out and "[fuzz] fuzz: 20000 lines" in out and "[f28335]" in out
    assert "[simavr]" not in out and "[size]" not in out
    proc = subprocess.run(args, capture_output=True, text=True, timeout=600,
                          env={**env, "CI": "1"})
    assert proc.returncode != 0
    assert "(CI is set: a skip is a failure)" in proc.stdout
    assert re.search(r"\d+ passed, [1-9]\d* failed$", proc.stdout.strip())
