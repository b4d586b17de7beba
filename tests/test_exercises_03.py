"""Chapter 3's exercises (notebooks/03_motor_parameters.ipynb) graded by the harness: right
answers computed another way than the instructor's, plausible wrong ones and the driver's
attacks (tests/exercise_cases.py) on one student's motor; the instructor's answers on another
student's motor; student A's answers handed in on B's; errors carried forward from the least
squares of exercise 3.4 into 3.5 (the model's time constants), 3.6 (its validation) and
3.7 (the Coulomb torque the handout's estimates imply).

Each student's motor is another unit of the bench, its parameters 5-15 % away (``course
release --roster``: the student's data regenerated from their seed): the three records of
experiments 4.1-4.3 are in the student's ``data/motor``, which the chapter's
``records = "data/motor"`` finds beside the notebook.
"""

from __future__ import annotations

from exercise_cases import NOTEBOOKS, assert_rates, run_cases
from handin import harnesses_fixture, on_b

NB = "03_motor_parameters.ipynb"


VA5 = "va_final = (5.0 - region.intercept) / region.slope\n"
W5 = "w_final = 5.0 / g.Kt\nrpm_final = w_final * 30.0 / np.pi\n"
#: the handout's least squares (exercise 3.4), with a slip to choose
LS = """\
_ue = rec.va - (g.Kg / g.Kt) * rec.vt {ue}
_um = g.Kg * g.Kt * rec.ia
_Me, _Mm = np.column_stack([rec.ia[:-1], _ue[:-1]]), np.column_stack([rec.vt[:-1], _um[:-1]])
_xe = np.linalg.inv(_Me.T @ _Me) @ _Me.T @ rec.ia[1:]
_xm = np.linalg.inv(_Mm.T @ _Mm) @ _Mm.T @ rec.vt[1:]
Ra_ls = (1.0 - _xe[0]) / _xe[1]
La_ls = -Ra_ls * {h} / {log}(_xe[0])
f_ls = (1.0 - _xm[0]) / _xm[1]
J_ls = -f_ls * {h} / {log}(_xm[0])
"""


def ls(ue="", h="rec.h", log="np.log"):
    return LS.format(ue=ue, h=h, log=log)


RIGHT_SCIPY = """\
from scipy.linalg import lstsq
_Me = np.column_stack([rec.ia[:-1], rec.va[:-1] - g.Kg / g.Kt * rec.vt[:-1]])
_Mm = np.column_stack([rec.vt[:-1], g.Kg * g.Kt * rec.ia[:-1]])
(_pe, _ge), (_pm, _gm) = lstsq(_Me, rec.ia[1:])[0], lstsq(_Mm, rec.vt[1:])[0]
Ra_ls, f_ls = (1 - _pe) / _ge, (1 - _pm) / _gm
La_ls, J_ls = -Ra_ls * rec.h / np.log(_pe), -f_ls * rec.h / np.log(_pm)
"""
#: (4.18) with the student's parameters, as a python-control system (exercises 3.5, 3.6)
SS18 = """\
_A = np.array([[-Ra_ls / La_ls, -g.Kg / (g.Kt * La_ls)], [g.Kg * g.Kt / J_ls, -f_ls / J_ls]])
_S = control.ss(_A, [[1.0 / La_ls], [0.0]], [[0.0, 1.0]], [[0.0]])
"""
FIT_SIM = """\
from labkit.identify import fit_percent
_mp = MotorParams(Ra=Ra_ls, La=La_ls, J=J_ls, f=f_ls, Kg=g.Kg, Ka=g.Kg, Kt=g.Kt, Tc={tc})
_ia, _vt = mi.simulate(_mp, rec.va, rec.h, {x0}, td={tc})
fit_vt = {fit}
"""


def fit(tc="0.0", x0="(rec.ia[0], rec.vt[0])", fit="fit_percent(rec.vt, _vt)"):
    return FIT_SIM.format(tc=tc, x0=x0, fit=fit)


CASES = {
    "ch3_dead_zone": {
        "right": ["_m = (lv41.va >= region.lo) & (lv41.va <= region.hi)\n"
                  "_s, _i = np.polyfit(lv41.va[_m], lv41.vt[_m], 1)\ndz = -_i / _s"],
        "wrong": ["dz = -region.intercept",                    # vt's intercept, not va's
                  "dz = region.lo",                            # where the region starts
                  "dz = va_dz",                                # the staircase's first turning level
                  "dz = bench_p.dead_zone()",                  # the bench's truth typed in
                  "dz = 0.7"],                                 # a round number typed
    },
    "ch3_final_speed": {
        "right": ["_Ktx = np.polyfit(t41.w, t41.vt, 1)[0]\nw_final = 5.0 / _Ktx\n"
                  "rpm_final = w_final * 60.0 / (2.0 * np.pi)\nva_final = np.polyval(np.polyfit(t41.vt, t41.va, 1), 5.0)",
                  "w_final = 5.0 / g462.Kt\nrpm_final = 5.0 / g462.Kt * 30.0 / np.pi\n"
                  "va_final = g.va0 + (5.0 - g.vt0) / g.Kbar"],
        "wrong": [VA5 + "w_final = 5.0 / g.Kg\nrpm_final = w_final * 30.0 / np.pi",     # Kg for Kt
                  VA5 + "w_final = 5.0 / g.Kt\nrpm_final = w_final",                   # no conversion
                  VA5 + "w_final = 3.0 / g.Kt\nrpm_final = w_final * 30.0 / np.pi",    # the start level
                  VA5 + "w_final = 5.0 / g.Kt\nrpm_final = w_final * 2.0 * np.pi / 60.0",
                  W5 + "va_final = 5.0 / g.Kbar",                 # through the origin: no dead zone
                  W5 + "va_final = 5.0 / 1.2592",                 # chapter 2's handout model
                  W5 + "va_final = (5.0 + region.intercept) / region.slope"],
    },
    "ch3_ls": {
        "right": [ls(), RIGHT_SCIPY],
        "wrong": ["Ra_ls, La_ls, J_ls, f_ls = handout.Ra, handout.La, handout.J, handout.f",  # + ones
                  "Ra_ls, La_ls, J_ls, f_ls = est.Ra, est.La, est.J, est.f",    # the kit's corrected
                  "Ra_ls, La_ls, J_ls, f_ls = from_record.Ra, from_record.La, from_record.J, "
                  "from_record.f",                                              # Kg from the record
                  ls(log="np.log10"), ls(h="1.0"),                              # log10; h in ms
                  ls(ue="+ 2 * (g.Kg / g.Kt) * rec.vt")],                       # u_e's sign
    },
    "ch3_poles": {
        "right": [SS18 + "_q = np.sort(-_S.poles().real)\ntau_mech, tau_el = 1 / _q[0], 1 / _q[1]",
                  "_b = Ra_ls / La_ls + f_ls / J_ls\n_c = (Ra_ls * f_ls + g.Kg ** 2) / (La_ls * J_ls)\n"
                  "_d = np.sqrt(_b * _b / 4 - _c)\ntau_mech, tau_el = 1 / (_b / 2 - _d), 1 / (_b / 2 + _d)"],
        "wrong": ["_q = sorted(np.real(control.poles(G)), key=abs)\n"
                  "tau_mech, tau_el = -1 / _q[0], -1 / _q[1]",                  # the kit's model
                  "tau_mech, tau_el = J_ls / f_ls, La_ls / Ra_ls",              # uncoupled
                  SS18 + "_q = np.sort(-_S.poles().real)\ntau_mech, tau_el = 1 / _q[1], 1 / _q[0]",
                  SS18 + "_q = np.sort(-_S.poles().real)\n"
                  "tau_mech, tau_el = 2 * np.pi / _q[0], 2 * np.pi / _q[1]"],
    },
    "ch3_fit": {
        "right": [fit(),
                  SS18 + "from labkit.identify import fit_percent\n"
                  "_o = control.forced_response(_S, T=rec.t - rec.t[0], U=rec.va, X0=[rec.ia[0], rec.vt[0]])\n"
                  "fit_vt = fit_percent(rec.vt, _o.outputs)"],
        "wrong": ["fit_vt = val.fit_vt",                                        # the kit's model
                  fit(fit="fit_percent(rec.ia, _ia)"),                          # the current's
                  fit(tc="est.Tc"),                                             # with Coulomb
                  fit(x0="(0.0, 0.0)"),                                         # from rest
                  fit(fit="100 * (1 - np.sum((rec.vt - _vt) ** 2) / np.sum((rec.vt - rec.vt.mean()) ** 2))")],
    },
    "ch3_table41": {
        "right": ["_c = np.linalg.lstsq(np.column_stack([t41.vt, np.ones_like(t41.vt)]), t41.va, rcond=None)[0]\n"
                  "V_off = _c[1]\nTc_41 = g462.Kt / g462.Kbar * V_off / Ra_ls",
                  "V_off = np.mean(t41.va - t41.vt / g462.Kbar)\nTc_41 = g.Kt / g.Kbar * V_off / Ra_ls"],
        "wrong": ["V_off = np.polyfit(t41.vt, t41.va, 1)[1]\nTc_41 = est.Kg * V_off / est.Ra",  # corrected
                  "V_off = np.polyfit(t41.vt, t41.va, 1)[1]\nTc_41 = est.Tc",    # the PRBS intercept
                  "V_off = np.polyfit(t41.vt, t41.va, 1)[1]\nTc_41 = V_off / Ra_ls",   # no Ka
                  "V_off = -np.polyfit(t41.va, t41.vt, 1)[1]\nTc_41 = g.Kg * V_off / Ra_ls",
                  "V_off = np.polyfit(t41.vt, t41.va, 1)[1]\nTc_41 = truth['Tc']"],     # the bench's
    },
}


harnesses = harnesses_fixture(NOTEBOOKS / NB)


def test_exercises_on_a_students_motor(harnesses):
    assert_rates(NB, run_cases(NB, CASES, harness=harnesses[0]))


def test_instructor_full_marks_on_b_and_a_answers_on_b_score_little(harnesses):
    b = on_b(*harnesses)
    # errors carried forward: a wrong 3.4 costs 3.4 only; 3.5 and 3.6 built on it score
    chain = b.grade_chain("ch3_ls", ls(log="np.log10"), ["ch3_poles", "ch3_fit"])
    assert not chain["ch3_ls"].passed
    assert chain["ch3_poles"].passed, chain["ch3_poles"].why
    assert chain["ch3_fit"].passed, chain["ch3_fit"].why
    # 3.7 builds on Ra_ls only: a wrong Ra (u_e's sign) carried into Tc_41 still scores
    chain = b.grade_chain("ch3_ls", ls(ue="+ 2 * (g.Kg / g.Kt) * rec.vt"), ["ch3_table41"])
    assert not chain["ch3_ls"].passed
    assert chain["ch3_table41"].passed, chain["ch3_table41"].why
