"""``python -m labkit metrics`` and ``identify`` through a subprocess."""

import json
import subprocess
import sys

import pytest

from labkit.io.paths import PROJECT_ROOT, data_path


def _run(*args):
    return subprocess.run([sys.executable, "-m", "labkit", *map(str, args)],
                          capture_output=True, text=True, cwd=PROJECT_ROOT, timeout=60)


FIELDS = {"y0", "yinf", "rise_time", "delay_time", "peak_time", "peak", "overshoot",
          "settling_time"}


def test_metrics_json_on_bench_folder_and_single_csv():
    folder = data_path("ch1", "plant", "ALL0000")
    p = _run("metrics", folder, "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert FIELDS <= set(out) and out["channel"] == "CH1"
    from labkit.io import load
    from labkit.metrics import step_metrics

    cap = load(folder)
    ref = step_metrics(cap.t, cap["CH1"])
    for k in FIELDS:
        assert out[k] == pytest.approx(getattr(ref, k), rel=1e-12)
    p = _run("metrics", folder / "F0000CH1.CSV", "--band", "0.02", "--json")
    assert p.returncode == 0, p.stderr
    out2 = json.loads(p.stdout)
    assert out2["band"] == 0.02 and out2["settling_time"] > out["settling_time"]


def test_metrics_plain_csv_default_channel_y(tmp_path):
    import numpy as np

    t = np.linspace(-0.1, 1, 1101)
    y = np.where(t < 0, 0, 1 - np.exp(-t / 0.1))
    f = tmp_path / "step.csv"
    f.write_text("t,u,y\n" + "".join(f"{float(a)!r},{1.0 if a >= 0 else 0.0},{float(b)!r}\n"
                                     for a, b in zip(t, y)))
    p = _run("metrics", f, "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["channel"] == "y"
    assert out["rise_time"] == pytest.approx(0.1 * np.log(9), rel=2e-3)


def test_identify_json():
    folder = data_path("ch1", "plant", "ALL0000")
    p = _run("identify", folder, "--model", "third", "--u0", "1.0", "--u1", "1.5", "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert {"num", "den", "delay", "rms", "fit_percent"} <= set(out)
    assert len(out["den"]) == 4 and out["den"][0] == 1.0 and out["delay"] == 0.0
    assert out["rms"] < 2e-3 and out["fit_percent"] > 98
    truth = json.loads(data_path("ch1", "truth.json").read_text())["sections"]["plant"]
    assert out["den"][-1] == pytest.approx(truth["den"][-1], rel=0.03)
    p = _run("identify", folder, "--model", "fopdt", "--json")
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["delay"] > 0


def test_bad_channel_lists_the_channels():
    p = _run("metrics", data_path("ch1", "block2", "ALL0000"), "--channel", "CH3", "--json")
    assert p.returncode == 2
    assert "CH3" in p.stderr and "CH1, CH2" in p.stderr
    assert p.stdout == ""


def test_missing_file_is_exit_1_with_clear_message(tmp_path):
    missing = tmp_path / "ALL9999"
    for cmd in (("metrics", missing, "--json"), ("identify", missing, "--model", "second")):
        p = _run(*cmd)
        assert p.returncode == 2
        assert str(missing) in p.stderr and "no such file" in p.stderr
        assert "Traceback" not in p.stderr


def test_flat_record_is_a_clear_error(tmp_path):
    f = tmp_path / "flat.csv"
    f.write_text("t,y\n" + "".join(f"{i / 100},{1.0}\n" for i in range(100)))
    p = _run("metrics", f, "--json")
    assert p.returncode == 2 and "no step" in p.stderr and "Traceback" not in p.stderr


def test_default_channel_without_a_step_names_the_other_channels(tmp_path):
    # seed-000 SCT2 captures carry the output on CH2: the default CH1 has no step
    f = tmp_path / "two.csv"
    f.write_text("t,y,y2\n" + "".join(f"{i / 100},{1.0},{1.0 + (i >= 20)}\n"
                                      for i in range(-20, 100)))
    for cmd in (["metrics", f, "--json"], ["identify", f, "--model", "first", "--json"]):
        p = _run(*cmd)
        assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr
        assert "no step" in p.stderr and "channel y was used by default" in p.stderr
        assert "also has y2: choose with --channel" in p.stderr
    p = _run("metrics", f, "--channel", "y", "--json")       # asked for: no hint
    assert p.returncode == 2 and "by default" not in p.stderr
    p = _run("metrics", f, "--channel", "y2", "--t0", "0.2", "--json")
    assert p.returncode == 0 and json.loads(p.stdout)["yinf"] == pytest.approx(2.0)


def test_negative_t0_and_defaults_in_help(tmp_path):
    import numpy as np

    t = np.linspace(-0.1, 1, 1101)
    y = np.where(t < -1e-3, 0, 1 - np.exp(-np.clip(t + 1e-3, 0, None) / 0.1))
    f = tmp_path / "step.csv"
    f.write_text("t,y\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, y)))
    a = _run("metrics", f, "--t0", "-1e-3", "--json")
    b = _run("metrics", f, "--t0=-1e-3", "--json")
    assert a.returncode == 0, a.stderr
    assert json.loads(a.stdout) == json.loads(b.stdout)
    assert json.loads(a.stdout)["t0"] == -1e-3
    h = _run("metrics", "--help")
    assert h.returncode == 0 and "(default: 0.05)" in h.stdout and "(default: 0.0)" in h.stdout
    h = _run("identify", "--help")
    text = " ".join(h.stdout.split())
    assert "from the input column, else 1.0" in text and "from the input column, else 1.5" in text


def test_time_in_ms_gives_figures_in_seconds(tmp_path):
    import numpy as np

    t = np.linspace(-100, 1000, 1101)                        # ms
    y = np.where(t < 0, 0, 1 - np.exp(-np.clip(t, 0, None) / 100.0))
    f = tmp_path / "ms.csv"
    f.write_text("t [ms],y\n" + "".join(f"{float(a)!r},{float(b)!r}\n" for a, b in zip(t, y)))
    p = _run("metrics", f, "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["rise_time"] == pytest.approx(0.1 * np.log(9), rel=3e-3)   # s, not ms
    assert out["notes"] == ["time read in ms, converted to s"]
    p = _run("metrics", f)
    assert "note: time read in ms" in p.stdout and "rise 10-90%   219." in p.stdout


def test_channel_choice_is_named_and_the_trigger_is_refused(tmp_path):
    from labkit.io.tektronix import write_tek_folder
    import numpy as np

    t = -0.005 + np.arange(2500) * 2e-5
    step = 1.0 * (t > 0)
    y = 0.5 * (t > 0) * (1 - np.exp(-np.clip(t, 0, None) / 0.005))
    folder = write_tek_folder(tmp_path, 1, -0.005, 2e-5, {"CH1": y, "CH2": step},
                              {"CH1": 0.1, "CH2": 0.5}, 5e-3, trigger_source="CH2")
    p = _run("metrics", folder, "--json")
    assert p.returncode == 0, p.stderr
    out = json.loads(p.stdout)
    assert out["channel"] == "CH1"
    assert "not CH2: it is the scope's trigger source (CH2)" in out["channel_choice"]
    p = _run("metrics", folder, "--channel", "CH2")
    assert p.returncode == 2 and "trigger source" in p.stderr
    p = _run("metrics", folder / "F0001CH1.CSV", "--json")                 # a lone file
    assert p.returncode == 0 and json.loads(p.stdout)["channel"] == "CH1"
    # a folder without CH1: CH2 (the trigger) is not used silently
    (folder / "F0001CH1.CSV").unlink()
    p = _run("metrics", folder)
    assert p.returncode == 2 and "no output channel: CH2" in p.stderr
    assert "trigger source" in p.stderr and "is the output's file missing?" in p.stderr
    p = _run("metrics", tmp_path / "ALL0001" / "F0001CH2.CSV", "--json")   # the lone edge
    assert p.returncode == 2 and "CH2: it is a logic edge" in p.stderr


def test_plot_into_a_missing_folder_is_a_clear_error(tmp_path):
    folder = data_path("ch1", "plant", "ALL0000")
    p = _run("metrics", folder, "--plot", tmp_path / "nope" / "step.png")
    assert p.returncode == 2 and "does not exist" in p.stderr and "Traceback" not in p.stderr
    p = _run("metrics", folder, "--plot", tmp_path / "step.png")
    assert p.returncode == 0, p.stderr
    assert (tmp_path / "step.png").stat().st_size > 1000


def test_bad_arguments_exit_2_with_one_line(tmp_path):
    folder = data_path("ch1", "plant", "ALL0000")
    for args in (["metrics", folder, "--t0", "nan"], ["metrics", folder, "--band", "x"],
                 ["identify", folder, "--model", "first", "--u1", "nan"],
                 ["identify", folder, "--model", "first", "--u0", "1e300"],
                 ["metrics"], ["metrics", folder, "--bogus"]):
        p = _run(*args)
        assert p.returncode == 2, (args, p.stderr)
        assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def test_exit_1_is_for_the_unexpected_with_a_bug_report_line(monkeypatch, capsys, tmp_path):
    from labkit import cli
    from labkit.commands import metrics as cmd

    def boom(args):
        raise ZeroDivisionError("division by zero")

    monkeypatch.setattr(cmd, "run", boom)
    assert cli.main(["metrics", "x.csv"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "internal error: ZeroDivisionError" in err[0]
    assert "bug in labkit" in err[0] and "report" in err[0]

    def missing(args):
        open(tmp_path / "no" / "such.png", "w")

    monkeypatch.setattr(cmd, "run", missing)
    assert cli.main(["metrics", "x.csv"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(tmp_path / "no" / "such.png") in err[0]


def test_a_torn_row_warning_is_one_line(tmp_path, capsys):
    from labkit import cli

    f = tmp_path / "torn.csv"
    f.write_text("t,y\n" + "".join(f"{k / 100},{float(k >= 20)}\n" for k in range(100))
                 + "1.0,")
    assert cli.main(["metrics", str(f), "--t0", "0.195"]) == 0
    cap = capsys.readouterr()
    assert cap.err.strip() == (f"labkit metrics: warning: {f}, line 102: torn last row "
                               "dropped (column 'y': '(empty)' is not a number): '1.0,'")
    assert "note: torn last row (line 102) dropped" in cap.out
