"""``python -m labkit export DESIGN.json --target arduino --fixed-point -o FILE.h`` (issue 13):
the Q15 header of labkit.fixedpoint, and the refusals (quantisation, target, no plant)."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest

from labkit import controllers as lc
from labkit import export as lx
from labkit.design import pid_controller
from labkit.fixedpoint import to_fixed

PLANT = ([1.2592], [0.21, 1.0])  # seed 001, example 4.1


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "labkit", "export", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


def _pid(tmp_path):
    c = pid_controller(Kp=0.3335, Ti=0.21, Td=0.0, N=10, Ts=1e-3, umin=0.0, umax=5.0,
                       aw="conditional")
    return c, lx.save_design(c, tmp_path / "pid.json", plant=PLANT)


def test_fixed_point_header_holds_the_q15_words(tmp_path):
    c, js = _pid(tmp_path)
    out = tmp_path / "q15.h"
    res = _cli(js, "--target", "arduino", "--fixed-point", "-o", out)
    assert res.returncode == 0, res.stderr
    text = out.read_text()
    words = [int(w) for w in re.search(r"LK_Q15_PARAMS\[\d+\] LK_PROGMEM = \{([^}]*)\}", text)
             .group(1).split(",")]
    assert words == list(to_fixed(c).words)
    assert "#define LK_Q15_RATE_HZ 1000" in text and "stays within" in text


def test_fixed_point_header_compiles(tmp_path):
    _, js = _pid(tmp_path)
    out = lx.export_fixed_design_file(js, "arduino", tmp_path / "q15.h")
    src = tmp_path / "use.c"
    src.write_text(f'#include "{out}"\nint n(void) {{ return LK_Q15_PARAMS[0] + '
                   'LK_Q15_NPARAMS + LK_Q15_TYPE; }\n')
    res = subprocess.run(["gcc", "-std=c99", "-Wall", "-Werror", "-Wno-unused-const-variable",
                          "-c", str(src), "-o", str(tmp_path / "use.o")],
                         capture_output=True, text=True)
    assert res.returncode == 0, res.stderr


def test_refused_design_exits_2_with_the_reason_and_keeps_the_old_header(tmp_path):
    # an 6-fold pole of S at 0.8 in direct form: fine in float32, broken by Q15 words
    R = np.array([1e-4])
    c = lc.RST.from_polys(R, np.poly([0.8] * 6), [R.sum()], umin=0.0, umax=5.0, Ts=1e-3)
    js = lx.save_design(c, tmp_path / "rst.json", plant=PLANT)
    lx.export_design_file(js, "arduino", tmp_path / "float.h")      # the float path takes it
    out = tmp_path / "q15.h"
    out.write_text("previous\n")
    res = _cli(js, "--target", "arduino", "--fixed-point", "-o", out)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr
    assert "refused for 16-bit fixed point" in lines[0] and "rst.json" in lines[0]
    assert out.read_text() == "previous\n"


@pytest.mark.parametrize("case", ["f28335", "no plant"])
def test_fixed_point_refusals(tmp_path, case):
    c, js = _pid(tmp_path)
    target = "arduino"
    if case == "f28335":
        target = "f28335"
    else:
        js = lx.save_design(c, tmp_path / "noplant.json")
    res = _cli(js, "--target", target, "--fixed-point", "-o", tmp_path / "q.h")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1
    assert ("F28335" in res.stderr) if case == "f28335" else ('"plant"' in res.stderr)
    assert not (tmp_path / "q.h").exists()
