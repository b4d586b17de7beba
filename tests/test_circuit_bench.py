"""The chapter-1 virtual bench: circuit model, scope model, shipped data, Monte Carlo."""

import json
import math

import numpy as np
import pytest
from datafiles import first_difference

from labkit.io import load
from labkit.identify import fit_step
from labkit.metrics import model_step_metrics, step_metrics
from labkit.io.paths import data_path
from labkit.virtual.base import Plant
from labkit.virtual.circuit import (NOMINAL, TOLERANCE, CircuitError, CircuitParams,
                                    CircuitPlant, generate_data, tolerance_corners,
                                    tolerance_monte_carlo)
from labkit.virtual.scope import Scope


def test_nominal_board_matches_seed_table1():
    p = CircuitParams()
    assert p.R1 == pytest.approx(17875.0)
    assert p.p1 == pytest.approx(1 / (10e3 * 150e-9))
    assert p.wn == pytest.approx(1 / math.sqrt(17875 * 68e3 * 700e-9 * 100e-9))
    m1 = model_step_metrics(p.tf("AB"))
    assert m1.rise_time == pytest.approx(3.29e-3, rel=0.01)      # table 1: 3.29 ms
    m2 = model_step_metrics(p.tf("BC"))
    assert m2.overshoot == pytest.approx(19.25, abs=0.15)         # table 1: 19.25 %
    assert m2.settling_time == pytest.approx(49.0e-3, rel=0.015)  # table 1: 49.0 ms


def test_plant_is_a_bench_plant_and_matches_the_linear_model():
    p = CircuitParams.manufactured(7)
    t = np.arange(-100, 2500) * 1e-4
    for section in ("AB", "BC", "AC"):
        plant = CircuitPlant(p, section=section, u_init=1.0)
        assert isinstance(plant, Plant)
        y = plant.simulate(t, np.where(t >= 0, 1.5, 1.0))
        ref = p.step(t, section, 1.0, 1.5)
        assert np.max(np.abs(y - ref)) < 2e-5, section
    plant = CircuitPlant(p)
    plant.reset(1.2)
    v = plant.step(1.2, 1e-3)
    assert isinstance(v, float)
    assert v == pytest.approx(1.2 * p.input_gain + p.offset1 + p.offset2, abs=1e-9)
    assert set(plant.outputs()) == {"A", "B", "C", "M"}


def test_exact_linear_step_agrees_with_rk4():
    plant = CircuitPlant(CircuitParams.manufactured(5), u_init=1.0)
    x = plant.x
    lin = plant._linear_step(x, 1.5, 1e-3)
    assert lin is not None
    assert np.allclose(lin, plant._rk4(x, 1.5, 1e-3), atol=1e-8)
    near_rail = plant.equilibrium(0.01)
    assert plant._linear_step(near_rail, 0.01, 1e-3) is None   # RK4 with clamps there


def test_op_amp_rails_of_the_5v_supply():
    plant = CircuitPlant(CircuitParams(), section="AC", u_init=0.0)
    t = np.arange(0, 3000) * 1e-4
    y = plant.simulate(t, np.full(t.size, 3.3))
    # the linear model overshoots to 3.3 * 1.19 = 3.9 V; the op-amp stops at 3.5 V
    assert y.max() == pytest.approx(3.5, abs=1e-9)
    assert y[-1] == pytest.approx(3.3, abs=1e-3)
    plant.reset(0.0)
    assert plant.step(10.0, 1.0) == pytest.approx(3.3, abs=1e-6)  # PWM average <= 3.3 V
    with pytest.raises(CircuitError):
        CircuitPlant(section="XY")
    with pytest.raises(CircuitError):
        plant.step(1.0, 0.0)


def test_manufactured_board_is_seeded_and_within_tolerance():
    a, b = CircuitParams.manufactured(3), CircuitParams.manufactured(3)
    assert a == b and a != CircuitParams.manufactured(4)
    for k, v in NOMINAL.items():
        assert abs(getattr(a, k) / v - 1) <= TOLERANCE[k]


def test_scope_model_quantises_averages_and_clips():
    sc = Scope(horizontal_scale=25e-3, vertical_scale={"CH1": 0.09})
    assert sc.dt == pytest.approx(1e-4) and sc.time()[250] == 0.0
    rng = np.random.default_rng(0)
    sig = np.where(sc.time_fine() >= 0, 1.5, 1.0)
    out = sc.acquire({"CH1": sig}, rng, centers={"CH1": 1.25})
    v = out["CH1"]
    lsb = 0.09 / 25
    center = -sc.offsets["CH1"]                       # the header's Vertical Offset
    assert center == pytest.approx(347 * lsb)          # screen centre on a whole LSB
    assert v.size == 2500
    assert np.allclose(np.round((v - center) / lsb), (v - center) / lsb, atol=1e-6)
    # averaging 128 acquisitions of 8 mV noise leaves well under one LSB of noise
    assert np.std(v[:240]) < lsb
    assert abs(np.mean(v[:240]) - 1.0) < lsb / 2
    sc1 = Scope(vertical_scale={"CH1": 0.01}, averages=1)
    clipped = sc1.acquire({"CH1": np.full(sc1.time_fine().size, 5.0)}, rng,
                          centers={"CH1": 0.0})["CH1"]
    assert clipped.max() == pytest.approx(127 * 0.01 / 25)


def test_generate_data_is_deterministic_and_matches_shipped(tmp_path):
    paths = generate_data(tmp_path, 2019)
    assert (tmp_path / "ch1" / "truth.json") in paths
    for p in paths:
        assert p.is_file() and (tmp_path / "ch1") in p.parents
        shipped = data_path("ch1", *p.relative_to(tmp_path / "ch1").parts)
        diff = first_difference(shipped.read_bytes(), p.read_bytes())
        assert diff is None, f"{shipped} is stale ({diff}): regenerate"
    cap = load(tmp_path / "ch1" / "plant" / "ALL0000")
    assert cap.names == ["CH1", "CH2"] and len(cap) == 2500
    assert cap.meta["settings"]["averages"] == 128
    assert cap.meta["CH1"]["model"] == "TDS1012C-EDU"


@pytest.fixture(scope="module")
def truth():
    return json.loads(data_path("ch1", "truth.json").read_text())


def _cap(truth, name):
    return load(data_path("ch1", *truth["sections"][name]["folder"].split("/")))


def test_parameter_recovery_block1(truth):
    cap = _cap(truth, "block1")
    r = fit_step(cap.t, cap["CH1"], "first", u0=1.0, u1=1.5)
    assert 1 / r.params["tau"] == pytest.approx(truth["board"]["p1"], rel=0.02)
    assert r.params["K"] == pytest.approx(truth["board"]["input_gain"], rel=0.02)


def test_parameter_recovery_block2(truth):
    cap = _cap(truth, "block2")
    r = fit_step(cap.t, cap["CH1"], "second", u0=1.0, u1=1.5)
    assert r.params["wn"] == pytest.approx(truth["board"]["wn"], rel=0.02)
    assert r.params["zeta"] == pytest.approx(truth["board"]["zeta"], rel=0.02)


def test_parameter_recovery_plant_third_order(truth):
    cap = _cap(truth, "plant")
    r = fit_step(cap.t, cap["CH1"], "third", u0=1.0, u1=1.5)
    b = truth["board"]
    assert r.params["a"] == pytest.approx(b["p1"], rel=0.02)
    assert r.params["wn"] == pytest.approx(b["wn"], rel=0.02)
    assert r.params["zeta"] == pytest.approx(b["zeta"], rel=0.02)
    assert r.params["K"] == pytest.approx(b["input_gain"], rel=0.02)
    assert r.rms < 2e-3
    m = step_metrics(cap.t, cap["CH1"])
    true_m = model_step_metrics(CircuitParams(**{k: b[k] for k in NOMINAL}).tf("AC"))
    assert m.rise_time == pytest.approx(true_m.rise_time, rel=0.02)
    assert m.overshoot == pytest.approx(true_m.overshoot, abs=0.5)


def test_tolerance_monte_carlo_and_corners():
    mc = tolerance_monte_carlo(n=200, seed=1, section="BC")
    lo, hi = mc.envelope()
    assert np.all(lo <= mc.nominal + 1e-12) and np.all(mc.nominal <= hi + 1e-12)
    ov = mc.metrics["overshoot"]
    assert ov.min() < 19.16 < ov.max()
    assert mc.responses.shape == (200, mc.t.size)
    c = tolerance_corners("AB")
    assert len(c.params) == 9
    tau = 10e3 * 150e-9
    tr = c.metrics["rise_time"]
    assert tr.min() == pytest.approx(math.log(9) * tau * 0.9 * 0.8, rel=2e-3)
    assert tr.max() == pytest.approx(math.log(9) * tau * 1.1 * 1.2, rel=2e-3)
    assert len(tolerance_corners("AC", t=np.linspace(0, 0.2, 401)).params) == 3 ** 7
