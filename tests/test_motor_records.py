"""What chapters 3 and 5 need from labkit to run on any motor of their class: the linear
region of experiment 4.1 from the derivative's plateau, experiments 4.2-4.3 planned inside it
by the virtual bench (as a student does), the folder of the three records checked by
``chapters.require("03", ...)``, the speed target moved when the clamp cannot meet it, and the
bench a motor board's records came from."""

from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from labkit import chapters
from labkit import motor_ident as mi
from labkit.io import load
from labkit.io.paths import PROJECT_ROOT
from labkit.plant import load as load_board
from labkit.virtual import motor
from labkit.virtual.motor import MotorBenchError, MotorParams, MotorPlant, staircase

LEVELS = np.round(np.arange(0.0, 10.0 + 1e-9, 0.25), 6)


def _steady(params, seed=0, noise=True):
    cap = MotorPlant(params, seed=seed, noise=noise).record(staircase(LEVELS, 1.2, 1e-3),
                                                            Ts=1e-3, log_every=50,
                                                            quantize=noise)
    return mi.steady_levels(cap)


# a bench on which the derivative's maximum sat on the polynomial's ringing (the region was
# 8.15..8.62 V), a large dead zone, and one whose tachometer clips at va ~ 7 V
BENCHES = {"ringing": dict(Ra=2.6 * 1.73, Tc=0.0135 * 1.77, Kg=0.05 * 1.06, Ka=0.05 * 1.06),
           "dead zone": dict(Ra=2.6 * 1.8, Tc=0.0135 * 1.8, Kg=0.05 * 0.55, Ka=0.05 * 0.55),
           "clipping": dict(Kg=0.05 * 0.66, Ka=0.05 * 0.66, f=2.4e-4 * 0.8)}


@pytest.mark.parametrize("name", sorted(BENCHES))
def test_the_linear_region_spans_the_motor_between_dead_zone_and_clipping(name):
    p = MotorParams().replace(**BENCHES[name])
    lv = _steady(p)
    r = mi.linear_region(lv.va, lv.vt)
    dz = p.dead_zone()
    top = min(10.0, dz + 9.99 / p.dc_gain())          # the board's +10 V input, or the last level
    width = top - dz
    assert dz < r.lo < dz + 0.25 * width and top - 0.25 * width < r.hi <= top + 1e-9, (r.lo, r.hi)
    assert r.dead_zone == pytest.approx(dz, rel=0.03, abs=0.05)   # levels 0.25 V apart
    assert r.slope == pytest.approx(p.dc_gain(), rel=0.01)


def test_plateau_run_ignores_a_swing_above_the_plateau():
    d = np.r_[np.linspace(0, 1, 50), np.ones(300), 1.3 * np.ones(20), np.ones(30)]
    a, b = mi.plateau_run(d)
    assert (a, b) == (np.flatnonzero(d >= 0.9)[0], 349)
    with pytest.raises(mi.MotorIdentError, match="never rises"):
        mi.plateau_run(-np.ones(5))


def test_the_bench_plans_experiments_4_2_and_4_3_inside_the_region_it_read():
    # the handout-like motor: the shipped 4.5 +/- 2.5 V fits, and is kept
    lv = _steady(MotorParams())
    plan = motor.plan_experiments(LEVELS, lv.vt)
    assert (plan.va0, plan.amplitude, plan.span42) == (motor.OPERATING_POINT_VA,
                                                      motor.PRBS_AMPLITUDE, 1.0)
    # a motor clipping at 7 V: the plan moves inside what 4.1 shows
    p = MotorParams().replace(**BENCHES["clipping"])
    lv = _steady(p)
    plan = motor.plan_experiments(LEVELS, lv.vt)
    r = mi.linear_region(lv.va, lv.vt)
    assert r.lo <= plan.va0 - plan.amplitude and plan.va0 + plan.amplitude <= r.hi
    assert plan.amplitude < motor.PRBS_AMPLITUDE and plan.amplitude % 0.25 == 0
    with pytest.raises(MotorBenchError, match="does not turn"):
        motor.plan_experiments(LEVELS, np.zeros(LEVELS.size))


def test_a_drawn_bench_identifies_with_its_prbs_in_the_linear_region(tmp_path):
    p = MotorParams().replace(**BENCHES["dead zone"])
    motor.generate_data(tmp_path, 5, params=p)
    ident = mi.identify(tmp_path / "motor")      # raised "outside the linear region" before
    assert ident.region.contains(ident.prbs.va).all()
    assert load(tmp_path / "motor" / "exp42_operating_point.csv").meta["operating_point_va"] > 4.5
    for k in ("Ra", "La", "J"):
        assert getattr(ident.params, k) == pytest.approx(getattr(p, k), rel=0.03), k


def test_chapter_3_needs_a_folder_of_the_three_records(tmp_path):
    assert chapters.require("03", "data/motor").name == "motor"
    # a motor board file stands for the records it names as its source
    assert chapters.require("03", "data/boards/motor_identified.json").name == "motor"
    for folder, why in ((tmp_path / "none", "no such folder"), (tmp_path, "it is empty"),
                        ("data/ch1/plant/ALL0000", "it holds F0000CH1.CSV"),
                        ("README.md", "not a folder")):
        with pytest.raises(chapters.BoardClassError, match=why) as exc:
            chapters.require("03", folder)
        assert str(exc.value).startswith(f"{folder}: chapter 03 needs the motor's three records")
    # a record without the channel the identification reads
    shutil.copytree(PROJECT_ROOT / "data" / "motor", tmp_path / "m")
    text = (tmp_path / "m" / "exp43_prbs.csv").read_text().replace(",vi,", ",vx,", 1)
    (tmp_path / "m" / "exp43_prbs.csv").write_text(text)
    with pytest.raises(chapters.BoardClassError, match="exp43_prbs.csv has channels"):
        chapters.require("03", tmp_path / "m")


def test_the_speed_target_moves_only_beyond_the_clamp():
    K, tau = -6.29, 0.206
    assert mi.feasible_ts(K, tau, 1.0, 3.0, 5.0, 3.0) == mi.SpeedTarget(1.0, 1.0)
    t = mi.feasible_ts(K, tau, 0.02, 3.0, 5.0, 3.0)
    fastest = 4 * tau * 2.0 / (abs(K) * 3.0 - 5.0)
    assert t.ts == pytest.approx(fastest) and "beyond the 3 V clamp" in t.why
    # the moved target meets the clamp exactly: |Kp| dr + |r1/K| = u_max
    Kp = 4 * tau / (K * t.ts)
    assert abs(Kp) * 2.0 + 5.0 / abs(K) == pytest.approx(3.0)
    with pytest.raises(mi.MotorIdentError, match="beyond the clamp"):
        mi.feasible_ts(-1.0, tau, 1.0, 3.0, 5.0, 3.0)
    with pytest.raises(mi.MotorIdentError, match="finite number"):
        mi.feasible_ts(K, math.nan, 1.0, 3.0, 5.0, 3.0)


def test_the_bench_of_a_motor_board(tmp_path):
    shipped = load_board("data/boards/motor_identified.json")
    truth, note = mi.bench_params(shipped)
    assert truth == MotorParams(**load("data/motor/exp43_prbs.csv").meta["params"])
    assert "virtual motor" in note
    moved = shipped.__class__(shipped.num, shipped.den, u0=shipped.u0, y0=shipped.y0,
                              source=str(tmp_path), model=shipped.model, extra=shipped.extra)
    truth, note = mi.bench_params(moved)
    assert truth == mi.params_from_board(shipped) and "identified model stands" in note


def test_chapter_5_targets_move_only_when_the_board_output_cannot_follow():
    from labkit import motor_tracking as mt
    from labkit.ui.sliders import ch5

    shipped = ch5.default_state(params=mi.params_from_board(
        load_board("data/boards/motor_identified.json")), Ts=1e-3).model()
    t = mt.feasible_targets(shipped, 0.8, 30.0, 0.95, 0.7, 1e-3)
    assert (t.wn, t.obs, t.why) == (30.0, 0.7, "") and t.u_peak <= 3.0
    # a motor of small La: its electrical pole is faster than the observer, and the take-over
    # of the turning motor with the observer at zero asks more than 3 V
    fast = MotorParams().replace(La=0.0029, Kg=0.0895, Ka=0.0895, J=3.3e-4)
    model = ch5.default_state(params=fast, Ts=1e-3).model()
    asked = mt.effort(model, 0.8, 30.0, 0.95, 0.7, 1e-3)
    assert asked > 3.0
    t = mt.feasible_targets(model, 0.8, 30.0, 0.95, 0.7, 1e-3)
    assert t.wn == 30.0 and t.obs < 0.7 and "observer pole moves" in t.why
    assert t.u_peak <= 3.0 < mt.effort(model, 0.8, 30.0, 0.95, t.obs * 1.01, 1e-3)
    with pytest.raises(mt.TrackingTargetError, match="choose a slower p3"):
        mt.feasible_targets(model, 0.8, 30.0, 0.95, 0.7, 1e-3, u_max=0.01)
