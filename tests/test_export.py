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


def _period(c, Ts=1e-3):
    """The controller with its period (the design functions of labkit set it)."""
    c.Ts = Ts
    return c


def _designs():
    return {k: _period(c) for k, c in _raw_designs().items()}


def _raw_designs():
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
    text = export.header(c, target="arduino", plant_check=False)
    assert text == export.header(_period(c.copy()), target="arduino",
                                 plant_check=False)                    # same bytes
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
    a = export.header(c, target="arduino", plant=PLANT)
    f = export.header(c, target="f28335", plant=PLANT)
    assert "#define LK_TARGET_ARDUINO 1" in a and "#define LK_TARGET_F28335 1" in f
    ga, gf = _arrays(a)["LK_GOLDEN_R"], _arrays(f)["LK_GOLDEN_R"]
    assert max(float(x[:-1]) for x in gf) <= 3.0 < max(float(x[:-1]) for x in ga) + 3.0
    assert _arrays(a)["LK_PARAMS"] == _arrays(f)["LK_PARAMS"]
    with pytest.raises(ExportError, match="unknown target"):
        export.header(c, target="esp32")


def test_comment_block_states_plant_ts_poles_design():
    text = export.header(_pi(), plant=PLANT, notes="cancellation PI")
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
    p = _period(PID(0.5 + 1e-9, 0.0, 0.0, 0.0, 0.0, -10.0, 10.0, 0))
    plant = {"num": [1.0], "den": [1.0, -1.5], "dt": 1e-3}
    with pytest.raises(ExportError, match="rounding the coefficients to float32 breaks"):
        export.header(p, plant=plant)
    with pytest.raises(ExportError, match="unstable"):
        export.header(_period(PID(0.4, 0, 0, 0, 0, -10, 10, 0)), plant=plant)
    export.header(_period(PID(0.6, 0, 0, 0, 0, -10, 10, 0)), plant=plant)  # pole 0.9: ok


def test_refuses_ss_with_unstable_loop():
    c = SS([[0.9, 0.1], [0.0, 0.8]], [0.0, 0.1], [1.0, 0.0], [-5.0, 0.0], 0.01, [0.5, 0.3],
           0.0, 5.0)                                     # observer fine, feedback not
    with pytest.raises(ExportError, match="closed loop"):
        export.header(_period(c), plant_check=False)


def test_header_compiles_as_c99(tmp_path):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not installed")
    for ctype, c in _designs().items():
        export.write_header(c, tmp_path / "labkit_params.h", plant_check=False)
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
    js = export.save_design(c, tmp_path / "D.json", plant=ct.tf(*PLANT, name="G"))
    out = tmp_path / "f.h"
    assert cli.main(["export", str(js), "--target", "f28335", "-o", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    expect = export.header(c, target="f28335", plant=PLANT, name="f.h")
    assert out.read_text() == expect
    (tmp_path / "broken.json").write_text("{nope")
    assert cli.main(["export", str(tmp_path / "broken.json"), "--target", "arduino",
                     "-o", str(out)]) == 2
    assert "not a JSON design file" in capsys.readouterr().err
    # -o a folder, or a path under a file: a clear error naming it, no traceback
    assert cli.main(["export", str(js), "--target", "arduino", "-o", str(tmp_path)]) == 2
    assert f"output {tmp_path} is a folder" in capsys.readouterr().err
    assert cli.main(["export", str(js), "--target", "arduino",
                     "-o", str(out / "x.h")]) == 2
    assert f"cannot write the header {out / 'x.h'}" in capsys.readouterr().err
    with pytest.raises(export.ExportError, match="is a folder"):
        export.save_design(c, tmp_path)


def test_refuses_a_period_other_than_the_designed_one(tmp_path, capsys):
    c = _pi()                                   # designed with Ts = 1 ms
    assert c.Ts == c.design["Ts"] == 1e-3
    c.Ts = 2e-3                                 # a period that is not the design's
    with pytest.raises(ExportError, match=r"design\['Ts'\] = 0.001 s"):
        export.header(c, target="arduino", plant=PLANT)
    with pytest.raises(ExportError, match="redesign at one period"):
        export.save_design(c, tmp_path / "x.json", plant=PLANT)
    # a DESIGN.json whose Ts was edited by hand is refused by the CLI, exit 2
    js = export.save_design(_pi(), tmp_path / "pi.json", plant=PLANT)
    d = json.loads(js.read_text())
    d["Ts"] = 2e-3
    js.write_text(json.dumps(d))
    assert cli.main(["export", str(js), "--target", "arduino", "-o",
                     str(tmp_path / "pi.h")]) == 2
    assert "computed for a sampling period design['Ts'] = 0.001 s" in capsys.readouterr().err
    assert not (tmp_path / "pi.h").exists()


# ------------------------------------------------------------------ safe export (issue 12) --

def test_header_takes_no_period_argument():
    import inspect

    for fn in (export.header, export.save_design, export.design_dict, export.check_export):
        assert "Ts" not in inspect.signature(fn).parameters, fn.__name__
    c = _pi()
    with pytest.raises(TypeError):
        export.header(c, plant=PLANT, Ts=1e-3)
    bare = PID(0.5, 0, 0, 0, 0, -1, 1, 0)                # no Ts, no design record
    with pytest.raises(ExportError, match="no sampling period"):
        export.header(bare, plant_check=False)


@pytest.mark.parametrize("Ts, msg", [
    (2.0, "outside what the arduino firmware runs: 1 Hz .. 4000 Hz"),
    (1 / 7, "not a whole number of arduino timer ticks"),     # 62500 / 7 below 31 Hz
    (1e-9, "outside"), (1e-4, "outside"),
    (1 / 300, "not a whole number of arduino timer ticks"),
    (0.0015, "whole number of Hz"),
])
def test_refuses_periods_the_target_cannot_run(Ts, msg):
    c = _period(PID(0.5, 0, 0, 0, 0, -1, 1, 0), Ts)
    with pytest.raises(ExportError, match=msg):
        export.header(c, target="arduino", plant_check=False)


def test_period_range_per_target():
    assert "#define LK_RATE_HZ 1\n" in export.header(             # seed 003: 1 Hz, 62500 ticks
        _period(PID(0.5, 0, 0, 0, 0, -1, 1, 0), 1.0), target="arduino", plant_check=False)
    assert "#define LK_RATE_HZ 50\n" in export.header(
        _period(PID(0.5, 0, 0, 0, 0, -1, 1, 0), 0.02), target="arduino", plant_check=False)
    f = export.header(_period(PID(0.5, 0, 0, 0, 0, -1, 1, 0), 50e-6), target="f28335",
                      plant_check=False)                   # seed 002 eq. 6: 20 kSPS
    assert "#define LK_RATE_HZ 20000\n" in f
    with pytest.raises(ExportError, match="outside what the arduino firmware runs"):
        export.header(_period(PID(0.5, 0, 0, 0, 0, -1, 1, 0), 50e-6), target="arduino",
                      plant_check=False)
    with pytest.raises(ExportError, match="1 Hz .. 20000 Hz"):
        export.header(_period(PID(0.5, 0, 0, 0, 0, -1, 1, 0), 2.0), target="f28335",
                      plant_check=False)


def test_export_without_plant_is_refused_unless_asked(tmp_path, capsys):
    c = _pi()
    with pytest.raises(ExportError, match="no plant given.*--no-plant-check"):
        export.header(c)
    js = export.save_design(c, tmp_path / "D.json")             # plant null
    assert json.loads(js.read_text())["plant"] is None
    out = tmp_path / "p.h"
    assert cli.main(["export", str(js), "--target", "arduino", "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no plant given" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()
    assert cli.main(["export", str(js), "--target", "arduino", "-o", str(out),
                     "--no-plant-check"]) == 0
    assert "closed loop NOT checked" in capsys.readouterr().out
    assert "plant:      (not given" in out.read_text()


def test_unstable_gain_without_plant_is_caught_with_it(tmp_path):
    hot = pid_controller(1e4, 0.21, 0.0, 10.0, 1e-3, umin=0.0, umax=5.0)
    with pytest.raises(ExportError, match="unstable"):
        export.header(hot, plant=PLANT)
    export.header(hot, plant_check=False)             # only when asked for


BAD_PLANTS = {
    "nan": ({"num": [float("nan")], "den": [1, 1]}, "not a finite number"),
    "inf": ({"num": [1], "den": [float("inf"), 1]}, "not a finite number"),
    "string": ({"num": ["1"], "den": [1, 1]}, "'1' is not a number"),
    "bool": ({"num": [True], "den": [1, 1]}, "True is not a number"),
    "nested": ({"num": [[1]], "den": [1, 1]}, "is not a number"),
    "zero_den": ({"num": [1], "den": [0, 0]}, "denominator is zero"),
    "zero_num": ({"num": [0.0], "den": [1, 1]}, "numerator is zero"),
    "improper": ({"num": [1, 2, 3], "den": [1, 1]}, "improper"),
    "empty": ({"num": [], "den": [1, 1]}, "non-empty list"),
    "no_den": ({"num": [1]}, "needs 'num' and 'den'"),
    "bad_dt": ({"num": [1], "den": [1, 1], "dt": -1}, "plant dt"),
    "dt_string": ({"num": [1], "den": [1, 1], "dt": "1ms"}, "plant dt"),
    "huge": ({"num": [1e300], "den": [1, 1]}, "magnitude"),
    "long": ({"num": [1], "den": [1.0] * 40}, "at most 13"),
    "name": ({"num": [1], "den": [1, 1], "name": ["G"]}, "plant name"),
    "list": ([1, 2, 3], "cannot use"),
    "string_plant": ("G", "cannot use"),
}


@pytest.mark.parametrize("case", sorted(BAD_PLANTS))
def test_every_malformed_plant_is_a_clear_error(case, tmp_path):
    plant, msg = BAD_PLANTS[case]
    with pytest.raises(ExportError, match=msg):
        export.header(_pi(), plant=plant)
    js = export.save_design(_pi(), tmp_path / "D.json", plant=PLANT)
    d = json.loads(js.read_text())
    d["plant"] = plant
    js.write_text(json.dumps(d))
    with pytest.raises(ExportError, match=msg + "|NaN is not|Infinity is not|out of range"):
        export.load_design(js)


@pytest.mark.parametrize("edit, msg", [
    (lambda d: d.update(design=[1, 2]), "\"design\" must be an object"),
    (lambda d: d.update(notes=["x"]), "\"notes\" must be a string"),
    (lambda d: d.update(type="PIDX"), "\"type\" must be one of"),
    (lambda d: d.update(type=1), "\"type\" must be one of"),
    (lambda d: d.update(Ts=0), "\"Ts\" must be a period > 0"),
    (lambda d: d.update(Ts="0.001"), "\"Ts\" must be a period > 0"),
    (lambda d: d.update(vector=["a"] * 8), "'a' is not a number"),
    (lambda d: d.update(vector=[0.1] * 3), "vector"),
    (lambda d: d.update(vector64=[0.1] * 3), "vector64"),
    (lambda d: d.update(version=True), "format version"),
    (lambda d: d.pop("Ts"), "missing key 'Ts'"),
])
def test_malformed_design_json_is_a_clear_error(edit, msg, tmp_path):
    js = export.save_design(_pi(), tmp_path / "D.json", plant=PLANT)
    d = json.loads(js.read_text())
    edit(d)
    js.write_text(json.dumps(d))
    with pytest.raises(ExportError, match=msg) as exc:
        export.load_design(js)
    assert str(js) in str(exc.value)


@pytest.mark.parametrize("text, msg", [
    ('{"format": "labkit-design", "Ts": 1e999}', "out of range"),
    ('{"format": "labkit-design", "Ts": NaN}', "NaN is not a number"),
    ('{"format": "labkit-design", "version": ' + "9" * 5000 + "}", "5000 digits"),
    ("[" * 100000 + "]" * 100000, "nested 100000 levels"),
    ('{"format": "labkit-design", "format": "x"}', "appears twice"),
])
def test_hostile_json_is_a_clear_error(text, msg, tmp_path):
    js = tmp_path / "D.json"
    js.write_text(text)
    with pytest.raises(ExportError, match=msg):
        export.load_design(js)


def test_failed_export_leaves_the_existing_header(tmp_path, capsys):
    out = tmp_path / "labkit_params.h"
    good = export.write_header(_pi(), out, plant=PLANT)
    before = good.read_bytes()
    hot = pid_controller(1e4, 0.21, 0.0, 10.0, 1e-3, umin=0.0, umax=5.0)
    with pytest.raises(ExportError):
        export.write_header(hot, out, plant=PLANT)
    assert out.read_bytes() == before
    js = export.save_design(_pi(), tmp_path / "D.json", plant=PLANT, notes="caf\u00e9 */ x")
    assert cli.main(["export", str(js), "--target", "arduino", "-o", str(out)]) == 0
    assert "caf<U+00E9> * / x" in out.read_text(encoding="ascii")
    d = json.loads(js.read_text())
    d["plant"]["den"] = [0, 0]
    js.write_text(json.dumps(d))
    kept = out.read_bytes()
    assert cli.main(["export", str(js), "--target", "arduino", "-o", str(out)]) == 2
    assert out.read_bytes() == kept
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []  # no temp left


def test_injection_into_comments_cannot_escape(tmp_path):
    gcc = shutil.which("gcc")
    if gcc is None:
        pytest.skip("gcc not installed")
    c = _pi()
    c.design["x */ int injected = 1; /* y"] = "*/ int injected2 = 2; /*"
    c.design["trigraph"] = "end ??/"
    plant = {"num": [1.2592], "den": [0.21, 1.0], "name": "G*/int g;/*"}
    notes = "line */ int injected3;\n/* nested\n\x1b[31m\x00 tab\t \\\n\u00e9\u2603"
    out = export.write_header(c, tmp_path / "labkit_params.h", plant=plant, notes=notes)
    text = out.read_text(encoding="ascii")
    comment, rest = text.split("\n */\n", 1)
    assert "*/" not in comment and "/*" not in comment[2:] and "??" not in comment
    assert "injected" not in rest
    (tmp_path / "t.c").write_text(
        '#include "labkit_params.h"\nint main(void) { return LK_PARAMS_N != 8; }\n'
        "int injected, injected2, injected3, g;\n")          # would clash if declared above
    subprocess.run([gcc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-o",
                    str(tmp_path / "t"), str(tmp_path / "t.c")], check=True)
    assert subprocess.run([str(tmp_path / "t")]).returncode == 0


def test_loop_poles_are_those_of_python_control_feedback():
    import control as ct

    c = _pi()
    Bz, Az = export._plant_z(export.plant_dict(PLANT), 1e-3)
    ny, dy = C.feedback_polys("PID", c.vector().astype(float))
    expect = np.sort_complex(ct.feedback(ct.tf(Bz, Az, 1e-3), ct.tf(ny, dy, 1e-3)).poles())
    got = np.sort_complex(export.check_export(c, PLANT)["loop_poles"])
    np.testing.assert_allclose(got, expect, rtol=1e-12)
    # the cancellation PI: the plant pole exp(-Ts/tau) and 1 - Kp K Ts / tau
    np.testing.assert_allclose(sorted(abs(got)), sorted([np.exp(-1e-3 / 0.21),
                                                         1 - 0.3335 * 1.2592 * 1e-3 / 0.21]),
                               rtol=1e-4)


def test_non_finite_design_values_are_saved_as_text(tmp_path):
    c = _pi()
    c.design["Ti"] = float("inf")                       # no integral action
    c.design["poles"] = [0.5, float("nan")]
    js = export.save_design(c, tmp_path / "D.json", plant=PLANT)
    d = json.loads(js.read_text())                      # strict JSON: no Infinity/NaN
    assert d["design"]["Ti"] == "inf" and d["design"]["poles"] == [0.5, "nan"]
    back, _ = export.load_design(js)
    assert "Ti = inf" in export.header(back, plant=PLANT)
