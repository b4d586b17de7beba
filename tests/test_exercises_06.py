"""Chapter 6's exercises (issue 18) in one live kernel per data set: every exercise's right
answers computed another way, plausible wrong ones and the driver's attacks
(:mod:`exercise_cases`); errors carried forward (a wrong Sylvester matrix costs only 6.2, a
wrong design only 6.3); the instructor's answers on another student's data; and student A's
answers handed in on student B's data.

Students A and B each have their own bench (``labkit.course.roster.prepare``: the handout's
Sallen-Key board spread by 5-15 %); a third run grades the instructor's answers on the corner
of the chapter's class where exercise 6.6 used to crash.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from exercise_cases import NOTEBOOKS, assert_rates, run_cases
from handin import harnesses_fixture, on_b
from labkit.course.harness import Harness

NB = "06_rst.ipynb"
BOARD = "seed002_sallen_key.json"

# the design of 6.3 computed by lstsq instead of solve, and the closed loop by python-control
_LSTSQ = ("_x = np.linalg.lstsq(M6, p6, rcond=None)[0]\n"
          "S6 = np.polymul(_x[:3], [1.0, -1.0])\nR6 = np.polymul(_x[3:], [1.0, 1.0])\n")
_CL = ("_P = np.convolve(A, S6) + np.convolve(B, R6)\n"
       "_cl = control.tf(np.r_[T6 * np.asarray(B), 0.0, 0.0, 0.0], _P, Ts)\n"
       "_tt = np.arange(0, horizon, Ts)\n")
_UN = ("_P = np.convolve(A, S6) + np.convolve(B, R6)\n"
       "_un = control.tf(-np.convolve(A, R6), _P, Ts)\n")
_Q = ("try:\n"
      "    _r = fixedpoint.check_quantisation(d10k.to_controller(umin=0.0, umax=3.3), d10k.plant(),"
      " bits={bits}, board=F28335)\n"
      "except fixedpoint.QuantisationError as _e:\n"
      "    _r = _e.report\n")

def _toeplitz(a: str, b: str) -> str:
    """M6 built from the columns' polynomials ``a``, ``b`` (code) with scipy's toeplitz."""
    return ("from scipy.linalg import toeplitz\n"
            f"_a = np.r_[{a}, np.zeros(6 - len({a}))]\n_b = np.r_[{b}, np.zeros(6 - len({b}))]\n"
            "M6 = np.hstack([toeplitz(_a, np.zeros(3)), toeplitz(_b, np.zeros(3))])\n")


CASES = {
    "ch6_dc_gain": {
        "right": ["dc6 = control.dcgain(Gd)",
                  "dc6 = np.polyval(B[::-1], 1.0) / np.polyval(A[::-1], 1.0)",
                  "dc6 = KG"],
        "wrong": ["dc6 = 2.45",                                   # the handout's K_G typed
                  "dc6 = float(np.sum(B))",                       # B(1) alone
                  "dc6 = 20 * np.log10(np.sum(B) / np.sum(A))",   # in dB
                  "dc6 = float(np.sum(A) / np.sum(B))"],          # upside down
    },
    "ch6_sylvester": {
        "right": [_toeplitz("np.convolve(A, [1, -1])", "np.convolve(B, [1, 1])")
                  + "p6 = np.r_[np.real(np.poly([pd[0], pd[1], 0.2, 0.0])), 0.0]",
                  # column by column, with np.pad instead of slices
                  "M6 = np.column_stack([np.pad(np.convolve(A, [1, -1]), (_j, 2 - _j)) for _j in range(3)]\n"
                  "                     + [np.pad(np.convolve(B, [1, 1]), (_j, 2 - _j)) for _j in range(3)])\n"
                  "p6 = np.r_[poly_from_poles(list(pd) + [0.2, 0.0]), 0.0]"],
        "wrong": [_toeplitz("np.convolve(A, [1, -1])", "np.convolve(B, [1, 1])") + "M6 = M6.T\n"
                  "p6 = np.r_[poly_from_poles(list(pd) + [0.2, 0.0]), 0.0]",     # transposed
                  _toeplitz("np.convolve(A, [1, -1])", "np.r_[B, 0.0]")
                  + "p6 = np.r_[poly_from_poles(list(pd) + [0.2, 0.0]), 0.0]",   # H_R left out
                  _toeplitz("np.convolve(A, [1, -1])", "np.convolve(B, [1, 1])")
                  + "p6 = np.r_[poly_from_poles(list(pd) + [0.1, 0.0]), 0.0]",   # eq 26's aux poles
                  _toeplitz("np.convolve(B, [1, 1])", "np.convolve(A, [1, -1])")
                  + "p6 = np.r_[poly_from_poles(list(pd) + [0.2, 0.0]), 0.0]"],  # B' first
    },
    "ch6_bezout": {
        "right": [_LSTSQ + "T6 = np.sum(R6)",
                  _LSTSQ + "T6 = np.sum(p6) / np.sum(B)"],                    # P(1)/B(1)
        "wrong": [_LSTSQ + "R6 = np.r_[_x[3:], 0.0]\nT6 = np.sum(R6)",          # H_R left out
                  _LSTSQ + "S6, R6 = R6, S6\nT6 = np.sum(R6)",                  # S and R swapped
                  _LSTSQ + "T6 = R6[0]",                                        # r0, not R(1)
                  _LSTSQ + "T6 = 1.0"],
    },
    "ch6_rise": {
        "right": [_CL + "tr6 = control.step_info(_cl, T=_tt)['RiseTime']\nmeets6 = tr6 <= rise_time",
                  _CL + "_y = np.squeeze(control.step_response(_cl, T=_tt).outputs)\n"
                  "tr6 = (np.argmax(_y >= 0.9) - np.argmax(_y >= 0.1)) * Ts\n"
                  "meets6 = np.bool_(tr6 <= rise_time)"],
        "wrong": [_CL + "tr6 = 1e3 * control.step_info(_cl, T=_tt)['RiseTime']\nmeets6 = True",   # ms
                  _CL + "_y = np.squeeze(control.step_response(_cl, T=_tt).outputs)\n"
                  "tr6 = np.argmax(_y >= 1.0) * Ts\nmeets6 = tr6 <= rise_time",   # 0-100 %
                  "_y = np.squeeze(control.step_response(Gd / KG, T=np.arange(0, horizon, Ts)).outputs)\n"
                  "tr6 = (np.argmax(_y >= 0.9) - np.argmax(_y >= 0.1)) * Ts\n"
                  "meets6 = tr6 <= rise_time",                                     # the open loop
                  _CL + "tr6 = control.step_info(_cl, T=_tt)['RiseTime']\nmeets6 = not tr6 <= rise_time"],
    },
    "ch6_noise": {
        "right": [_UN + "un3k = 20 * np.log10(np.abs(_un(np.exp(3000j * Ts))))",
                  _UN + "un3k = 20 * np.log10(np.squeeze(control.frequency_response(_un, [3000.0]).magnitude))"],
        "wrong": ["_un = control.tf(-np.convolve(A, R6), np.convolve(A, S6) + np.convolve(B, S6), Ts)\n"
                  "un3k = 20 * np.log10(np.abs(_un(np.exp(3000j * Ts))))",       # the appendix's bug
                  _UN + "un3k = 10 * np.log10(np.abs(_un(np.exp(3000j * Ts))))",   # 10 log10
                  _UN + "un3k = 20 * np.log10(np.abs(_un(np.exp(2j * np.pi * 3000 * Ts))))",  # Hz
                  _UN + "un3k = float(np.abs(_un(np.exp(3000j * Ts))))"],         # not in dB
    },
    "ch6_quant10": {
        "right": [_Q.format(bits=10) + "kept10 = np.bool_(_r.ok)\nmove10 = np.max(_r.moves)",
                  "from scipy.optimize import linear_sum_assignment\n"
                  "_c = fixedpoint.to_fixed(d10k.to_controller(umin=0.0, umax=3.3), F28335, 10).coefficients\n"
                  "_p = fixedpoint.closed_loop_poles('RST', {'R': d10k.R, 'S': d10k.S}, d10k.plant())\n"
                  "_q = fixedpoint.closed_loop_poles('RST', _c, d10k.plant())\n"
                  "_i, _j = linear_sum_assignment(np.abs(_p[:, None] - _q[None, :]))\n"
                  "_mv = np.abs(_q[_j] - _p[_i])\n"
                  "move10 = _mv.max()\n"
                  "kept10 = bool(np.all(np.abs(_q) < 1) and np.all(_mv <= 0.1 * (1 - np.abs(_p[_i]))))"],
        "wrong": [_Q.format(bits=16) + "kept10 = _r.ok\nmove10 = np.max(_r.moves)",       # 16 bits
                  _Q.format(bits=12) + "kept10 = _r.ok\nmove10 = np.max(_r.moves)",       # 12 bits
                  _Q.format(bits=10) + "kept10 = not _r.ok\nmove10 = np.max(_r.moves)",   # negated
                  _Q.format(bits=10).replace("d10k", "d_hr") + "kept10 = _r.ok\nmove10 = np.max(_r.moves)"],
    },
    "ch6_rate": {
        "right": ["_fmax = avr_cycles.max_rate(cyc['rst_ch6_q15'])\n"
                  "rate6 = max(f for f in rates6 if f <= _fmax)\n"
                  "period_cycles6 = 16_000_000 // rate6"],
        "wrong": ["rate6 = max(f for f in rates6 if cyc['rst_ch6_q15'] <= 16e6 / f)\n"
                  "period_cycles6 = 16e6 / rate6",                                # no quarter free
                  "rate6 = max(f for f in rates6 if cyc['rst_ch6'] <= 0.75 * 16e6 / f)\n"
                  "period_cycles6 = 16e6 / rate6",                                # float32's cycles
                  "rate6 = max(f for f in rates6 if cyc['rst_ch6_q15'] <= 0.75 * 16e6 / f)\n"
                  "period_cycles6 = 1.0 / rate6"],                                # seconds
    },
}


#: students A and B, each on their own bench, each with the notebook in a live kernel
benches = harnesses_fixture(NOTEBOOKS / NB)


def test_right_wrong_and_attacks(benches):
    assert_rates(NB, run_cases(NB, CASES, harness=benches[0]))


def test_errors_carried_forward(benches):
    h_a = benches[0]
    # a wrong Sylvester matrix (transposed), solved right: only 6.2 is lost
    out = h_a.grade_chain("ch6_sylvester", CASES["ch6_sylvester"]["wrong"][0],
                          ["ch6_bezout", "ch6_rise", "ch6_noise"])
    assert not out["ch6_sylvester"].passed
    assert all(out[g].passed for g in ("ch6_bezout", "ch6_rise", "ch6_noise")), out
    # a wrong design (eq 26's auxiliary poles): the rise time and U/N of it still score
    wrong = ("_p = np.r_[poly_from_poles(np.r_[pd, 0.1, 0.0]), 0.0]\n_x = np.linalg.solve(M6, _p)\n"
             "S6, R6 = np.convolve(_x[:3], [1, -1]), np.convolve(_x[3:], [1, 1])\nT6 = np.sum(R6)")
    out = h_a.grade_chain("ch6_bezout", wrong, ["ch6_rise", "ch6_noise"])
    assert not out["ch6_bezout"].passed
    assert out["ch6_rise"].passed and out["ch6_noise"].passed, out


def test_instructor_full_marks_on_another_students_data_and_a_on_b_at_most_a_fifth(benches):
    on_b(*benches)


def test_every_exercise_holds_on_a_corner_board_with_a_moved_target(tmp_path):
    """The corner where 6.6 used to crash (8-bit R did not fit: FixedPointError): K and wn at
    half the handout's, zeta 0.066, a rise time the actuator cannot follow (moved)."""
    import json

    from labkit import handouts
    from labkit.plant import load

    h = handouts.SEED002_SALLEN_KEY
    r = complex(np.roots(h.den)[0])
    wn, zeta = 0.501 * abs(r), 0.501 * -r.real / abs(r)      # 0.5x (the class's edge: 0.066)
    (tmp_path / "run").mkdir()
    board = tmp_path / "run" / "corner.json"
    p = load(NOTEBOOKS.parent / "data" / "boards" / BOARD)
    dataclasses.replace(p, num=(0.501 * p.dc_gain * wn**2,),
                        den=(1.0, 2 * zeta * wn, wn**2)).save(board)
    nb = json.loads((NOTEBOOKS / NB).read_text(encoding="utf-8"))
    cell = next(c for c in nb["cells"] if c.get("id") == "43a70020")   # the parameters
    src = "".join(cell["source"])
    assert 'board = "data/boards/seed002_sallen_key.json"' in src and "rise_time = 5e-3" in src
    cell["source"] = src.replace("data/boards/seed002_sallen_key.json", "corner.json").replace(
        "rise_time = 5e-3", "rise_time = 0.5e-3")
    path = tmp_path / NB
    path.write_text(json.dumps(nb), encoding="utf-8")
    with Harness(path, folder=tmp_path / "run") as hc:
        assert hc.output("print(target.moved)").strip() == "True"
        failed = {gid: v.why for gid in hc.graded if not (v := hc.grade(gid)).passed}
    assert not failed, failed
