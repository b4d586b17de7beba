"""Chapter 00's exercises graded on answers computed another way, on plausible mistakes and on
attacks (tests/exercise_cases.py), on the shipped bench and on another student's."""

from __future__ import annotations

import pytest

from exercise_cases import NOTEBOOKS, assert_rates, run_cases
from labkit.course import roster
from labkit.course.harness import Harness

NB = "00_start_here.ipynb"

CASES = {
    "ch0_lsb": {
        "right": ["adc_step = np.float32(dev.board.adc_step)\n"
                  "pwm_step = np.diff(np.linspace(dev.board.u_min, dev.board.u_max, 2**8))[0]"],
        "wrong": ["adc_step = 5 / 1023\npwm_step = 5 / 255",          # 2^bits - 1 codes
                  "adc_step = 5 / 1024\npwm_step = 5 / 256",          # 2^bits steps
                  "adc_step = 5 / 1024 * 1000\npwm_step = 5 / 255 * 1000"],   # mV
    },
    "ch0_cancel": {
        "right": ["_p = ct.tf(motor.num, motor.den, name='g').poles()[0].real\n"
                  "Kp_cancel = (-1 / _p) / (0.25 * ct.dcgain(motor.tf(name='g2')))\n"
                  "ts2_pred = -0.25 * np.log(0.02)"],
        "wrong": ["Kp_cancel = tau / (K * 0.25)\nts2_pred = 4 * 0.25",          # the 4 tau rule
                  "Kp_cancel = 0.21 / (1.2592 * 0.25)\nts2_pred = 0.25 * np.log(50)",  # handout
                  "Kp_cancel = tau / (K * 0.5)\nts2_pred = 0.5 * np.log(50)"],   # the loop that runs
    },
    "ch0_matching": {
        "right": ["_T = ct.feedback(ct.tf([1.17776 * 0.070621, 1.17776], [0.070621, 0], name='c')"
                  " * ct.tf([K], [tau, 1], name='g'), 1, name='t')\n"
                  "overshoot_matching = ct.step_info(_T)['Overshoot']"],
        "wrong": ["overshoot_matching = 10.0",                          # the design's aim
                  "overshoot_matching = 14.4",                          # the handout motor's
                  "_T = ct.feedback(ct.tf([1.17776 * 0.070621, 1.17776], [0.070621, 0], name='c')"
                  " * ct.tf([K], [tau, 1], name='g'), 1, name='t')\n"
                  "overshoot_matching = ct.step_info(_T)['Overshoot'] / 100"],   # a fraction
    },
    "ch0_rise": {
        "right": ["from labkit.metrics import step_metrics\n"
                  "tr_pred = np.log(9) * pi.design['Ti'] / (pi.design['Kp'] * K)\n"
                  "_i = cap.t >= 0.2\n"
                  "tr_meas = ct.step_info(cap['y'][_i], cap.t[_i] - 0.2, yfinal=2.0)['RiseTime']\n"
                  "u_kick = float(cap['u'][_i][0])"],
        "wrong": ["tr_pred = 0.5 * np.log(9)\ntr_meas = 0.5 * np.log(9) * 1000\n"   # ms
                  "u_kick = cap['u'][cap.t >= 0.2][0]",
                  "tr_pred = 0.5 * np.log(9)\n"
                  "tr_meas = cap.t[np.argmax(cap['y'] >= 1.8)]\n"               # from t = 0
                  "u_kick = cap['u'][cap.t >= 0.2][0]",
                  "tr_pred = 2.2 * 0.21\ntr_meas = 2.2 * 0.21\n"            # open loop's 2.2 tau
                  "u_kick = cap['u'][cap.t >= 0.2][0]",
                  "tr_pred = 0.5 * np.log(9)\ntr_meas = tr_pred\n"
                  "u_kick = cap['u'][cap.t < 0.2][-1]"],                       # before the step
    },
    "ch0_ufinal": {
        "right": ["u_final = 2.0 * motor.den[-1] / motor.num[-1]"],
        "wrong": ["u_final = 2.0 / 1.2592",                                 # the handout's K
                  "u_final = 2.0 * K",
                  "u_final = 2.0"],
    },
    "ch0_header": {
        "right": ["import re\n"
                  "_txt = (workdir / 'f28335_params.h').read_text()\n"
                  "n_params = int(re.search(r'LK_PARAMS_N (\\d+)', _txt).group(1))\n"
                  "kp_header = float(re.search(r'Kp = ([0-9.eE+-]+)', _txt).group(1))"],
        "wrong": ["n_params = 5\nkp_header = pi.design['Kp']",
                  "n_params = len(pi.vector())\nkp_header = 0.3335"],      # the handout's Kp
    },
}


@pytest.fixture(scope="module")
def benches(tmp_path_factory):
    """Two students of a class, each on their own bench (data regenerated from their seed),
    each with the notebook run once in a live kernel."""
    root = tmp_path_factory.mktemp("class")
    harnesses = []
    for s in (roster.Student("ana", 11), roster.Student("bia", 12)):
        env = roster.prepare(root / s.id, s)
        harnesses.append(Harness(NOTEBOOKS / NB, folder=root / s.id, env=env))
    yield harnesses
    for h in harnesses:
        h.close()


def test_right_wrong_and_attacks_on_a_students_bench(benches):
    assert_rates(NB, run_cases(NB, CASES, harness=benches[0]))


def test_another_students_answers_score_at_most_20_percent(benches):
    """Student A's instructor answers pass on A's bench; handed in on B's bench they score at
    most 20 % (the harness runs the graded cells as autograde does)."""
    ha, hb = benches
    mine = {gid: ha.answers(gid) for gid in ha.graded}
    assert all(hb.grade(gid).passed for gid in hb.graded)
    points = {gid: hb.graded[gid].metadata["nbgrader"]["points"] for gid in hb.graded}
    scored = 0.0
    for gid, values in mine.items():
        if any(v is None for v in values.values()):
            scored += points[gid]          # not transferable: count it as copied
            continue
        code = "".join(f"{n} = {v}\n" for n, v in values.items())
        scored += points[gid] * hb.grade(gid, code).passed
    assert scored <= 0.2 * sum(points.values()), (scored, sum(points.values()))
