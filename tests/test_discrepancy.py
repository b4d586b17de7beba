"""Chapter 7: the effect library, the simulation, diagnose() on hidden effects, the report."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.signal

from labkit import LabkitError
from labkit.discrepancy import AugmentedModel, DiscrepancyError, NominalModel, diagnose
from labkit.discrepancy import cases
from labkit.discrepancy import effects as fx
from labkit.discrepancy.simulate import LinearSim, zoh_tf
from labkit.discrepancy.workflow import holdout_mask, noise_floor


# ------------------------------------------------------------------ effect transforms
def test_dead_zone_and_saturation_are_the_textbook_maps():
    v = np.array([-2.0, -0.5, 0.0, 0.3, 1.0, 3.0])
    assert fx.dead_zone(v, 0.5).tolist() == [-1.5, 0.0, 0.0, 0.0, 0.5, 2.5]
    assert fx.saturation(v, -1.0, 2.0).tolist() == [-1.0, -0.5, 0.0, 0.3, 1.0, 2.0]


def test_backlash_waits_for_the_play_after_a_reversal():
    u = np.concatenate((np.linspace(0, 1, 11), np.linspace(1, 0, 11)[1:]))
    out = fx.backlash(u, 0.2)
    # going up: output trails the input by half the play once the play is taken up
    assert out[10] == pytest.approx(0.9)
    # just after the reversal the output holds until the input has moved back by the play
    assert out[11] == pytest.approx(0.9) and out[12] == pytest.approx(0.9)
    assert out[13] == pytest.approx(0.8)      # input 0.7 + 0.1
    assert out[-1] == pytest.approx(0.1)


def test_rate_limit_run_path_equals_sample_loop():
    dt = 0.01
    u = np.repeat([0.0, 1.0, -0.5, -0.5, 2.0], 100)
    fast = fx.rate_limit(u, 5.0, dt)              # few runs: per-run ramps
    noisy = u + 1e-9 * np.arange(u.size)          # every sample differs: scalar loop
    slow = fx.rate_limit(noisy, 5.0, dt)
    assert np.max(np.abs(fast - slow)) < 1e-6
    assert fast[100] == pytest.approx(0.05)       # one step of rate*dt
    assert fast[119] == pytest.approx(1.0)        # 1.0 reached after 20 samples
    assert np.max(np.abs(np.diff(fast))) <= 5.0 * dt + 1e-12


def test_transport_delay_integer_and_fractional():
    v = np.arange(10, dtype=float)
    assert fx.transport_delay(v, 0.3, 0.1).tolist() == [0, 0, 0] + list(range(7))
    half = fx.transport_delay(v, 0.25, 0.1)
    assert half[5] == pytest.approx(2.5)          # between v[3] and v[2]


def test_quantization_grid_is_recovered_from_the_data():
    rng = np.random.default_rng(0)
    y = np.sin(np.linspace(0, 20, 3000)) * 3 + 0.01 * rng.standard_normal(3000)
    q, o = 0.0732, 0.021
    yq = fx.quantize(y, q, o)
    est = fx.estimate_quantization(yq)
    assert est is not None
    assert est[0] == pytest.approx(q, rel=1e-9)
    assert fx.quantize(np.array([o + 5 * q]), *est)[0] == pytest.approx(o + 5 * q)
    assert fx.estimate_quantization(y) is None    # continuous noise: no grid


# ------------------------------------------------------------------ simulation
@pytest.mark.parametrize("num,den,dt", [
    ([7239000.0], [1, 722.4, 78410, 7239000], 1e-3),      # seed 000 eq 13, Ts = 1 ms
    ([10680.0], [1, 103.3, 10680], 1e-3),                 # eq 12
    ([1.0, 2.0, 3.0], [1.0, 3.0, 3.0, 1.0], 0.1),
    ([1.0], [1.0, 0.0], 0.1),                             # integrator
])
def test_zoh_equals_scipy_cont2discrete(num, den, dt):
    b, a = zoh_tf(np.array(num, float), np.array(den, float), dt)
    ref = scipy.signal.cont2discrete((num, den), dt, method="zoh")
    assert np.allclose(b, np.ravel(ref[0]), atol=1e-12, rtol=1e-9)
    assert np.allclose(a, ref[1], atol=1e-12, rtol=1e-9)


def test_seed000_eq16_from_the_simulation_path():
    """Errata: eq 16 (ZOH of eq 13 at 1 ms) den [1, -2.427244, 1.917951, -0.485585]."""
    m = NominalModel([7239000.0], [1, 722.4, 78410, 7239000])
    b, a = LinearSim(m, 1e-3).coefficients()
    assert np.allclose(a, [1, -2.427244, 1.917951, -0.485585], atol=2e-6)
    assert np.allclose(b[1:], [0.001013, 0.003403, 0.000706], atol=2e-6)


def test_time_scale_is_g_of_a_s():
    m = NominalModel([2.0], [1.0, 1.0])
    v = np.ones(400)
    y = LinearSim(m, 0.01).response(v, a=2.0)
    t = np.arange(400) * 0.01          # ZOH: y[k] at t_k, the input applied from t_0
    assert np.allclose(y, 2.0 * (1 - np.exp(-t / 2.0)), atol=1e-12)


def test_discrete_model_is_retimed_through_the_inverse_zoh():
    cont = NominalModel([3.0], [0.5, 1.0], u0=1.0, y0=2.0)
    b, a = LinearSim(cont, 0.05).coefficients()
    disc = NominalModel(b, a, u0=1.0, y0=2.0, dt=0.05)
    assert disc.retimable
    assert disc.dominant_time_constant() == pytest.approx(0.5, rel=1e-9)
    u = np.repeat([1.0, 2.0, 0.0], 60)
    y1 = AugmentedModel(cont, time_scale=1.1).simulate_dt(0.02, u)
    y2 = AugmentedModel(disc, time_scale=1.1).simulate_dt(0.02, u)
    assert np.allclose(y1, y2, atol=1e-9)


def test_discrete_only_model_needs_its_own_sample_time():
    m = NominalModel([0.0, 0.5], [1.0, 0.0], dt=0.1)      # y[k] = 0.5 u[k-1]: pole at z = 0
    assert not m.retimable
    y = AugmentedModel(m).simulate_dt(0.1, np.ones(5))
    assert y.tolist() == [0.0, 0.5, 0.5, 0.5, 0.5]
    with pytest.raises(DiscrepancyError, match="sampled at"):
        LinearSim(m, 0.05)


@pytest.mark.parametrize("d,msg", [
    ({"num": [1]}, "missing key"),
    ({"num": [1, 2, 3], "den": [1, 1]}, "improper"),
    ({"num": [1], "den": [1, 1], "u0": "x"}, "u0"),
    ({"num": [1], "den": [0, 0]}, "all zeros"),
    ({"num": [1], "den": [1, 1], "dt": -1}, "dt"),
    ({"num": [1], "den": [1, 1], "gain": 2}, "unknown key"),
    ({"num": ["a"], "den": [1, 1]}, "num"),
])
def test_bad_models_are_clear_errors(d, msg):
    with pytest.raises(LabkitError, match=msg):
        NominalModel.from_dict(d, source="MODEL.json")


def test_python_control_models_are_accepted():
    import control

    g = control.tf([2.0], [1.0, 1.0], name="G")
    m = NominalModel.from_lti(control.tf2ss(g), u0=0.5, y0=1.0)
    assert m.dc_gain() == pytest.approx(2.0)
    assert (m.u0, m.y0) == (0.5, 1.0)


# ------------------------------------------------------------------ the workflow
def test_noise_floor_and_holdout_split():
    rng = np.random.default_rng(3)
    t = np.linspace(0, 50, 5000)
    y = np.where(t > 5, 1 - np.exp(-(t - 5)), 0.0) + 0.01 * rng.standard_normal(t.size)
    assert noise_floor(y) == pytest.approx(0.01, rel=0.1)
    m = holdout_mask(5000)
    assert m.sum() == 2500 and np.any(m[:250]) | np.any(m[-250:])


def _staircase(n=5000, T=60.0):
    t = np.linspace(0, T, n)
    u = np.zeros(n)
    for k, lvl in enumerate([0, 0.5, 1.0, -0.3, -1.0, 0.2, 0.8, -0.6, 0.4, 0]):
        u[int(k * n * 0.0973) + (k > 0) * 37:] = lvl
    return t, u


HIDDEN = [
    ("extra_pole", {"tau": 0.2}),
    ("transport_delay", {"delay": 0.2}),
    ("dead_zone", {"width": 0.15}),
    ("saturation", {"lower": -0.7, "upper": 0.6}),
    ("backlash", {"width": 0.2}),
    ("rate_limit", {"rate": 1.0}),
    ("offset", {"offset": 0.1}),
    ("gain_error", {"gain_factor": 1.3}),
]


@pytest.mark.parametrize("effect,params", HIDDEN, ids=[h[0] for h in HIDDEN])
def test_diagnose_names_the_hidden_effect_and_its_size(effect, params):
    rng = np.random.default_rng(11)
    t, u = _staircase()
    nom = NominalModel([2.0], [1.0, 1.0], name="G1")
    y = AugmentedModel(nom, effects={effect: params}).simulate(t, u)
    y = y + 0.01 * rng.standard_normal(t.size)
    d = diagnose(nom, t, u, y)
    assert d.effect == effect
    for k, v in params.items():
        assert d.params[k] == pytest.approx(v, rel=0.05, abs=0.005), k
    assert d.gap_after < 1.2 * 0.01
    assert d.gap_before > 3 * d.gap_after
    assert d.elapsed_s < 2.0
    assert f"Verdict ({effect})" in d.explanation


def test_quantized_output_is_named():
    rng = np.random.default_rng(5)
    t = np.linspace(0, 60, 5000)
    u = np.zeros(t.size)
    for k, lvl in enumerate([0, 0.37, 0.93, -0.21, -0.88, 0.14, 0.71]):
        u[k * 700:] = lvl
    nom = NominalModel([2.0], [1.0, 1.0])
    y = fx.quantize(AugmentedModel(nom).simulate(t, u) + 0.003 * rng.standard_normal(t.size),
                    0.1, 0.03)
    d = diagnose(nom, t, u, y)
    assert d.effect == "quantization"
    assert d.params["step"] == pytest.approx(0.1, rel=1e-6)
    assert d.gap_after < 0.7 * d.recalibration["gap"]


def test_right_model_gets_none_even_when_slightly_off():
    """Gain 5 % and time scale 8 % off, within the re-calibration tolerance: no effect."""
    rng = np.random.default_rng(2)
    t, u = _staircase()
    truth = NominalModel([2.0], [1.0, 1.0])
    nominal = NominalModel([2.0 / 1.05], [1.08, 1.0])
    y = AugmentedModel(truth).simulate(t, u) + 0.01 * rng.standard_normal(t.size)
    d = diagnose(nominal, t, u, y)
    assert d.effect == "none" and d.effects == []
    assert d.recalibration["gain"] == pytest.approx(1.05, rel=0.01)
    assert d.recalibration["time_scale"] == pytest.approx(1 / 1.08, rel=0.01)
    assert d.gap_after == pytest.approx(0.01, rel=0.1)
    assert "right within the noise" in d.explanation
    assert d.model_right and d.to_dict()["model_right"] is True
    assert not any(r["significant"] for r in d.ranking)


def test_second_effect_is_added_when_still_significant():
    rng = np.random.default_rng(4)
    t, u = _staircase()
    nom = NominalModel([2.0], [1.0, 1.0])
    hidden = {"dead_zone": {"width": 0.15}, "offset": {"offset": 0.08}}
    y = AugmentedModel(nom, effects=hidden).simulate(t, u) + 0.01 * rng.standard_normal(t.size)
    d = diagnose(nom, t, u, y)
    assert set(d.effects) == {"dead_zone", "offset"}
    assert d.model.effects["dead_zone"]["width"] == pytest.approx(0.15, rel=0.05)
    assert d.model.effects["offset"]["offset"] == pytest.approx(0.08, rel=0.05)
    assert d.gap_after < 1.2 * 0.01
    # the augmented model simulates on its own
    y_sim = d.model.simulate(t, u)
    assert np.sqrt(np.mean((y - y_sim) ** 2)) == pytest.approx(d.gap_after, rel=1e-9)
    # the whole-record gap is that of both effects, and the verdict says so
    first, second = d.effects
    verdict = d.explanation[d.explanation.index("Verdict"):]
    adding = verdict[verdict.index("Adding"):verdict.index("cuts the RMS gap")]
    assert "(with " in adding and f"{d.gap_after:.3g}" in verdict
    assert f"{first} alone" in verdict and "both effects" in verdict


def test_record_errors_are_clear():
    nom = NominalModel([1.0], [1.0, 1.0])
    t = np.linspace(0, 10, 200)
    with pytest.raises(DiscrepancyError, match="differ in length"):
        diagnose(nom, t, np.zeros(200), np.zeros(199))
    with pytest.raises(DiscrepancyError, match="NaN"):
        diagnose(nom, t, np.full(200, np.nan), np.zeros(200))
    # a gap (missing samples) is a time base; a time that goes back is not, and is named
    t2 = np.concatenate((t[:100], t[100:] + 3.0))
    u2 = (t2 > 1).astype(float)
    assert diagnose(nom, t2, u2, AugmentedModel(nom).simulate(t2, u2)).effect == "none"
    t3 = t.copy()
    t3[120] = t3[118]
    with pytest.raises(DiscrepancyError, match="time does not increase at sample 120"):
        diagnose(nom, t3, u2, np.zeros(200))
    with pytest.raises(DiscrepancyError, match="unknown candidate"):
        diagnose(nom, t, np.zeros(200), np.zeros(200), candidates=("friction",))
    with pytest.raises(DiscrepancyError, match="candidates is empty"):
        diagnose(nom, t, np.ones(200), np.zeros(200), candidates=())
    # an input that never leaves u0 tests nothing: not "the model is right"
    with pytest.raises(DiscrepancyError, match="never leaves the operating point u0 = 0.5"):
        diagnose(nom, t, np.full(200, 0.5), np.zeros(200), u0=0.5)


@pytest.mark.parametrize("model,pole", [
    (NominalModel([1.0], [0.5, -1.0]), "s = 2"),               # a sign typo in den
    (NominalModel([1.0], [1.0, 0.2, -0.1]), "s = 0.2317"),
    (NominalModel([0.1], [1.0, -1.1], dt=0.1), "z = 1.1"),
])
def test_unstable_model_is_a_clear_error(model, pole):
    t = np.linspace(0, 10, 200)
    u = (t > 1).astype(float)
    with pytest.raises(DiscrepancyError, match=f"unstable .*{pole}"):
        diagnose(model, t, u, np.zeros(200))


def test_integrating_model_is_accepted():
    """A pole at s = 0 (motor position) is not unstable for this purpose."""
    t = np.arange(400) * 0.01
    u = np.where((t > 0.5) & (t < 1.5), 1.0, 0.0)
    m = NominalModel([2.0], [0.1, 1.0, 0.0])
    y = AugmentedModel(m).simulate_dt(0.01, u) + 1e-3 * np.random.default_rng(0).standard_normal(400)
    d = diagnose(m, t, u, y, candidates=("offset",))
    assert d.effect == "none" and d.gap_after < 2e-3


def test_report_plot_has_the_two_panels():
    import matplotlib

    matplotlib.use("Agg")
    rng = np.random.default_rng(1)
    t, u = _staircase(2000, 30.0)
    nom = NominalModel([2.0], [1.0, 1.0])
    y = AugmentedModel(nom, effects={"transport_delay": {"delay": 0.25}}).simulate(t, u)
    d = diagnose(nom, t, u, y + 0.01 * rng.standard_normal(t.size))
    fig = d.plot()
    assert len(fig.axes) == 2
    assert len(fig.axes[0].lines) == 3 and len(fig.axes[1].lines) == 2
    assert d.localisation["regions"]            # flagged regions shaded
    assert len(fig.axes[1].patches) == len(d.localisation["regions"])
    js = d.to_dict()
    assert set(js) >= {"effect", "params", "gap_before", "gap_after", "ranking", "explanation"}
    assert all(set(r) >= {"effect", "gap_after", "score"} for r in js["ranking"])
    import matplotlib.pyplot as plt

    plt.close(fig)


# ------------------------------------------------------------------ the real TCLab step
def test_real_tclab_step_with_first_order_model(tclab_csv):
    """A first-order, no-delay model of the real TCLab step (Q1 = 50 % from t = 0): the
    missing effect is the lag between heater and sensor, and adding it shrinks the gap >= 2x."""
    from labkit.io import load
    from labkit.discrepancy.workflow import first_order_model

    cap = load(tclab_csv)
    t, u, y = cap.t, cap["Q1"], cap["T1"]
    model = first_order_model(t, u, y, u0=0.0)
    d = diagnose(model, t, u, y, units={"u": "%", "y": "degC"})
    assert d.effect in ("extra_pole", "transport_delay")
    assert d.gap_before / d.gap_after >= 2.0
    lag = d.params.get("tau", d.params.get("delay"))
    assert 3.0 < lag < 60.0                        # seconds: a sensor/conduction lag
    assert "degC" in d.explanation


def test_saturation_limit_never_reached_is_reported_as_infinite():
    rng = np.random.default_rng(8)
    t = np.linspace(0, 10, 1000)
    u = np.repeat(rng.uniform(0, 2, 20), 50)          # u0 = 0: no room below
    nom = NominalModel([2.0], [1.0, 1.0])
    y = AugmentedModel(nom, effects={"saturation": {"lower": -10.0, "upper": 1.2}}).simulate(t, u)
    d = diagnose(nom, t, u, y + 0.005 * rng.standard_normal(t.size))
    assert d.effect == "saturation"
    assert d.params["upper"] == pytest.approx(1.2, rel=0.01)
    assert d.params["lower"] == -math.inf
    assert d.to_dict()["params"]["lower"] is None       # JSON: null
    assert "input saturation at 1.2 (upper)" in d.explanation


# ------------------------------------------------------------------ the chapter's stories
def test_seed000_story_names_block1_pole_and_the_fixed_model_is_right():
    """Eq 12 against a board whose blocks are eq 6 and the corrected eq 11 (errata): the
    missing pole is block 1's, 1/613.9 s = 1.629 ms; with it added, a fresh record says none."""
    from labkit.discrepancy import cases

    board = cases.seed000_board()
    assert board.p1 == pytest.approx(613.9)
    assert board.wn ** 2 == pytest.approx(11792.0)
    assert 2 * board.zeta * board.wn == pytest.approx(108.5)
    eq12 = NominalModel(*cases.EQ12, u0=1.0, y0=1.0)
    d = diagnose(eq12, cases.circuit_record(board, seed=1))
    assert d.effect == "extra_pole"
    assert d.params["tau"] == pytest.approx(1 / 613.9, rel=0.02)
    assert d.gap_before / d.gap_after > 10
    fixed = d.model.to_nominal()
    assert fixed.den.size == 4                          # third order now
    rec = cases.circuit_record(board, levels=(1.0, 2.1, 1.3, 0.7, 1.7, 2.3, 0.9), seed=7)
    d2 = diagnose(fixed, rec)
    assert d2.effect == "none"
    with pytest.raises(DiscrepancyError, match="not linear"):
        AugmentedModel(eq12, effects={"dead_zone": {"width": 0.1}}).to_nominal()


def test_gap_no_effect_explains_is_not_called_a_right_model():
    """A damping error (zeta 0.5 vs 0.7) is no library effect: the answer is none, but the
    report must not say the model is right."""
    rng = np.random.default_rng(0)
    t, u = _staircase()
    truth = NominalModel([1.0], [1.0, 1.0, 1.0])
    nominal = NominalModel([1.0], [1.0, 1.4, 1.0])
    y = AugmentedModel(truth).simulate(t, u) + 0.005 * rng.standard_normal(t.size)
    d = diagnose(nominal, t, u, y)
    assert d.effect == "none"
    assert not d.model_right and d.to_dict()["model_right"] is False
    assert "no effect of the library explains the gap" in d.explanation
    assert "right within the noise" not in d.explanation


def test_motor_story_names_the_coulomb_dead_zone():
    """Notebook 07 (b): the linear motor model (seed 001 eq 4.18, amplifier gain -5) against
    the bench with Coulomb friction: a dead zone of Ra Tc / Ka of armature voltage."""
    from labkit.virtual.motor import MotorParams

    mp = MotorParams()
    d = diagnose(NominalModel.from_lti(mp.speed_model(amplifier=True)), cases.motor_record(seed=3))
    assert d.effect == "dead_zone"
    assert abs(mp.amp_gain) * d.params["width"] == pytest.approx(mp.dead_zone(), rel=0.05)
    assert d.gap_before > 10 * d.gap_after
    # a torque is not exactly an input dead zone: the report says the rest is left
    assert d.holdout["augmented"] > 1.5 * d.noise_floor
    assert "explains most of the gap, not all of it" in d.explanation


def test_thermal_story_names_the_dead_time():
    """Notebook 07 (c): seed 003's plant without its 5 s dead time (errata k = 6.068): the
    named delay is the dead time plus the LM35's 2 s lag, which acts like more dead time."""
    rec = cases.thermal_record(seed=2019)
    m = rec.meta
    d = diagnose(NominalModel([m["k"]], [m["tau"], 1.0], y0=m["ambient"]), rec)
    assert d.effect == "transport_delay"
    assert m["delay"] < d.params["delay"] <= m["delay"] + m["sensor_tau"] + 1.0
    assert d.gap_before > 5 * d.gap_after
    assert "not all of it" not in d.explanation


# ------------------------------------------------------------------ the next experiment
def test_separating_input_contrasts_and_board_limits():
    from labkit.boards import ARDUINO_UNO
    from labkit.discrepancy.experiment import separating_input

    e = separating_input(names={"rate_limit", "extra_pole", "transport_delay"}, u0=2.0,
                         amplitude=1.0, tau=0.1, Ts=1e-3, effect_time=0.01, board=ARDUINO_UNO)
    assert e.parts == ["amplitudes", "fast"]
    assert e.u[0] == ARDUINO_UNO.quantize_u(2.0) and e.t[1] == pytest.approx(1e-3)
    steps = np.abs(np.diff(e.u))
    steps = steps[steps > 0.02]
    assert steps.max() > 2.0 * steps.min()          # several amplitudes
    assert 0.0 <= e.u.min() and e.u.max() <= 5.0
    dz = separating_input(names={"dead_zone", "gain_error"}, u0=0.0, amplitude=2.0, tau=1.0,
                          Ts=0.01)
    assert "small" in dz.parts and np.any((np.abs(dz.u) > 0) & (np.abs(dz.u) < 0.5))
    with pytest.raises(DiscrepancyError, match="needs a Diagnosis"):
        separating_input()
    with pytest.raises(DiscrepancyError, match="Ts must be a positive"):
        separating_input(names={"offset"}, u0=0.0, amplitude=1.0, tau=1.0, Ts=-1.0)


def test_notebook_07_exercises_are_in_nbgrader_format():
    import json
    from pathlib import Path

    nb = json.loads((Path(__file__).resolve().parents[1] / "notebooks"
                     / "07_model_discrepancy.ipynb").read_text(encoding="utf-8"))
    cells = nb["cells"]
    graded = [i for i, c in enumerate(cells) if c["metadata"].get("nbgrader", {}).get("grade")
              and c["cell_type"] == "code"]        # the "why" answers are markdown, by hand
    assert 4 <= len(graded) <= 6
    for i in graded:
        g = cells[i]["metadata"]["nbgrader"]
        assert g["grade_id"].startswith("ch7_") and g["points"] > 0 and g["locked"]
        assert g["schema_version"] == 3 and not g["solution"] and not g["task"]
        sol = cells[i - 1]
        s = sol["metadata"]["nbgrader"]
        assert s["solution"] and not s["grade"] and not s["locked"]
        assert s["grade_id"] == g["grade_id"] + "_sol"
        src = "".join(sol["source"])
        assert "### BEGIN SOLUTION" in src and "### END SOLUTION" in src
        assert "assert" in "".join(cells[i]["source"])
