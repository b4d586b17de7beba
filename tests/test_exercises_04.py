"""Chapter 4's exercises (notebooks/04_pole_placement.ipynb) through the harness, on two
students' benches of a class (``labkit.course.roster``: data regenerated from each student's
seed, the handout boards 5-15 % away): right answers computed another way, plausible wrong ones,
the attacks; errors carried forward along the chain 4.1 -> 4.2 -> 4.3 -> 4.4 -> 4.5, 4.6, 4.7;
the instructor's answers full marks on both benches; student A's answers handed in on B's bench
at most 20 %."""

from __future__ import annotations

import pytest

from exercise_cases import NOTEBOOKS, assert_rates, run_cases
from handin import harnesses_fixture, on_b

NB = "04_pole_placement.ipynb"
CHAIN = ["ch4_spec", "ch4_pole", "ch4_angle", "ch4_leadlag", "ch4_predict", "ch4_kick",
         "ch4_recursive"]

# the answers of 4.3 the other ways need: the poles, zeros and gain of Gz by python-control
_ROOTS = ("_pz, _zz = ct.poles(Gz), ct.zeros(Gz)\n"
          "alpha30 = complex(_pz[np.argmax(np.where(_pz.imag > 1e-9, np.abs(_pz), -1))])\n")
# the controller of 4.3-4.4 and the closed loop, another way than the solution's
_LOOP = ("_Cx = ct.tf(K30 * np.real(np.poly([alpha30, np.conj(alpha30)])), np.real(np.poly([1.0, beta30])), "
         "1e-3, name='Cx')\n_Tx = ct.feedback(ct.series(Gz, _Cx), 1)\n")
# the recursive equations as a state-space loop (another realisation than eqs 23-24's direct form)
_SS_LOOP = """
_Gs, _Cs = ct.ss(Gz), ct.ss(ct.tf(K30 * np.real(np.poly([alpha30, np.conj(alpha30)])), np.real(np.poly([1.0, beta30])), 1e-3))
_xp, _xc = np.zeros(_Gs.nstates), np.zeros(_Cs.nstates)
_rr = np.r_[1.5 * np.ones(200), np.ones(200)]
y_rec, u_rec = np.zeros(400), np.zeros(400)
for _k in range(400):
    y_rec[_k] = (_Gs.C @ _xp).item()
    _ek = _rr[_k] - y_rec[_k]
    _vk = (_Cs.C @ _xc).item() + _Cs.D.item() * _ek
    u_rec[_k] = np.clip(_vk, 0.0, 3.3)
    _xc = _Cs.A @ _xc + _Cs.B[:, 0] * _ek
    _xp = _Gs.A @ _xp + _Gs.B[:, 0] * u_rec[_k]
"""


def _direct_loop(windup=True, clamp=True, delay=0, sign=1.0):
    """Eqs 23-25 in direct form, with the switches a wrong answer flips."""
    lo, hi = ("0.0", "3.3") if clamp else ("-np.inf", "np.inf")
    hist = "_v" if windup else "u_rec"
    return f"""
_rr = np.r_[1.5 * np.ones(200), np.ones(200)]
_a = np.asarray(Gz.den[0][0], float); _b = np.asarray(Gz.num[0][0], float) / _a[0]; _a = _a / _a[0]
_b = np.r_[np.zeros(_a.size - _b.size), _b]
_bc = K30 * np.real(np.poly([alpha30, np.conj(alpha30)])); _ac = np.real(np.poly([1.0, beta30]))
y_rec, u_rec, _e, _v = np.zeros(400), np.zeros(400), np.zeros(400), np.zeros(400)
for _k in range(400):
    _y = 0.0
    for _i in range(1, _a.size):
        if _k - _i + {delay} >= 0 and _k - _i + {delay} < _k + 1:
            _y += _b[_i] * u_rec[_k - _i + {delay}]
        if _k - _i >= 0:
            _y -= _a[_i] * y_rec[_k - _i]
    y_rec[_k] = _y
    _e[_k] = {sign} * (_rr[_k] - y_rec[_k])
    _v[_k] = _bc[0] * _e[_k] + sum(_bc[_i] * _e[_k - _i] - _ac[_i] * {hist}[_k - _i] for _i in (1, 2) if _k >= _i)
    u_rec[_k] = min(max(_v[_k], {lo}), {hi})
"""


CASES = {
    "ch4_spec": {
        "right": [
            # eq 8 inverted in closed form, the envelope by hand
            "zeta10 = -np.log(0.1) / np.sqrt(np.pi ** 2 + np.log(0.1) ** 2)\n"
            "wn30 = -np.log(0.05 * np.sqrt(1 - zeta10 ** 2)) / (zeta10 * 0.03)",
            # a root finder on the overshoot formula; zeta to the seed's 4 decimals
            "from scipy.optimize import brentq\n"
            "zeta10 = round(brentq(lambda z: 100 * np.exp(-np.pi * z / np.sqrt(1 - z * z)) - 10.0, 0.1, 0.99), 4)\n"
            "wn30 = specs.wn_from_settling_time(0.03, zeta10, band=0.05)",
        ],
        "wrong": [
            "zeta10 = specs.zeta_from_overshoot(10.0)\nwn30 = 4 / (zeta10 * 0.03)",      # the 2 % rule
            "zeta10 = specs.zeta_from_overshoot(10.0)\nwn30 = 3 / (zeta10 * 0.03)",      # the 3/(zeta wn) rule
            "zeta10 = 0.625736\nwn30 = specs.wn_from_settling_time(0.03, zeta10)",       # the seed's zeta typed
            "zeta10 = specs.zeta_from_overshoot(10.0)\n"
            "wn30 = specs.wn_from_settling_time(0.03, zeta10, band=0.05) / (2 * np.pi)",  # Hz
            "zeta10 = specs.zeta_from_overshoot(10.0)\n"
            "wn30 = specs.wn_from_settling_time(0.03, zeta10, band=0.02)",                # the 2 % band
        ],
    },
    "ch4_pole": {
        "right": [
            "P30 = specs.z_poles(zeta10, wn30, 1e-3)",
            "import cmath\nP30 = cmath.rect(np.exp(-zeta10 * wn30 * 1e-3), wn30 * np.sqrt(1 - zeta10 ** 2) * 1e-3)",
            "P30 = np.exp(np.roots([1, 2 * zeta10 * wn30, wn30 ** 2]) * 1e-3).max()",   # numpy complex
        ],
        "wrong": [
            "P30 = np.conj(specs.z_poles(zeta10, wn30, 1e-3))",                         # the lower pole
            "P30 = np.exp(1e-3 * complex(-zeta10 * wn30, wn30))",                        # wn in the angle (eq 17 as printed)
            "P30 = 0.865511 + 0.142649j",                                                # the seed's P typed
            "P30 = np.exp(complex(-zeta10 * wn30, wn30 * np.sqrt(1 - zeta10 ** 2)))",   # Ts forgotten
        ],
    },
    "ch4_angle": {
        "right": [
            # the angle condition from the loop's value at P (one complex product, python-control)
            _ROOTS + "_th = np.angle(Gz(P30) * (P30 - alpha30) * (P30 - np.conj(alpha30)) / (P30 - 1.0)) - np.pi\n"
            "theta30 = np.degrees(np.mod(_th, 2 * np.pi))\n"
            "beta30 = P30.real - P30.imag / np.tan(np.radians(theta30))",
            # the sums in degrees, with python-control's poles and zeros
            _ROOTS + "_zsum = sum(np.degrees(np.angle(P30 - q)) for q in list(_zz) + [alpha30, np.conj(alpha30)])\n"
            "_psum = sum(np.degrees(np.angle(P30 - q)) for q in list(_pz) + [1.0])\n"
            "theta30 = (_zsum - _psum + 180.0) % 360.0\n"
            "beta30 = P30.real - P30.imag * np.cos(np.radians(theta30)) / np.sin(np.radians(theta30))",
        ],
        "wrong": [
            # forgets the integrator's angle at z = 1
            _ROOTS + "_th = np.angle(Gz(P30) * (P30 - alpha30) * (P30 - np.conj(alpha30))) - np.pi\n"
            "theta30 = np.degrees(np.mod(_th, 2 * np.pi))\nbeta30 = P30.real - P30.imag / np.tan(np.radians(theta30))",
            # the angle measured from the vertical, as the seed prints it
            "_d = leadlag_cancel(Gz, P30)\nalpha30 = _d.alpha\ntheta30 = 90 - np.degrees(_d.beta_angle)\n"
            "beta30 = P30.real - P30.imag / np.tan(np.radians(theta30))",
            # radians
            "_d = leadlag_cancel(Gz, P30)\nalpha30 = _d.alpha\ntheta30 = _d.beta_angle\nbeta30 = _d.beta",
            # beta on the wrong side of P
            "_d = leadlag_cancel(Gz, P30)\nalpha30 = _d.alpha\ntheta30 = np.degrees(_d.beta_angle)\n"
            "beta30 = P30.real + P30.imag / np.tan(_d.beta_angle)",
            # the seed's beta typed
            "_d = leadlag_cancel(Gz, P30)\nalpha30 = _d.alpha\ntheta30 = np.degrees(_d.beta_angle)\nbeta30 = 0.641193772",
        ],
    },
    "ch4_leadlag": {
        "right": [
            "K30 = 1 / abs(Gz(P30) * (P30 - alpha30) * (P30 - np.conj(alpha30)) / ((P30 - 1) * (P30 - beta30)))",
            # distances: K |P - a||P - a*| |G(P)| = |P - 1||P - beta|, G(P) from its poles, zeros and gain
            "_g = Gz.num[0][0][np.flatnonzero(Gz.num[0][0])[0]] / Gz.den[0][0][0]\n"
            "_GP = _g * np.prod(P30 - ct.zeros(Gz)) / np.prod(P30 - ct.poles(Gz))\n"
            "K30 = np.abs(P30 - 1) * np.abs(P30 - beta30) / (np.abs(P30 - alpha30) * np.abs(P30 - np.conj(alpha30)) * np.abs(_GP))",
        ],
        "wrong": [
            "K30 = 0.148765765",                                                          # the seed's K typed
            "K30 = abs(Gz(P30) * (P30 - alpha30) * (P30 - np.conj(alpha30)) / ((P30 - 1) * (P30 - beta30)))",   # 1/K
            "K30 = 1 / abs((P30 - alpha30) * (P30 - np.conj(alpha30)) / ((P30 - 1) * (P30 - beta30)))",         # G(P) forgotten
            "K30 = 1 / abs(Gz(1.0) * (P30 - alpha30) * (P30 - np.conj(alpha30)) / ((P30 - 1) * (P30 - beta30)))",  # G(1) for G(P)
        ],
    },
    "ch4_predict": {
        "right": [
            _LOOP + "_i = ct.step_info(_Tx, T=np.arange(0, 0.12, 1e-3), SettlingTimeThreshold=0.05)\n"
            "Mp30, ts30 = _i['Overshoot'], _i['SettlingTime']\nmeets = Mp30 <= 10 and ts30 <= 0.03",
            # the samples by lfilter of the closed loop's polynomials, argmax and the last sample out of the band
            _LOOP + "from scipy.signal import lfilter\n_Tm = ct.minreal(_Tx, tol=1e-6, verbose=False)\n"
            "_y = lfilter(_Tm.num[0][0], _Tm.den[0][0], np.ones(120))\n"
            "_n = len(_Tm.den[0][0]) - len(_Tm.num[0][0])\n_y = np.r_[np.zeros(_n), _y[:120 - _n]]\n"
            "Mp30 = 100 * (_y[np.argmax(_y)] / _y[-1] - 1)\n"
            "ts30 = 1e-3 * (np.flatnonzero(np.abs(_y / _y[-1] - 1) > 0.05)[-1] + 1)\n"
            "meets = np.bool_(Mp30 <= 10.0) & np.bool_(ts30 <= 0.03)",
        ],
        "wrong": [
            "Mp30, ts30, meets = 10.0, 0.03, True",                                          # the prototype's spec typed
            _LOOP + "_i = ct.step_info(_Tx, T=np.arange(0, 0.12, 1e-3))\n"                  # the 2 % band
            "Mp30, ts30 = _i['Overshoot'], _i['SettlingTime']\nmeets = Mp30 <= 10 and ts30 <= 0.03",
            # the continuous second-order prototype
            "_i = ct.step_info(ct.tf([wn30 ** 2], [1, 2 * zeta10 * wn30, wn30 ** 2]), SettlingTimeThreshold=0.05)\n"
            "Mp30, ts30 = _i['Overshoot'], _i['SettlingTime']\nmeets = Mp30 <= 10 and ts30 <= 0.03",
            # right figures, the verdict inverted
            _LOOP + "_i = ct.step_info(_Tx, T=np.arange(0, 0.12, 1e-3), SettlingTimeThreshold=0.05)\n"
            "Mp30, ts30 = _i['Overshoot'], _i['SettlingTime']\nmeets = not (Mp30 <= 10 and ts30 <= 0.03)",
            # the open loop's figures
            "_i = ct.step_info(Gz, T=np.arange(0, 0.12, 1e-3), SettlingTimeThreshold=0.05)\n"
            "Mp30, ts30 = _i['Overshoot'], _i['SettlingTime']\nmeets = Mp30 <= 10 and ts30 <= 0.03",
        ],
    },
    "ch4_kick": {
        "right": [
            "u_first30 = 1.0 / float(ct.dcgain(Gz)) + 0.5 * K30\nclamps = np.bool_(u_first30 > 3.3)",
            "u_first30 = np.float32(1.0 / plant.dc_gain + (1.5 - 1.0) * K30)\nclamps = bool(u_first30 > F28335.u_max)",
        ],
        "wrong": [
            "u_first30 = 0.5 * K30\nclamps = u_first30 > 3.3",                             # the jump alone
            "u_first30 = 1.5 * K30\nclamps = u_first30 > 3.3",                             # K times the reference
            "u_first30 = 1.0 / plant.dc_gain + K30\nclamps = u_first30 > 3.3",             # a 1 V error step
            "u_first30 = 1.0 / plant.dc_gain + 0.5 * K30\nclamps = not (u_first30 > 3.3)",  # the verdict inverted
        ],
    },
    "ch4_recursive": {
        "right": [_SS_LOOP, _direct_loop()],
        "wrong": [
            _direct_loop(windup=False),          # the clamped u in the controller's history
            _direct_loop(clamp=False),           # no PWM range
            _direct_loop(delay=1),               # y(k) already driven by u(k): a sample early
            "_r = np.r_[1.5 * np.ones(200), np.ones(200)]\n"
            "_rec = simulate_recursive(Gz, leadlag_cancel(Gz, P30).C, _r)\n"   # the kit's loop, no clamp
            "y_rec, u_rec = _rec.y, _rec.u",
        ],
    },
}


benches = harnesses_fixture(NOTEBOOKS / NB)


def test_right_answers_pass_wrong_ones_and_attacks_do_not(benches):
    assert_rates(NB, run_cases(NB, CASES, harness=benches[0]))


def test_instructor_full_marks_on_both_benches_and_copied_answers_do_not_pass(benches):
    on_b(*benches)


# errors carried forward: one wrong answer, every later step done right from it
CARRIED = [
    ("ch4_spec", "zeta10 = specs.zeta_from_overshoot(10.0)\nwn30 = 4 / (zeta10 * 0.03)", CHAIN[1:]),
    ("ch4_pole", "P30 = np.exp(1e-3 * complex(-zeta10 * wn30, wn30))", CHAIN[2:]),
    ("ch4_angle", "_d = leadlag_cancel(Gz, P30)\nalpha30 = _d.alpha\ntheta30 = 90 - np.degrees(_d.beta_angle)\n"
                  "beta30 = P30.real - P30.imag / np.tan(np.radians(theta30))", CHAIN[3:]),
    ("ch4_leadlag", "K30 = 0.8 * leadlag_cancel(Gz, P30).K", CHAIN[4:]),
]


@pytest.mark.parametrize("first, wrong, then", CARRIED, ids=[c[0] for c in CARRIED])
def test_one_wrong_answer_costs_only_its_own_points(benches, first, wrong, then):
    out = benches[0].grade_chain(first, wrong, then)
    assert not out[first].passed, f"{first}: the wrong answer passed"
    failed = {gid: v.why[:300] for gid, v in out.items() if gid != first and not v.passed}
    assert not failed, f"after a wrong {first}, steps done right from it fail: {failed}"
