"""Files and exports that used to give a wrong answer with exit 0, or a misleading message
(issue 21): each reproduction with the answer it must give (the right one, or exit 2 with
one line on stderr naming the file)."""

from __future__ import annotations

import json
import os
import shutil
import stat
import subprocess
import sys

import control as ct
import numpy as np
import pytest

from labkit import cli, export
from labkit.design import pid_controller
from labkit.io import CaptureWarning, load
from labkit.io.paths import PROJECT_ROOT
from labkit.metrics import MetricsError, step_metrics
from labkit.plant import IdentifiedPlant, PlantFileError
from labkit.plant import load as load_board

BENCH = PROJECT_ROOT / "data" / "ch1" / "plant" / "ALL0000"     # CH1 output, CH2 edge, EXT


def run(capsys, *argv):
    """(exit status, stdout, stderr) of ``python -m labkit ARGV`` in-process; an error is
    one line."""
    rc = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    assert "Traceback" not in err and "internal error" not in err, err
    if rc == 2:
        assert len([ln for ln in err.splitlines() if ": error: " in ln]) == 1, err
    return rc, out, err


def _first_order_table(path, pulse_end=None, noise=1e-5):
    t = np.round(np.arange(-100, 500) * 0.01, 10)
    u = ((t >= 0) & (t < (pulse_end if pulse_end is not None else np.inf))).astype(float)
    y = ct.forced_response(ct.tf([1.0], [0.2, 1.0]), t - t[0], u).outputs
    y = y + noise * np.random.default_rng(1).standard_normal(t.size)
    path.write_text("t,u,y\n" + "".join(f"{a!r},{b!r},{c!r}\n" for a, b, c in
                                         zip(t.tolist(), u.tolist(), y.tolist())))
    return path


# ------------------------------------------------------------------------------ files --
def test_a_last_row_cut_inside_its_last_field_is_dropped_with_a_warning(tmp_path, capsys):
    rows = "t,y\n" + "".join(f"{k / 1000!r},{1.99999998 if k >= 50 else 0.99999999!r}\n"
                             for k in range(-50, 200))
    full, torn = tmp_path / "full.csv", tmp_path / "torn.csv"
    full.write_text(rows)
    torn.write_text(rows + "0.2,1")                  # was 0.2,1.99999998 when interrupted
    with pytest.warns(CaptureWarning, match="line 252: torn last row dropped.*'1'.*cut short"):
        cap = load(torn)
    assert len(cap) == len(load(full)) and cap["y"][-1] == 1.99999998
    rc, out, err = run(capsys, "metrics", torn, "--json")
    assert rc == 0 and json.loads(out)["notes"] == ["torn last row (line 252) dropped"]
    torn.write_text(rows + "0.2,1.99999998")         # complete but unterminated: kept
    assert len(load(torn)) == len(load(full)) + 1


def test_a_scope_folder_without_its_output_file_is_not_measured_on_the_trigger_edge(
        tmp_path, capsys):
    folder = tmp_path / "ALL0000"
    folder.mkdir()
    for name in ("F0000CH2.CSV", "F0000TEK.SET"):        # CH1 (the output) is missing
        shutil.copy(BENCH / name, folder / name)
    assert load(folder).meta["settings"]["trigger_source"] == "EXT"
    rc, _, err = run(capsys, "metrics", folder)
    assert rc == 2 and "no output channel: CH2: it is a logic edge" in err
    rc, out, _ = run(capsys, "metrics", folder, "--channel", "CH2", "--json")
    assert rc == 0 and json.loads(out)["rise_time"] < 1e-4      # asked for: the edge's rise
    (folder / "F0000TEK.SET").unlink()                   # and without the settings
    for argv in (["metrics", folder], ["identify", folder, "--model", "first"]):
        rc, _, err = run(capsys, *argv)
        assert rc == 2 and "CH2: it is a logic edge" in err and str(folder) in err
    # the full folder still measures CH1 and says why CH2 is not used
    rc, out, _ = run(capsys, "metrics", BENCH, "--json")
    assert rc == 0 and json.loads(out)["channel"] == "CH1"
    assert "not CH2: it is a logic edge" in json.loads(out)["channel_choice"]


def test_a_log_saved_with_a_byte_order_mark_keeps_its_units(tmp_path):
    t_ms = np.arange(-100, 500) * 1.0
    y = np.where(t_ms < 0, 0.0, 1 - np.exp(-np.clip(t_ms, 0, None) / 50.0))
    text = ('# labkit-log v1\n# meta: {}\n# units: {"t": "ms"}\nt,y\n'
            + "".join(f"{a!r},{b!r}\n" for a, b in zip(t_ms.tolist(), y.tolist())))
    plain, bom = tmp_path / "plain.csv", tmp_path / "bom.csv"
    plain.write_text(text, encoding="utf-8")
    bom.write_text(text, encoding="utf-8-sig")
    a, b = load(plain), load(bom)
    np.testing.assert_array_equal(b.t, t_ms * 1e-3)
    np.testing.assert_array_equal(a.t, b.t)
    assert step_metrics(b.t, b["y"]).rise_time == pytest.approx(0.05 * np.log(9), rel=1e-2)


def test_a_pulse_record_is_refused_not_measured(tmp_path, capsys):
    pulse = load(_first_order_table(tmp_path / "pulse.csv", pulse_end=3.0, noise=1e-6))
    with pytest.raises(MetricsError, match="not a step response.*returns towards"):
        step_metrics(pulse.t, pulse["y"])
    rc, _, err = run(capsys, "metrics", tmp_path / "pulse.csv")
    assert rc == 2 and "not a step response" in err
    step = load(_first_order_table(tmp_path / "step.csv"))   # the same step, held: measured
    assert step_metrics(step.t, step["y"]).rise_time == pytest.approx(0.2 * np.log(9), rel=2e-2)


def test_the_default_channel_hint_names_only_channels_that_could_be_the_output(
        tmp_path, capsys):
    f = tmp_path / "flat.csv"                    # an input column u, a flat output y
    f.write_text("t,u,y\n" + "".join(f"{k / 100},{float(k >= 0)},1.0\n"
                                     for k in range(-20, 100)))
    for argv in (["metrics", f], ["identify", f, "--model", "first"]):
        rc, _, err = run(capsys, *argv)
        assert rc == 2 and "no step" in err and "used by default" not in err


def test_non_utf8_file_names_print_under_a_strict_utf8_stdout(tmp_path):
    name = os.fsdecode(b"x\xff.csv")
    shutil.copy(BENCH / "F0000CH1.CSV", tmp_path / name)
    env = {**os.environ, "PYTHONIOENCODING": "utf-8"}            # errors="strict"
    for argv in (["metrics", name], ["identify", name, "--model", "first"]):
        p = subprocess.run([sys.executable, "-m", "labkit", *argv], cwd=tmp_path, env=env,
                           capture_output=True, text=True, errors="replace")
        assert p.returncode == 0, p.stderr
        assert p.stdout.startswith("x\\udcff.csv  channel CH1")


# -------------------------------------------------------------------- paths and outputs --
def _special_paths(tmp_path):
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    loop = tmp_path / "loop.json"
    loop.symlink_to(loop)
    return {"a FIFO": fifo, "a folder": tmp_path, "a character device": "/dev/null",
            "symbolic link loop": loop}


def test_a_board_path_that_is_not_a_file_says_what_it_is(tmp_path):
    for kind, path in _special_paths(tmp_path).items():
        with pytest.raises(PlantFileError, match=kind) as info:
            load_board(path)
        assert str(path) in str(info.value) and "no such" not in str(info.value)


def test_a_chain_of_45_links_is_not_called_a_loop(tmp_path):
    target = _first_order_table(tmp_path / "data.csv")
    prev = target
    for k in range(45):
        link = tmp_path / f"l{k}.csv"
        link.symlink_to(prev)
        prev = link
    with pytest.raises(ValueError, match="a chain of 45 symbolic links") as info:
        load(prev)
    assert "loop" not in str(info.value)
    assert len(load(tmp_path / "l30.csv")) == len(load(target))   # 31 links: followed


def test_save_never_replaces_a_device_node_or_names_a_temporary_file(tmp_path, capsys):
    before = os.stat("/dev/null")
    for target, kind in (("/dev/null", "a character device"), (tmp_path, "a folder")):
        rc, _, err = run(capsys, "identify", BENCH, "--model", "first", "--save", target)
        assert rc == 2 and f"--save {target}: is {kind}" in err and ".tmp" not in err
    after = os.stat("/dev/null")
    assert stat.S_ISCHR(after.st_mode) and after.st_rdev == before.st_rdev
    fifo = tmp_path / "plot.png"
    os.mkfifo(fifo)
    rc, _, err = run(capsys, "metrics", BENCH, "--plot", fifo)
    assert rc == 2 and f"--plot {fifo}: is a FIFO" in err


def test_written_files_get_the_mode_of_a_plain_open(tmp_path):
    old = os.umask(0o027)
    try:
        plant = IdentifiedPlant((1.0,), (0.2, 1.0), source="s")
        board = plant.save(tmp_path / "board.json")
        pi = pid_controller(Kp=0.3335, Ti=0.21, Ts=1e-3, umin=0.0, umax=5.0)
        design = export.save_design(pi, tmp_path / "D.json", plant=([1.0], [0.2, 1.0]))
        header = export.write_header(pi, tmp_path / "p.h", plant=([1.0], [0.2, 1.0]))
        for path in (board, design, header):
            assert stat.S_IMODE(path.stat().st_mode) == 0o640, path
        header.chmod(0o644)                          # an existing file keeps its mode
        export.write_header(pi, header, plant=([1.0], [0.2, 1.0]))
        assert stat.S_IMODE(header.stat().st_mode) == 0o644
    finally:
        os.umask(old)


# ----------------------------------------------------------------------------- export --
PI = dict(Kp=10.0, Ti=0.02, Ts=1e-3, umin=-10.0, umax=10.0)
FIRST = {"num": [1.0], "den": [0.02, 1.0], "dt": 0.0, "name": "G"}


def _loop_poles(delay):
    return export.check_export(pid_controller(**PI), {**FIRST, "delay": delay})["loop_poles"]


def test_the_dead_time_is_in_the_closed_loop_check(tmp_path, capsys):
    pi = pid_controller(**PI)
    assert len(_loop_poles(0.002)) == len(_loop_poles(0.0)) + 2     # z^-2: two more poles
    with pytest.raises(export.ExportError, match="unstable"):
        export.check_export(pi, {**FIRST, "delay": 0.005})     # stable without it
    path = export.save_design(pi, tmp_path / "D.json", plant={**FIRST, "delay": 0.002})
    assert json.loads(path.read_text())["plant"]["delay"] == 0.002
    rc, out, _ = run(capsys, "export", path, "--target", "arduino", "-o", tmp_path / "p.h")
    assert rc == 0 and "closed loop checked with the plant's dead time of 0.002 s" in out
    assert "dead time 0.002 s" in (tmp_path / "p.h").read_text()
    d = json.loads(path.read_text())
    d["plant"]["delay"] = 1.0                                   # 1000 periods
    path.write_text(json.dumps(d))
    rc, _, err = run(capsys, "export", path, "--target", "arduino", "-o", tmp_path / "p.h")
    assert rc == 2 and "dead time 1 s is 1000 periods" in err
    d["plant"]["delay"] = True
    path.write_text(json.dumps(d))
    rc, _, err = run(capsys, "export", path, "--target", "arduino", "-o", tmp_path / "p.h")
    assert rc == 2 and "plant delay must be a dead time >= 0 [s], got True" in err


def test_a_fractional_dead_time_is_discretised_exactly():
    G, Ts, delay = ct.tf([1.0], [0.002, 0.03, 1.0]), 1e-3, 2.4e-3
    num, den = export._plant_z({"num": [1.0], "den": [0.002, 0.03, 1.0], "dt": 0.0,
                                "delay": delay}, Ts)
    u = np.random.default_rng(0).standard_normal(40)
    y = ct.forced_response(ct.tf(num, den, Ts), np.arange(40) * Ts, u).outputs
    fine = 600                                      # the held, delayed input on a fine grid
    tf = np.arange(40 * fine) * (Ts / fine)
    k = np.floor((tf - delay) / Ts + 1e-9).astype(int)
    uf = np.where(k >= 0, u[np.clip(k, 0, 39)], 0.0)
    yc = ct.forced_response(G, tf, uf).outputs[::fine]
    assert np.max(np.abs(y - yc)) < 2e-3 * np.max(np.abs(y))


def test_a_static_gain_is_a_valid_plant():
    pi = pid_controller(**PI)
    checks = export.check_export(pi, ([0.5], [1.0]))
    assert np.max(np.abs(checks["loop_poles"])) < 1.0
    text = export.header(pi, plant={"num": [0.5], "den": [1.0]})
    assert "G(s) = (0.5) / (1)" in text


def test_save_design_refuses_what_export_refuses(tmp_path):
    pi = pid_controller(**PI)
    pi.design["informative"] = 1e16
    with pytest.raises(export.ExportError, match=r"1e\+16 is out of range"):
        export.save_design(pi, tmp_path / "D.json", plant=FIRST)
    assert not (tmp_path / "D.json").exists()
    with pytest.raises(export.ExportError, match="unstable"):
        export.save_design(pid_controller(**PI), tmp_path / "D.json",
                           plant={**FIRST, "delay": 0.005})


def test_a_period_mismatch_shows_the_digits_that_differ():
    pi = pid_controller(**PI)
    pi.design["Ts"] = 0.0010000001
    with pytest.raises(export.ExportError,
                       match=r"design\['Ts'\] = 0.0010000001 s but Ts = 0.001 s"):
        export.controller_period(pi)
