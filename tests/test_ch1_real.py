"""Chapter 1 on the real captures of the seed-000 bench and the real TCLab step test.

The captures are shipped in data/real/ (see data/real/README.md).
"""

import math

import numpy as np
import pytest

from labkit.io import load
from labkit.identify import fit_step
from labkit.metrics import MetricsError, step_metrics


def _output_channel(folder):
    # SCT2_*: output on CH2; SCT_* (first series): output on CH1, trigger on CH2
    return "CH2" if folder.parent.name.startswith("SCT2_") else "CH1"


def test_every_real_csv_loads_and_gives_metrics(sct2_data):
    csvs = sorted(sct2_data.rglob("*.CSV"))
    assert len(csvs) >= 30
    folders = sorted({p.parent for p in csvs})
    computed = 0
    for f in csvs:
        cap = load(f)
        assert len(cap) == 2500, f
    for folder in folders:
        cap = load(folder)
        full_window = cap.t[0] < 0          # zoomed captures start after the step
        for ch in cap.names:
            try:
                m = step_metrics(cap.t, cap[ch])
            except MetricsError as exc:
                # only zoomed windows and non-step channels may refuse (clear error)
                assert not (full_window and ch == _output_channel(folder)), (folder, ch)
                if not full_window:      # a window starting after the step: no initial level
                    assert "zoomed window" in str(exc) or "no step" in str(exc), exc
                continue
            assert full_window, (folder, ch)         # zoomed windows never give figures
            computed += 1
            assert math.isfinite(m.rise_time) and m.rise_time >= 0
            assert math.isfinite(m.overshoot) and m.overshoot >= 0
        if full_window:
            m = step_metrics(cap.t, cap[_output_channel(folder)])
            assert 0.4 < m.yinf - m.y0 < 0.6, folder       # the 1.0 -> 1.5 V step
    assert computed >= 22      # full-window channels (CH1 of SCT2_bloco2/ALL0000 has no step)


def _block2_full(sct2_data):
    """The full-window block-2 capture: starts before the trigger, longest record."""
    folders = [load(p) for p in sorted((sct2_data / "SCT2_bloco2").iterdir())]
    full = [c for c in folders if c.t[0] < 0]
    return max(full, key=lambda c: c.t[-1] - c.t[0])


def test_block2_rise_time_and_fit_at_noise_floor(sct2_data):
    cap = _block2_full(sct2_data)
    y = cap["CH2"]
    m = step_metrics(cap.t, y)
    assert m.rise_time == pytest.approx(15.0e-3, rel=0.03)   # seed 000: 15.0 ms
    noise = float(np.std(y[cap.t < 0]))                        # pre-trigger noise floor
    lsb = cap.meta["CH2"]["vertical_scale"] / 25
    second = fit_step(cap.t, y, "second", u0=1.0, u1=1.5)
    third = fit_step(cap.t, y, "third", u0=1.0, u1=1.5)
    for r in (second, third):
        assert r.rms < 3e-3                 # a few mV
        assert r.rms < 1.5 * max(noise, lsb / math.sqrt(12))
        assert r.fit_percent > 98
    assert third.rms <= second.rms * 1.01     # nested models: third is never worse
    # the Sallen-Key block alone: a second-order pair near eq 11 corrected (108.6 rad/s)
    assert second.params["wn"] == pytest.approx(108.6, rel=0.03)
    assert second.params["zeta"] == pytest.approx(0.4997, rel=0.05)
    print(f"block 2: tr {1e3 * m.rise_time:.3f} ms, noise {1e3 * noise:.2f} mV, "
          f"rms second {1e3 * second.rms:.2f} mV, third {1e3 * third.rms:.2f} mV")


def test_tclab_fopdt_fit(tclab_csv):
    cap = load(tclab_csv)
    assert cap["Q1"][0] == 50.0            # 50 % heater step at t = 0
    r = fit_step(cap.t, cap["T1"], "fopdt", u0=0.0, u1=50.0, t0=0.0)
    K, tau, theta = r.params["K"], r.params["tau"], r.delay
    print(f"TCLab FOPDT: K {K:.4f} degC/%, tau {tau:.1f} s, delay {theta:.1f} s, "
          f"rms {r.rms:.3f} degC, fit {r.fit_percent:.2f} %")
    assert r.rms < 0.5
    assert r.fit_percent > 95
    assert 0.3 < K < 1.5 and 60 < tau < 400 and 0 < theta < 60
