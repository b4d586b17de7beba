"""Chapter 5's exercises (notebooks/05_robust_tracking_observer.ipynb) through the harness, on
two students' benches of a class (``labkit.course.roster``: each student's motor 5-15 % away,
its records and identified board regenerated from the seed): right answers computed another
way, plausible wrong ones, the attacks; the error carried forward from 5.6 (k_sf) to 5.7; the
instructor's answers full marks on both benches; student A's answers on B's at most 20 %."""

from __future__ import annotations

import pytest

from exercise_cases import assert_rates, run_cases
from handin import harnesses_fixture, on_b
from exercise_cases import NOTEBOOKS

NB = "05_robust_tracking_observer.ipynb"
# the loop of section 3 by hand (p3 = 0.9): u = ki z - K xh, z += r - y, the prediction observer,
# the load torque from 0.6 s
_SS_STEP = """
_dd = robust_tracking(Ad, Bd, Cd, *ch5.poles_from_sliders(zeta=zeta, wn=wn, p3=0.9, obs=obs, Ts=Ts), Ts=Ts)
_x, _xh, _z, _y = np.zeros(2), np.zeros(2), 0.0, np.zeros(1000)
for _k in range(1000):
    _y[_k] = Cd @ _x
    _u = _dd.ki * _z - _dd.K @ _xh
    _xh = Ad @ _xh + Bd * _u + _dd.L * (_y[_k] - Cd @ _xh)
    _z = _z + 2.0 - _y[_k]
    _x = Ad @ _x + Bd * _u + Ed * (0.01 if _k >= 600 else 0.0)
"""
_SF_PLACE = "p_sf = np.exp(1e-3 * (-28.0 + 1j * 40.0 * np.sqrt(0.51)))\n" \
            "a_sf = np.real(np.poly([p_sf, np.conj(p_sf)]))[1:]\n"

CASES = {
    "ch5_dc_gain": {
        "right": ["dc_td = control.dcgain(control.ss(Ad, Ed.reshape(2, 1), Cd.reshape(1, 2), 0, Ts))",
                  # the fixed point reached by iterating the model with a unit torque
                  "_x = np.zeros(2)\nfor _k in range(20000):\n    _x = Ad @ _x + Ed\ndc_td = Cd @ _x"],
        "wrong": ["dc_td = float(Cd @ Ed)",                                          # one sample's gain
                  "dc_td = -float(Cd @ np.linalg.solve(np.eye(2) - Ad, Ed))",       # the sign
                  "dc_td = float(Cd @ np.linalg.solve(np.eye(2) - Ad, Ed)) / params.Kt",   # rad/s for V
                  "dc_td = float(Cd @ np.linalg.solve(np.eye(2) - Ad, Bd)) * 10"],  # the u column
    },
    "ch5_augmented": {
        "right": ["from labkit.design.statefeedback import integral_augment\nAa, Ba = integral_augment(Ad, Bd, Cd)\n"
                  "rank_a = np.linalg.matrix_rank(np.column_stack([np.linalg.matrix_power(Aa, _j) @ Ba for _j in range(3)]))"],
        "wrong": ["Aa = np.block([[Ad, np.zeros((2, 1))], [Cd.reshape(1, 2), np.ones((1, 1))]])\nBa = np.r_[Bd, 0.0]\n"
                  "rank_a = 3",                                                     # + Cd: z integrates y - r
                  "Aa = np.block([[Ad, np.zeros((2, 1))], [-Cd.reshape(1, 2), np.zeros((1, 1))]])\nBa = np.r_[Bd, 0.0]\n"
                  "rank_a = 3",                                                     # z forgets: no integrator
                  "Aa = np.block([[Ad, np.zeros((2, 1))], [-Cd.reshape(1, 2), np.ones((1, 1))]])\nBa = np.r_[Bd, 1.0]\n"
                  "rank_a = 3",                                                     # u into the integrator
                  "Aa = np.block([[Ad, np.zeros((2, 1))], [-Cd.reshape(1, 2), np.ones((1, 1))]])\nBa = np.r_[Bd, 0.0]\n"
                  "rank_a = 2"],                                                    # the plant's rank
    },
    "ch5_observer": {
        "right": [
            # coefficient matching for L: det(zI - Ad + L Cd) against z^2 - 0.9 z + 0.2
            "Wo5 = np.array([Cd, Cd @ Ad])\nphi5 = (Ad - 0.4 * np.eye(2)) @ (Ad - 0.5 * np.eye(2))\n"
            "_c = lambda l: np.array([-np.trace(Ad - np.outer(l, Cd)), np.linalg.det(Ad - np.outer(l, Cd))])\n"
            "_J = np.column_stack([_c(_u) - _c(np.zeros(2)) for _u in np.eye(2)])\n"
            "L5 = np.linalg.solve(_J, np.array([-0.9, 0.2]) - _c(np.zeros(2)))",
        ],
        "wrong": [
            "Wo5 = control.obsv(Ad, Cd.reshape(1, 2))\nphi5 = Ad ** 2 - 0.9 * Ad + 0.2 * np.eye(2)\n"   # element-wise square
            "L5 = phi5 @ np.linalg.solve(Wo5, [0.0, 1.0])",
            "Wo5 = np.vstack([Cd, Ad @ Cd])\nphi5 = (Ad - 0.5 * np.eye(2)) @ (Ad - 0.4 * np.eye(2))\n"       # A Cd^T for Cd A
            "L5 = phi5 @ np.linalg.solve(Wo5, [0.0, 1.0])",
            "Wo5 = control.obsv(Ad, Cd.reshape(1, 2))\nphi5 = (Ad - 0.5 * np.eye(2)) @ (Ad - 0.4 * np.eye(2))\n"
            "L5 = np.linalg.solve(Wo5, [0.0, 1.0])",                                                     # phi forgotten
            "Wo5 = control.obsv(Ad, Cd.reshape(1, 2))\nphi5 = (Ad - 0.5 * np.eye(2)) @ (Ad - 0.4 * np.eye(2))\n"
            "L5 = np.ravel(control.place(Ad.T, Cd.reshape(2, 1), [0.5, 0.4])) * 1000",                    # a slip of 1000
        ],
    },
    "ch5_load_u": {
        "right": [
            # the continuous model's equilibrium: A x + B u + E td = 0 with vt = 2 V
            "_m = params.linear_model(torque_input=True, amplifier=True)\n"
            "_s = np.linalg.lstsq(np.block([[np.asarray(_m.A), np.asarray(_m.B)[:, :1]], [np.array([[0.0, 1.0, 0.0]])]]),"
            " np.r_[-np.asarray(_m.B)[:, 1] * 0.01, 2.0], rcond=None)[0]\nu_ss = _s[2]",
            # superposition: the speed's share plus the load's share
            "_ia = np.linalg.solve(np.eye(2) - Ad, Bd); _it = np.linalg.solve(np.eye(2) - Ad, Ed)\n"
            "u_ss = (2.0 - 0.01 * (Cd @ _it)) / (Cd @ _ia)",
        ],
        "wrong": [
            "u_ss = 2.0 / float(Cd @ np.linalg.solve(np.eye(2) - Ad, Bd))",                  # the load forgotten
            "_M = np.block([[np.eye(2) - Ad, -Bd.reshape(2, 1)], [Cd.reshape(1, 2), np.zeros((1, 1))]])\n"
            "u_ss = float(np.linalg.solve(_M, np.r_[-Ed * 0.01, 2.0])[2])",                   # the torque's sign
            "_M = np.block([[np.eye(2) - Ad, -Bd.reshape(2, 1)], [Cd.reshape(1, 2), np.zeros((1, 1))]])\n"
            "u_ss = -float(np.linalg.solve(_M, np.r_[Ed * 0.01, 2.0])[2])",                   # the amplifier's sign
        ],
    },
    "ch5_settling": {
        "right": [
            _SS_STEP + "_i = control.step_info(_y[:600], T=np.arange(600) * Ts, yfinal=2.0, SettlingTimeThreshold=0.05)\n"
                       "Mp5, ts5 = _i['Overshoot'], _i['SettlingTime']\ndip5 = 2.0 - np.min(_y[600:])",
            # argmax and the last sample outside the band, on simulate_ss
            _SS_STEP + "_y = simulate_ss(_dd, np.full(1000, 2.0), plant=(Ad, Bd, Cd, Ed), dist=0.01 * (np.arange(1000) >= 600))['y']\n"
            "Mp5 = 100 * (_y[np.argmax(_y[:600])] / 2.0 - 1)\n"
            "ts5 = Ts * (np.flatnonzero(np.abs(_y[:600] / 2.0 - 1) > 0.05)[-1] + 1)\ndip5 = 2.0 - _y[600 + np.argmin(_y[600:])]",
        ],
        "wrong": [
            _SS_STEP + "_i = control.step_info(_y[:600], T=np.arange(600) * Ts, yfinal=2.0)\n"     # the 2 % band
                       "Mp5, ts5 = _i['Overshoot'], _i['SettlingTime']\ndip5 = 2.0 - np.min(_y[600:])",
            _SS_STEP + "Mp5 = 100 * np.exp(-np.pi * zeta / np.sqrt(1 - zeta ** 2))\n"            # the pair's prototype
            "ts5 = -np.log(0.05 * np.sqrt(1 - zeta ** 2)) / (zeta * wn)\ndip5 = 2.0 - np.min(_y[600:])",
            _SS_STEP + "_i = control.step_info(_y[:600], T=np.arange(600) * Ts, yfinal=2.0, SettlingTimeThreshold=0.05)\n"
                       "Mp5, ts5 = _i['Overshoot'], _i['SettlingTime']\ndip5 = np.max(_y[600:]) - np.min(_y[600:])",  # not from 2 V
            # section 3's design (p3 = 0.95), whose figures section 6's readout prints
            "_y = simulate_ss(design, np.full(1000, 2.0), plant=(Ad, Bd, Cd, Ed), dist=0.01 * (np.arange(1000) >= 600))['y']\n"
            "_f = step_figures(np.arange(600) * Ts, _y[:600] / 2.0, yfinal=1.0)\n"
            "Mp5, ts5 = _f['overshoot'], _f['settling_time']\ndip5 = 2.0 - np.min(_y[600:])",
            _SS_STEP + "_i = control.step_info(_y[:600], T=np.arange(600) * Ts, yfinal=2.0, SettlingTimeThreshold=0.05)\n"
                       "Mp5, ts5 = _i['Overshoot'], _i['SettlingTime']\ndip5 = 1000 * (2.0 - np.min(_y[600:]))",  # mV
        ],
    },
    "ch5_sf": {
        "right": [# Ackermann (the exercise asks for coefficient matching): k = [0 1] Wc^-1 phi(Ad)
                  _SF_PLACE + "_Wc = np.column_stack([Bd, Ad @ Bd])\n"
                  "k_sf = np.linalg.solve(_Wc, np.eye(2))[1] @ (Ad @ Ad + a_sf[0] * Ad + a_sf[1] * np.eye(2))"],
        "wrong": [
            _SF_PLACE + "k_sf = np.ravel(control.place(Ad, Bd.reshape(2, 1), ctrl_poles[:2]))",   # section 3's pair
            "p_sf = np.exp(1e-3 * (-28.0 + 40.0j))\na_sf = np.real(np.poly([p_sf, np.conj(p_sf)]))[1:]\n"  # wn in the angle
            "k_sf = np.ravel(control.place(Ad, Bd.reshape(2, 1), [p_sf, np.conj(p_sf)]))",
            _SF_PLACE + "a_sf = -a_sf\nk_sf = np.ravel(control.place(Ad, Bd.reshape(2, 1), [p_sf, np.conj(p_sf)]))",  # signs
            _SF_PLACE + "k_sf = -np.ravel(control.place(Ad, Bd.reshape(2, 1), [p_sf, np.conj(p_sf)]))",     # u = +k x
        ],
    },
    "ch5_kp": {
        "right": [
            "kp_sf = 1 / control.dcgain(control.ss(Ad - np.outer(Bd, k_sf), Bd.reshape(2, 1), Cd.reshape(1, 2), 0, Ts))\n"
            "_A2, _B2, _C2, _ = ch5.default_state(params=params.replace(amp_gain=-4.75), Ts=Ts).model()\n"
            "_x = np.zeros(2)\n"
            "for _k in range(20000):\n    _x = _A2 @ _x + _B2 * (kp_sf * 1.0 - k_sf @ _x)\n"
            "err_amp = _C2 @ _x - 1.0",                                          # the loop run to steady state
        ],
        "wrong": [
            "kp_sf = 1 / float(Cd @ np.linalg.solve(np.eye(2) - Ad, Bd))\n"                     # the open loop's G(1)
            "_A2, _B2, _C2, _ = ch5.default_state(params=params.replace(amp_gain=-4.75), Ts=Ts).model()\n"
            "err_amp = float(kp_sf * _C2 @ np.linalg.solve(np.eye(2) - _A2 + np.outer(_B2, k_sf), _B2)) - 1.0",
            "kp_sf = 1.0 / float(Cd @ np.linalg.solve(np.eye(2) - Ad + np.outer(Bd, k_sf), Bd))\n"
            "err_amp = 4.75 / 5 - 1",                                                            # the amplifier's own 5 %
            "kp_sf = 1.0 / float(Cd @ np.linalg.solve(np.eye(2) - Ad + np.outer(Bd, k_sf), Bd))\n"
            "_A2, _B2, _C2, _ = ch5.default_state(params=params.replace(amp_gain=-4.75), Ts=Ts).model()\n"
            "err_amp = 100 * (float(kp_sf * _C2 @ np.linalg.solve(np.eye(2) - _A2 + np.outer(_B2, k_sf), _B2)) - 1.0)",  # %
        ],
    },
}


benches = harnesses_fixture(NOTEBOOKS / NB)


def test_right_answers_pass_wrong_ones_and_attacks_do_not(benches):
    assert_rates(NB, run_cases(NB, CASES, harness=benches[0]))


def test_instructor_full_marks_on_both_benches_and_copied_answers_do_not_pass(benches):
    on_b(*benches)


def test_a_wrong_k_sf_costs_only_its_own_points(benches):
    out = benches[0].grade_chain("ch5_sf", CASES["ch5_sf"]["wrong"][0], ["ch5_kp"])
    assert not out["ch5_sf"].passed
    assert out["ch5_kp"].passed, out["ch5_kp"].why
