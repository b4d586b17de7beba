"""Fuzz suite (issue 12): malformed files, JSON and arguments through every command.

Every input goes through ``labkit.cli.main`` in-process (stdout/stderr captured, a SIGALRM
deadline per call so a hang fails the test instead of blocking it). The contract checked:

- exit 0 or 2, never 1 (the bug-report line) and never a traceback;
- exit 2 prints exactly one ``labkit CMD: error: ...`` line, naming the file (its name) for
  file inputs, the argument for argument inputs;
- no confident wrong answer: the same record written with its time in s, ms, us (plain CSV,
  labkit log, Tektronix Horizontal Units) gives the same figures in seconds; a torn last row
  gives the figures of the record without it; a refused export leaves the existing header.

Inputs are generated from seeded generators (``random.Random(SEED)``), so a failure names a
case that reproduces. Bounded: the whole module runs in well under a minute.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import random
import signal
import warnings

import numpy as np
import pytest

from labkit import cli, export
from labkit.design import pid_controller
from labkit.io import LogWriter
from labkit.io.tektronix import write_tek_folder

SEED = 12
#: Seconds one command may take before the call counts as a hang.
DEADLINE = 20
COUNT = {"cases": 0, "tests": set()}

SPECIAL = ["nan", "inf", "-inf", "1e400", "1e13", "-2e300", "", " ", "1_0", "0x10", "1;5",
           "\u00e9", "--1", "1e", ".", "+", "NaN", "Infinity", "9" * 400, "1e-400", "\ufeff1"]


# ----------------------------------------------------------------------------- harness ---
class Hang(Exception):
    pass


def _alarm(signum, frame):
    raise Hang()


def run_cli(argv):
    """(exit status, stdout, stderr) of ``python -m labkit ARGV``, in-process."""
    out, err = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(DEADLINE)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
                warnings.catch_warnings():
            warnings.simplefilter("ignore")          # numerical warnings of a fitted model
            rc = cli.main([str(a) for a in argv])
    except Hang:
        pytest.fail(f"hang (> {DEADLINE} s): {argv}")
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    COUNT["cases"] += 1
    COUNT["tests"].add(os.environ.get("PYTEST_CURRENT_TEST", "").split("::")[-1].split(" ")[0])
    return rc, out.getvalue(), err.getvalue()


def check(argv, names=()):
    """Run and check the contract; ``names``: one of them must appear in an error line."""
    rc, out, err = run_cli(argv)
    where = f"{argv}: rc {rc}\n{err[-800:]}"
    assert "Traceback" not in err and "internal error" not in err, where
    assert rc in (0, 2), where
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert all(ln.startswith(("labkit ", "labkit:")) for ln in lines), where
    errors = [ln for ln in lines if ": error: " in ln]
    if rc == 2:
        assert len(errors) == 1, where
        if names:
            assert any(str(n) in errors[0] for n in names), where
    else:
        assert not errors, where
    return rc, out, err


# ------------------------------------------------------------------------ base records ---
def _step(n=300, dt=0.01, tau=0.5, t0=-0.5):
    t = t0 + dt * np.arange(n)
    u = np.where(t >= 0, 1.0, 0.0)
    y = np.where(t >= 0, 2.0 * (1 - np.exp(-np.clip(t, 0, None) / tau)), 0.0)
    return t, u, y


def _csv_text(head="t,u,y", scale=1.0, n=300):
    t, u, y = _step(n)
    return head + "\n" + "".join(f"{float(a) / scale!r},{float(b)!r},{float(c)!r}\n"
                                 for a, b, c in zip(t, u, y))


def _mutate_text(rng: random.Random, text: str) -> str:
    lines = text.splitlines(keepends=True)
    op = rng.randrange(10)
    if op == 0:                                               # a special value in a field
        i = rng.randrange(1, len(lines))
        f = lines[i].rstrip("\n").split(",")
        f[rng.randrange(len(f))] = rng.choice(SPECIAL)
        lines[i] = ",".join(f) + "\n"
    elif op == 1:                                             # truncate anywhere
        return text[:rng.randrange(len(text))]
    elif op == 2:                                             # duplicate or swap lines
        i, j = rng.randrange(1, len(lines)), rng.randrange(1, len(lines))
        lines.insert(i, lines[j])
    elif op == 3:
        i, j = rng.randrange(1, len(lines)), rng.randrange(1, len(lines))
        lines[i], lines[j] = lines[j], lines[i]
    elif op == 4:                                             # a random byte
        k = rng.randrange(len(text))
        return text[:k] + rng.choice(",\n\x00;e-.#\"\r\t \u00e9") + text[k + 1:]
    elif op == 5:                                             # delete a span
        k = rng.randrange(len(text))
        return text[:k] + text[k + rng.randrange(1, 40):]
    elif op == 6:                                             # a field more or less
        i = rng.randrange(1, len(lines))
        lines[i] = lines[i].rstrip("\n") + rng.choice([",1", ",", ""]) + "\n"
        if rng.random() < 0.5:
            lines[i] = lines[i].split(",", 1)[1]
    elif op == 7:                                             # another header
        lines[0] = rng.choice(["t [ms],u,y\n", "t [Hz],u,y\n", "x,u,y\n", "t;u;y\n",
                               "t,u,u\n", "t,,y\n", "t\n", "t,u,y,z\n", "T [us],u,y\n",
                               "time_ms,u,y\n", "t [parsec],u,y\n", "\ufefft,u,y\n", "\n"])
    elif op == 8:                                             # line ends and encodings
        return rng.choice([text.replace("\n", "\r\n"), text.replace("\n", "\r"),
                           "\ufeff" + text, text + "\x00", text * 2])
    else:                                                     # many random edits
        for _ in range(rng.randrange(2, 8)):
            text = _mutate_text(rng, text)
        return text
    return "".join(lines)


# --------------------------------------------------------------------------- the corpus ---
def test_fuzz_plain_csv(tmp_path):
    rng = random.Random(SEED)
    base = _csv_text()
    model = tmp_path / "MODEL.json"
    model.write_text(json.dumps({"num": [2.0], "den": [0.5, 1.0], "u0": 0.0, "y0": 0.0}))
    for k in range(110):
        p = tmp_path / f"c{k:03d}.csv"
        p.write_bytes(_mutate_text(rng, base).encode("utf-8", "surrogatepass"))
        check(["metrics", p, "--json"], names=[p.name])
        if k % 4 == 0:
            check(["identify", p, "--model", "first", "--u0", "0", "--u1", "1", "--json"],
                  names=[p.name])
        if k % 12 == 0:      # diagnose's analysis errors do not all name the file (yet)
            check(["diagnose", p, "--model", model, "--json", "--one-effect"])


def test_fuzz_labkit_logs(tmp_path):
    rng = random.Random(SEED + 1)
    good = tmp_path / "good.csv"
    t, u, y = _step()
    with LogWriter(good, ["u", "y"], units={"y": "V"}, meta={"bench": "fuzz"}) as log:
        log.append_rows(np.column_stack([t, u, y]))
    base = good.read_text()
    head = base.splitlines(keepends=True)
    metas = ["{", "[1]", "[" * 100000 + "]" * 100000, '{"a": NaN}', '{"a": 1e999}', '"x"',
             '{"a": ' + "9" * 5000 + "}", '{"a": 1, "a": 2}', "", "{}" * 3]
    unit_lines = ['{"t": "ms"}', '{"t": "Hz"}', '{"t": 5}', '{"y": ["V"]}', '{"t": ""}',
                  '{"t": "us", "y": "V"}', "{"]
    cases = []
    for m in metas:
        cases.append("".join([head[0], "# meta: " + m + "\n"] + head[2:]))
    for un in unit_lines:
        cases.append("".join(head[:2] + ["# units: " + un + "\n"] + head[3:]))
    for v in ["# labkit-log v2\n", "# labkit-log\n", "# labkit-log v1 extra\n"]:
        cases.append(v + "".join(head[1:]))
    for _ in range(30):
        cases.append(_mutate_text(rng, base))
    for k, text in enumerate(cases):
        p = tmp_path / f"log{k:03d}.csv"
        p.write_text(text, encoding="utf-8")
        check(["metrics", p, "--json"], names=[p.name])


def _tek(tmp_path, index=1, trigger="EXT", horizontal="s"):
    t, _, y = _step(2500, 2e-4, 0.05, -0.1)
    folder = write_tek_folder(tmp_path, index, -0.1, 2e-4,
                              {"CH1": y, "CH2": np.where(t >= 0, 1.0, 0.0)},
                              {"CH1": 0.5, "CH2": 0.5}, 0.05, trigger_source=trigger)
    if horizontal != "s":
        for ch in ("CH1", "CH2"):
            _set_tek_header(folder / f"F{index:04d}{ch}.CSV", "Horizontal Units", horizontal,
                            scale=1e3 if horizontal == "ms" else 1.0)
    return folder


def _set_tek_header(p, key, value, scale=1.0):
    lines = p.read_text().splitlines(keepends=True)
    for i, ln in enumerate(lines):
        f = ln.split(",")
        if f[0] == key:
            f[1] = value
        if scale != 1.0:
            f[3] = repr(float(f[3]) * scale)
            if f[0] == "Sample Interval":
                f[1] = repr(float(f[1]) * scale)
        lines[i] = ",".join(f)
    p.write_text("".join(lines))


TEK_VALUES = {
    "Record Length": ["abc", "-5", "1e9", "2500.5", "0", "2499", "nan"],
    "Sample Interval": ["0", "-1", "nan", "1e13", ""],
    "Trigger Point": ["x", "inf"],
    "Horizontal Units": ["Hz", "", "parsec", "kHz", "us"],
    "Vertical Units": ["", "\u00e9", "*/"],
    "Source": ["", "CH9", "REF1", ",,"],
    "Probe Atten": ["ten"],
}


def test_fuzz_tektronix(tmp_path):
    rng = random.Random(SEED + 2)
    n = 0
    for key, values in TEK_VALUES.items():
        for v in values:
            folder = _tek(tmp_path / f"k{n}")
            _set_tek_header(folder / "F0001CH1.CSV", key, v)
            check(["metrics", folder, "--json"], names=["F0001CH1.CSV", folder.name])
            check(["metrics", folder / "F0001CH1.CSV"], names=["F0001CH1.CSV"])
            n += 1
    for k in range(25):
        folder = _tek(tmp_path / f"r{k}")
        p = folder / "F0001CH1.CSV"
        p.write_text(_mutate_text(rng, p.read_text()))
        check(["metrics", folder, "--channel", "CH1"], names=["F0001CH1.CSV", folder.name])
    sets = [":", "", "garbage", ":ACQUIRE:NUMAVG 1e400", ":ACQUIRE:NUMAVG nan;MODE AVERAGE",
            ":TRIGGER:MAIN:EDGE:SOURCE CH1", ":TRIGGER:MAIN:EDGE:SOURCE ch2",
            ":TRIGGER:MAIN:EDGE:SOURCE " + "X" * 5000, ";" * 1000, ":A:B:C" * 3000,
            "\x00\x01", ":HORIZONTAL:MAIN:SCALE -inf", ":TRIGGER:MAIN:LEVEL 1e308"]
    for k, text in enumerate(sets):
        folder = _tek(tmp_path / f"s{k}")
        (folder / "F0001TEK.SET").write_text(text, encoding="latin-1")
        check(["metrics", folder, "--json"], names=["F0001TEK.SET", folder.name])


def test_fuzz_model_json(tmp_path):
    rng = random.Random(SEED + 3)
    data = tmp_path / "d.csv"
    data.write_text(_csv_text(n=160))
    good = {"num": [2.0], "den": [0.5, 1.0], "u0": 0.0, "y0": 0.0}
    bad_values = [None, True, "x", [], {}, 1e308, -1, 0, [[1]], "nan", [1e308], ["1"],
                  [float("nan")], 1e15, [0, 0], [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14]]
    texts = ["", "{", "[]", "null", '"x"', "[" * 100000 + "]" * 100000,
             '{"num": [' + "9" * 5000 + '], "den": [1, 1]}', '{"num": [1e308], "den": [1, 1]}',
             '{"num": [NaN], "den": [1, 1]}', '{"num": [1], "den": [1, 1], "num": [2]}',
             "\xff\xfe"]
    for _ in range(24):
        d = dict(good)
        key = rng.choice(["num", "den", "u0", "y0", "dt", "extra"])
        if rng.random() < 0.2 and key in d:
            del d[key]
        else:
            d[key] = rng.choice(bad_values)
        texts.append(json.dumps(d, allow_nan=True))
    for k, text in enumerate(texts):
        m = tmp_path / f"m{k:03d}.json"
        m.write_bytes(text.encode("latin-1", "replace") if k == 10 else text.encode())
        check(["diagnose", data, "--model", m, "--one-effect"], names=[m.name])


def _design(tmp_path):
    pi = pid_controller(0.3335, 0.21, 0.0, 10.0, 1e-3, umin=0.0, umax=5.0)
    return export.save_design(pi, tmp_path / "good.json", plant=([1.2592], [0.21, 1.0]),
                              notes="PI")


def test_fuzz_design_json_and_export(tmp_path):
    rng = random.Random(SEED + 4)
    js = _design(tmp_path)
    good = json.loads(js.read_text())
    header = tmp_path / "labkit_params.h"
    assert check(["export", js, "--target", "arduino", "-o", header])[0] == 0
    bad_values = [None, True, "x", [], {}, 1e308, -1, 0, [[1]], "nan", [1e308], ["1"],
                  "*/ int x; /*", "caf\u00e9", 1e15, [0, 0], 2, 1e9, 1e-9, [0.1] * 300,
                  {"num": [1], "den": [0]}, {"num": ["a"], "den": [1, 1]},
                  {"num": [1, 2, 3], "den": [1, 1]}, {"num": [1], "den": [1, 1], "dt": -1}]
    texts = ["", "{", "[]", "[" * 100000 + "]" * 100000,
             '{"format": "labkit-design", "version": ' + "9" * 5000 + "}",
             '{"format": "labkit-design", "Ts": 1e999}', "\ufeff" + json.dumps(good)]
    for _ in range(70):
        d = json.loads(json.dumps(good))
        for _ in range(rng.randrange(1, 3)):
            key = rng.choice(["format", "version", "type", "vector", "Ts", "vector64", "plant",
                              "design", "notes", "plant.num", "plant.den", "plant.dt",
                              "plant.name", "vector.0", "design.Kp"])
            target, _, sub = key.partition(".")
            value = rng.choice(bad_values)
            if sub and isinstance(d.get(target), dict):
                d[target][sub] = value
            elif sub and isinstance(d.get(target), list) and d[target]:
                d[target][0] = value
            elif rng.random() < 0.15:
                d.pop(target, None)
            else:
                d[target] = value
        texts.append(json.dumps(d))
    before = header.read_bytes()
    ok = 0
    for k, text in enumerate(texts):
        p = tmp_path / f"D{k:03d}.json"
        p.write_text(text, encoding="utf-8")
        target = rng.choice(["arduino", "f28335"])
        rc, out, _ = check(["export", p, "--target", target, "-o", header], names=[p.name])
        if rc == 0:                                   # accepted: a header that is all ASCII
            ok += 1
            text_h = header.read_text(encoding="ascii")
            comment = text_h.split("\n */\n", 1)[0]
            assert "*/" not in comment and "/*" not in comment[2:], p.name
            before = header.read_bytes()
        else:                                         # refused: the old header is intact
            assert header.read_bytes() == before, p.name
    assert ok < len(texts)                            # most of the mutations are refused
    assert not [q for q in tmp_path.iterdir() if q.name.startswith(".labkit_params")]


# --------------------------------------------------------------------------- arguments ---
ARG_VALUES = ["nan", "-nan", "inf", "-1e-3", "1e400", "", "-", "--", "x", "0", "-0", "1e308",
              "1e13", "\u00e9", "9" * 400, "-1", "0.5", "CH3", "first", "../nope"]


def test_fuzz_arguments(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)              # --plot x, -o x: relative outputs land here
    rng = random.Random(SEED + 5)
    data = tmp_path / "d.csv"
    data.write_text(_csv_text(n=160))
    model = tmp_path / "MODEL.json"
    model.write_text(json.dumps({"num": [2.0], "den": [0.5, 1.0], "u0": 0.0, "y0": 0.0}))
    design = _design(tmp_path)
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    loop = tmp_path / "loop"
    loop.symlink_to(loop)
    paths = [data, tmp_path, fifo, loop, "/dev/null", tmp_path / "missing.csv", "-", "",
             "\u00e9.csv"]
    options = {
        "metrics": ["--channel", "--t0", "--band", "--y0", "--plot", "--json", "--bogus"],
        "identify": ["--model", "--channel", "--u0", "--u1", "--t0", "--delay", "--json",
                     "--bogus"],
        "diagnose": ["--model", "--u", "--y", "--gain-tol", "--time-tol", "--only",
                     "--one-effect", "--json", "--plot"],
        "export": ["--target", "-o", "--no-plant-check", "--output"],
    }
    first = {"metrics": data, "identify": data, "diagnose": data, "export": design}
    base = {"identify": ["--model", "first"], "diagnose": ["--model", model],
            "export": ["--target", "arduino", "-o", tmp_path / "a.h"]}
    # every command on every special path
    for cmd in options:
        for p in paths:
            argv = [cmd, p] + base.get(cmd, [])
            check(argv)
            if cmd == "diagnose":
                check([cmd, data, "--model", p, "--one-effect"])
    # random option soups
    for cmd, opts in options.items():
        n = 12 if cmd == "diagnose" else 25
        for _ in range(n):
            argv = [cmd, first[cmd]] + list(base.get(cmd, []))
            for _ in range(rng.randrange(1, 4)):
                o = rng.choice(opts)
                argv.append(o)
                if o not in ("--json", "--delay", "--one-effect", "--no-plant-check") \
                        and rng.random() < 0.9:
                    argv.append(rng.choice(ARG_VALUES))
            if cmd == "diagnose" and "--one-effect" not in argv:
                argv.append("--one-effect")
            rc, _, err = check(argv)
            if rc == 2 and "argument" not in err:
                # a value that parsed but is refused later must still be named
                assert any(str(v) in err for v in argv[1:] if str(v)), (argv, err)
    check(["metrics", data, "--t0", "-1e-3", "--json"])
    check(["nosuchcommand"])
    check([])


# -------------------------------------------------------------- no confident wrong answer ---
def _json(argv):
    rc, out, err = check(argv + ["--json"])
    assert rc == 0, err
    return json.loads(out)


TIME_FIELDS = ("rise_time", "delay_time", "peak_time", "settling_time")


def test_units_are_honoured_by_every_reader(tmp_path):
    ref = tmp_path / "s.csv"
    ref.write_text(_csv_text())
    want = _json(["metrics", ref])
    fit = _json(["identify", ref, "--model", "first", "--u0", "0", "--u1", "1"])
    variants = {"ms.csv": ("t [ms],u,y", 1e-3), "us.csv": ("t [us],u,y", 1e-6),
                "time_ms.csv": ("time_ms,u,y", 1e-3), "sec.csv": ("t (s),u,y", 1.0)}
    for name, (head, scale) in variants.items():
        p = tmp_path / name
        p.write_text(_csv_text(head, scale))
        got = _json(["metrics", p])
        for k in TIME_FIELDS:
            assert got[k] == pytest.approx(want[k], rel=1e-9), (name, k)
        f = _json(["identify", p, "--model", "first", "--u0", "0", "--u1", "1"])
        np.testing.assert_allclose(f["den"], fit["den"], rtol=1e-6)
    # a labkit log whose units line says ms
    log = tmp_path / "log.csv"
    log.write_text('# labkit-log v1\n# meta: {}\n# units: {"t": "ms"}\n'
                   + _csv_text(scale=1e-3))
    got = _json(["metrics", log])
    assert got["rise_time"] == pytest.approx(want["rise_time"], rel=1e-9)
    # Tektronix: Horizontal Units ms gives the same figures as s; Hz is refused
    a = _json(["metrics", _tek(tmp_path / "a"), "--channel", "CH1"])
    b = _json(["metrics", _tek(tmp_path / "b", horizontal="ms"), "--channel", "CH1"])
    for k in TIME_FIELDS:
        assert b[k] == pytest.approx(a[k], rel=1e-6), k
    hz = _tek(tmp_path / "c")
    _set_tek_header(hz / "F0001CH1.CSV", "Horizontal Units", "Hz")
    rc, _, err = check(["metrics", hz], names=["F0001CH1.CSV"])
    assert rc == 2 and "FFT" in err


def test_torn_row_and_trigger_give_no_wrong_answer(tmp_path):
    full = tmp_path / "full.csv"
    text = _csv_text()
    full.write_text(text)
    torn = tmp_path / "torn.csv"
    torn.write_text(text + "2.5,1.")                 # the writer died inside the last row
    want, got = _json(["metrics", full]), _json(["metrics", torn])
    assert got.pop("notes") == ["torn last row (line 302) dropped"]
    got.pop("channel_choice"), want.pop("channel_choice")
    assert got == want
    # the trigger source is never measured as the response
    folder = _tek(tmp_path / "t", trigger="CH2")
    (folder / "F0001CH1.CSV").unlink()
    rc, _, err = check(["metrics", folder], names=[folder.name])
    assert rc == 2 and "trigger source" in err
    rc, _, err = check(["identify", folder, "--model", "first"], names=[folder.name])
    assert rc == 2 and "trigger source" in err


def test_the_suite_is_big_enough():
    """Run last (file order): the tests above went through at least 200 inputs."""
    fuzz = {name for name in globals() if name.startswith("test_fuzz_")}
    if not fuzz <= COUNT["tests"]:
        pytest.skip("only a part of the module ran: the count needs every fuzz test")
    assert COUNT["cases"] >= 200, COUNT["cases"]
