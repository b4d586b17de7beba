"""labkit.export: reproducible C headers, float32 literals, refusals, DESIGN.json, CLI."""

import json
import re
import shutil
import subprocess

import numpy as np
import pytest

from labkit import cli, export
from labkit import controllers as C
from labkit.controllers import PID, RST, SOS, SS, CoefficientError
from labkit.design import pid_controller
from labkit.export import ExportError

PLANT = ([1.2592], [0.21, 1.0])          # seed 001 first-order motor model
LIT = re.compile(r"-?\d+(\.\d*)?(e[-+]\d+)?f")


def _pi():
    return pid_controller(0.3335, 0.21, 0.0, 10.0, 1e-3, umin=0.0, umax=5.0)


def _designs():
    return {
        "PID": pid_controller(1.0, 0.5, 0.02, 10.0, 1e-3, umin=0.0, umax=5.0,
                              aw="back-calculation", Tt=0.05),
        "SOS": SOS.from_tf(4.148568 * np.real(np.poly([0.942996 + 0.08896j,
                                                       0.942996 - 0.08896j])),
                           np.real(np.poly([1.0, 0.6411941])), umin=0.0, umax=3.0),
        "RST": RST.from_polys([61.996, -122.714, 60.747], [1, -0.5006, -0.4994], [0.029],
                              umin=-5, umax=5),
        "SS": SS.from_design([[0.9, 0.1], [0.0, 0.8]], [0.0, 0.1], [1.0, 0.0], [0.5, 0.2],
                             0.01, [0.5, 0.3]),
    }


def _arrays(text):
    out = {}
    for m in re.finditer(r"static const float (\w+)\[\w+\] LK_PROGMEM = \{([^}]*)\};", text):
        out[m.group(1)] = [t.strip() for t in m.group(2).split(",")]
    return out


def test_c_float_literals():
    assert export.c_float(8) == "8.0f"
    assert export.c_float(0.1) == "0.100000001f"
    assert export.c_float(1e-5) == "9.99999975e-06f"
    assert export.c_float(-0.0) == "-0.0f"
    assert export.c_float(np.float32(-2.5)) == "-2.5f"
    with pytest.raises(ExportError, match="non-finite"):
        export.c_float(float("inf"))


@pytest.mark.parametrize("ctype", ["PID", "SOS", "RST", "SS"])
def test_header_literals_golden_and_reproducible(ctype):
    c = _designs()[ctype]
    text = export.header(c, target="arduino", Ts=1e-3)
    assert text == export.header(c.copy(), target="arduino", Ts=1e-3)  # same bytes
    assert not re.search(r"20\d\d-\d\d|\d\d:\d\d:\d\d", text)          # no timestamps
    arr = _arrays(text)
    assert set(arr) == {"LK_PARAMS", "LK_GOLDEN_R", "LK_GOLDEN_Y", "LK_GOLDEN_U"}
    for name, lits in arr.items():
        assert all(LIT.fullmatch(x) for x in lits), name
        for x in lits:                                    # %.9g of the float32, then 'f'
            body = x[:-1][:-2] if x.endswith(".0f") else x[:-1]
            assert body == f"{float(np.float32(float(body))):.9g}", x
    vals = {k: np.array([np.float32(float(x[:-1])) for x in v], dtype=np.float32)
            for k, v in arr.items()}
    assert np.array_equal(vals["LK_PARAMS"], c.vector())
    assert f"#define LK_PARAMS_N {c.vector().size}\n" in text
    assert f"#define LK_CTRL_TYPE {C.TYPE_CODES[ctype]} " in text
    assert "#define LK_GOLDEN_N 32\n" in text and "#define LK_TS 0.00100000005f\n" in text
    u = C.run(c.copy(), vals["LK_GOLDEN_R"], vals["LK_GOLDEN_Y"])
    assert np.array_equal(u, vals["LK_GOLDEN_U"])          # the replay the firmware does
    assert len(set(vals["LK_GOLDEN_U"].tolist())) > 4      # not a constant vector


def test_targets_differ_only_where_documented():
    c = _pi()
    a = export.header(c, target="arduino", plant=PLANT, Ts=1e-3)
    f = export.header(c, target="f28335", plant=PLANT, Ts=1e-3)
    assert "#define LK_TARGET_ARDUINO 1" in a and "#define LK_TARGET_F28335 1" in f
    ga, gf = _arrays(a)["LK_GOLDEN_R"], _arrays(f)["LK_GOLDEN_R"]
    assert max(float(x[:-1]) for x in gf) <= 3.0 < max(float(x[:-1]) for x in ga) + 3.0
    assert _arrays(a)["LK_PARAMS"] == _arrays(f)["LK_PARAMS"]
    with pytest.raises(ExportError, match="unknown target"):
        export.header(c, target="esp32")


def test_comment_block_states_plant_ts_poles_design():
    text = export.header(_pi(), plant=PLANT, Ts=1e-3, notes="cancellation PI")
    head = text.split("*/")[0]
    assert "plant:      G(s) = (1.2592) / (0.21 s + 1)" in head
    assert "Ts:         0.001 s (1000 Hz)" in head
    assert "Kp = 0.3335" in head and "Ti = 0.21" in head
    assert "controller poles: 1" in head
    # cancellation: closed-loop poles are the plant pole exp(-h/tau) and 1 - Kp K h/tau
    assert f"{np.exp(-1e-3 / 0.21):.6g}" in head
    assert "notes: cancellation PI" in head


def test_refuses_when_float32_rounding_breaks_stability():
    # a section with poles +/- j*sqrt(1 - 1e-9): stable in double, |z| = 1 in float32
    with pytest.raises(CoefficientError, match="rounding the coefficients to float32"):
        SOS(1.0, [[1.0, 0.0, 0.0, 0.0, 1.0 - 1e-9]], -1.0, 1.0)
    with pytest.raises(CoefficientError, match="rounding the coefficients to float32"):
        SS([[1.0 - 1e-9]], [1.0], [1.0], [0.5], 0.1, [0.0], -1.0, 1.0)
    # closed loop with G(z) = 1/(z - 1.5) and P gain 0.5 + 1e-9: pole 1 - 1e-9 in double,
    # exactly 1 once kp is rounded to float32 (0.5)
    p = PID(0.5 + 1e-9, 0.0, 0.0, 0.0, 0.0, -10.0, 10.0, 0)
    plant = {"num": [1.0], "den": [1.0, -1.5], "dt": 1e-3}
    with pytest.raises(ExportError, match="rounding the coefficients to float32 breaks"):
        export.header(p, plant=plant, Ts=1e-3)
    with pytest.raises(ExportError, match="unstable"):
        export.header(PID(0.4, 0, 0, 0, 0, -10, 10, 0), plant=plant, Ts=1e-3)
    export.header(PID(0.6, 0, 0, 0, 0, -10, 10, 0), plant=plant, Ts=1e-3)  # pole 0.9: ok


def test_refuses_ss_with_unstable_loop():
    c = SS([[0.9, 0.1], [0.0, 0.8]], [0.0, 0.1], [1.0, 0.0], [-5.0, 0.0], 0.01, [0.5, 0.3],
           0.0, 5.0)                                     # observer fine, feedback not
    with pytest.raises(ExportError, match="closed loop"):
        export.header(c)


def test_header_compiles_as_c99(tmp_path):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not installed")
    for ctype, c in _designs().items():
        export.write_header(c, tmp_path / "labkit_params.h", Ts=1e-3)
        (tmp_path / "t.c").write_text(
            '#include <stdio.h>\n#include "labkit_params.h"\n'
            "int main(void) { int i; for (i = 0; i < LK_PARAMS_N; i++) "
            'printf("%.9g\\n", (double)LK_PARAMS[i]); return LK_GOLDEN_N != 32; }\n')
        subprocess.run([gcc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-o",
                        str(tmp_path / "t"), str(tmp_path / "t.c")], check=True)
        out = subprocess.run([str(tmp_path / "t")], capture_output=True, text=True, check=True)
        got = np.array([np.float32(float(x)) for x in out.stdout.split()], dtype=np.float32)
        assert np.array_equal(got, c.vector()), ctype


def test_design_json_round_trip(tmp_path):
    c = _pi()
    path = export.save_design(c, tmp_path / "pi.json", plant=PLANT, notes="PI")
    d = json.loads(path.read_text())
    assert d["format"] == "labkit-design" and d["version"] == 1 and d["type"] == "PID"
    assert d["Ts"] == 1e-3 and d["plant"]["num"] == [1.2592] and d["notes"] == "PI"
    assert d["design"]["Kp"] == 0.3335
    back, info = export.load_design(path)
    assert np.array_equal(back.vector(), c.vector())
    assert path.read_bytes() == export.save_design(c, tmp_path / "pi2.json", plant=PLANT,
                                                   notes="PI").read_bytes()
    (tmp_path / "bad.json").write_text('{"format": "something-else"}')
    with pytest.raises(ExportError, match="not a labkit design"):
        export.load_design(tmp_path / "bad.json")
    with pytest.raises(ExportError, match="no such design file"):
        export.load_design(tmp_path / "missing.json")


def test_cli_export(tmp_path, capsys):
    import control as ct

    c = _designs()["SOS"]
    js = export.save_design(c, tmp_path / "D.json", plant=ct.tf(*PLANT, name="G"), Ts=1e-3)
    out = tmp_path / "f.h"
    assert cli.main(["export", str(js), "--target", "f28335", "-o", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    expect = export.header(c, target="f28335", plant=PLANT, Ts=1e-3, name="f.h")
    assert out.read_text() == expect
    (tmp_path / "broken.json").write_text("{nope")
    assert cli.main(["export", str(tmp_path / "broken.json"), "--target", "arduino",
                     "-o", str(out)]) == 1
    assert "not a JSON design file" in capsys.readouterr().err
    # -o a folder, or a path under a file: a clear error naming it, no traceback
    assert cli.main(["export", str(js), "--target", "arduino", "-o", str(tmp_path)]) == 1
    assert f"output {tmp_path} is a folder" in capsys.readouterr().err
    assert cli.main(["export", str(js), "--target", "arduino",
                     "-o", str(out / "x.h")]) == 1
    assert f"cannot write the header {out / 'x.h'}" in capsys.readouterr().err
    with pytest.raises(export.ExportError, match="is a folder"):
        export.save_design(c, tmp_path, Ts=1e-3)


def test_refuses_a_period_other_than_the_designed_one(tmp_path, capsys):
    c = _pi()                                   # designed with Ts = 1 ms
    assert c.Ts == c.design["Ts"] == 1e-3
    with pytest.raises(ExportError, match="Ts = 0.001 s but Ts = 0.002 s"):
        export.header(c, target="arduino", plant=PLANT, Ts=2e-3)
    with pytest.raises(ExportError, match="redesign at the new period"):
        export.save_design(c, tmp_path / "x.json", plant=PLANT, Ts=2e-3)
    # a DESIGN.json whose Ts was edited by hand is refused by the CLI, exit 1
    js = export.save_design(c, tmp_path / "pi.json", plant=PLANT)
    d = json.loads(js.read_text())
    d["Ts"] = 2e-3
    js.write_text(json.dumps(d))
    assert cli.main(["export", str(js), "--target", "arduino", "-o",
                     str(tmp_path / "pi.h")]) == 1
    assert "computed for a sampling period Ts = 0.001 s" in capsys.readouterr().err
    assert not (tmp_path / "pi.h").exists()
