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
