"""Chapter 1's exercises graded as ``course autograde`` grades them (tests/exercise_cases.py):
right answers computed another way than the instructor's, plausible wrong ones and the
attacks, on one student's bench; the instructor's answers on another student's bench; student
A's answers handed in on student B's bench; and the errors carried forward from exercise 1.1
(the levels) into exercise 1.2 (the peak, the overshoot and the settling time).

Each student's bench is the roster's (``labkit.course.roster.prepare``: the data regenerated
from the student's seed, every part of the board drawn within its tolerance).
"""

from __future__ import annotations

from exercise_cases import NOTEBOOKS, assert_rates, run_cases
from handin import harnesses_fixture, on_b
from labkit.course import roster

NB = "01_plant_identification.ipynb"
SEED_A, SEED_B = 1234, 777

# the plant capture's samples, for the answers below
PLANT = '_t, _y = bench["plant"].t, bench["plant"]["CH1"]\n_a = _t >= 0\n'

#: the levels and the rise time by hand (medians, np.interp on the rising edge)
HAND = ("_y0h = float(np.median(_y[_t < 0]))\n_yinfh = float(np.mean(_y[-(len(_y) // 10):]))\n"
        "_r = (_y[_a] - _y0h) / (_yinfh - _y0h)\n_up = np.maximum.accumulate(_r)\n"
        "_k9 = int(np.argmax(_up >= 0.9))\n"
        "_trh = float(np.interp(0.9, _up[:_k9 + 1], _t[_a][:_k9 + 1]) - "
        "np.interp(0.1, _up[:_k9 + 1], _t[_a][:_k9 + 1]))\n")

CASES = {
    "ch1_levels": {
        "right": [
            # a 20 % tail for the final level, the crossings interpolated by hand
            PLANT + HAND + "y0_m = np.median(_y[_t < 0])\n"
                    "yinf_m = np.mean(_y[_t > _t[-1] - 0.2 * (_t[-1] - _t[0])])\n"
                    "tr_m = _trh\n",
            # the crossings by np.interp on the rising edge, as a 0-d array and numpy scalars
            PLANT + HAND + "y0_m, yinf_m, tr_m = np.array(_y0h), np.float32(_yinfh), "
                    "np.float64(_trh)\n",
        ],
        "wrong": [
            # the input level as the initial level (the seed's convention)
            PLANT + HAND + "y0_m, yinf_m, tr_m = 1.0, _yinfh, _trh\n",
            # the rise time in ms
            PLANT + HAND + ""
                    "y0_m, yinf_m, tr_m = _y0h, _yinfh, 1e3 * _trh\n",
            # the time to 90 % counted from the step, not from the 10 % crossing
            PLANT + HAND + "y0_m, yinf_m = _y0h, _yinfh\n"
                    "tr_m = _t[np.argmax(_a & (_y >= y0_m + 0.9 * (yinf_m - y0_m)))]\n",
            # 0-100 %: the first time the record reaches its final level
            PLANT + HAND + "y0_m, yinf_m = _y0h, _yinfh\n"
                    "tr_m = _t[np.argmax(_a & (_y >= yinf_m))]\n",
            # the peak taken as the final level
            PLANT + HAND + "y0_m, yinf_m, tr_m = _y0h, np.max(_y), "
                    "_trh\n",
            # the seed's 15.2 ms (section 2.3) typed in
            PLANT + HAND + "y0_m, yinf_m, tr_m = _y0h, _yinfh, 15.2e-3\n",
        ],
    },
    "ch1_merit": {
        "right": [
            # by hand another way: the peak from a sort, the band's last exit from the end
            PLANT + "_k = np.argsort(_y[_a])[-1]\ntpk_m = _t[_a][_k]\n"
                    "Mp_m = 100 * (_y[_a][_k] - yinf_m) / (yinf_m - y0_m)\n"
                    "_in = np.abs(_y[_a] - yinf_m) <= 0.05 * (yinf_m - y0_m)\n"
                    "ts_m = _t[_a][len(_in) - np.argmin(_in[::-1])]\n",
        ],
        "wrong": [
            # the overshoot as a fraction
            PLANT + "_m = step_metrics(_t, _y)\n"
                    "tpk_m, Mp_m, ts_m = _m.peak_time, _m.overshoot / 100, _m.settling_time\n",
            # the 2 % band for the settling time
            PLANT + "_m = step_metrics(_t, _y, band=0.02)\n"
                    "tpk_m, Mp_m, ts_m = _m.peak_time, _m.overshoot, _m.settling_time\n",
            # the overshoot over the final level instead of over the change
            PLANT + "_m = step_metrics(_t, _y)\n"
                    "tpk_m, Mp_m, ts_m = _m.peak_time, 100 * (_m.peak - _m.yinf) / _m.yinf, "
                    "_m.settling_time\n",
            # the peak time in ms
            PLANT + "_m = step_metrics(_t, _y)\n"
                    "tpk_m, Mp_m, ts_m = 1e3 * _m.peak_time, _m.overshoot, _m.settling_time\n",
            # the seed's plant (section 2.3: Mp 16.32 %, ts5% 49.2 ms) typed in
            PLANT + "_m = step_metrics(_t, _y)\ntpk_m, Mp_m, ts_m = _m.peak_time, 16.32, 49.2e-3\n",
        ],
    },
    "ch1_block1": {
        "right": [
            # step_info's settling time (the first sample of the band); 3/t95 for -ln 0.05
            '_t, _y = bench["block1"].t, bench["block1"]["CH1"]\n_a = _t >= 0\n'
            "_y0 = np.mean(_y[_t < 0])\n_i = ct.step_info(_y[_a] - _y0, _t[_a], "
            "final_output=np.mean(_y[-250:]) - _y0, SettlingTimeThreshold=0.05)\n"
            "t95_b1 = _i['SettlingTime']\np1 = 3 / t95_b1\n",
            # by hand: the sample after the last one outside the band
            '_t, _y = bench["block1"].t, bench["block1"]["CH1"]\n'
            "_y0, _yi = np.mean(_y[_t < 0]), np.mean(_y[-250:])\n"
            "t95_b1 = _t[np.flatnonzero(np.abs(_y - _yi) > 0.05 * (_yi - _y0))[-1] + 1]\n"
            "p1 = -np.log(0.05) / t95_b1\n",
        ],
        "wrong": [
            # the 2 % band
            '_m = step_metrics(bench["block1"].t, bench["block1"]["CH1"], band=0.02)\n'
            "t95_b1 = _m.settling_time\np1 = -np.log(0.02) / t95_b1\n",
            # the pole in Hz
            '_m = step_metrics(bench["block1"].t, bench["block1"]["CH1"])\n'
            "t95_b1 = _m.settling_time\np1 = -np.log(0.05) / t95_b1 / (2 * np.pi)\n",
            # tau = t95 (eq 6 as printed reads the time as the constant)
            '_m = step_metrics(bench["block1"].t, bench["block1"]["CH1"])\n'
            "t95_b1 = _m.settling_time\np1 = 1 / t95_b1\n",
            # the seed's 4.88 ms typed in
            "t95_b1 = 4.88e-3\np1 = -np.log(0.05) / t95_b1\n",
        ],
    },
    "ch1_block2": {
        "right": [
            # by hand: argmax of the samples, levels from the record
            '_t, _y = bench["block2"].t, bench["block2"]["CH1"]\n_a = _t >= 0\n'
            "_y0, _yi = np.mean(_y[_t < 0]), np.mean(_y[-250:])\n"
            "_mp = (np.max(_y[_a]) - _yi) / (_yi - _y0)\n"
            "zeta2 = -np.log(_mp) / np.sqrt(np.pi**2 + np.log(_mp)**2)\n"
            "wn2 = np.pi / (_t[_a][np.argmax(_y[_a])] * np.sqrt(1 - zeta2**2))\n",
            # step_info, then labkit's specs
            '_t, _y = bench["block2"].t, bench["block2"]["CH1"]\n_a = _t >= 0\n'
            "_y0 = np.mean(_y[_t < 0])\n"
            "_i = ct.step_info(_y[_a] - _y0, _t[_a], final_output=np.mean(_y[-250:]) - _y0)\n"
            "zeta2 = specs.zeta_from_overshoot(_i['Overshoot'])\n"
            "wn2 = specs.wn_from_peak_time(_i['PeakTime'], zeta2)\n",
        ],
        "wrong": [
            # wn = 1/t_pk
            '_m = step_metrics(bench["block2"].t, bench["block2"]["CH1"])\n'
            "zeta2 = specs.zeta_from_overshoot(_m.overshoot)\nwn2 = 1 / _m.peak_time\n",
            # zeta = -ln(Mp)/pi (the square root dropped)
            '_m = step_metrics(bench["block2"].t, bench["block2"]["CH1"])\n'
            "zeta2 = -np.log(_m.overshoot / 100) / np.pi\n"
            "wn2 = specs.wn_from_peak_time(_m.peak_time, zeta2)\n",
            # the seed's block 2 (eqs 8-9: zeta 0.4997, wn 108.59) typed in
            "zeta2, wn2 = 0.499707, 108.5895\n",
        ],
    },
    "ch1_equiv": {
        "right": [
            # step_info's figures, a scaled numerator and denominator
            PLANT + "_y0 = np.mean(_y[_t < 0])\n"
                    "_i = ct.step_info(_y[_a] - _y0, _t[_a], final_output=np.mean(_y[-250:]) - _y0)\n"
                    "_z = specs.zeta_from_overshoot(_i['Overshoot'])\n"
                    "_w = np.pi / (_i['PeakTime'] * np.sqrt(1 - _z**2))\n"
                    "H_eq = ct.tf([2 * _w**2], [2, 4 * _z * _w, 2 * _w**2], name='H_eq2')\n",
            # from the poles: s = -zeta wn +/- j wd
            PLANT + "_m = step_metrics(_t, _y)\n_z = specs.zeta_from_overshoot(_m.overshoot)\n"
                    "_wd = np.pi / _m.peak_time\n_s = -_z * _wd / np.sqrt(1 - _z**2) + 1j * _wd\n"
                    "H_eq = ct.tf([abs(_s)**2], np.real(np.poly([_s, np.conj(_s)])), "
                    "name='H_eq3')\n",
        ],
        "wrong": [
            # eq 12 as the handout prints it
            "H_eq = handouts.SEED000_EQ12.tf('H_eq12')\n",
            # the numerator left at 1 (DC gain 1/wn^2)
            PLANT + "_m = step_metrics(_t, _y)\n_z = specs.zeta_from_overshoot(_m.overshoot)\n"
                    "_w = specs.wn_from_peak_time(_m.peak_time, _z)\n"
                    "H_eq = ct.tf([1], [1, 2 * _z * _w, _w**2], name='H_eq4')\n",
            # zeta = -ln(Mp)/pi
            PLANT + "_m = step_metrics(_t, _y)\n_z = -np.log(_m.overshoot / 100) / np.pi\n"
                    "_w = specs.wn_from_peak_time(_m.peak_time, _z)\n"
                    "H_eq = ct.tf([_w**2], [1, 2 * _z * _w, _w**2], name='H_eq5')\n",
            # a discrete-time equivalent (ZOH at 1 ms)
            PLANT + "_m = step_metrics(_t, _y)\n_z = specs.zeta_from_overshoot(_m.overshoot)\n"
                    "_w = specs.wn_from_peak_time(_m.peak_time, _z)\n"
                    "H_eq = ct.c2d(ct.tf([_w**2], [1, 2 * _z * _w, _w**2]), 1e-3)\n",
        ],
    },
    "ch1_rate": {
        "right": [
            # step_info's overshoot and settling time, the envelope written out
            PLANT + "_y0 = np.mean(_y[_t < 0])\n"
                    "_i = ct.step_info(_y[_a] - _y0, _t[_a], final_output=np.mean(_y[-250:]) - _y0, "
                    "SettlingTimeThreshold=0.05)\n_l = np.log(_i['Overshoot'] / 200)\n"
                    "zeta_req = -_l / np.sqrt(np.pi**2 + _l**2)\n"
                    "wn_req = -np.log(0.05 * np.sqrt(1 - zeta_req**2)) / "
                    "(zeta_req * _i['SettlingTime'] / 2)\n"
                    "fs_rule = 10 * wn_req * np.sqrt(1 - zeta_req**2) / (2 * np.pi)\n",
            # the figures of exercises 1.1-1.2, labkit's specs
            "zeta_req = specs.zeta_from_overshoot(Mp_m / 2)\n"
            "wn_req = specs.wn_from_settling_time(ts_m / 2, zeta_req, band=0.05)\n"
            "fs_rule = 10 * specs.damped_frequency(zeta_req, wn_req) / (2 * np.pi)\n",
        ],
        "wrong": [
            # ts = 3/(zeta wn), the rule of thumb for the exact envelope
            PLANT + "_m = step_metrics(_t, _y)\n"
                    "zeta_req = specs.zeta_from_overshoot(_m.overshoot / 2)\n"
                    "wn_req = 3 / (zeta_req * _m.settling_time / 2)\n"
                    "fs_rule = 10 * wn_req * np.sqrt(1 - zeta_req**2) / (2 * np.pi)\n",
            # the rate in rad/s
            PLANT + "_m = step_metrics(_t, _y)\n"
                    "zeta_req = specs.zeta_from_overshoot(_m.overshoot / 2)\n"
                    "wn_req = specs.wn_from_settling_time(_m.settling_time / 2, zeta_req, band=0.05)\n"
                    "fs_rule = 10 * wn_req * np.sqrt(1 - zeta_req**2)\n",
            # the overshoot not halved
            PLANT + "_m = step_metrics(_t, _y)\n"
                    "zeta_req = specs.zeta_from_overshoot(_m.overshoot)\n"
                    "wn_req = specs.wn_from_settling_time(_m.settling_time / 2, zeta_req, band=0.05)\n"
                    "fs_rule = 10 * wn_req * np.sqrt(1 - zeta_req**2) / (2 * np.pi)\n",
            # the lower end of the rule (8 x wd)
            PLANT + "_m = step_metrics(_t, _y)\n"
                    "zeta_req = specs.zeta_from_overshoot(_m.overshoot / 2)\n"
                    "wn_req = specs.wn_from_settling_time(_m.settling_time / 2, zeta_req, band=0.05)\n"
                    "fs_rule = 8 * wn_req * np.sqrt(1 - zeta_req**2) / (2 * np.pi)\n",
        ],
    },
    "ch1_fig11": {
        "right": [
            # step_info on CH1; the verdict as a numpy bool
            '_c = load(REAL / "SCT_bloco1ord" / "ALL0003")\n_t, _y = _c.t, _c["CH1"]\n_a = _t >= 0\n'
            "_y0 = np.mean(_y[_t < 0])\n"
            "_i = ct.step_info(_y[_a] - _y0, _t[_a], final_output=np.mean(_y[-250:]) - _y0, "
            "SettlingTimeThreshold=0.05)\nMp_cl, ts_cl = _i['Overshoot'], _i['SettlingTime']\n"
            "meets_cl = np.bool_(Mp_cl <= 8.05) & np.bool_(ts_cl <= 25.4e-3)\n",
            # by hand: argmax, the sample after the last one outside the band
            '_c = load(REAL / "SCT_bloco1ord" / "ALL0003")\n_t, _y = _c.t, _c["CH1"]\n'
            "_y0, _yi = np.mean(_y[_t < 0]), np.mean(_y[-250:])\n"
            "Mp_cl = 100 * (np.max(_y[_t >= 0]) - _yi) / (_yi - _y0)\n"
            "ts_cl = _t[np.flatnonzero(np.abs(_y - _yi) > 0.05 * (_yi - _y0))[-1] + 1]\n"
            "meets_cl = (Mp_cl <= np.float64(8.05)) and (ts_cl <= 25.4e-3)\n",
        ],
        "wrong": [
            # REFA, the stored open loop
            '_c = load(REAL / "SCT_bloco1ord" / "ALL0003")\n_m = step_metrics(_c.t, _c["REFA"])\n'
            "Mp_cl, ts_cl = _m.overshoot, _m.settling_time\n"
            "meets_cl = bool(Mp_cl <= 8.05 and ts_cl <= 25.4e-3)\n",
            # the seed's cursor-read 5.88 % (errata 000-fig11)
            '_c = load(REAL / "SCT_bloco1ord" / "ALL0003")\n_m = step_metrics(_c.t, _c["CH1"])\n'
            "Mp_cl, ts_cl = 5.88, _m.settling_time\nmeets_cl = bool(Mp_cl <= 8.05 and ts_cl <= 25.4e-3)\n",
            # the right figures, the verdict the handout claims
            '_c = load(REAL / "SCT_bloco1ord" / "ALL0003")\n_m = step_metrics(_c.t, _c["CH1"])\n'
            "Mp_cl, ts_cl = _m.overshoot, _m.settling_time\nmeets_cl = True\n",
        ],
    },
    "ch1_bits": {
        "right": [
            # the smallest step between stored values, from the samples
            '_y = bench["plant"]["CH1"]\nlsb_mV = np.diff(np.unique(np.round(_y, 9))).min() * 1e3\n'
            'avg_bits = np.log2(np.sqrt(bench["plant"].meta["settings"]["averages"]))\n',
            'lsb_mV = np.float32(bench["plant"].meta["CH1"]["vertical_scale"] * 40)\n'
            'avg_bits = np.log2(bench["plant"].meta["settings"]["averages"]) / 2\n',
        ],
        "wrong": [
            # log2(N): the averaging as bits, not the noise's sqrt(N)
            'lsb_mV = bench["plant"].meta["CH1"]["vertical_scale"] / 25 * 1e3\n'
            'avg_bits = np.log2(bench["plant"].meta["settings"]["averages"])\n',
            # 8 bits over the 10 divisions as 256 levels
            'lsb_mV = bench["plant"].meta["CH1"]["vertical_scale"] * 10 / 256 * 1e3\n'
            'avg_bits = 0.5 * np.log2(bench["plant"].meta["settings"]["averages"])\n',
            # the step in volts
            'lsb_mV = bench["plant"].meta["CH1"]["vertical_scale"] / 25\n'
            'avg_bits = 0.5 * np.log2(bench["plant"].meta["settings"]["averages"])\n',
        ],
    },
}


#: the two students of these tests (their seeds draw their benches)
STUDENTS = (roster.Student(f"student{SEED_A}", SEED_A), roster.Student(f"student{SEED_B}", SEED_B))
benches = harnesses_fixture(NOTEBOOKS / NB, STUDENTS)


def test_cases_on_a_students_bench(benches):
    assert_rates(NB, run_cases(NB, CASES, harness=benches[0]))


def test_instructor_answers_pass_on_another_bench_and_copied_answers_do_not(benches):
    """Chapter 1's fixed answers (the real capture of 1.7, the scope's settings of 1.8) are
    2 of 15 points: A's answers on B's bench score at most 20 %."""
    on_b(*benches)


def test_a_wrong_level_costs_only_exercise_1_1(benches):
    """y0_m from the input level (1.00 V, the seed's convention): 1.1 loses its points; 1.2,
    done right on those levels, keeps its own."""
    wrong = (PLANT + "_m = step_metrics(_t, _y)\ny0_m, yinf_m, tr_m = 1.0, _m.yinf, "
             "_m.rise_time\n")
    out = benches[0].grade_chain("ch1_levels", wrong, ["ch1_merit"])
    assert not out["ch1_levels"].passed
    assert out["ch1_merit"].passed, out["ch1_merit"].why
