"""Chapter 7 on records it has never seen (issue 11, "done means").

The battery of :mod:`labkit.discrepancy.independent` produces its hidden effects by physics
(the motor bench's Coulomb friction and amplifier rails, the seed-000 board's RC block, the
thermal bench's dead time, the Arduino ADC's real step, mechanisms integrated on a 16x finer
grid by scipy) and never by the effect code the candidates are fitted with. Thresholds: at
least 97 % with the exact nominal model, 95 % with one off by up to 7 % in gain and 10 % in
time scale, 90 % with two effects at once, 95 % on jittered logs with missing samples; false
alarms on ``none`` at most 5 %. This test runs one case per combination (the benchmark,
``python -m labkit bench --only discrepancy``, runs three).
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from labkit.discrepancy import diagnose, independent
from labkit.discrepancy.independent import correct, physics_battery

KINDS = {"exact": 0.97, "off": 0.95, "two": 0.90, "jitter": 0.95}


@pytest.fixture(scope="module")
def results():
    out = {}
    for kind in KINDS:
        rows = []
        for case in physics_battery(kind):
            d = diagnose(case.model, case.t, case.u, case.y)
            rows.append((case, d))
        out[kind] = rows
    return out


def test_the_battery_is_written_without_the_fitting_code():
    src = Path(independent.__file__).read_text(encoding="utf-8")
    for node in ast.walk(ast.parse(src)):
        if isinstance(node, ast.ImportFrom):
            assert not (node.module or "").startswith("labkit.discrepancy"), node.module
        if isinstance(node, ast.Import):
            assert not any(a.name.startswith("labkit.discrepancy") for a in node.names)


def test_the_battery_covers_the_issue(results):
    exact = [c for c, _ in results["exact"]]
    sources = {c.source for c in exact}
    assert {"motor bench", "thermal bench", "circuit bench", "Arduino 10-bit ADC"} <= sources
    assert {c.effect for c in exact} == set(independent.SINGLE)
    two = [c for c, _ in results["two"]]
    assert all(len(c.truth) == 2 and c.truth[0] in independent.INPUT_EFFECTS
               and c.truth[1] in independent.OUTPUT_EFFECTS for c in two)
    for c, _ in results["jitter"]:
        d = np.diff(c.t)
        med = float(np.median(d))
        assert d.min() < 0.99 * med and np.max(d[d < 1.5 * med]) > 1.01 * med   # jitter
        assert np.any(d > 1.8 * med)                                           # missing


@pytest.mark.parametrize("kind", list(KINDS))
def test_accuracy(results, kind):
    rows = results[kind]
    good = [correct(c, d) for c, d in rows]
    misses = [(c.name, d.effects) for (c, d), g in zip(rows, good) if not g]
    print(f"\n{kind}: {sum(good)}/{len(good)}; misses: {misses}")
    assert np.mean(good) >= KINDS[kind], misses


def test_false_alarms_on_none(results):
    nones = [d for rows in results.values() for c, d in rows if not c.truth]
    assert len(nones) >= 4
    assert np.mean([d.effect != "none" for d in nones]) <= 0.05


def test_jittered_records_say_how_they_were_simulated(results):
    for c, d in results["jitter"]:
        assert "each actual interval" in d.time_base and "missing" in d.time_base
        if correct(c, d) and c.truth:
            assert d.gap_after < 1.3 * d.noise_floor, c.name


# ------------------------------------------------------------------ honest ties
def test_single_step_third_order_ties_and_the_next_experiment_breaks_it():
    """Done means: a single step of the 3rd-order board against eq 12 returns extra_pole
    or a tie that includes it, with a next experiment; running the generated experiment on
    the virtual bench names extra_pole alone, with block 1's time constant."""
    from labkit.boards import F28335
    from labkit.discrepancy import cases

    c = independent.single_step_third_order()
    d = diagnose(c.model, c.t, c.u, c.y)
    named = {d.effect, *d.indistinguishable}
    assert "extra_pole" in named
    assert d.indistinguishable and d.next_experiment
    js = d.to_dict()
    assert js["indistinguishable"] == d.indistinguishable
    assert js["next_experiment"] == d.next_experiment
    # never a pattern the record does not contain: one input change
    assert "large input changes more slowly than small" not in d.explanation
    assert "Tie:" in d.explanation and "1 input change" in d.explanation
    exp = d.experiment(board=F28335)
    assert exp.u.min() >= F28335.u_min and exp.u.max() <= F28335.u_max
    assert np.allclose([F28335.quantize_u(v) for v in exp.u[:50]], exp.u[:50])
    rec = cases.circuit_run(exp.u, exp.Ts, seed=3)
    d2 = diagnose(c.model, rec)
    assert d2.effect == "extra_pole" and d2.indistinguishable == [] and d2.next_experiment == ""
    assert d2.params["tau"] == pytest.approx(1 / 613.9, rel=0.05)


# ------------------------------------------------------------------ the linear part
def test_real_reference_capture_reaches_the_noise_floor_with_the_linear_part_refitted():
    """Done means: eq 12 against the real whole-plant step (SCT_bloco1ord/ALL0003, REFA):
    with the effect in and the linear part re-fitted, gap_after <= 1.2x the noise floor;
    the report says what moved. Without the re-fit it stays above."""
    from labkit.discrepancy import NominalModel, cases
    from labkit.handouts import SEED000_EQ12

    rec = cases.seed000_reference_record()
    if rec is None:
        pytest.skip("the real captures (sct2_projeto1) are not on this machine")
    m = NominalModel(SEED000_EQ12.num, SEED000_EQ12.den, u0=1.0, y0=rec.meta["y0"])
    d = diagnose(m, rec)
    assert "extra_pole" in {d.effect, *d.indistinguishable}
    assert d.linear["applied"] and d.linear["moves"]
    assert d.gap_after <= 1.2 * d.noise_floor
    assert "Linear part re-fitted" in d.explanation
    assert all(m_["text"] in d.explanation for m_ in d.linear["moves"])
    plain = diagnose(m, rec, refit_linear=False, candidates=("extra_pole",))
    assert plain.gap_after > d.gap_after


def test_the_refit_reports_the_damping_it_moved():
    """A damping error (zeta 0.5 vs 0.7) is no library effect: with the re-fit the model's
    damping moves to the truth, within the stated tolerance, and the gap reaches the floor."""
    from labkit.discrepancy import AugmentedModel, NominalModel

    rng = np.random.default_rng(0)
    t = np.linspace(0, 60, 5000)
    u = np.repeat([0.0, 0.6, -0.4, 1.0, -1.0, 0.3, 0.8, -0.6, 0.2, 0.0], 500)
    truth = NominalModel([1.0], [1.0, 1.0, 1.0])
    y = AugmentedModel(truth).simulate(t, u) + 0.005 * rng.standard_normal(t.size)
    d = diagnose(NominalModel([1.0], [1.0, 1.4, 1.0]), t, u, y)
    assert d.effect == "none" and not d.model_right
    moves = {m["parameter"]: m for m in d.linear["moves"]}
    damp = moves["the damping of the pole pair"]
    assert damp["nominal"] == pytest.approx(0.7) and damp["fitted"] == pytest.approx(0.5, abs=0.02)
    assert "moved from 0.7 to" in d.explanation
    assert d.gap_after < 1.2 * 0.005


# ------------------------------------------------------------------ noise, long records
def test_coloured_noise_is_seen_by_the_pre_trigger_floor():
    """A right model, coloured (low-pass) noise: the second-difference floor is far too low,
    the pre-trigger segment sees the real floor, and the model is not blamed."""
    from labkit.discrepancy import AugmentedModel, NominalModel
    import scipy.signal

    rng = np.random.default_rng(4)
    t = np.arange(5000) * 0.01
    u = np.where(t >= 5.0, 1.0, 0.0)
    u[2500:] = -0.5
    m = NominalModel([2.0], [1.0, 1.0])
    noise = scipy.signal.lfilter([0.1], [1.0, -0.9], rng.standard_normal(t.size)) * 0.02
    y = AugmentedModel(m).simulate(t, u) + noise
    d = diagnose(m, t, u, y)
    assert d.noise["pre_trigger"] > 3 * d.noise["white"]
    assert d.noise_floor == pytest.approx(float(np.std(noise)), rel=0.35)
    assert d.effect == "none" and d.model_right
    assert not d.noise["whiteness"]["white"]


def test_long_record_cost_and_the_report_says_it_decimated():
    long_c = independent.long_record(600_000)
    short = independent.long_record(5000)
    ds = diagnose(short.model, short.t, short.u, short.y)
    dl = diagnose(long_c.model, long_c.t, long_c.u, long_c.y)
    assert ds.effect == dl.effect == "dead_zone"
    assert dl.params["width"] == pytest.approx(0.3, rel=0.05)
    assert dl.data_reduction["samples"] == 600_000 and dl.data_reduction["decimation"] > 1
    assert f"every {dl.data_reduction['decimation']}th sample" in dl.explanation
    assert dl.y_after.size == 600_000 and dl.gap_after < 1.2 * long_c.noise_std
    # the cost ratio (goal <= 10) is the benchmark figure diagnose_cost_ratio_600k
