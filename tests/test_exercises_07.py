"""Chapter 7's exercises (issue 18) in one live kernel per data set: every exercise's right
answers computed another way, plausible wrong ones and the driver's attacks
(:mod:`exercise_cases`); errors carried forward (a wrong residual costs only exercise 1, a
wrong block 1 only exercise 3); the instructor's answers on another student's data; and
student A's answers handed in on student B's data.

Students A and B each have their own bench (``labkit.course.roster.prepare``): their chapter-1
board gives the exercises' block 1, their seed the bench's noise.
"""

from __future__ import annotations

from exercise_cases import NOTEBOOKS, assert_rates, run_cases
from handin import harnesses_fixture, on_b

NB = "07_model_discrepancy.ipynb"

_DT = "_dt = float(rec_x.t[1] - rec_x.t[0])\n"
_SIM = (_DT + "from scipy.signal import cont2discrete, lfilter\n"
        "_nd, _dd, _ = cont2discrete((cases.EQ12[0], cases.EQ12[1]), _dt, method='zoh')\n"
        "_ys = 1.0 + lfilter(np.squeeze(_nd), _dd, rec_x['u'] - 1.0)\n")
_STEADY = ("_u, _y = rec_x['u'], rec_x['y']\n"
           "_ok = np.array([_k >= 51 and np.all(_u[_k - 50:_k + 2] == _u[_k]) for _k in range(1, _y.size - 1)])\n"
           "_dd = np.diff(_y, 2)[_ok]\n")
_TAU = "_tau = diagnose(eq12, rec_x).params['tau']\n"
_G13 = ("_G = control.tf(*cases.EQ12) * control.tf([1.0], [tau1_x, 1.0])\n"
        "G13_x = control.tf(_G.num, _G.den, name='G13_x')\n")

CASES = {
    "ch7_gap": {
        "right": [_SIM + "res_x = rec_x['y'] - _ys\ngap_x = np.sqrt(np.mean(res_x ** 2))",
                  # the sampled state-space model run sample by sample
                  _DT + "_s = control.c2d(control.ss(control.tf(*cases.EQ12)), _dt, 'zoh')\n"
                  "_x, _ys = np.zeros(_s.nstates), []\n"
                  "for _uk in rec_x['u'] - 1.0:\n"
                  "    _ys.append(1.0 + (_s.C @ _x).item())\n"
                  "    _x = _s.A @ _x + _s.B.ravel() * _uk\n"
                  "res_x = rec_x['y'] - np.array(_ys)\ngap_x = np.sqrt(np.mean(res_x ** 2))"],
        "wrong": [  # linear interpolation of the input (lsim's FOH), not the held input
                  "_ys = 1.0 + np.squeeze(control.forced_response(control.tf(*cases.EQ12), T=rec_x.t, "
                  "U=rec_x['u'] - 1.0).outputs)\nres_x = rec_x['y'] - _ys\ngap_x = np.sqrt(np.mean(res_x ** 2))",
                  # without the operating point: u and y taken as deviations from 0
                  _DT + "_ys = np.squeeze(control.forced_response(control.c2d(control.tf(*cases.EQ12), _dt), "
                  "U=rec_x['u']).outputs)\nres_x = rec_x['y'] - _ys\ngap_x = np.sqrt(np.mean(res_x ** 2))",
                  # the input one sample late
                  _SIM.replace("rec_x['u'] - 1.0)", "np.r_[1.0, rec_x['u'][:-1]] - 1.0)")
                  + "res_x = rec_x['y'] - _ys\ngap_x = np.sqrt(np.mean(res_x ** 2))",
                  # eq 13 (the product of the handout's blocks) instead of eq 12
                  _SIM.replace("cases.EQ12[0], cases.EQ12[1]", "cases.EQ13[0], cases.EQ13[1]")
                  + "res_x = rec_x['y'] - _ys\ngap_x = np.sqrt(np.mean(res_x ** 2))"],
    },
    "ch7_floor": {
        "right": [_STEADY + "floor_x = np.sqrt(np.mean(_dd ** 2) / 6)\nsnr_x = gap_x / floor_x",
                  _STEADY + "floor_x = 1.4826 * np.median(np.abs(_dd - np.median(_dd))) / np.sqrt(6)\n"
                  "snr_x = gap_x / floor_x",
                  "floor_x = np.std(np.diff(rec_x['y'], 2)) / 6 ** 0.5\nsnr_x = gap_x / floor_x"],
        "wrong": [_STEADY + "floor_x = np.std(_dd)\nsnr_x = gap_x / floor_x",             # no sqrt(6)
                  _STEADY + "floor_x = np.std(_dd) / 6\nsnr_x = gap_x / floor_x",         # / 6
                  _STEADY + "floor_x = np.std(np.diff(_y)[1:][_ok]) / np.sqrt(2)\nsnr_x = gap_x / floor_x",  # first differences
                  "floor_x = np.std(res_x)\nsnr_x = gap_x / floor_x",                    # the gap itself
                  _STEADY + "floor_x = 1e3 * np.std(_dd) / np.sqrt(6)\nsnr_x = gap_x / floor_x"],  # mV
    },
    "ch7_tau": {
        "right": [_TAU + "tau1_x = 1.0 / mine.p1\ntau_err_pct = 100 * (_tau / tau1_x - 1)"],
        "wrong": [_TAU + "from labkit.handouts import SEED000_BLOCK1\n"                      # the handout's block 1
                  "tau1_x = SEED000_BLOCK1.den[0] / SEED000_BLOCK1.den[1]\n"
                  "tau_err_pct = 100 * (_tau / tau1_x - 1)",
                  _TAU + "tau1_x = 1e3 * mine.R3 * mine.C3\ntau_err_pct = 100 * (1e3 * _tau / tau1_x - 1)",  # ms
                  _TAU + "tau1_x = mine.p1\ntau_err_pct = 100 * (1 / _tau / tau1_x - 1)",    # rad/s
                  "tau1_x = mine.R3 * mine.C3\n"                                         # section (a)'s tau
                  "tau_err_pct = 100 * (d_a.params['tau'] - tau1_x) / tau1_x"],
    },
    "ch7_fold": {
        "right": [_G13 + "from labkit.discrepancy import AugmentedModel, NominalModel\n"
                  "_y = AugmentedModel(NominalModel.from_lti(G13_x, u0=1.0, y0=1.0)).simulate(rec_x.t, rec_x['u'])\n"
                  "res13_x = rec_x['y'] - _y\ngap13_x = np.sqrt(np.mean(res13_x ** 2))"],
        "wrong": [_G13.replace(", name='G13_x'", "")                                     # not named
                  + "res13_x = res_x\ngap13_x = gap_x",
                  "G13_x = control.tf(*cases.EQ12, name='G13_x') * control.tf([1.0], [1.0, 1.0 / tau1_x])\n"
                  "res13_x = res_x\ngap13_x = gap_x",                                   # 1/(s + 1/tau)
                  _G13.replace("[tau1_x, 1.0]", "[1e3 * tau1_x, 1.0]")                   # tau in ms
                  + "res13_x = res_x\ngap13_x = gap_x",
                  _G13 + "res13_x = res_x\ngap13_x = gap_x"],                            # eq 12's residual
    },
    "ch7_experiment": {
        "right": ["my_levels = [1.0, 1.1, 2.3, 0.5, 1.3, 1.0, 2.6, 0.8, 1.2]"],
        "wrong": ["my_levels = [1.0, 1.5, 1.0, 1.5, 1.0, 1.5]",                           # one step size
                  "my_levels = [1.0, 1.5]",                                              # one step
                  "my_levels = [1.0, 1.2, 0.9, 3.0, 0.4, 1.5, 1.1, 2.5, 1.0]",            # beyond 2.7 V
                  "my_levels = [0.5, 1.2, 0.9, 2.0, 0.4, 1.5, 1.1, 2.5, 1.0]"],           # not from 1.0 V
    },
}


#: students A and B, each on their own bench, each with the notebook in a live kernel
benches = harnesses_fixture(NOTEBOOKS / NB)


def test_errors_carried_forward(benches):
    h_a = benches[0]
    # a wrong residual (the FOH simulation): the noise floor and its ratio still score
    out = h_a.grade_chain("ch7_gap", CASES["ch7_gap"]["wrong"][0], ["ch7_floor"])
    assert not out["ch7_gap"].passed and out["ch7_floor"].passed, out
    # a wrong block 1 (the handout's): G13_x built on it still scores
    out = h_a.grade_chain("ch7_tau", CASES["ch7_tau"]["wrong"][0], ["ch7_fold"])
    assert not out["ch7_tau"].passed and out["ch7_fold"].passed, out


def test_right_wrong_and_attacks(benches):
    assert_rates(NB, run_cases(NB, CASES, harness=benches[0]))


def test_instructor_full_marks_on_another_students_data_and_a_on_b_at_most_a_fifth(benches):
    on_b(*benches)
