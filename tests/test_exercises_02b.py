"""Chapter 2b's exercises graded as ``course autograde`` grades them (tests/exercise_cases.py):
right answers computed another way than the instructor's, plausible wrong ones and the
attacks, on one student's bench; the instructor's answers on another student's bench; and
student A's answers handed in on student B's bench.

Each student's bench is the roster's (``labkit.course.roster.prepare``): a thermal unit of
their own, its gain, time constant and dead time 5-15 % from the handout's
(``labkit.virtual.spread``).
"""

from __future__ import annotations

from exercise_cases import NOTEBOOKS, assert_rates, run_cases
from handin import harnesses_fixture, on_b
from labkit.course import roster

NB = "02b_thermal_adaptive.ipynb"
SEED_A, SEED_B = 1234, 777
STUDENTS = (roster.Student(f"student{SEED_A}", SEED_A), roster.Student(f"student{SEED_B}", SEED_B))

STEP = '_t, _y, _u = step.t, step["y"], step["u"]\n_du = _u[-1] - _u[0]\n'

CASES = {
    "ch2b_pwm_lsb": {
        "right": ["pwm_lsb = np.float32(THERMAL_BOARD.u_max / (2**8 - 1))\n",
                  "pwm_lsb = 13 / 255\n"],
        "wrong": ["pwm_lsb = 13 / 256\n",                      # 2**8 steps
                  "pwm_lsb = 0.0051\n",                        # eq 1 as printed (errata 003-1)
                  "pwm_lsb = 13 / 255 * 1e3\n"],               # mV
    },
    "ch2b_gain": {
        "right": [STEP + "k_step = (np.mean(_y[-75:]) - np.median(_y[_t < 1])) / _du\n",
                  "k_step = thermal.fopdt_63(step.t, step['y'], 0.0, u1, 1.0).k\n"],
        "wrong": ["k_step = 6.0\n",                            # eq 2 as printed
                  "k_step = 6.068\n",                          # the handout's corrected gain
                  STEP + "k_step = (np.mean(_y[-60:]) - np.mean(_y[_t < 1])) / (150 / 255)\n",
                  STEP + "k_step = np.mean(_y[-60:]) - np.mean(_y[_t < 1])\n"],
    },
    "ch2b_lsq": {
        "right": [
            # curve_fit on a model function, y0 fixed to the pre-step mean
            "from scipy.optimize import curve_fit as _cf\n" + STEP +
            "_y0 = np.mean(_y[_t < 1])\n"
            "def _model(_s, _k, _tau, _L):\n"
            "    return _y0 + _k * _du * (1 - np.exp(-np.clip(_s - 1 - _L, 0, None) / _tau))\n"
            "k_fit, tau_fit, L_fit = _cf(_model, _t, _y, p0=[5, 150, 3])[0]\n",
            # a grid over the dead time (0.1 s), least squares for the rest at each
            "from scipy.optimize import least_squares as _ls\n" + STEP +
            "_best = None\n"
            "for _L in np.arange(0.0, 20.0, 0.1):\n"
            "    _r = _ls(lambda _q: _q[2] + _q[0] * _du * (1 - np.exp(-np.clip(_t - 1 - _L, 0, None)"
            " / _q[1])) - _y, [5, 150, 25])\n"
            "    if _best is None or _r.cost < _best[0]:\n"
            "        _best = (_r.cost, _L, _r.x)\n"
            "k_fit, tau_fit, L_fit = _best[2][0], _best[2][1], _best[1]\n",
        ],
        "wrong": [
            # the 63 % method's values
            "_m = thermal.fopdt_63(step.t, step['y'], 0.0, u1, 1.0)\n"
            "k_fit, tau_fit, L_fit = _m.k, _m.tau, _m.delay\n",
            # the handout's eq 3 typed in
            "k_fit, tau_fit, L_fit = 6.0, 189.0, 5.0\n",
            # the dead time counted from t = 0
            "_m = thermal.fopdt_lsq(step.t, step['y'], 0.0, u1, 1.0)\n"
            "k_fit, tau_fit, L_fit = _m.k, _m.tau, _m.delay + 1.0\n",
            # the 63 % time (tau + L) taken as tau
            "_m = thermal.fopdt_lsq(step.t, step['y'], 0.0, u1, 1.0)\n"
            "k_fit, tau_fit, L_fit = _m.k, _m.tau + _m.delay, _m.delay\n",
        ],
    },
    "ch2b_t63": {
        "right": [
            # interpolated crossing of 1 - 1/e
            STEP + "_y0, _yf = np.mean(_y[_t < 1]), np.mean(_y[-60:])\n"
                   "_lv = _y0 + (1 - np.exp(-1)) * (_yf - _y0)\n_i = int(np.argmax(_y >= _lv))\n"
                   "t63 = _t[_i - 1] + (_lv - _y[_i - 1]) / (_y[_i] - _y[_i - 1]) - 1.0\n",
            # labkit's 63 % method: tau + dead time
            "_m = thermal.fopdt_63(step.t, step['y'], 0.0, u1, 1.0)\nt63 = _m.tau + _m.delay\n",
        ],
        "wrong": [
            "t63 = mls.tau\n",                                 # the fitted time constant
            STEP + "_y0, _yf = np.mean(_y[_t < 1]), np.mean(_y[-60:])\n"
                   "t63 = (_t[np.argmax(_y >= _y0 + 0.632 * (_yf - _y0))] - 1.0) / 60\n",   # min
            STEP + "_y0, _yf = np.mean(_y[_t < 1]), np.mean(_y[-60:])\n"
                   "t63 = _t[np.argmax(_y >= _y0 + 0.5 * (_yf - _y0))] - 1.0\n",            # 50 %
            "t63 = 189.0\n",                                   # the handout's tau
        ],
    },
    "ch2b_pi": {
        "right": [
            "_d = pid.pi_matching(mls.k, mls.tau, zeta_m, wn_m, target='eq4')\n"
            "kp_ls, ki_ls = _d.Kp, _d.ki\n",
            # the coefficients of s and s^0 matched as a linear system in (kp, kp ki)
            "_x = np.linalg.solve([[mls.k / mls.tau, 0], [0, mls.k / mls.tau]],\n"
            "                     [2 * zeta_m * wn_m - 1 / mls.tau, wn_m**2])\n"
            "kp_ls, ki_ls = _x[0], _x[1] / _x[0]\n",
        ],
        "wrong": [
            "kp_ls = (2 * zeta_m * wn_m * mls.tau - 1)\nki_ls = wn_m**2 * mls.tau / kp_ls\n",  # k = 1
            "kp_ls = (2 * zeta_m * wn_m * 189 - 1) / 6\nki_ls = wn_m**2 * 189 / (6 * kp_ls)\n",
            "kp_ls = (2 * zeta_m * wn_m * mls.tau - 1) / mls.k\n"
            "ki_ls = wn_m**2 * mls.tau / mls.k\n",                                # kp ki as ki
            "kp_ls = 2 * zeta_m * wn_m * mls.tau / mls.k\n"
            "ki_ls = wn_m**2 * mls.tau / (mls.k * kp_ls)\n",                     # the -1 lost
        ],
    },
    "ch2b_delay_margin": {
        "right": [
            # the crossover solved with brentq, the phase from numpy
            "from scipy.optimize import brentq as _bq\n"
            "_L = lambda _w: (26 / 6) * (1 + 0.003 / (1j * _w)) * mls.k / (mls.tau * 1j * _w + 1)\n"
            "_wc = _bq(lambda _w: np.abs(_L(_w)) - 1, 1e-3, 10)\n"
            "delay_margin = (np.pi + np.angle(_L(_wc))) / _wc\n",
            "_gm, _pm, _wg, _wc = control.margin(seed_pi * mls.tf())\n"
            "delay_margin = np.deg2rad(_pm) / _wc\n",
        ],
        "wrong": [
            "_gm, _pm, _wg, _wc = control.margin(seed_pi * mls.tf())\ndelay_margin = _pm / _wc\n",
            "_gm, _pm, _wg, _wc = control.margin(seed_pi * G6)\n"
            "delay_margin = np.radians(_pm) / _wc\n",                       # the handout's plant
            "_gm, _pm, _wg, _wc = control.margin(seed_pi * mls.tf())\ndelay_margin = 1 / _wc\n",
        ],
    },
    "ch2b_pwm_code": {
        "right": ["up_written = int(np.trunc(u_c * 19 / mls.k))\n"
                  "up_exact = int(np.floor(u_c * 255 / (13 * mls.k)))\n",
                  "up_written = np.int64(u_c / mls.k * thermal.Seed003PI.as_written().pwm_scale)\n"
                  "up_exact = np.int32(u_c / mls.k * 255 / 13)\n"],
        "wrong": ["up_written = int(u_c / 6 * (255 // 13))\nup_exact = int(u_c / 6 * (255 / 13))\n",
                  "up_written = int(u_c / mls.k * (255 / 13))\n"
                  "up_exact = int(u_c / mls.k * (255 / 13))\n",        # no integer division
                  "up_written = int(u_c * (255 // 13))\n"
                  "up_exact = int(u_c * (255 / 13))\n"],              # u taken as volts
    },
    "ch2b_theta": {
        "right": [STEP + "_Ta = np.mean(_y[_t < 1])\n"
                         "theta_ss = 1 / mls.k - c0_ex - _Ta / (mls.k * ref_ex)\n",
                  "theta_ss = rmrac.theta_star(mls.k, mls.y0, ref_ex)\n"],
        "wrong": ["theta_ss = rmrac.theta_star(plant.k, plant.ambient, ref_ex)\n",  # nominal
                  "theta_ss = 1 / mls.k - c0_ex\n",                            # no ambient
                  "theta_ss = -(1 / mls.k - c0_ex - mls.y0 / (mls.k * ref_ex))\n"],  # sign
    },
    "ch2b_delay_pi": {
        "right": [
            # Pade of order 10 on a 0.01 s grid, the loop built from mls.tf()
            "_L = mls.delay + 0.5\nkp_L = mls.tau / (mls.k * 1.5 * _L)\n"
            "_C = control.tf([kp_L * mls.tau, kp_L], [mls.tau, 0], name='C_x')\n"
            "_D = control.tf(*control.pade(_L, 10), name='D_x')\n"
            "_r = control.step_response(control.feedback(_C * mls.tf() * _D, 1), "
            "np.linspace(0, 600, 60001))\n"
            "overshoot_L = 100 * (np.max(_r.outputs) - 1)\n",
        ],
        "wrong": [
            # tau_c = L, the setting of the next cell
            "_L = mls.delay + 0.5\nkp_L = mls.tau / (mls.k * 2 * _L)\n"
            "_C = control.tf([kp_L * mls.tau, kp_L], [mls.tau, 0], name='C_x')\n"
            "_D = control.tf(*control.pade(_L, 8), name='D_x')\n"
            "overshoot_L = 100 * (np.max(control.step_response(control.feedback(_C * mls.tf() * _D, 1),"
            " np.linspace(0, 600, 6001)).outputs) - 1)\n",
            # the delay left out of the loop
            "_L = mls.delay + 0.5\nkp_L = mls.tau / (mls.k * 1.5 * _L)\n"
            "_C = control.tf([kp_L * mls.tau, kp_L], [mls.tau, 0], name='C_x')\n"
            "overshoot_L = 100 * (np.max(control.step_response(control.feedback(_C * mls.tf(), 1),"
            " np.linspace(0, 600, 6001)).outputs) - 1) + 1e-9\n",
            # the overshoot as a fraction
            "_L = mls.delay + 0.5\nkp_L = mls.tau / (mls.k * 1.5 * _L)\n"
            "_C = control.tf([kp_L * mls.tau, kp_L], [mls.tau, 0], name='C_x')\n"
            "_D = control.tf(*control.pade(_L, 8), name='D_x')\n"
            "overshoot_L = np.max(control.step_response(control.feedback(_C * mls.tf() * _D, 1),"
            " np.linspace(0, 600, 6001)).outputs) - 1\n",
        ],
    },
}


benches = harnesses_fixture(NOTEBOOKS / NB, STUDENTS)


def test_cases_on_a_students_bench(benches):
    assert_rates(NB, run_cases(NB, CASES, harness=benches[0]))


def test_instructor_answers_pass_on_another_bench_and_copied_answers_do_not(benches):
    """Only the board's PWM step (exercise 1, 1 of 18 points) is the same for everyone."""
    on_b(*benches)


def test_the_students_step_moves_the_answers(benches):
    """The bench of the test is another unit: its gain is not the handout's (the answers
    must come from the student's record, not from a constant)."""
    k = float(benches[0].answers("ch2b_gain")["k_step"])
    assert not 0.97 * 6.068 <= k <= 1.03 * 6.068, k
