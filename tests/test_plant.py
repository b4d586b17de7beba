"""The board file (labkit.plant): round trip, every malformed file refused with a named error,
the shipped board files are what labkit writes, and identify --save writes one."""

from __future__ import annotations

import json
import subprocess
import sys

import control as ct
import numpy as np
import pytest

from labkit import LabkitError, boardfiles, handouts, motor_ident
from labkit.commands.data import DEFAULT_SEED
from labkit.identify import fit_percent, fit_step, identify_capture, input_step, pick_output
from labkit.io import load
from labkit.io.capture import Capture
from labkit.io.paths import PROJECT_ROOT
from labkit.plant import KEYS, IdentifiedPlant, PlantFileError, load as load_board


def test_round_trip_keeps_every_field(tmp_path):
    p = IdentifiedPlant((2.0, 3.0), (1.0, 4.0, 5.0), delay=0.01, u0=1.0, y0=0.5,
                        source="x.csv", model="second", fit_percent=97.5, residual_rms=0.01,
                        name="Gx", target="f28335", notes="n", extra={"channel": "CH1"})
    f = p.save(tmp_path / "b.json")
    q = load_board(f)
    assert q == p and q.extra == {"channel": "CH1"}
    d = json.loads(f.read_text())
    assert all(k in d for k in KEYS)
    assert np.allclose(ct.tf(q.tf()).num[0][0], [2.0, 3.0])
    assert q.dc_gain == pytest.approx(3.0 / 5.0)
    assert "Gx(s)" in q.summary() and "x.csv" in q.summary()


def test_from_tf_round_trip(tmp_path):
    g = ct.tf([5.0], [0.2, 1.0], name="Gm")
    p = IdentifiedPlant.from_tf(g, source="s")
    assert p.name == "Gm"
    back = load_board(p.save(tmp_path / "g.json")).tf()
    assert np.allclose(back.poles(), g.poles()) and ct.dcgain(back) == pytest.approx(5.0)
    with pytest.raises(PlantFileError, match="continuous"):
        IdentifiedPlant.from_tf(ct.tf([1.0], [1.0, -0.5], 0.1))


GOOD = {"num": [1.0], "den": [1.0, 1.0], "delay": 0.0, "u0": 0.0, "y0": 0.0, "source": "s"}

MALFORMED = [
    ("[1, 2]", "expected a JSON object"),
    ("{", "not a JSON board file"),
    ("\udcff", None),
    ("{\"den\": [1, 1]}", "'num' is missing"),
    ("{\"num\": [1]}", "'den' is missing"),
    (json.dumps({**GOOD, "num": []}), "'num' must be a non-empty list"),
    (json.dumps({**GOOD, "num": "1"}), "'num' must be a non-empty list"),
    (json.dumps({**GOOD, "num": [True]}), "not a finite number"),
    (json.dumps({**GOOD, "num": ["1"]}), "not a finite number"),
    ('{"num": [NaN], "den": [1, 1]}', "NaN is not a number labkit accepts"),
    ('{"num": [1], "den": [1, Infinity]}', "Infinity is not a number labkit accepts"),
    (json.dumps({**GOOD, "num": [0.0]}), "all zeros"),
    (json.dumps({**GOOD, "den": [0.0, 1.0]}), "leading coefficient"),
    (json.dumps({**GOOD, "num": [1.0, 2.0, 3.0]}), "improper"),
    (json.dumps({**GOOD, "delay": -1.0}), "'delay' is -1.0"),
    (json.dumps({**GOOD, "delay": "0"}), "'delay' is '0'"),
    (json.dumps({**GOOD, "u0": [1]}), "'u0'"),
    (json.dumps({**GOOD, "y0": True}), "'y0'"),
    (json.dumps({**GOOD, "source": 3}), "'source' must be a string"),
    (json.dumps({**GOOD, "name": None}), "'name' must be a string"),
    (json.dumps({**GOOD, "target": 1}), "'target' must be a string"),
    (json.dumps({**GOOD, "fit_percent": "97"}), "'fit_percent'"),
    (json.dumps({**GOOD, "residual_rms": -0.1}), "'residual_rms'"),
    ("[" * 100000 + "]" * 100000, "not a JSON board file"),
    ('{"num": [' + "9" * 5000 + '], "den": [1, 1]}', None),
]


@pytest.mark.parametrize("text,match", MALFORMED)
def test_malformed_board_files_are_refused_naming_the_file(tmp_path, text, match):
    f = tmp_path / "bad.json"
    f.write_bytes(text.encode("utf-8", "surrogateescape"))
    with pytest.raises(PlantFileError) as info:
        load_board(f)
    assert str(f) in str(info.value)
    if match:
        assert match in str(info.value)
    assert isinstance(info.value, LabkitError) and isinstance(info.value, ValueError)


def test_missing_big_and_folder_paths(tmp_path):
    with pytest.raises(PlantFileError, match="no such board file"):
        load_board(tmp_path / "none.json")
    with pytest.raises(PlantFileError, match="is a folder"):
        load_board(tmp_path)
    big = tmp_path / "big.json"
    big.write_text(" " * (2 << 20))
    with pytest.raises(PlantFileError, match="more than the 1048576 labkit reads"):
        load_board(big)


def test_save_refuses_what_json_cannot_hold_and_keeps_the_old_file(tmp_path):
    f = handouts.SEED000_EQ12.save(tmp_path / "b.json")
    before = f.read_text()
    bad = IdentifiedPlant((1.0,), (1.0, 1.0), extra={"x": float("inf")})
    with pytest.raises(PlantFileError, match="cannot store"):
        bad.save(f)
    assert f.read_text() == before
    with pytest.raises(PlantFileError, match="cannot write"):
        handouts.SEED000_EQ12.save(tmp_path / "missing" / "b.json")


def test_relative_paths_resolve_from_the_repository_root(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    p = load_board("data/boards/seed000_eq13.json")
    assert p == handouts.SEED000_EQ13


def test_shipped_board_files_are_what_labkit_writes(tmp_path):
    written = boardfiles.write_all(tmp_path)
    assert [p.name for p in boardfiles.generate_data(tmp_path / "gen", DEFAULT_SEED)] == \
        [p.name for p in written]
    shipped = sorted(p.name for p in (PROJECT_ROOT / "data" / "boards").glob("*.json"))
    assert sorted(p.name for p in written) == shipped
    for p in written:
        a = load_board(p)
        b = load_board(PROJECT_ROOT / "data" / "boards" / p.name)
        assert np.allclose(a.num, b.num, rtol=1e-9) and np.allclose(a.den, b.den, rtol=1e-9)
        assert a.source == b.source and a.model == b.model
    for chapter, rel in boardfiles.CHAPTER_DEFAULTS.items():
        if rel.endswith(".json"):           # chapter 3's default is its records folder
            assert load_board(rel).num, chapter


def test_handout_files_equal_the_constants():
    for key, plant in handouts.ALL.items():
        assert load_board(f"data/boards/{key}.json") == plant


def test_motor_board_keeps_the_identified_parameters(tmp_path):
    ident = motor_ident.identify()
    b = load_board(motor_ident.board(ident).save(tmp_path / "m.json"))
    mp = motor_ident.params_from_board(b)
    assert mp.Ra == pytest.approx(ident.params.Ra) and mp.J == pytest.approx(ident.params.J)
    assert ct.dcgain(b.tf()) == pytest.approx(ct.dcgain(mp.speed_model()))
    with pytest.raises(PlantFileError, match="not a motor board file"):
        motor_ident.params_from_board(handouts.SEED000_EQ13)
    bad = IdentifiedPlant(b.num, b.den, extra={"motor": {**b.extra["motor"], "Ra": "x"}})
    with pytest.raises(PlantFileError, match="'Ra'"):
        motor_ident.params_from_board(bad)


# --- identify: the input column, the output channel, fit % in one place ---------------------

def test_thermal_step_gain_from_the_input_column():
    cap = load(PROJECT_ROOT / "data" / "thermal" / "step.csv")
    rep, ch, notes = identify_capture(cap, "fopdt")
    u = cap["u"]
    assert rep.u0 == u[0] and rep.u1 == pytest.approx(np.median(u[u > 0]))
    assert ch == "y" and "input column 'u'" in notes[1]
    # the gain is the final rise over the input step, from the data themselves
    rise = np.mean(cap["y"][-50:]) - np.mean(cap["y"][:1])
    assert rep.params["K"] == pytest.approx(rise / (rep.u1 - rep.u0), rel=0.02)


def test_input_levels_from_a_tuy_table():
    t = np.arange(400) * 0.01
    u = np.where(t >= 1.0, 2.0, 0.0)
    g = ct.tf([1.0], [0.2, 1.0])
    y = np.r_[np.zeros(100), ct.step_response(2.0 * g, t[100:] - 1.0).outputs]
    st = input_step(t, u)
    assert (st.u0, st.u1, st.t0) == (0.0, 2.0, t[100])
    cap = Capture.from_arrays(t, {"u": u, "y": y}, units={"t": "s"})
    rep, _, notes = identify_capture(cap, "first")
    assert rep.params["K"] == pytest.approx(1.0, rel=1e-3)
    assert rep.params["tau"] == pytest.approx(0.2, rel=1e-2)
    # given levels win over the column, and say so
    rep2, _, notes2 = identify_capture(cap, "first", u0=0.0, u1=4.0, t0=1.0)
    assert rep2.params["K"] == pytest.approx(0.5, rel=1e-3) and "levels given" in notes2[1]
    with pytest.raises(LabkitError, match="constant"):
        input_step(t, np.ones_like(t))


def test_output_channel_is_named_and_the_trigger_refused():
    cap = load(PROJECT_ROOT / "data" / "ch1" / "plant" / "ALL0000")
    ch, why = pick_output(cap)
    assert ch == "CH1" and "CH2" in why and "trigger" in why
    with pytest.raises(LabkitError, match="CH2 cannot be the output.*trigger"):
        pick_output(cap, "CH2")
    with pytest.raises(LabkitError, match="no channel 'CH9'"):
        pick_output(cap, "CH9")
    two = Capture.from_arrays(np.arange(50) * 1.0, {"CH3": np.random.default_rng(0).normal(
        size=50), "CH4": np.random.default_rng(1).normal(size=50)})
    with pytest.raises(LabkitError, match="which channel is the output"):
        pick_output(two)
    # a table's coarse output (three ADC codes) is an output, not a trigger
    coarse = Capture.from_arrays(np.arange(50) * 1.0, {"v": np.repeat([0.0, 1.0, 2.0], [10, 10, 30])})
    assert pick_output(coarse, "v")[0] == "v" and pick_output(coarse)[0] == "v"


def test_fit_percent_is_one_definition():
    rng = np.random.default_rng(3)
    y = rng.normal(size=200)
    yh = y + 0.1 * rng.normal(size=200)
    want = 100 * (1 - np.linalg.norm(y - yh) / np.linalg.norm(y - y.mean()))
    assert fit_percent(y, yh) == pytest.approx(want)
    assert motor_ident.fit_percent(y, yh) == fit_percent(y, yh)
    t = np.arange(300) * 1e-3
    yy = 1 + 0.5 * (1 - np.exp(-np.maximum(t - 0.05, 0) / 0.02)) * (t >= 0.05)
    rep = fit_step(t, yy + 1e-3 * rng.normal(size=t.size), "first", 1.0, 1.5, 0.05)
    assert rep.fit_percent == pytest.approx(fit_percent(rep.y, rep.yhat))


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "labkit", *map(str, args)],
                          capture_output=True, text=True, cwd=PROJECT_ROOT, timeout=120)


def test_cli_identify_save_writes_the_board_file(tmp_path):
    out = tmp_path / "BOARD.json"
    p = _cli("identify", "data/thermal/step.csv", "--model", "fopdt", "--save", out, "--json")
    assert p.returncode == 0, p.stderr
    res = json.loads(p.stdout)
    board = load_board(out)
    assert board.num == tuple(res["num"]) and board.den == tuple(res["den"])
    assert board.u0 == res["u0"] == 0.0 and board.source == "data/thermal/step.csv"
    assert board.fit_percent == res["fit_percent"] and board.model == "fopdt"
    assert any("input column 'u'" in n for n in res["used"])
    for k in KEYS + ("model", "fit_percent", "residual_rms"):
        assert k in json.loads(out.read_text())
    p = _cli("identify", "data/ch1/plant/ALL0000", "--model", "third", "--channel", "CH2")
    assert p.returncode != 0 and "Traceback" not in p.stderr and "trigger" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    h = " ".join(_cli("identify", "--help").stdout.split())
    assert "from the input column, else 1.0" in h and "else 1.5" in h
    p = _cli("identify", "data/ch1/plant/ALL0000", "--model", "first", "--t0", "-1e-3")
    assert p.returncode == 0, p.stderr


def test_long_records_are_fitted_fast_and_judged_on_every_sample():

    from labkit.identify import FIT_SAMPLES

    n = 25 * FIT_SAMPLES
    t = np.linspace(-0.01, 0.2, n)
    y = 1 + 0.5 * (1 - np.exp(-np.maximum(t, 0) / 0.02)) * (t >= 0)
    y = y + 1e-3 * np.random.default_rng(0).normal(size=n)
    rep = fit_step(t, y, "first", 1.0, 1.5, 0.0)
    assert rep.params["tau"] == pytest.approx(0.02, rel=1e-3)
    assert rep.yhat.size == n and rep.fit_percent == pytest.approx(fit_percent(y, rep.yhat))


def test_conversion_round_off_is_not_stored():
    """ss2tf of a strictly proper plant leaves a leading numerator coefficient of rounding
    noise (1e-13 beside 1.6e4) whose value, and so the polynomial's length, depends on the
    machine: the board file stores the plant without it."""
    noisy = IdentifiedPlant.without_roundoff([1.1368683772161603e-13, -15763.83],
                                             [1.0, 521.78, 2506.2])
    assert list(noisy[0]) == [-15763.83] and list(noisy[1]) == [1.0, 521.78, 2506.2]
    # real coefficients spanning many decades are kept (poles at 1e4 rad/s: 1 ... 1e12)
    num, den = IdentifiedPlant.without_roundoff([1.0, 2e4], [1.0, 3e4, 3e8, 1e12])
    assert list(num) == [1.0, 2e4] and list(den) == [1.0, 3e4, 3e8, 1e12]
    # an integrator's zero constant term is not a scale; a zero far beyond the poles is kept
    assert list(IdentifiedPlant.without_roundoff([1e-6, 1.0], [1.0, 0.0])[0]) == [1e-6, 1.0]
    # from a state-space model: the same board whatever the round-off of the conversion
    g = ct.ss(ct.tf([-15763.83], [1.0, 521.78, 2506.2]))
    b = IdentifiedPlant.from_tf(g, name="G")
    assert len(b.num) == 1 and b.num[0] == pytest.approx(-15763.83, rel=1e-12)
    shipped = load_board(PROJECT_ROOT / "data" / "boards" / "motor_identified.json")
    assert len(shipped.num) == 1, "the shipped motor board stores conversion noise"


def test_board_files_state_their_operating_point_and_units(tmp_path):
    """Issue 17 item 5: a file without u0 is not read as u0 = 0 beside y0 = 0.984; units are
    recorded (time always in seconds)."""
    d = load_board("data/boards/ch1_block2.json").to_dict()
    assert d["units"] == {"t": "s", "y": "V"} and d["levels"] == "assumed"
    for key in ("u0", "y0"):
        bad = dict(d)
        del bad[key]
        f = tmp_path / f"no_{key}.json"
        f.write_text(json.dumps(bad))
        with pytest.raises(PlantFileError, match=f"'{key}' is missing: a board file states its "
                                                 "operating point"):
            load_board(f)
    bad = dict(d, units={"t": "ms"})
    (tmp_path / "ms.json").write_text(json.dumps(bad))
    with pytest.raises(PlantFileError, match="coefficients are in seconds"):
        load_board(tmp_path / "ms.json")
    assert load_board("data/boards/thermal_step.json").units == {"t": "s", "u": "V", "y": "degC"}


def test_identify_refuses_to_save_what_the_record_cannot_determine(tmp_path):
    def identify(*args):
        return subprocess.run([sys.executable, "-m", "labkit", "identify", *args],
                              capture_output=True, text=True, timeout=120)

    out = tmp_path / "B.json"
    p = identify("data/thermal/step.csv", "--model", "third", "--save", str(out))
    assert p.returncode == 2 and not out.exists(), p.stderr
    assert "cannot determine a third-order model" in p.stderr and "try --model second" in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1
    # the model the record supports is saved, with its units and recorded input levels
    p = identify("data/thermal/step.csv", "--model", "fopdt", "--save", str(out))
    assert p.returncode == 0, p.stderr
    b = load_board(out)
    assert b.extra["levels"] == "recorded" and b.units["y"] == "degC"
    # without an input column the assumed levels are said loudly and recorded
    p = identify("data/ch1/plant/ALL0000", "--model", "third", "--save", str(out))
    assert p.returncode == 0 and "warning" in p.stderr and "assumed" in p.stderr
    assert load_board(out).extra["levels"] == "assumed"
    p = identify("data/ch1/plant/ALL0000", "--model", "third", "--u0", "1", "--u1", "1.5",
                 "--t0", "0", "--save", str(out))
    assert p.returncode == 0 and "warning" not in p.stderr
    assert load_board(out).extra["levels"] == "given"


def test_board_problems_names_an_unstable_plant_and_loose_parameters():
    import dataclasses

    from labkit.identify import board_problems, fit_step

    rng = np.random.default_rng(5)
    t = np.arange(0.0, 2.0, 1e-3)
    y = np.where(t >= 0.5, 1 - np.exp(-(t - 0.5) / 0.2), 0.0) + rng.normal(0, 1e-3, t.size)
    rep = fit_step(t, y, model="first", u0=0.0, u1=1.0, t0=0.5)
    assert board_problems(rep) == []
    unstable = dataclasses.replace(rep, den=[0.2, -1.0])
    assert any("unstable" in m and "5" in m for m in board_problems(unstable))
    loose = dataclasses.replace(rep, stderr={**rep.stderr, "tau": 3 * rep.params["tau"]})
    (msg,) = board_problems(loose)
    assert "cannot determine a first-order model" in msg and "tau = 0.2" in msg
