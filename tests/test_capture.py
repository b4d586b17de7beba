"""Capture object, labkit logs, plain CSV and Tektronix files: good and malformed input."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from labkit.io import Capture, CaptureError, CaptureFormatError, LogWriter, load
from labkit.io.tektronix import load_folder, parse_settings, write_tek_folder

T0, DT, N = -0.0046, 2e-5, 2500


def _tek_folder(tmp_path, index=2):
    t = T0 + np.arange(N) * DT
    y = 1.0 + 0.5 * (t > 0) * (1 - np.exp(-np.clip(t, 0, None) / 0.003))
    trig = 0.8 + 1.0 * (t > 0)
    return write_tek_folder(tmp_path, index, T0, DT, {"CH1": trig, "CH2": y},
                            {"CH1": 0.5, "CH2": 0.09}, 5e-3, averages=128), t, y


# ----------------------------------------------------------------------- good input ----

def test_tek_folder_round_trip(tmp_path):
    folder, t, y = _tek_folder(tmp_path)
    cap = load(folder)
    assert cap.names == ["CH1", "CH2"]
    np.testing.assert_allclose(cap.t, t, atol=1e-15)
    # 8-bit vertical at 0.09 V/div: 25 levels per division -> 3.6 mV steps
    assert np.max(np.abs(cap["CH2"] - y)) <= 0.09 / 25 / 2 + 1e-9
    h = cap.meta["CH2"]
    assert h["sample_interval"] == pytest.approx(DT)
    assert h["trigger_point"] == pytest.approx(230)
    assert h["vertical_scale"] == pytest.approx(0.09)
    assert h["probe_atten"] == 10 and h["model"] == "TDS1012C-EDU"
    s = cap.meta["settings"]
    assert (s["acquisition_mode"], s["averages"], s["trigger_source"]) == ("AVERAGE", 128, "EXT")
    # a single channel file reads alone too
    one = load(folder / "F0002CH2.CSV")
    assert one.names == ["CH2"] and np.array_equal(one["CH2"], cap["CH2"])


def test_capture_helpers(tmp_path):
    folder, t, y = _tek_folder(tmp_path)
    cap = load(folder)
    assert cap.baseline("CH2") == pytest.approx(1.0, abs=2e-3)
    assert cap.step_time("CH1") == pytest.approx(0.0, abs=DT)
    part = cap.slice(0.0, 0.01)
    assert part.t[0] >= 0 and part.t[-1] <= 0.01 and len(part) == 501
    assert cap.shift_time(-1.0).t[0] == pytest.approx(T0 + 1.0)
    with pytest.raises(CaptureError, match="no channel 'CH3'.*CH1, CH2"):
        cap["CH3"]
    with pytest.raises(CaptureError, match="no samples between"):
        cap.slice(1.0, 2.0)
    with pytest.raises(CaptureError, match="no samples of 'CH2' before"):
        cap.slice(0.001).baseline("CH2")


def test_log_round_trip_is_lossless(tmp_path):
    rng = np.random.default_rng(1)
    t = np.cumsum(rng.uniform(1e-4, 2e-3, 300))
    chans = {"u": rng.normal(size=300), "y": rng.normal(size=300) * 1e-7}
    cap = Capture.from_arrays(t, chans, units={"u": "V", "y": "A"},
                              meta={"bench": "x", "seed": np.int64(3), "K": [1.5, 2]})
    path = cap.save(tmp_path / "sub" / "log.csv")
    back = load(path)
    assert np.array_equal(back.t, t)
    assert all(np.array_equal(back[k], v) for k, v in chans.items())
    assert back.units == {"t": "s", "u": "V", "y": "A"}
    assert back.meta == {"bench": "x", "seed": 3, "K": [1.5, 2]}


def test_log_writer_appends_and_flushes(tmp_path):
    path = tmp_path / "dev.csv"
    w = LogWriter(path, ["r", "y", "u"], units={"y": "V"}, meta={"port": "virtual"})
    w.append(0.001, 1.0, 0.25, 0.5)
    # flushed: readable before close (a crashed kernel loses nothing written so far)
    assert load(path)["y"].tolist() == [0.25]
    w.append_rows([[0.002, 1.0, 0.3, 0.6], [0.003, 1.0, 0.35, 0.7]])
    w.close()
    cap = load(path)
    assert cap["u"].tolist() == [0.5, 0.6, 0.7] and cap.meta == {"port": "virtual"}


def test_plain_csv_and_tclab_header(tmp_path):
    p = tmp_path / "tclab.csv"
    p.write_text("Time,T1,T2,Q1,Q2\n0,22.84,22.84,50.0,0.0\n1.0,22.9,22.84,50.0,0.0\n")
    cap = load(p)
    assert cap.names == ["T1", "T2", "Q1", "Q2"] and cap.units["T1"] == "degC"
    q = tmp_path / "units.csv"
    q.write_text("t [s],u [V],y (degC)\r\n0,1,2\r\n0.5,1,2.5\r\n")
    cap = load(q)
    assert cap.units == {"t": "s", "u": "V", "y": "degC"} and cap["y"].tolist() == [2, 2.5]


def test_parse_settings_relative_paths():
    s = parse_settings(":ACQUIRE:MODE AVERAGE;NUMAVG 128;:HORIZONTAL:VIEW MAIN;MAIN:SCALE 5.0E-3;"
                       ':TRIGGER:MAIN:EDGE:SOURCE EXT;COUPLING DC;:CH1:YUNIT "V"')
    assert s["ACQUIRE:NUMAVG"] == "128" and s["HORIZONTAL:MAIN:SCALE"] == "5.0E-3"
    assert s["TRIGGER:MAIN:EDGE:COUPLING"] == "DC" and s["CH1:YUNIT"] == "V"


# -------------------------------------------------------------------- malformed input ----
GOOD_CSV = "t,u,y\n0,0,0\n0.1,1,0.2\n0.2,1,0.4\n"


def _edit_tek(folder, name, fn):
    p = folder / name
    lines = p.read_text().splitlines(keepends=True)
    p.write_text("".join(fn(lines)))
    return p


def _replace_field(lines, row, col, value):
    f = lines[row].rstrip("\n").split(",")
    f[col] = value
    lines[row] = ",".join(f) + "\n"
    return lines


PLAIN_CASES = {
    "empty": ("", "empty file", None),
    "whitespace": ("  \n\n  \n", "empty file", None),
    "header_only": ("t,u,y\n", "no data rows", 1),
    "truncated_row": ("t,u,y\n0,0,0\n0.1,1\n", "truncated row", 3),
    "too_many_fields": ("t,u,y\n0,0,0,9\n", "4 fields", 2),
    "non_numeric": ("t,u,y\n0,0,0\n0.1,abc,0.2\n", "'abc' is not a number", 3),
    "empty_cell": ("t,u,y\n0,0,0\n0.1,,0.2\n", "'(empty)' is not a number", 3),
    "nan": ("t,u,y\n0,0,0\n0.1,1,nan\n", "NaN/Inf", 3),
    "inf": ("t,u,y\n0,0,0\n0.1,inf,1\n", "NaN/Inf", 3),
    "time_decreasing": ("t,u,y\n0,0,0\n0.2,1,0\n0.1,1,0\n", "time is decreasing", 4),
    "time_duplicated": ("t,u,y\n0,0,0\n0.1,1,0\n0.1,1,0\n", "time is duplicated", 4),
    "no_time_column": ("u,y\n0,0\n1,1\n", "unknown format", 1),
    "duplicate_names": ("t,y,y\n0,0,0\n", "duplicated column names", 1),
    "empty_name": ("t,,y\n0,0,0\n", "empty name", 1),
    "binary": ("\x00\x01\x02garbage", "binary data", None),
    "log_bad_json": ("# labkit-log v1\n# meta: {nope\nt,y\n0,1\n", "bad JSON in the meta", 2),
    "log_wrong_version": ("# labkit-log v9\nt,y\n0,1\n", "unsupported log version", 1),
    "log_meta_not_object": ("# labkit-log v1\n# meta: [1]\nt,y\n0,1\n", "JSON object", 2),
    "log_no_header": ("# labkit-log v1\n# meta: {}\n", "no header row", None),
    "underscore_number": ("t,u,y\n0,0,0\n0.1,1,1_000\n", "'1_000' is not a number", 3),
    "time_column_only": ("t\n0\n0.1\n", "only the time column", 1),
    "semicolon_separated": ("t;u;y\n0;0;0\n0,1;1;0,2\n", "separated by ';'", 1),
}


@pytest.mark.parametrize("case", sorted(PLAIN_CASES))
def test_malformed_plain_and_log_files(tmp_path, case):
    text, msg, line = PLAIN_CASES[case]
    p = tmp_path / f"{case}.csv"
    p.write_bytes(text.encode("latin-1"))
    with pytest.raises(CaptureFormatError) as exc:
        load(p)
    err = exc.value
    assert msg in str(err) and str(p) in str(err)
    if line is not None:
        assert err.line == line and f"line {line}" in str(err)


TEK_CASES = {
    # name: (file edit, expected message, expected line or None)
    "tek_truncated_row": (lambda L: L[:100] + [",,,0.1\n"] + L[101:], "truncated row", 101),
    "tek_non_numeric_value": (lambda L: _replace_field(L, 40, 4, "  x.xx"), "is not a number", 41),
    "tek_non_numeric_time": (lambda L: _replace_field(L, 500, 3, "--"), "is not a number", 501),
    "tek_nan_value": (lambda L: _replace_field(L, 700, 4, "nan"), "NaN/Inf", 701),
    "tek_time_duplicated": (lambda L: _replace_field(L, 1000, 3, L[999].split(",")[3]),
                            "time is duplicated", 1001),
    "tek_time_decreasing": (lambda L: _replace_field(L, 1000, 3, "-1.0"), "time is decreasing",
                            1001),
    "tek_record_truncated": (lambda L: L[:1800], "Record Length 2500 but the file has 1800", 1800),
    "tek_bad_header_number": (lambda L: _replace_field(L, 1, 1, "fast"), "'Sample Interval'", 2),
    "tek_unknown_header": (lambda L: _replace_field(L, 12, 0, "Colour"), "unknown header field",
                           13),
    "tek_missing_header": (lambda L: _replace_field(L, 8, 0, ""), "missing ['Vertical Scale']",
                           None),
    "tek_blank_line": (lambda L: L[:300] + ["\n"] + L[300:], "empty line", 301),
}


@pytest.mark.parametrize("case", sorted(TEK_CASES))
def test_malformed_tektronix_files(tmp_path, case):
    folder, _, _ = _tek_folder(tmp_path)
    edit, msg, line = TEK_CASES[case]
    p = _edit_tek(folder, "F0002CH2.CSV", edit)
    for target in (p, folder):          # the file alone and the folder that holds it
        with pytest.raises(CaptureFormatError) as exc:
            load(target)
        assert msg in str(exc.value) and "F0002CH2.CSV" in str(exc.value)
        if line is not None:
            assert exc.value.line == line


def test_folder_channels_of_different_lengths(tmp_path):
    folder, _, _ = _tek_folder(tmp_path)
    t = np.arange(1000) * DT
    short = write_tek_folder(tmp_path / "short", 2, 0.0, DT, {"CH2": t}, {"CH2": 0.1}, 5e-3)
    shutil.copy(short / "F0002CH2.CSV", folder / "F0002CH2.CSV")
    with pytest.raises(CaptureFormatError, match="1000 samples, but F0002CH1.CSV .* 2500"):
        load_folder(folder)


def test_folder_time_bases_differ(tmp_path):
    folder, _, _ = _tek_folder(tmp_path)
    other = write_tek_folder(tmp_path / "o", 2, T0, 2 * DT, {"CH2": np.zeros(N)}, {"CH2": 0.1},
                             5e-3)
    shutil.copy(other / "F0002CH2.CSV", folder / "F0002CH2.CSV")
    with pytest.raises(CaptureFormatError, match="time base differs"):
        load(folder)


def test_folder_without_tek_files_and_missing_path(tmp_path):
    (tmp_path / "ALL0009").mkdir()
    (tmp_path / "ALL0009" / "notes.txt").write_text("hi")
    with pytest.raises(CaptureFormatError, match="folder without Tektronix"):
        load(tmp_path / "ALL0009")
    # the folder that holds ALLnnnn folders (a whole USB stick): the error names them
    with pytest.raises(CaptureFormatError, match="capture folders ALL0009: give one of them"):
        load(tmp_path)
    with pytest.raises(CaptureFormatError, match="no such file or folder"):
        load(tmp_path / "nope.csv")


def test_bad_settings_file(tmp_path):
    folder, _, _ = _tek_folder(tmp_path)
    (folder / "F0002TEK.SET").write_text("garbage settings")
    with pytest.raises(CaptureFormatError, match="F0002TEK.SET.*not a Tektronix settings"):
        load(folder)


def test_save_with_meta_that_is_not_json_is_a_clear_error(tmp_path):
    cap = Capture.from_arrays([0.0, 1.0], {"y": [1.0, 2.0]}, meta={"board": object()})
    with pytest.raises(CaptureError, match="cannot write the log .*object is not JSON"):
        cap.save(tmp_path / "log.csv")
    assert not (tmp_path / "log.csv").exists()      # no half-written file


def test_capture_rejects_bad_arrays():
    with pytest.raises(CaptureError, match="has 2 samples but t has 3"):
        Capture.from_arrays([0, 1, 2], {"y": [1, 2]})
    with pytest.raises(CaptureError, match="not strictly increasing"):
        Capture.from_arrays([0, 1, 1], {"y": [1, 2, 3]})


def test_malformed_case_count():
    n = len(PLAIN_CASES) + len(TEK_CASES) + 5   # + the folder/settings cases above
    assert n >= 20


# ------------------------------------------------------------------------ real data ----

def test_every_real_capture_loads(sct2_data):
    csvs = sorted(sct2_data.rglob("*.CSV"))
    assert len(csvs) >= 30
    for p in csvs:
        cap = load(p)
        assert len(cap) == 2500 and len(cap.names) == 1
        h = cap.meta[cap.names[0]]
        assert h["model"] == "TDS1012C-EDU" and h["probe_atten"] == 10
        # time axis is the header's: t_i = (i - trigger_point) * dt
        np.testing.assert_allclose(cap.t[0], -h["trigger_point"] * h["sample_interval"],
                                   atol=1e-12)
    folders = sorted(sct2_data.glob("*/ALL*"))
    assert len(folders) == 17
    for f in folders:
        cap = load(f)
        assert cap.meta["settings"]["acquisition_mode"] == "AVERAGE"
        assert cap.meta["settings"]["averages"] == 128
    ref = load(sct2_data / "SCT_bloco1ord" / "ALL0003")
    assert ref.names == ["CH1", "CH2", "REFA"]


def test_real_tclab_loads(tclab_csv):
    cap = load(tclab_csv)
    assert cap.names == ["T1", "T2", "Q1", "Q2"] and len(cap) == 901
    assert cap["Q1"][0] == 50.0 and cap.units["T1"] == "degC"
    assert json.dumps(cap.meta) == "{}"


# ----------------------------------------------------- the one strict reader (issue 12) ----

@pytest.mark.parametrize("head, scale", [("t [ms]", 1e-3), ("t [us]", 1e-6), ("t (s)", 1.0),
                                         ("time_ms", 1e-3), ("t [\u00b5s]", 1e-6),
                                         ("Time", 1.0), ("t_us", 1e-6)])
def test_time_units_are_converted_to_seconds(tmp_path, head, scale):
    p = tmp_path / "u.csv"
    p.write_text(f"{head},y\n" + "".join(f"{k},{k * k}\n" for k in range(10)), encoding="utf-8")
    cap = load(p)
    np.testing.assert_allclose(cap.t, np.arange(10) * scale, rtol=1e-15)
    assert cap.units["t"] == "s"
    if scale != 1.0:
        assert cap.meta["time_unit"]["seconds_per_unit"] == scale


@pytest.mark.parametrize("head, msg", [("t [Hz]", "frequency axis"), ("t [h]", "not a time unit"),
                                       ("t [V]", "not a time unit"),
                                       ("t_ms [s]", "says ms in its name and s")])
def test_unknown_time_units_are_refused(tmp_path, head, msg):
    p = tmp_path / "u.csv"
    p.write_text(f"{head},y\n0,1\n1,2\n")
    with pytest.raises(CaptureFormatError, match=msg) as exc:
        load(p)
    assert exc.value.line == 1


def test_a_log_units_line_in_ms_is_honoured(tmp_path):
    p = tmp_path / "log.csv"
    p.write_text('# labkit-log v1\n# meta: {}\n# units: {"t": "ms"}\nt,y\n0,1\n5,2\n')
    assert load(p).t[-1] == pytest.approx(5e-3)


def _tek_edit_header(folder, name, key, value):
    p = folder / name
    lines = p.read_text().splitlines(keepends=True)
    for i, ln in enumerate(lines):
        if ln.startswith(key + ","):
            f = ln.split(",")
            f[1] = value
            lines[i] = ",".join(f)
    p.write_text("".join(lines))


def test_tektronix_horizontal_units(tmp_path):
    folder, t, _ = _tek_folder(tmp_path)
    _tek_edit_header(folder, "F0002CH2.CSV", "Horizontal Units", "Hz")
    for target in (folder / "F0002CH2.CSV", folder):
        with pytest.raises(CaptureFormatError, match="Hz: a frequency axis .*FFT") as exc:
            load(target)
        assert "F0002CH2.CSV" in str(exc.value)
    folder2, _, _ = _tek_folder(tmp_path / "b")
    _tek_edit_header(folder2, "F0002CH1.CSV", "Horizontal Units", "ms")
    cap = load(folder2 / "F0002CH1.CSV")
    np.testing.assert_allclose(cap.t, t * 1e-3, rtol=1e-9, atol=1e-15)
    assert cap.meta["CH1"]["time_unit"]["file"] == "ms"


def test_torn_last_row_of_a_log_is_dropped_with_a_warning(tmp_path):
    from labkit.io import CaptureWarning

    p = tmp_path / "run.csv"
    with LogWriter(p, ["u", "y"]) as log:
        for k in range(1503):
            log.append(k * 1e-3, 0.5, k * 0.01)
    good = p.read_bytes()
    for torn in (b"1.503,0.5", b"1.503,0.", b"1.5", b"1.503,0.5,15.0"):
        p.write_bytes(good + torn)
        with pytest.warns(CaptureWarning, match="line 1508: torn last row dropped"):
            cap = load(p)
        assert len(cap) == 1503 and cap["y"][-1] == pytest.approx(15.02)
        assert cap.meta["torn_last_row"]["line"] == 1508
    p.write_bytes(good[:-1])                        # a complete row lost only its line end
    with pytest.warns(CaptureWarning):
        assert len(load(p)) == 1502
    p.write_bytes(good + b"1.503,0.5\n")           # a short row that ended: not torn
    with pytest.raises(CaptureFormatError, match="truncated row"):
        load(p)


def test_torn_last_row_of_a_plain_csv(tmp_path):
    from labkit.io import CaptureWarning

    p = tmp_path / "t.csv"
    p.write_text("t,y\n0,1\n0.1,2\n0.2,")
    with pytest.warns(CaptureWarning, match="line 4"):
        assert len(load(p)) == 2
    p.write_text("t,y\n0,1\n0.1,2\n0.2,3")         # no final line break but complete: kept
    assert len(load(p)) == 3


def test_special_files_are_refused_without_blocking(tmp_path):
    import os

    fifo = tmp_path / "fifo.csv"
    os.mkfifo(fifo)
    with pytest.raises(CaptureFormatError, match="FIFO"):
        load(fifo)
    loop = tmp_path / "loop.csv"
    loop.symlink_to(loop)
    with pytest.raises(CaptureFormatError, match="symbolic link loop"):
        load(loop)
    dang = tmp_path / "dang.csv"
    dang.symlink_to(tmp_path / "nowhere.csv")
    with pytest.raises(CaptureFormatError, match="dangling symbolic link"):
        load(dang)
    with pytest.raises(CaptureFormatError, match="character device"):
        load("/dev/null")
    good = tmp_path / "good.csv"
    good.write_text("t,y\n0,1\n1,2\n")
    link = tmp_path / "link.csv"
    link.symlink_to(good)
    assert len(load(link)) == 2                      # a link to a file is fine


def test_size_and_row_limits(tmp_path, monkeypatch):
    from labkit.io import capture

    p = tmp_path / "big.csv"
    p.write_text("t,y\n" + "".join(f"{k},{k}\n" for k in range(1000)))
    monkeypatch.setattr(capture, "MAX_FILE_BYTES", 1000)
    with pytest.raises(CaptureFormatError, match="larger than the"):
        load(p)
    monkeypatch.setattr(capture, "MAX_FILE_BYTES", 1 << 20)
    monkeypatch.setattr(capture, "MAX_ROWS", 999)
    with pytest.raises(CaptureFormatError, match="1000 data rows: more than the 999"):
        load(p)


@pytest.mark.parametrize("value", ["1e13", "-2e300", "1e400"])
def test_huge_values_are_refused(tmp_path, value):
    p = tmp_path / "h.csv"
    p.write_text(f"t,y\n0,1\n0.1,{value}\n")
    with pytest.raises(CaptureFormatError, match="out of range|NaN/Inf") as exc:
        load(p)
    assert exc.value.line == 3


def test_columns_reads_only_the_named_channels(tmp_path):
    p = tmp_path / "notes.csv"
    p.write_text("t,u,note,y\n0,0,start,1\n0.1,1,,2\n")
    with pytest.raises(CaptureFormatError, match="'start' is not a number"):
        load(p)
    cap = load(p, columns=["u", "y"])
    assert cap.names == ["u", "y"] and cap["y"].tolist() == [1.0, 2.0]
    with pytest.raises(CaptureFormatError, match="no column 'z'"):
        load(p, columns=["z"])


def test_read_json_is_strict(tmp_path):
    from labkit.io import JsonFileError, read_json

    p = tmp_path / "m.json"
    for text, msg in [("{", "not valid JSON"), ('{"a": NaN}', "NaN"),
                      ('{"a": 1e999}', "out of range"), ('{"a": 1e300}', "out of range"),
                      ("[" * 50 + "]" * 50, "nested 50 levels"),
                      ('{"a": ' + "1" * 5000 + "}", "5000 digits"),
                      ('{"a": 1, "a": 2}', "appears twice"), ("", "empty")]:
        p.write_text(text)
        with pytest.raises(JsonFileError, match=msg) as exc:
            read_json(p, "model file")
        assert str(p) in str(exc.value)
    p.write_text('{"num": [1.0], "den": [1, 2]}')
    assert read_json(p) == {"num": [1.0], "den": [1, 2]}
    p.write_bytes(b'{"a": "\xff"}')
    with pytest.raises(JsonFileError, match="not UTF-8"):
        read_json(p, "model file")


def test_tektronix_time_column_must_agree_with_the_header(tmp_path):
    folder, _, _ = _tek_folder(tmp_path)
    _tek_edit_header(folder, "F0002CH2.CSV", "Sample Interval", "2.000000e-08")
    with pytest.raises(CaptureFormatError, match="advances by 2e-05 s per sample but the "
                       "header says Sample Interval 2e-08 s") as exc:
        load(folder)
    assert "F0002CH2.CSV" in str(exc.value) and exc.value.line == 2


def test_capture_time_is_seconds_at_the_door():
    with pytest.raises(CaptureError, match="capture time is in seconds"):
        Capture.from_arrays([0, 1], {"y": [1, 2]}, units={"t": "ms"})
    assert Capture.from_arrays([0, 1], {"y": [1, 2]}, units={"t": "s"}).units["t"] == "s"
