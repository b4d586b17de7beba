"""CLI probe (issue 21, "Done means" 3, the file side): exit 1 results for user input.

Every ``python -m labkit`` command that reads a user's file (``metrics``, ``identify``,
``diagnose``, ``export``) runs in-process (``labkit.cli.main``) over a seeded set of malformed
inputs, with stdout strict UTF-8 as under ``PYTHONIOENCODING=utf-8`` (a name that cannot be printed must not crash
the command). The inputs come from the fuzz suite's generators (``tests/test_fuzz_files.py``:
mutated plain CSVs, labkit logs, Tektronix folders, MODEL.json and DESIGN.json, option
soups), plus the cases issue 21 named (a torn last field, a missing CH1 with the EXT
trigger, a BOM before a log's units line, a pulse record, JSON booleans, ``num [1e15]`` /
``den [1e-15, 1]``, a bad ``--plot`` suffix, a file name with a non-UTF-8 byte in text mode).

Counted: exit 0, exit 2, and **exit 1** (the bug-report line, or an exception escaping
``main``): the contract is exit 0 or 2 for anything a user can type or save.
"""

from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import os
import random
import signal
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from labkit import LabkitError, cli, export
from labkit.design.pid import pid_controller
from labkit.io.paths import PROJECT_ROOT

__all__ = ["probe", "run", "SEED", "CASES", "FAMILIES"]

SEED = 21
#: cases of the bench run
CASES = 800
FAMILIES = ("csv", "log", "tek", "model", "design", "args", "named")
#: seconds one command may take in the bench before it counts as a hang (None: no limit)
DEADLINE = 60


def _generators():
    """The fuzz suite's generators (tests/test_fuzz_files.py), loaded from the checkout."""
    path = PROJECT_ROOT / "tests" / "test_fuzz_files.py"
    if not path.is_file():
        raise LabkitError(f"the CLI probe reuses the fuzz suite's generators: {path} is not "
                          "there (run it from a labkit checkout)")
    spec = importlib.util.spec_from_file_location("_labkit_fuzz_generators", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class _Hang(Exception):
    pass


def _alarm(signum, frame):
    raise _Hang()


def run_cli(argv, deadline=None) -> tuple[int, str]:
    """(exit status, stderr) of ``python -m labkit ARGV`` in-process, stdout strict UTF-8
    (``PYTHONIOENCODING=utf-8``); an exception escaping ``main`` is exit 1, a hang too."""
    out = io.TextIOWrapper(io.BytesIO(), encoding="utf-8", errors="strict")
    # Python's own stderr always escapes what it cannot encode (backslashreplace), whatever
    # PYTHONIOENCODING says; stdout is strict under PYTHONIOENCODING=utf-8
    err = io.TextIOWrapper(io.BytesIO(), encoding="utf-8", errors="backslashreplace")
    old = None
    if deadline:
        old = signal.signal(signal.SIGALRM, _alarm)
        signal.alarm(deadline)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), \
                warnings.catch_warnings():
            warnings.simplefilter("ignore")
            rc = cli.main([str(a) for a in argv])
    except _Hang:
        rc, msg = 1, f"hang (> {deadline} s)"
        return rc, msg
    except BaseException as exc:          # noqa: BLE001 - counted, not raised
        return 1, f"escaped main: {type(exc).__name__}: {exc}"
    finally:
        if deadline:
            signal.alarm(0)
            signal.signal(signal.SIGALRM, old)
    try:
        err.flush()
        text = err.buffer.getvalue().decode("utf-8", "replace")
    except Exception:                     # noqa: BLE001
        text = ""
    return rc, text


def _bom_log(G, tmp: Path, rng) -> Path:
    text = '# labkit-log v1\n# meta: {}\n# units: {"t": "ms"}\n' + G._csv_text(scale=1e-3)
    p = tmp / f"bom{rng.randrange(10**6)}.csv"
    p.write_text("\ufeff" + text, encoding="utf-8")
    return p


def _pulse(tmp: Path) -> Path:
    t = 0.01 * np.arange(400) - 0.5
    u = np.where((t >= 0) & (t < 1.5), 1.0, 0.0)
    y = np.zeros_like(t)
    for k in range(1, t.size):
        y[k] = y[k - 1] + 0.01 / 0.3 * (2.0 * u[k - 1] - y[k - 1])
    p = tmp / "pulse.csv"
    p.write_text("t,u,y\n" + "".join(f"{a!r},{b!r},{c!r}\n" for a, b, c in zip(t, u, y)))
    return p


def _case(G, family: str, rng: random.Random, tmp: Path, k: int) -> list:
    """One argv of ``family`` (files written under ``tmp``)."""
    model = tmp / "MODEL.json"
    data = tmp / "d.csv"
    if family == "csv":
        p = tmp / f"c{k}.csv"
        text = G._mutate_text(rng, G._csv_text())
        if rng.random() < 0.1:                      # a torn last field
            text = G._csv_text() + "2.99,1,1." + "9" * rng.randrange(4)
        p.write_bytes(text.encode("utf-8", "surrogatepass"))
        cmd = rng.choice(["metrics", "metrics", "identify", "diagnose"])
        if cmd == "metrics":
            return ["metrics", p] + (["--json"] if rng.random() < 0.5 else [])
        if cmd == "identify":
            return ["identify", p, "--model", rng.choice(["first", "first-delay", "second"]),
                    "--u0", "0", "--u1", "1"] + (["--json"] if rng.random() < 0.5 else [])
        return ["diagnose", p, "--model", model, "--one-effect", "--json"]
    if family == "log":
        if rng.random() < 0.2:
            return ["metrics", _bom_log(G, tmp, rng)]
        p = tmp / f"log{k}.csv"
        head = '# labkit-log v1\n# meta: {"bench": "probe"}\n# units: {"y": "V"}\n'
        p.write_text(G._mutate_text(rng, head + G._csv_text()), encoding="utf-8")
        return [rng.choice(["metrics", "identify"]), p] + (
            ["--model", "first"] if rng.random() < 0.5 else [])
    if family == "tek":
        folder = G._tek(tmp / f"tek{k}", trigger=rng.choice(["EXT", "CH2", "CH1"]))
        op = rng.randrange(4)
        if op == 0:
            key = rng.choice(sorted(G.TEK_VALUES))
            G._set_tek_header(folder / "F0001CH1.CSV", key, rng.choice(G.TEK_VALUES[key]))
        elif op == 1:
            p = folder / "F0001CH1.CSV"
            p.write_text(G._mutate_text(rng, p.read_text()))
        elif op == 2:
            (folder / "F0001CH1.CSV").unlink()
        else:
            (folder / "F0001TEK.SET").unlink(missing_ok=True)
        cmd = rng.choice(["metrics", "identify"])
        return [cmd, folder] + (["--model", "first"] if cmd == "identify" else [])
    if family == "model":
        d = {"num": [2.0], "den": [0.5, 1.0], "u0": 0.0, "y0": 0.0}
        if rng.random() < 0.15:
            d = {"num": [1e15], "den": [1e-15, 1.0], "u0": 0.0, "y0": 0.0}
        else:
            for _ in range(rng.randrange(1, 3)):
                key = rng.choice(["num", "den", "u0", "y0", "dt", "delay", "extra"])
                d[key] = rng.choice([None, True, False, "x", [], {}, 1e308, -1, 0, [[1]],
                                     [True], [1e308], ["1"], [float("nan")], 1e15, [0, 0],
                                     [1e-15, 1], [1e15], 1.0, 1e-3])
        m = tmp / f"m{k}.json"
        m.write_text(json.dumps(d, allow_nan=True))
        extra = ["--plot", f"out{k}." + rng.choice(["xyz", "", "png.", "PNG"])] \
            if rng.random() < 0.1 else []
        return ["diagnose", rng.choice([data, _pulse(tmp)]), "--model", m, "--one-effect",
                "--json"] + extra
    if family == "design":
        good = json.loads((tmp / "good.json").read_text())
        for _ in range(rng.randrange(1, 3)):
            key = rng.choice(["format", "version", "type", "vector", "Ts", "plant", "design",
                              "plant.num", "plant.den", "plant.dt", "plant.delay", "vector.0"])
            target, _, sub = key.partition(".")
            value = rng.choice([None, True, "x", [], {}, 1e308, -1, 0, [[1]], [1e308], ["1"],
                                "*/ int x; /*", 1e15, [0, 0], 2, 1e-9, [0.1] * 300, [1],
                                1.0, 0.001])
            if sub and isinstance(good.get(target), dict):
                good[target][sub] = value
            elif sub and isinstance(good.get(target), list) and good[target]:
                good[target][0] = value
            else:
                good[target] = value
        p = tmp / f"D{k}.json"
        p.write_text(json.dumps(good))
        return ["export", p, "--target", rng.choice(["arduino", "f28335"]), "-o",
                tmp / f"h{k}.h"]
    if family == "args":
        cmd = rng.choice(["metrics", "identify", "diagnose", "export"])
        opts = {"metrics": ["--channel", "--t0", "--band", "--y0", "--plot", "--json"],
                "identify": ["--channel", "--u0", "--u1", "--t0", "--delay", "--json",
                             "--name"],
                "diagnose": ["--u", "--y", "--gain-tol", "--time-tol", "--only", "--json",
                             "--plot"],
                "export": ["--target", "-o", "--no-plant-check", "--fixed-point"]}[cmd]
        argv = {"metrics": ["metrics", data], "identify": ["identify", data, "--model", "first"],
                "diagnose": ["diagnose", data, "--model", model, "--one-effect"],
                "export": ["export", tmp / "good.json", "--target", "arduino", "-o",
                           tmp / f"a{k}.h"]}[cmd]
        for _ in range(rng.randrange(1, 4)):
            o = rng.choice(opts)
            argv.append(o)
            if o not in ("--json", "--delay", "--no-plant-check", "--fixed-point"):
                argv.append(rng.choice(G.ARG_VALUES + [f"p{k}.xyz", f"p{k}.png"]))
        return argv
    # named: a file name with a byte that is not UTF-8, in text mode (strict stdout)
    name = os.fsdecode(b"r\xff" + bytes([rng.randrange(0x80, 0x100)]) + b".csv")
    p = tmp / name
    p.write_text(G._csv_text() if rng.random() < 0.7 else G._mutate_text(rng, G._csv_text()))
    return [rng.choice(["metrics", "identify"]), p] + (
        ["--model", "first"] if rng.random() < 0.5 else [])


def probe(cases: int = CASES, seed: int = SEED, deadline: int | None = None) -> dict:
    """Run ``cases`` seeded cases; ``{"cases", "exit0", "exit2", "exit1", "failures"}``
    (failures: up to 8 ``(family, argv, stderr tail)``)."""
    G = _generators()
    rng = random.Random(seed)
    res = {"cases": 0, "exit0": 0, "exit2": 0, "exit1": 0, "failures": [],
           "by_family": {f: 0 for f in FAMILIES}}
    cwd = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="labkit-cli-probe-") as td:
        tmp = Path(td)
        os.chdir(tmp)                             # --plot x, -o x: relative outputs land here
        try:
            (tmp / "d.csv").write_text(G._csv_text(n=160))
            (tmp / "MODEL.json").write_text(json.dumps({"num": [2.0], "den": [0.5, 1.0],
                                                        "u0": 0.0, "y0": 0.0}))
            pi = pid_controller(0.3335, 0.21, 0.0, 10.0, 1e-3, umin=0.0, umax=5.0)
            export.save_design(pi, tmp / "good.json", plant=([1.2592], [0.21, 1.0]),
                               notes="PI")
            for k in range(cases):
                family = FAMILIES[k % len(FAMILIES)]
                argv = _case(G, family, rng, tmp, k)
                rc, err = run_cli(argv, deadline)
                res["cases"] += 1
                res["by_family"][family] += 1
                key = {0: "exit0", 2: "exit2"}.get(rc, "exit1")
                res[key] += 1
                if key == "exit1" and len(res["failures"]) < 8:
                    res["failures"].append((family, [str(a) for a in argv],
                                            err.strip().splitlines()[-1:] or [""]))
        finally:
            os.chdir(cwd)
    return res


def run(cases: int = CASES, seed: int = SEED):
    t0 = time.perf_counter()
    res = probe(cases, seed, deadline=DEADLINE)
    wall = time.perf_counter() - t0
    fails = "; ".join(f"{fam}: {' '.join(a)[:120]} -> {e[0][:160]}"
                      for fam, a, e in res["failures"])
    yield {"name": "cli_probe_exit1", "value": res["exit1"], "unit": "runs",
           "detail": (f"seed {seed}, {res['cases']} runs of metrics/identify/diagnose/export "
                      f"over malformed inputs ({', '.join(FAMILIES)}), strict UTF-8 stdout: "
                      f"exit 0 {res['exit0']}, exit 2 {res['exit2']}, exit 1 {res['exit1']}; "
                      f"{wall:.0f} s wall time" + (f"; {fails}" if fails else ""))}
