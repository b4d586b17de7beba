"""``python -m labkit diagnose DATA.csv --model MODEL.json --json`` (issue 6 contract)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from labkit import LabkitError
from labkit.discrepancy import EFFECT_NAMES
from labkit.discrepancy.battery import make_case


def _run(*args):
    return subprocess.run([sys.executable, "-m", "labkit", "diagnose", *map(str, args)],
                          capture_output=True, text=True, timeout=120)


class _Result:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def _main(capsys, *args):
    """The same command line in-process (the error paths: no interpreter start-up each)."""
    from labkit.cli import main

    rc = main(["diagnose", *map(str, args)])
    out = capsys.readouterr()
    return _Result(rc, out.out, out.err)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("diag")
    case = make_case(7, 1, "transport_delay", 0)
    data = d / "data.csv"
    extra = np.full(case.t.size, 3.0)
    np.savetxt(data, np.c_[case.t, extra, case.u, case.y], delimiter=",",
               header="t,other,u,y", comments="")
    model = d / "model.json"
    model.write_text(json.dumps(case.model.to_dict()))
    return case, data, model


def test_json_contract(files):
    case, data, model = files
    p = _run(data, "--model", model, "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert set(out) >= {"effect", "params", "gap_before", "gap_after", "ranking",
                        "explanation"}
    assert out["leading"] == "transport_delay"
    # a tie is headlined as undecided (effect null), never as one of its members
    assert out["effect"] == (None if out["indistinguishable"] else "transport_delay")
    assert out["explained"] in ("fully", "partly", "no")
    assert out["params"]["delay"] == pytest.approx(case.params["delay"], rel=0.1)
    assert out["gap_after"] < out["gap_before"]
    # gap_before: RMS of y minus the model's output over the record, y0 included
    from labkit.discrepancy import AugmentedModel

    y_nom = AugmentedModel(case.model).simulate(case.t, case.u)
    assert out["gap_before"] == pytest.approx(float(np.sqrt(np.mean((case.y - y_nom) ** 2))),
                                              rel=1e-9)
    for r in out["ranking"]:
        assert r["effect"] in EFFECT_NAMES
        assert isinstance(r["gap_after"], float) and isinstance(r["score"], float)
    assert "transport delay" in out["explanation"]


def test_discrete_model_json(files, tmp_path, capsys):
    """An optional "dt" makes the model discrete (coefficients in powers of z)."""
    from labkit.discrepancy.simulate import LinearSim

    case, data, _ = files
    dt = float(case.t[1] - case.t[0])
    b, a = LinearSim(case.model, dt).coefficients()
    m = tmp_path / "dmodel.json"
    m.write_text(json.dumps({"num": b.tolist(), "den": a.tolist(), "u0": case.model.u0,
                             "y0": case.model.y0, "dt": dt}))
    p = _main(capsys, data, "--model", m, "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["leading"] == "transport_delay"


def test_text_report_and_plot(files, tmp_path, capsys):
    _, data, model = files
    png = tmp_path / "report.png"
    p = _main(capsys, data, "--model", model, "--plot", png)
    assert p.returncode == 0, p.stderr
    head = p.stdout.splitlines()[0]
    assert head.startswith("effect: transport_delay") or (
        head.startswith("effect: undecided between") and "transport_delay" in head)
    assert "Verdict" in p.stdout and "explained: " in p.stdout
    assert png.stat().st_size > 5000


@pytest.mark.parametrize("content,msg", [
    ("not json", "not valid JSON"),
    ('{"num": [1]}', "missing key(s) den"),
    ('{"num": [1, 2, 3], "den": [1, 1]}', "improper"),
    ('[1, 2]', "expected a JSON object"),
])
def test_bad_model_exit_2(files, tmp_path, capsys, content, msg):
    _, data, _ = files
    m = tmp_path / "bad.json"
    m.write_text(content)
    p = _main(capsys, data, "--model", m, "--json")
    assert p.returncode == 2
    assert msg in p.stderr and p.stdout == "" and p.stderr.count("\n") == 1


def test_bad_data_exit_2(files, tmp_path, capsys):
    _, _, model = files
    p = _run(tmp_path / "missing.csv", "--model", model)       # one real process start
    assert p.returncode == 2 and "no such file" in p.stderr
    assert p.stderr.count("\n") == 1 and "Traceback" not in p.stderr
    noy = tmp_path / "noy.csv"
    noy.write_text("t,u\n0,1\n1,2\n")
    p = _main(capsys, noy, "--model", model)
    assert p.returncode == 2 and "no column 'y'" in p.stderr
    junk = tmp_path / "junk.csv"
    junk.write_text("t,u,y\n0,1,x\n")
    p = _main(capsys, junk, "--model", model)
    assert p.returncode == 2 and "junk.csv" in p.stderr
    p = _main(capsys, noy, "--model", tmp_path / "nomodel.json")
    assert p.returncode == 2 and "nomodel.json: model file: no such file" in p.stderr
    p = _main(capsys, noy, "--model", model, "--plot", tmp_path / "nowhere" / "r.png")
    assert p.returncode == 2 and "nowhere" in p.stderr and p.stderr.count("\n") == 1


def test_only_some_candidates(files, capsys):
    _, data, model = files
    p = _main(capsys, data, "--model", model, "--json", "--only", "extra_pole",
              "--only", "offset", "--one-effect")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert {r["effect"] for r in out["ranking"]} == {"extra_pole", "offset"}
    assert out["effect"] == "extra_pole"        # the delay's nearest stand-in
    p = _main(capsys, data, "--model", model, "--only", "friction")
    assert p.returncode == 2 and "unknown candidate" in p.stderr


def test_unstable_model_exit_2(files, tmp_path, capsys):
    _, data, _ = files
    m = tmp_path / "unstable.json"
    m.write_text('{"num": [1.0], "den": [0.2, -1.0]}')
    p = _main(capsys, data, "--model", m, "--json")
    assert p.returncode == 2 and "unstable" in p.stderr and "s = 5" in p.stderr


def test_hand_made_backlash_under_a_triangle_wave(tmp_path, capsys):
    """A record not from the battery generator: 1.5/(0.04 s^2 + 0.3 s + 1) behind a backlash
    of 0.6, driven by a slow triangle wave (an input the battery does not use), simulated by
    scipy's lsim on a 10x finer grid, with 0.5 % noise."""
    from scipy.signal import lsim, sawtooth

    dt, f = 0.01, 10
    t = np.arange(3000) * dt
    u = np.round(2.0 * sawtooth(2 * np.pi * (t + 2.0) / 8.0, 0.5), 2)   # starts at 0
    uf = np.repeat(u, f)
    v, pos = np.empty_like(uf), uf[0]
    for i, x in enumerate(uf):          # play of total width 0.6, starting centred
        pos = x - 0.3 if x - pos > 0.3 else (x + 0.3 if pos - x > 0.3 else pos)
        v[i] = pos
    y = lsim(([1.5], [0.04, 0.3, 1.0]), v, np.arange(uf.size) * dt / f)[1][::f]
    y = y + 0.005 * np.ptp(y) * np.random.default_rng(11).standard_normal(y.size)
    data, model = tmp_path / "bl.csv", tmp_path / "bl.json"
    np.savetxt(data, np.c_[t, u, y], delimiter=",", header="t,u,y", comments="")
    model.write_text('{"num": [1.5], "den": [0.04, 0.3, 1.0], "u0": 0.0, "y0": 0.0}')
    p = _main(capsys, data, "--model", model, "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["effect"] == "backlash"
    assert out["params"]["width"] == pytest.approx(0.6, rel=0.05)
    assert out["gap_before"] > 5 * out["gap_after"]
    assert out["gap_after"] < 1.5 * out["noise_floor"]


def test_what_the_strict_reader_refuses_diagnose_refuses(files, tmp_path, capsys):
    """Issue 12 item 7: one reader. A file ``labkit.io.load`` refuses (a note column that is
    not a number, ``1_5``, a row with an extra field, a non-increasing time) is refused by
    diagnose with exit 2 and one line on stderr, the reader's message."""
    from labkit.io import load

    case, _, model = files
    rows = [f"{float(a)!r},{float(b)!r},{float(c)!r}" for a, b, c in
            zip(case.t[:200], case.u[:200], case.y[:200])]
    bad = {
        "noted.csv": "t,u,y,note\n" + "\n".join(r + f",step {i}" for i, r in
                                                enumerate(rows)) + "\n",
        "underscore.csv": "t,u,y\n" + "\n".join(rows[:50]) + "\n1_5,1.0,2.0\n"
                          + "\n".join(rows[51:]) + "\n",
        "extra.csv": "t,u,y\n" + "\n".join(rows[:30]) + "\n" + rows[30] + ",7\n"
                     + "\n".join(rows[31:]) + "\n",
        "backwards.csv": "t,u,y\n" + "\n".join(rows[:40] + [rows[10]] + rows[41:]) + "\n",
    }
    for name, text in bad.items():
        path = tmp_path / name
        path.write_text(text)
        with pytest.raises(LabkitError) as exc:
            load(path)
        p = _main(capsys, path, "--model", model, "--json")
        assert p.returncode == 2, (name, p.stdout[:200])
        assert p.stdout == "" and p.stderr.count("\n") == 1, name
        assert " ".join(str(exc.value).split()) in p.stderr, name


def test_jittered_log_with_missing_samples_is_diagnosed(tmp_path, capsys):
    """A serial log: +/-3 % interval jitter and 1 % missing samples. The command accepts it,
    names the hidden delay and says it simulated over the actual intervals."""
    from labkit.discrepancy import AugmentedModel

    case = make_case(7, 1, "transport_delay", 0)
    rng = np.random.default_rng(5)
    dt = float(case.t[1] - case.t[0])
    h = dt * (1.0 + rng.uniform(-0.03, 0.03, case.t.size))
    t = np.concatenate(([0.0], np.cumsum(h[:-1])))
    y_clean = AugmentedModel(case.model, effects={"transport_delay": case.params}).simulate(
        t, case.u)
    y = y_clean + case.noise_std * rng.standard_normal(t.size)
    keep = rng.random(t.size) > 0.01
    keep[:5] = True
    data, model = tmp_path / "log.csv", tmp_path / "m.json"
    np.savetxt(data, np.c_[t[keep], case.u[keep], y[keep]], delimiter=",", header="t,u,y",
               comments="")
    model.write_text(json.dumps(case.model.to_dict()))
    p = _main(capsys, data, "--model", model, "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["leading"] == "transport_delay"
    assert out["params"]["delay"] == pytest.approx(case.params["delay"], rel=0.1)
    assert "actual interval" in out["time_base"] and "missing" in out["time_base"]
    assert isinstance(out["indistinguishable"], list)
    assert isinstance(out["next_experiment"], str)
    assert (out["next_experiment"] == "") == (out["indistinguishable"] == [])


def test_shipped_thermal_step_is_a_tie_not_a_rate_limit_verdict(tmp_path, capsys):
    """Issue 11: on data/thermal/step.csv (one step) with the bench's own nominal model the
    old report named rate_limit over transport_delay by 28.850 to 28.842 and said "large vs
    small input changes". Now: a tie that includes the delay, and the next experiment."""
    from labkit.io import load
    from labkit.io.paths import data_path

    path = data_path("thermal", "step.csv", must_exist=False)
    if not path.exists():
        pytest.skip("data/thermal/step.csv not generated on this machine")
    plant = load(path).meta["plant"]
    model = tmp_path / "thermal.json"
    model.write_text(json.dumps({"num": [plant["k"]], "den": [plant["tau"], 1.0],
                                 "u0": 0.0, "y0": plant["ambient"]}))
    p = _main(capsys, path, "--model", model, "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    named = {out["leading"], *out["indistinguishable"]}
    assert "transport_delay" in named and len(named) >= 2
    assert out["effect"] is None and out["undecided"][0] == out["leading"]
    assert out["next_experiment"]
    assert "more slowly than small ones" not in out["explanation"]


def test_readme_example_heads_with_the_tie(capsys):
    """Issue 20, done means: the README's example heads its report with the tie, not one of
    its members (the bench has a 5 s dead time and a 2 s sensor lag)."""
    from labkit.io.paths import data_path

    path = data_path("thermal", "step.csv", must_exist=False)
    model = data_path("samples", "MODEL.json", must_exist=False)
    if not (path.exists() and model.exists()):
        pytest.skip("data/thermal/step.csv or data/samples/MODEL.json not generated")
    p = _main(capsys, path, "--model", model)
    assert p.returncode == 0, p.stderr
    head = p.stdout.splitlines()[0]
    assert head.startswith("effect: undecided between "), head
    assert "transport_delay" in head and "extra_pole" in head
    assert "Verdict: undecided between" in p.stdout


def test_out_of_scale_model_is_refused_with_exit_2(files, tmp_path, capsys):
    """Issue 21: num [1e15], den [1e-15, 1] was a LinAlgError (exit 1)."""
    _, data, _ = files
    m = tmp_path / "huge.json"
    m.write_text('{"num": [1e15], "den": [1e-15, 1]}')
    p = _main(capsys, data, "--model", m, "--json")
    assert p.returncode == 2 and p.stdout == "" and p.stderr.count("\n") == 1
    assert "out of scale" in p.stderr and "Traceback" not in p.stderr


def test_bad_plot_suffix_is_refused_before_the_analysis(files, tmp_path, capsys):
    """Issue 21: --plot out.xyz failed after the whole analysis; now it is refused first
    (even the data file is not read: a missing one would be another message)."""
    _, _, model = files
    p = _main(capsys, tmp_path / "missing.csv", "--model", model, "--plot", tmp_path / "out.xyz")
    assert p.returncode == 2 and p.stderr.count("\n") == 1
    assert "out.xyz" in p.stderr and ".png" in p.stderr


def test_model_file_booleans_and_paths_that_are_no_file_are_refused(tmp_path):
    """Issue 21: "dt": true is not 1 s, "num": [true] is not [1]; a MODEL path that is a folder
    or a FIFO says what it is, not "does not exist"."""
    import json as _json
    import os as _os
    import subprocess as _sp
    import sys as _sys

    data = "data/thermal/step.csv"
    cases = {"dt": {"num": [1.0], "den": [1.0, 1.0], "dt": True},
             "num": {"num": [True], "den": [1.0, 1.0]}}
    for key, model in cases.items():
        m = tmp_path / f"{key}.json"
        m.write_text(_json.dumps(model))
        p = _sp.run([_sys.executable, "-m", "labkit", "diagnose", data, "--model", str(m)],
                    capture_output=True, text=True, timeout=120)
        assert p.returncode == 2 and f"'{key}' holds a boolean" in p.stderr, p.stderr
    fifo = tmp_path / "fifo.json"
    _os.mkfifo(fifo)
    for path in (tmp_path, fifo):
        p = _sp.run([_sys.executable, "-m", "labkit", "diagnose", data, "--model", str(path)],
                    capture_output=True, text=True, timeout=120)
        assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
        assert "does not exist" not in p.stderr and str(path) in p.stderr, p.stderr
