"""Chapter 2's exercises (notebooks/02_discrete_pid.ipynb) graded by the harness: for each
graded cell, right answers computed another way than the instructor's, plausible wrong ones
and the driver's attacks (tests/exercise_cases.py); the instructor's answers on another
student's board; student A's answers handed in on B's board; errors carried forward from
exercise 2.7 (the Tustin coefficients) into 2.8 (the one-equation law).

Each student's board is the handout's first-order motor with K and tau moved by 5-15 %
(``course release --roster``: the student's data regenerated from their seed); it sits in the
student's folder as ``data/boards/seed001_motor_first_order.json``, where the chapter's default
``board`` finds it.
"""

from __future__ import annotations

from exercise_cases import NOTEBOOKS, assert_rates, run_cases
from handin import harnesses_fixture, on_b

NB = "02_discrete_pid.ipynb"

RIGHT_ARGMAX = """\
_k0 = int(round(1.0 / h))
_y, _tt = (lin.y[_k0:] - 3.0) / 2.0, t[_k0:] - 1.0
_kp = int(np.argmax(_y))
tpk, Mp = _tt[_kp], 100.0 * (_y[_kp] - 1.0)
tr = _tt[np.argmax(_y >= 0.9)] - _tt[np.argmax(_y >= 0.1)]
ts = _tt[np.flatnonzero(np.abs(_y - 1.0) > 0.02)[-1] + 1]
"""
RIGHT_STEPINFO = """\
_si = control.step_info(T_lin, T=np.arange(4000) * h)
tr, Mp, tpk, ts = _si["RiseTime"], _si["Overshoot"], _si["PeakTime"], _si["SettlingTime"]
"""
#: the section-1 example's Tustin route (c2d of the continuous parts), on the board's PI
RIGHT_C2D19 = """\
_Tdx, _Nx = d.Ti / 4.0, 10.0
_I = control.c2d(control.tf([d.Kp / d.Ti], [1.0, 0.0]), 1e-3, "tustin")
ki19 = float(np.squeeze(_I.num[0][0])[0])
_D = control.c2d(control.tf([-d.Kp * _Tdx, 0.0], [_Tdx / _Nx, 1.0]), 1e-3, "tustin")
_nD, _dD = np.squeeze(_D.num[0][0]), np.squeeze(_D.den[0][0])
ad19, bd19 = -_dD[1] / _dD[0], -_nD[0] / _dD[0]
"""
FORMULAS19 = """\
_Tdx, _Nx, _hx, _Kpx, _Tix = d.Ti / 4.0, 10.0, 1e-3, {Kp}, {Ti}
ki19 = _Kpx * _hx / ({two} * _Tix)
ad19 = {sign} (2 * _Tdx - _Nx * _hx) / (2 * _Tdx + _Nx * _hx)
bd19 = 2 * _Kpx * _Tdx * _Nx / (2 * _Tdx {h} + _Nx * _hx)
"""


def f19(Kp="d.Kp", Ti="d.Ti", two="2.0", sign="", h=""):
    return FORMULAS19.format(Kp=Kp, Ti=Ti, two=two, sign=sign, h=h)


#: eq 3.21 from its closed form (the labkit docstring's), errata applied or not
FORM21 = """\
_Kx, _Ix, _Dx, _Nx, _hx = d.Kp, d.Ti, d.Ti / 4.0, 10.0, 1e-3
_Q = 2 * _Dx + _Nx * _hx
a21 = np.array([1.0, -4 * _Dx / _Q, (2 * _Dx - _Nx * _hx) / _Q])
be21 = np.array([{e0},
                 _Kx / _Ix * (_Nx * _hx ** 2 - 4 * _Dx * _Ix) / _Q,
                 _Kx / (2 * _Ix) * (_Nx * _hx ** 2 - 2 * _hx * _Dx - 2 * _Ix * _Nx * _hx + 4 * _Dx * _Ix) / _Q])
_gy = {gy}
by21 = {sy} np.array([-_gy, 2 * _gy, -_gy])
"""
E0_RIGHT = "_Kx * (2 * _Ix + _hx) / (2 * _Ix)"
E0_PRINTED = "_Kx / (2 * _Ix) * (2 * _Ix + _hx) / _Q"
GY_RIGHT = "2 * _Kx * _Dx * _Nx / _Q"
GY_PRINTED = "2 * _Kx * _Dx * _Nx / (2 * _Dx * _hx + _Nx * _hx)"


def f21(e0=E0_RIGHT, gy=GY_RIGHT, sy=""):
    return FORM21.format(e0=e0, gy=gy, sy=sy)


CASES = {
    "ch2_tracking": {
        "right": ["vt_final = lin.y[-1]\nva_final = lin.u[-1]",
                  "vt_final = cap['y'][-500:].mean()\nva_final = cap['u'][-500:].mean()"],
        "wrong": ["vt_final = 5.0\nva_final = 5.0 * K",                 # gain the wrong way
                  "vt_final = 5.0\nva_final = 3.0 / K",                 # the start level
                  "vt_final = 5.0\nva_final = 5.0 / 1.2592",            # the handout's K typed
                  "vt_final = 3.0 + 2.0 * 0.9\nva_final = 5.0 / K"],     # a steady-state error
    },
    "ch2_figures": {
        "right": [RIGHT_ARGMAX, RIGHT_STEPINFO],
        "wrong": [RIGHT_STEPINFO + "tr, tpk, ts = 1e3 * tr, 1e3 * tpk, 1e3 * ts",   # ms
                  RIGHT_STEPINFO + "tpk, ts = tpk + 1.0, ts + 1.0",                  # from t = 0
                  RIGHT_STEPINFO + "Mp = Mp / 100.0",                                # a fraction
                  RIGHT_STEPINFO + "Mp = 10.0",                                      # the spec
                  RIGHT_STEPINFO + "Mp = d.true_overshoot",                          # continuous
                  "_si = control.step_info(T_lin, T=np.arange(4000) * h, SettlingTimeThreshold=0.05)\n"
                  "tr, Mp, tpk, ts = _si['RiseTime'], _si['Overshoot'], _si['PeakTime'], _si['SettlingTime']"],
    },
    "ch2_zoh": {
        "right": ["phi2, gamma2 = pid.zoh_first_order(K, tau, 2e-3)",
                  "_z = control.c2d(control.ss(G), 2e-3)\nphi2, gamma2 = _z.A[0, 0], _z.B[0, 0] * _z.C[0, 0]"],
        "wrong": ["phi2, gamma2 = phi, gamma",                                     # h = 1 ms
                  "_z = control.c2d(G, 2e-3, 'tustin')\nphi2 = -_z.den[0][0][1] / _z.den[0][0][0]\n"
                  "gamma2 = _z.num[0][0][-1] / _z.den[0][0][0]",                   # Tustin
                  "phi2 = np.exp(-2e-3 / tau)\ngamma2 = 1.0 - phi2",                # no K
                  "phi2 = np.exp(-2e-3 / 0.21)\ngamma2 = 1.2592 * (1.0 - phi2)"],   # the handout's
    },
    "ch2_cancel": {
        "right": ["Ti_c = -1.0 / G.poles()[0].real\nKp_c = 4.0 * Ti_c / control.dcgain(G)"],
        "wrong": ["Ti_c = tau\nKp_c = np.log(50) * tau / K",        # the exact 2 % rule, not 4 tau
                  "Ti_c = tau\nKp_c = tau / K",                     # tau_cl = ts
                  "Ti_c = 1.0 / tau\nKp_c = 4.0 * tau / K",         # Ti as the pole
                  "Ti_c = tau\nKp_c = 4.0 * tau / (K * ts_spec)",   # the section-3 ts of 2 s
                  "Ti_c = 0.21\nKp_c = 4 * 0.21 / 1.2592"],         # the handout's plant
    },
    "ch2_alias": {
        "right": ["_fs = 1.0 / 20e-3\nf_seen = _fs - 30.0\naliased = bool(f_seen != 30.0)",
                  "_lb = vmotor.sine_loopback(freq=30.0, Ts=20e-3, duration=4.0, noise_rms=0.0)\n"
                  "_S = np.abs(np.fft.rfft(_lb.adc - _lb.adc.mean()))\n"
                  "f_seen = np.fft.rfftfreq(_lb.adc.size, 20e-3)[np.argmax(_S)]\n"
                  "aliased = np.abs(f_seen - 30.0) > 1.0"],
        "wrong": ["f_seen = 30.0\naliased = False", "f_seen = 80.0\naliased = True",
                  "f_seen = 25.0\naliased = True", "f_seen = 20.0\naliased = False"],
    },
    "ch2_tustin19": {
        "right": [RIGHT_C2D19, f19() + "ki19, ad19, bd19 = np.float32(ki19), np.float32(ad19), "
                                       "np.float32(bd19)"],
        "wrong": [f19(two="1.0"),                       # the rectangle rule, not the trapezoid
                  f19(sign="-"),                        # the pole's sign ((Nh - 2Td), of eq 3.21)
                  f19(h="* _hx"),                       # the stray h of the printed (3.21)
                  f19(Kp="1.1776", Ti="0.0706"),        # the handout's PI typed in
                  "ki19, ad19, bd19 = three.ki, three.ad, three.bd"],   # section 1's example
    },
    "ch2_tustin21": {
        "right": [f21(),
                  "_Cx = pid.pid_continuous(d.Kp, d.Ti, d.Ti / 4.0, 10.0)\n"
                  "_ze = control.c2d(_Cx[0], 1e-3, 'tustin')\n_zy = control.c2d(_Cx[1], 1e-3, 'tustin')\n"
                  "_ne, _de = np.squeeze(_ze.num[0][0]), np.squeeze(_ze.den[0][0])\n"
                  "_ny, _dy = np.squeeze(_zy.num[0][0]), np.squeeze(_zy.den[0][0])\n"
                  "a21 = np.polymul(_de, _dy) / (_de[0] * _dy[0])\n"
                  "be21 = np.polymul(_ne, _dy) / (_de[0] * _dy[0])\n"
                  "by21 = np.polymul(_ny, _de) / (_de[0] * _dy[0])"],
        "wrong": [f21(e0=E0_PRINTED),                   # the misprinted e(t_k) coefficient
                  f21(gy=GY_PRINTED),                   # the misprinted y coefficient
                  f21(sy="-"),                          # + on y, as the printed (3.23)
                  "a21 = np.array([1.0, -1.0, 0.0])\nbe21 = np.array([d.Kp + ki19, ki19 - d.Kp, 0.0])\n"
                  "by21 = np.array([-bd19, bd19, 0.0])"],   # the filter's pole forgotten
    },
}


harnesses = harnesses_fixture(NOTEBOOKS / NB)


def test_exercises_on_a_students_board(harnesses):
    # Ti = tau is the cancellation itself: the board's tau, which the chapter prints with its
    # board, is that answer (exercise 2.5 grades Kp_c with it)
    assert_rates(NB, run_cases(NB, CASES, harness=harnesses[0],
                               printed_ok={"ch2_cancel": {"Ti_c"}}))


def test_instructor_full_marks_on_b_and_a_answers_on_b_score_little(harnesses):
    b = on_b(*harnesses)
    # errors carried forward: a wrong 2.7 costs 2.7 only; 2.8 built on it still scores
    chain = b.grade_chain("ch2_tustin19", f19(two="1.0"), ["ch2_tustin21"])
    assert not chain["ch2_tustin19"].passed
    assert chain["ch2_tustin21"].passed, chain["ch2_tustin21"].why

