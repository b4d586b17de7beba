"""data/bench/avr_cycles.json (chapter 6's float-vs-Q15 figures): what
labkit.benchmarks.avr_cycles writes, reads and derives from it."""

from __future__ import annotations

import json

import numpy as np
import pytest
from needs import need_tools

from labkit import LabkitError
from labkit.benchmarks import avr_cycles
from labkit.toolchain import SIMAVR
from labkit.fixedpoint import FixedController


def test_shipped_file_is_current_and_complete():
    data = avr_cycles.load()
    assert not data["stale"], "firmware changed: python -m labkit data regenerate --only bench"
    cyc = data["cycles"]
    for case in ("pid", "sos2", "rst4", "rst8_max", "ss4_max", avr_cycles.CASE):
        assert cyc[case] > 0 and cyc[f"{case}_q15"] > 0
        assert cyc[f"{case}_q15"] < cyc[case], f"{case}: Q15 is not faster than float32"


def test_fresh_measurement_equals_the_shipped_file():
    need_tools(*SIMAVR)
    fresh = avr_cycles.measure()
    assert all(fresh["golden_ok"].values())
    assert fresh["cycles"] == avr_cycles.load()["cycles"]   # simavr counts exactly


def test_chapter6_case_is_the_design_in_q15():
    d = avr_cycles.chapter6_design()
    assert len(d.R) == 4 and len(d.S) == 4                    # eq 49: degree 3
    assert abs(float(np.sum(d.R)) - float(d.T[0])) < 1e-12     # T = R(1)
    name, fixed, fvec, rq, yq, uq, uf = avr_cycles.chapter6_case(d)
    assert name == "rst_ch6" and len(rq) == len(yq) == len(uq) == len(uf) == 64
    assert FixedController("RST", fixed.words).run(rq, yq) == list(uq)
    # Q15 and float32 agree to a few LSB of 5 V where neither clamps
    free = (np.asarray(uf) > 0.05) & (np.asarray(uf) < 4.95)
    assert free.any()
    assert np.max(np.abs(np.asarray(uq)[free] * 5.0 / 32768 - np.asarray(uf)[free])) < 0.2


def test_max_rate_and_errors(tmp_path):
    assert avr_cycles.max_rate(1600) == pytest.approx(7500.0)
    assert avr_cycles.max_rate(1600, spare=0.0) == pytest.approx(10000.0)
    with pytest.raises(LabkitError, match="cycles"):
        avr_cycles.max_rate(0)
    with pytest.raises(avr_cycles.BenchFileError, match="regenerate --only bench"):
        avr_cycles.load(tmp_path / "none.json")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"cycles": {"pid": 1}}))
    with pytest.raises(avr_cycles.BenchFileError, match="rst_ch6"):
        avr_cycles.load(bad)
    bad.write_text("{")
    with pytest.raises(ValueError, match="not JSON"):
        avr_cycles.load(bad)


def test_without_simavr_the_shipped_measurement_is_kept(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(avr_cycles, "simavr_available", lambda: False)
    written = avr_cycles.generate_data(tmp_path, 7)
    assert written == [tmp_path / "bench" / "avr_cycles.json"]
    assert written[0].read_bytes() == avr_cycles.bench_file().read_bytes()
    assert "not measured again" in capsys.readouterr().err
