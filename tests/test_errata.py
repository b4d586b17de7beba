"""Every row of docs/errata.md, recomputed with labkit and python-control.

Each test is registered under the row's id (the first column of the document's tables, e.g.
``000-2``); ``test_every_row_is_verified`` fails when the document has a row no test checks,
or a test checks a row the document no longer has. The numbers compared against are the ones
the document prints (the handouts' values and the corrected ones): this file is what makes the
document trustworthy.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import control as ct
import numpy as np
import pytest

from labkit import specs, thermal
from labkit.design import pid, rmrac
from labkit.design.leadlag import leadlag_cancel
from labkit.design.rst import pid_to_rst, poly_from_poles, rst_place
from labkit.handouts import SEED000_EQ13, SEED001_MOTOR_FIRST_ORDER, SEED002_SALLEN_KEY
from labkit.metrics import model_step_metrics

DOC = Path(__file__).resolve().parents[1] / "docs" / "errata.md"
VERIFIED: dict[str, str] = {}


def erratum(*ids):
    def mark(fn):
        for i in ids:
            VERIFIED[i] = fn.__name__
        return fn
    return mark


def doc_ids() -> list[str]:
    ids = []
    for line in DOC.read_text(encoding="utf-8").splitlines():
        m = re.match(r"\|\s*`(\d{3}-[\w.-]+)`\s*\|", line)
        if m:
            ids.append(m.group(1))
    return ids


def test_every_row_is_verified():
    ids = doc_ids()
    assert len(ids) == len(set(ids)), "duplicate row ids in docs/errata.md"
    assert len(ids) >= 30
    assert sorted(set(ids) - set(VERIFIED)) == [], "rows of docs/errata.md without a test"
    assert sorted(set(VERIFIED) - set(ids)) == [], "tests for rows docs/errata.md lacks"


def _ts5(zeta, wn):
    return specs.settling_time(zeta, wn, 0.05)


# -- seed 000 -------------------------------------------------------------------------------------
def _sallen_key_nodal(R1, R2, C1, C2, w):
    """Unity-gain Sallen-Key low-pass by nodal analysis at s = jw: R1 from the input to node
    M, R2 from M to the + input (node P), C1 from M to the output (= P, follower), C2 from P
    to ground. Returns Vout/Vin."""
    s = 1j * w
    # unknowns (vM, vP); vout = vP
    A = np.array([[1 / R1 + 1 / R2 + s * C1, -1 / R2 - s * C1],
                  [-1 / R2, 1 / R2 + s * C2]], dtype=complex)
    b = np.array([1 / R1, 0.0], dtype=complex)
    vM, vP = np.linalg.solve(A, b)
    return vP


@erratum("000-2")
def test_000_eq2_sallen_key_s_coefficient():
    def formulas(R1, R2, C1, C2, s):
        w0sq = 1 / (R1 * R2 * C1 * C2)
        corrected = w0sq / (s * s + (1 / (R1 * C1) + 1 / (R2 * C1)) * s + w0sq)
        printed = w0sq / (s * s + (1 / (R1 * C1) + 1 / (R2 * C2)) * s + w0sq)
        return corrected, printed

    R1, R2, C1, C2 = 18e3, 68e3, 700e-9, 100e-9          # the seed's board (R1 = 33k || 39k)
    for w in (10.0, 100.0, 300.0, 1000.0):
        h = _sallen_key_nodal(R1, R2, C1, C2, w)
        corrected, printed = formulas(R1, R2, C1, C2, 1j * w)
        assert abs(h - corrected) < 1e-12 * abs(h)
        if w in (100.0, 300.0):                            # near the resonance (108 rad/s)
            assert abs(h - printed) > 0.2 * abs(h)
    corrected, printed = formulas(R1, R2, C2, C2, 300j)    # the two agree only if C1 = C2
    assert corrected == pytest.approx(printed)
    assert _sallen_key_nodal(R1, R2, C2, C2, 300.0) == pytest.approx(corrected)


@erratum("000-6", "000-7")
def test_000_eqs6_7_block1():
    # 5 % settling of a first-order step is 3 tau (ln 20): the seed's 4.88 ms -> tau
    tau = specs.tau_from_band_time(4.88e-3, 0.05)
    assert 1 / tau == pytest.approx(613.9, rel=2e-3)
    assert tau == pytest.approx(1.629e-3, rel=2e-3)
    g = ct.tf([613.9], [1, 613.9])
    assert ct.dcgain(g) == pytest.approx(1.0)              # unity-gain block: 613.9, not 631.9
    assert ct.dcgain(ct.tf([631.9], [1, 613.9])) == pytest.approx(1.0293, abs=1e-4)


@erratum("000-8", "000-9")
def test_000_eqs8_9_zeta_wn():
    zeta = specs.zeta_from_overshoot(16.3265)
    assert zeta == pytest.approx(0.499706, abs=2e-6)
    assert specs.wn_from_peak_time(33.4e-3, zeta) == pytest.approx(108.5895, rel=2e-4)
    assert specs.wn_from_peak_time(34.0e-3, zeta) == pytest.approx(106.67, rel=1e-3)


@erratum("000-10", "000-11")
def test_000_eqs10_11_block2():
    zeta, wn = 0.499706, 108.58948
    wd = specs.damped_frequency(zeta, wn)
    assert wd == pytest.approx(94.06, rel=1e-3)
    assert wn**2 == pytest.approx(11792, rel=1e-4) and 2 * zeta * wn == pytest.approx(108.5, rel=1e-3)
    # the printed 524.2 / 376800 / 613.5 reproduce neither wd nor 2 pi wn
    assert abs(2 * math.pi * wn * math.sqrt(1 - zeta**2) - 524.2) > 50
    assert abs(613.9 * math.sqrt(1 - zeta**2) - 524.2) > 5


@erratum("000-13")
def test_000_eq13_is_the_product_of_the_blocks():
    prod = ct.tf([613.9], [1, 613.9]) * ct.tf([11792], [1, 108.5, 11792])
    den = np.asarray(prod.den[0][0], float)
    assert den / den[0] == pytest.approx([1, 722.4, 78410, 7239000], rel=2e-3)


@erratum("000-12")
def test_000_eq12_second_order_equivalent():
    m = model_step_metrics(ct.tf([10680], [1, 103.3, 10680]))
    assert m.peak_time == pytest.approx(35.1e-3, abs=0.1e-3)


@erratum("000-13m")
def test_000_eq13_metrics_on_a_fine_grid():
    m = model_step_metrics(SEED000_EQ13.tf(), band=0.05)
    assert m.rise_time == pytest.approx(15.41e-3, abs=0.02e-3)
    assert m.settling_time == pytest.approx(50.38e-3, abs=0.05e-3)
    assert m.overshoot == pytest.approx(16.04, abs=0.01)
    assert m.peak_time == pytest.approx(35.17e-3, abs=0.05e-3)


@erratum("000-req", "000-poles")
def test_000_requirements_and_desired_poles():
    m = model_step_metrics(SEED000_EQ13.tf(), band=0.05)
    # requirements: half the open loop's printed ts5% (50.8 ms) and Mp (16.10 %)
    ts_req, mp_req = 50.8e-3 / 2, 16.10 / 2
    assert (ts_req, mp_req) == pytest.approx((25.4e-3, 8.05))
    zeta = specs.zeta_from_overshoot(mp_req)
    assert zeta == pytest.approx(0.6257, abs=2e-4)
    # the seed's wn = 209.41 is the exact settling formula at ts = 24.76 ms (a margin under 25.4)
    assert _ts5(0.625736, 209.409) == pytest.approx(24.758e-3, rel=1e-3)
    assert _ts5(0.625736, 209.409) < ts_req
    assert m.overshoot > mp_req


@erratum("000-16")
def test_000_eq16_zoh():
    gz = ct.c2d(SEED000_EQ13.tf(), 1e-3, "zoh")
    num = np.asarray(gz.num[0][0], float)
    den = np.asarray(gz.den[0][0], float)
    assert num / den[0] == pytest.approx([0.001013, 0.003403, 0.000706], abs=2e-6)
    assert den / den[0] == pytest.approx([1, -2.427244, 1.917951, -0.485585], abs=2e-6)


@erratum("000-17")
def test_000_eq17_z_pole_uses_wd():
    zeta, wn, Ts = 0.625736, 209.409, 1e-3
    p = specs.z_poles(zeta, wn, Ts)
    assert p == pytest.approx(0.865511 + 0.142649j, abs=1e-6)
    wrong = np.exp(-zeta * wn * Ts) * np.exp(1j * wn * Ts)          # wn in the angle
    assert abs(wrong - p) > 0.03


@erratum("000-18", "000-alpha", "000-K")
def test_000_eqs18_20_leadlag():
    p = 0.8655106224 + 0.1426489525j
    d = leadlag_cancel(ct.c2d(SEED000_EQ13.tf(), 1e-3, "zoh"), p)
    assert d.alpha == pytest.approx(0.942996 + 0.088960j, abs=1e-5)   # 6 printed digits
    assert d.beta == pytest.approx(0.6411941, abs=2e-7)
    assert d.K == pytest.approx(4.148568, abs=2e-6)
    assert abs(d.K - 0.148765765461027) > 3.9                      # the printed K drops the 4
    # the controller is K (z - alpha)(z - alpha*)/((z - 1)(z - beta)): minus signs
    num, den = d.controller_coefficients()
    zeros = np.roots(num)
    assert np.sort_complex(zeros) == pytest.approx(np.sort_complex([d.alpha, np.conj(d.alpha)]), abs=1e-9)
    assert sorted(np.roots(den).real) == pytest.approx([d.beta, 1.0], abs=1e-9)


@erratum("000-21")
def test_000_eq21_22_closed_loop():
    Ts = 1e-3
    d = leadlag_cancel(ct.c2d(SEED000_EQ13.tf(), Ts, "zoh"), 0.8655106224 + 0.1426489525j)
    # eq 21, the open loop after the cancellation (minimal: third order)
    ftma = ct.minreal(d.C * d.Gz, tol=1e-6, verbose=False)
    num, den = np.asarray(ftma.num[0][0], float), np.asarray(ftma.den[0][0], float)
    assert num / den[0] == pytest.approx([0.004202, 0.01412, 0.002929], abs=5e-6)   # 4 printed digits
    assert den / den[0] == pytest.approx([1, -2.182, 1.529, -0.347], abs=1e-3)
    T = ct.feedback(d.C * d.Gz, 1)
    tm = ct.minreal(T, tol=1e-6, verbose=False)
    poles = np.sort_complex(tm.poles())
    assert len(T.poles()) == 5 and len(poles) == 3                  # eq 22 is non-minimal
    assert sorted(poles, key=lambda z: z.imag)[1].real == pytest.approx(0.447218, abs=1e-5)
    assert max(poles, key=lambda z: z.imag) == pytest.approx(0.865511 + 0.142649j, abs=1e-5)
    t = np.arange(0, 0.2, Ts)
    y = ct.step_response(T, t).outputs
    mp = 100 * (y.max() - 1)
    assert mp == pytest.approx(7.7, abs=0.2)
    out = np.flatnonzero(np.abs(y - 1) > 0.05)
    assert t[out[-1] + 1] == pytest.approx(26e-3, abs=1.5e-3)


# -- seed 001 -------------------------------------------------------------------------------------
@erratum("001-zoh")
def test_001_example41_zoh():
    gz = ct.c2d(SEED001_MOTOR_FIRST_ORDER.tf(), 1e-3, "zoh")
    phi = -gz.den[0][0][1] / gz.den[0][0][0]
    gamma = gz.num[0][0][-1] / gz.den[0][0][0]
    assert phi == pytest.approx(math.exp(-1e-3 / 0.21), abs=1e-12)
    assert phi == pytest.approx(0.9952494, abs=1e-7)
    assert gamma == pytest.approx(0.0059819, abs=1e-7)


def _pid_s(Kp, Ti, Td, N):
    return ct.tf([Kp], [1]) * (ct.tf([1], [1]) + ct.tf([1], [Ti, 0])
                               + ct.tf([Td, 0], [Td / N, 1]))


@erratum("001-3.21e", "001-3.21y")
def test_001_eq321_coefficients():
    """The one-equation PID (3.21) from the Tustin integral and derivative (3.17, 3.18)
    with the derivative on -y: u(k) = u(k-1) + ... The e(k) coefficient is Kp(2Ti+h)/(2Ti) and
    the y coefficient -2KpTdN/(2Td+Nh); the printed ones differ."""
    Kp, Ti, Td, N, h = 1.3, 0.08, 0.01, 10.0, 1e-3
    law = pid.pid_tustin(Kp, Ti, Td, N, h)
    # e coefficient of the current sample
    assert law.b_e[0] == pytest.approx(Kp * (2 * Ti + h) / (2 * Ti), rel=1e-12)
    assert abs(law.b_e[0] - Kp / (2 * Ti) * (2 * Ti + h) / (2 * Td + N * h)) > 0.1
    assert law.b_y[0] == pytest.approx(-2 * Kp * Td * N / (2 * Td + N * h), rel=1e-12)
    assert abs(law.b_y[0] + 2 * Kp * Td * N / (2 * Td * h + N * h)) > 1.0


@erratum("001-3.23")
def test_001_eq323_pd_sign():
    Kp, Td, N, h = 1.3, 0.01, 10.0, 1e-3
    law = pid.pd_tustin(Kp, Td, N, h)
    assert law.b_y[0] < 0
    # against python-control: the derivative of -y by Tustin, same coefficient
    dz = ct.c2d(ct.tf([Kp * Td, 0], [Td / N, 1]), h, "tustin")
    assert -dz.num[0][0][0] / dz.den[0][0][0] == pytest.approx(law.b_y[0], rel=1e-9)


@erratum("001-pi")
def test_001_pi_by_matching_and_by_cancellation():
    """The kit's choice wn = 10 rad/s (section 3.2.2 gives the specs only), recomputed."""
    K, tau = 1.2592, 0.21
    zeta = specs.zeta_from_overshoot(10.0)
    assert zeta == pytest.approx(0.5912, abs=1e-4)
    assert 4 / (0.5912 * 10.0) == pytest.approx(0.68, abs=0.005)     # ts = 4/(zeta wn) <= 2 s
    d = pid.pi_matching(K, tau, 0.5912, 10.0)                 # PO 10 %, wn = 10 rad/s
    assert d.Kp == pytest.approx(1.17776, abs=1e-5) and d.Ti == pytest.approx(0.070621, abs=1e-6)
    T = ct.feedback(ct.tf([d.Kp * d.Ti, d.Kp], [d.Ti, 0]) * ct.tf([K], [tau, 1]), 1)
    assert model_step_metrics(T).overshoot == pytest.approx(14.4, abs=0.05)
    Kp_c = tau / (K * 0.5)                                     # Ti = tau, tau_cl = 0.5 s
    assert Kp_c == pytest.approx(0.3335, abs=1e-4)
    Tc = ct.feedback(ct.tf([Kp_c * tau, Kp_c], [tau, 0]) * ct.tf([K], [tau, 1]), 1)
    mc = model_step_metrics(Tc, band=0.02)
    assert mc.overshoot == pytest.approx(0.0, abs=1e-6)
    assert mc.settling_time == pytest.approx(1.96, abs=0.01)


@erratum("001-4.32")
def test_001_eq432_neglects_ra_f():
    from labkit import motor_ident
    from labkit.virtual.motor import MotorParams

    p = MotorParams()
    kbar = p.Kt * p.Ka / (p.Ra * p.f + p.Ka * p.Kg)                # (4.30) times Kt
    kg_432 = p.Kt / kbar
    assert kg_432 / p.Kg == pytest.approx(1.25, abs=0.01)          # 25 % high
    assert motor_ident.kg_from_4_30(kbar, p.Kt, p.Ra, p.f) == pytest.approx(p.Kg, rel=1e-9)
    ident = motor_ident.identify()                                  # the shipped motor bench
    assert ident.handout.Kg / p.Kg == pytest.approx(1.25, abs=0.02)
    assert ident.handout.La / p.La == pytest.approx(2.5, abs=0.15)  # La about 2.5x
    assert ident.params.La == pytest.approx(p.La, rel=0.02)          # corrected estimate


@erratum("001-tau")
def test_001_tau_is_ts_over_4_approximately():
    # a first-order step reaches 98 % at ln(50) tau = 3.91 tau, not 4 tau
    assert math.log(50) == pytest.approx(3.912, abs=1e-3)
    assert 1 - math.exp(-4) == pytest.approx(0.9817, abs=1e-4)


# -- seed 002 -------------------------------------------------------------------------------------
@erratum("002-2")
def test_002_eqs2_5_plant():
    g = SEED002_SALLEN_KEY.tf()
    wn = math.sqrt(g.den[0][0][2] / g.den[0][0][0])
    assert wn == pytest.approx(1632.99, abs=0.01)
    assert g.den[0][0][1] / (2 * wn) == pytest.approx(0.13268, abs=1e-5)
    assert ct.dcgain(g) == pytest.approx(2.45)


@erratum("002-8")
def test_002_eq8_zoh():
    gz = ct.c2d(SEED002_SALLEN_KEY.tf(), 50e-6, "zoh")
    num, den = np.asarray(gz.num[0][0]), np.asarray(gz.den[0][0])
    assert num / den[0] == pytest.approx([0.008104, 0.008045], abs=2e-6)
    assert den / den[0] == pytest.approx([1, -1.972, 0.9786], abs=1e-3)


@erratum("002-dmp")
def test_002_dominant_poles_from_5ms_5pct():
    zeta = specs.zeta_from_overshoot(5.0)
    assert zeta == pytest.approx(0.6901, abs=1e-3)
    # rise time 5 ms (10-90 %) of the second-order model, on a fine grid: wn = 420.07
    def tr(wn, z):
        return model_step_metrics(ct.tf([wn * wn], [1, 2 * z * wn, wn * wn])).rise_time
    z = 0.6914
    assert tr(420.07, z) == pytest.approx(5e-3, rel=2e-3)
    assert tr(431.2, z) == pytest.approx(5e-3 * 420.07 / 431.2, rel=3e-3)


@erratum("002-15")
def test_002_eqs13_15_z_poles():
    p = specs.z_poles(0.6914, 431.2, 50e-6)
    assert p == pytest.approx(0.9851 + 0.0153j, abs=1e-4)


def _seed002_AB():
    gz = ct.c2d(SEED002_SALLEN_KEY.tf(), 50e-6, "zoh")
    den = np.asarray(gz.den[0][0], float)
    num = np.asarray(gz.num[0][0], float)
    return den / den[0], np.concatenate([[0.0], num / den[0]])     # B(z^-1) = z^-1 (b1 + b2 z^-1)


def _rst(aux):
    A, B = _seed002_AB()
    p = specs.z_poles(0.6914, 431.2, 50e-6)
    P = poly_from_poles([p, p.conjugate(), *aux])
    return rst_place(A, B, P, d=0, Ts=50e-6)


@erratum("002-26")
def test_002_eq26_auxiliary_poles():
    d01 = _rst([0.1, 0.0])
    assert d01.S == pytest.approx([1, -0.5503, -0.4497], abs=2e-4)
    assert d01.R == pytest.approx([55.79, -110.5, 54.7], abs=0.1)
    d00 = _rst([0.0, 0.0])
    assert d00.S == pytest.approx([1, -0.5006, -0.4994], abs=2e-4)
    assert d00.R == pytest.approx([61.996, -122.714, 60.747], abs=2e-3)


@erratum("002-app")
def test_002_appendix_auxiliary_poles_half():
    d = _rst([0.5, 0.5])
    assert d.S == pytest.approx([1, -1.1227, 0.1227], abs=2e-4)
    assert d.R == pytest.approx([15.362, -30.595, 15.240], abs=2e-3)


@erratum("002-27")
def test_002_eq27_controller_pole_outside():
    # eq 27's S printed as 1 - 2.169 z^-1 + 1.169 z^-2 = (1 - z^-1)(1 - 1.169 z^-1)
    roots = np.roots([1, -2.169, 1.169])
    assert sorted(roots.real) == pytest.approx([1.0, 1.169], abs=1e-9)


@erratum("002-T")
def test_002_closed_loop_with_T_R1():
    d = _rst([0.0, 0.0])
    H = d.closed_loop()
    assert ct.dcgain(H) == pytest.approx(1.0, abs=1e-9)
    t = np.arange(0, 0.03, 50e-6)
    y = ct.step_response(H, t).outputs
    assert 100 * (y.max() - 1) == pytest.approx(4.95, abs=0.05)
    t10, t90 = t[np.argmax(y >= 0.1)], t[np.argmax(y >= 0.9)]
    assert t90 - t10 == pytest.approx(4.85e-3, abs=0.1e-3)


@erratum("002-UN")
def test_002_noise_to_control_gain():
    d = _rst([0.1, 0.0])
    un = d.noise_to_control()
    mag = abs(un(np.exp(1j * 3000 * 50e-6)))
    assert 20 * math.log10(mag) == pytest.approx(-0.2, abs=0.3)
    nyq = abs(un(-1.0))
    assert 20 * math.log10(nyq) > 40


@erratum("002-16", "002-18", "002-19")
def test_002_pid_as_rst_eqs16_21():
    """Backward differences of K(1 + 1/(Ti s) + Td s/(1 + Td s/N)): the derivation (and
    python-control's c2d with backward differences) has N where eqs 19-21 print N Ts/Td."""
    K, Ti, Td, N, Ts = 1.5, 2e-3, 5e-4, 10.0, 50e-6
    R, S = pid_to_rst(K, Ti, Td, N, Ts)
    s1p = -Td / (Td + N * Ts)                                     # eq 18 with T_c = T_s
    assert S == pytest.approx(np.convolve([1, -1], [1, s1p]), abs=1e-12)
    cz = ct.c2d(_pid_s(K, Ti, Td, N), Ts, "backward_diff")
    num = np.asarray(cz.num[0][0], float)
    den = np.asarray(cz.den[0][0], float)
    num, den = num / den[0], den / den[0]
    assert den == pytest.approx(S, abs=1e-12)
    assert num == pytest.approx(R, rel=1e-9)
    g = N                                                        # corrected factor
    assert R == pytest.approx([K * (1 + Ts / Ti - g * s1p),
                               K * (s1p * (1 + Ts / Ti + 2 * g) - 1),
                               -K * s1p * (1 + g)], rel=1e-12)
    g_printed = N * Ts / Td
    printed = np.array([K * (1 + Ts / Ti - g_printed * s1p),
                        K * (s1p * (1 + Ts / Ti + 2 * g_printed) - 1),
                        -K * s1p * (1 + g_printed)])
    assert np.max(np.abs(printed - R)) > 1.0
    # eq 16 as printed (Td without s) is not a derivative: no gain growth with frequency
    printed16 = ct.tf([K], [1]) * (1 + ct.tf([1], [Ti, 0]) + ct.tf([Td], [Td / N, 1]))
    assert abs(printed16(1e5j)) < 2 * K and abs(_pid_s(K, Ti, Td, N)(1e5j)) > 5 * K


# -- seed 003 -------------------------------------------------------------------------------------
@erratum("003-1")
def test_003_eq1_pwm_resolution():
    from labkit.virtual.thermal import THERMAL_BOARD

    assert (THERMAL_BOARD.u_max - THERMAL_BOARD.u_min) / 255 == pytest.approx(0.0510, abs=1e-4)


@erratum("003-2")
def test_003_eq2_gain():
    assert (72.3 - 25.9) / (150 / 255 * 13) == pytest.approx(6.068, abs=1e-3)


@erratum("003-8", "003-poles")
def test_003_pi_and_its_closed_loop():
    d1 = pid.pi_matching(1.0, 189.0, 3.5, 0.02, target="eq4")
    d6 = pid.pi_matching(6.0, 189.0, 3.5, 0.02, target="eq4")
    assert d1.Kp == pytest.approx(25.46, abs=0.01) and d1.ki == pytest.approx(0.00297, abs=1e-5)
    assert d6.Kp == pytest.approx(4.243, abs=1e-3) and d6.ki == pytest.approx(0.00297, abs=1e-5)
    C = ct.tf([26 / 6, 26 / 6 * 0.003], [1, 0])
    G = ct.tf([6.0], [189.0, 1.0])
    poles = sorted(ct.feedback(C * G, 1).poles().real)
    assert poles == pytest.approx([-0.1399, -0.00295], abs=1e-4)
    num, den = ct.pade(5.0, 8)
    y = ct.step_response(ct.feedback(C * G * ct.tf(num, den), 1), np.linspace(0, 1200, 24001)).outputs
    assert 100 * (y.max() - 1) == pytest.approx(17.6, abs=0.1)


@erratum("003-code")
def test_003_integer_division():
    assert thermal.Seed003PI.as_written().pwm_scale == 255 // 13 == 19
    assert 19 / (255 / 13) - 1 == pytest.approx(-0.031, abs=1e-3)


@erratum("003-clamp")
def test_003_integrator_clamp():
    """u is in degC-scaled units (the code divides by k before scaling to PWM): the supply's
    13 V is u = 13 k; the code's 0..255 clamp lets the integrator wind past it (section 3 of
    notebook 02b measures 149 at r = 60 degC)."""
    w = thermal.Seed003PI.as_written(r=60.0)
    cap = thermal.run_pi_on_bench(w, duration=2400)
    assert cap["ui"].max() > 13 * 6.0 * 1.5
    fixed = thermal.run_pi_on_bench(thermal.Seed003PI.fixed(r=60.0), duration=2400)
    assert fixed["ui"].max() <= 13 * 6.068 + 1e-9


@erratum("003-13", "003-12")
def test_003_rmrac_code_vs_equations():
    import inspect

    src = inspect.getsource(rmrac)
    assert "code" in src and "equations" in src
    p = rmrac.RMRACParams()
    u, y = 10.0, 32.0
    eq13 = p.delta1 * (abs(u) + abs(y) + 1)
    code = p.delta1 + abs(u) + abs(y)
    assert code != pytest.approx(eq13)


# -- real data ------------------------------------------------------------------------------------
@erratum("000-real")
def test_000_all0003_holds_the_closed_loop_and_the_open_loop_reference():
    from labkit.identify import fit_step
    from labkit.io import load
    from labkit.io.paths import real_data_path

    cap = load(real_data_path("sct2_projeto1", "SCT_bloco1ord", "ALL0003"))
    assert "REFA" in cap.names
    fit = fit_step(cap.t, cap["REFA"], "third", u0=1.0, u1=1.5, t0=0.0)
    assert fit.fit_percent > 95
    from labkit.metrics import step_metrics
    m_cl = step_metrics(cap.t, cap["CH1"], t0=0.0)
    m_ol = step_metrics(cap.t, cap["REFA"], t0=0.0)
    assert m_cl.settling_time < m_ol.settling_time          # CH1 is the faster closed loop



def _real(folder, name):
    from labkit.io import load
    from labkit.io.paths import real_data_path

    return load(real_data_path("sct2_projeto1", folder, name))


def _last_exit(t, y, lo, hi):
    out = np.flatnonzero((y < lo) | (y > hi))
    return t[out[-1] + 1] if out.size else t[0]


@erratum("000-T1")
def test_000_table1_old_block2_from_its_capture():
    from labkit.metrics import step_metrics

    cap = _real("SCT_bloco2ord", "ALL0000")
    m = step_metrics(cap.t, cap["CH1"], t0=0.0, band=0.05)
    assert m.overshoot == pytest.approx(17.38, abs=0.01)
    assert m.overshoot - 18.38 == pytest.approx(-1.0, abs=0.01)       # the units digit slipped
    assert m.settling_time == pytest.approx(49.1e-3, abs=0.05e-3)
    assert m.rise_time == pytest.approx(14.8e-3, abs=0.05e-3)          # the printed tr agrees
    tail = _real("SCT_bloco2ord", "ALL0004")                           # zoomed tail, 0.02 V/div
    assert _last_exit(tail.t, tail["CH1"], m.yinf - 0.05 * (m.yinf - m.y0),
                      m.yinf + 0.05 * (m.yinf - m.y0)) == pytest.approx(48.3e-3, abs=0.05e-3)
    # no choice of levels reproduces the printed 18.38 % or 40.0 ms
    for v0, vinf in ((m.y0, m.yinf), (1.00, 1.49), (1.01, 1.50)):
        d = vinf - v0
        assert abs(100 * (m.peak - vinf) / d - 18.38) > 0.9
        for c in (cap, tail):
            ts = _last_exit(c.t, c["CH1"], vinf - 0.05 * d, vinf + 0.05 * d)
            assert abs(ts - 40.0e-3) > 7e-3


@erratum("000-fig11")
def test_000_fig11_measured_closed_loop():
    from labkit.metrics import step_metrics

    cap = _real("SCT_bloco1ord", "ALL0003")
    m = step_metrics(cap.t, cap["CH1"], t0=0.0, band=0.05)
    assert m.overshoot == pytest.approx(6.96, abs=0.01)
    assert step_metrics(cap.t, cap["CH1"], t0=0.0, y0=1.0).overshoot == pytest.approx(6.86, abs=0.01)
    assert m.settling_time == pytest.approx(25.57e-3, abs=0.01e-3)
    assert m.rise_time == pytest.approx(9.66e-3, abs=0.01e-3)
    assert m.peak == pytest.approx(1.5447, abs=1e-4)
    assert 100 * (1.54 - 1.51) / (1.51 - 1.00) == pytest.approx(5.88, abs=0.005)   # the cursors
    assert m.overshoot - 5.88 > 1.0
    # the printed zeta, wn follow from 5.88 % and t_pk = 21.2 ms (eqs 8, 9)
    z = specs.zeta_from_overshoot(5.88)
    assert z == pytest.approx(0.6697192, abs=1e-4)
    assert specs.wn_from_peak_time(21.2e-3, z) == pytest.approx(199.5495, abs=0.02)


@erratum("000-fs")
def test_000_sampling_rate_rule():
    wd = specs.damped_frequency(0.625736, 209.409)                    # the desired poles
    assert wd == pytest.approx(163.34, abs=0.01)
    assert abs(wd - specs.damped_frequency(0.499706, 108.58948)) > 60  # not the plant's (94.06)
    fs_rule = np.array([8, 10]) * wd / (2 * math.pi)
    assert fs_rule == pytest.approx([208.0, 260.0], abs=0.1)
    assert 400 / (wd / (2 * math.pi)) == pytest.approx(15.4, abs=0.05)
    assert 1000 / (wd / (2 * math.pi)) == pytest.approx(38.5, abs=0.05)


@erratum("000-Pp")
def test_000_p_planta_from_eq17():
    p = specs.z_poles(0.6697192, 199.5495, 1e-3)
    assert p == pytest.approx(0.865314 + 0.129176j, abs=1e-6)
    printed = 0.865738 + 0.129468j
    assert abs(p - printed) == pytest.approx(5.1e-4, abs=0.05e-4)
    s = np.log(printed) / 1e-3                                        # the pole printed, back to s
    assert (-s.real / abs(s), abs(s)) == pytest.approx((0.6676, 199.39), abs=1e-2)


@erratum("002-amp")
def test_002_noise_amplification_pid_vs_rst():
    from scipy.signal import lfilter

    lsb10 = 2.0**6 / 2.0**15                                          # 0.1953 % in Q0.15
    out = {}
    for aux in ([0.1, 0.0], [0.5, 0.5]):
        d = _rst(aux)
        h = lfilter(-np.convolve(d.A, d.R), d.P, np.r_[1.0, np.zeros(3999)])
        step = np.cumsum(h)
        assert -step[0] == pytest.approx(d.R[0])                      # u jumps by r0 at once
        assert np.max(np.abs(step)) == pytest.approx(d.R[0], rel=1e-9)  # and that is its largest
        # U/N from R and S alone (-R/(S + R G)): T plays no part
        z = np.exp(1j * np.array([30.0, 3000.0, 30000.0]) * 50e-6)
        pv = lambda c, zz: np.polyval(np.asarray(c)[::-1], 1 / zz)
        un_rs = -pv(d.R, z) / (pv(d.S, z) + pv(d.R, z) * pv(d.Bd, z) / pv(d.A, z))
        assert np.abs(un_rs - d.noise_to_control()(z)) == pytest.approx(0, abs=1e-6 * np.abs(un_rs).max())
        out[tuple(aux)] = d.R[0]
    r0_01, r0_half = out[(0.1, 0.0)], out[(0.5, 0.5)]
    r0_00 = _rst([0.0, 0.0]).R[0]                                    # auxiliary poles at the origin
    assert r0_01 == pytest.approx(55.8, abs=0.05) and r0_half == pytest.approx(15.4, abs=0.05)
    assert r0_00 == pytest.approx(62.0, abs=0.05)                     # close to the printed "60"
    assert all(abs(r - 20) / 20 > 0.2 for r in (r0_00, r0_01, r0_half))   # no design gives 20
    assert 100 * lsb10 * 20 == pytest.approx(3.9, abs=0.01)            # the printed percentages are
    assert 100 * lsb10 * 60 == pytest.approx(11.71, abs=0.01)          # the printed factors x 1 LSB
    assert 100 * lsb10 * r0_01 == pytest.approx(10.9, abs=0.05)
    assert 100 * lsb10 * r0_half == pytest.approx(3.0, abs=0.05)


# -- issue 19: rows recomputed from the handouts' own numbers with numpy / scipy / python-control ---
def _seed000_plant_z():
    """Eq 16 from eq 15 (the handout's plant), ZOH at 1 ms; its zeros and poles."""
    gz = ct.c2d(ct.tf([7239000.0], [1, 722.4, 78410, 7239000], name="Gp"), 1e-3, "zoh")
    return np.roots(gz.num[0][0]), np.roots(gz.den[0][0])


@erratum("000-alpha")
def test_000_angle_sums_arctan_and_the_complement():
    P = 0.865511 + 0.142649j                                           # eq 17 as printed
    zs, ps = _seed000_plant_z()
    alpha = ps[np.argmax(ps.imag)]
    poles, zeros = list(ps) + [1.0], list(zs) + [alpha, np.conj(alpha)]
    arctan = lambda q: math.degrees(math.atan((P - q).imag / (P - q).real))
    sp, sz = sum(map(arctan, poles)), sum(map(arctan, zeros))
    assert sp == pytest.approx(-129.16058514023453, abs=0.01)           # the printed sums: arctan
    assert sz == pytest.approx(-96.7072372848905, abs=0.01)
    assert sp - sz == pytest.approx(-32.45, abs=0.01)
    assert 90 + (sp - sz) == pytest.approx(57.546652144655994, abs=0.01)   # the printed angle
    assert min(abs(sp - sz + 180 - 57.5467), abs(sp - sz - 180 - 57.5467)) > 89   # not +/- 180
    left = [sum((P - q).real < 0 for q in poles), sum((P - q).real < 0 for q in zeros)]
    assert left == [3, 2]                                              # arctan loses 180 deg each
    full = lambda q: math.degrees(np.angle(P - q))
    ang = (sum(map(full, zeros)) - sum(map(full, poles)) + 180) % 360  # angle condition at P
    assert ang == pytest.approx(32.45, abs=0.01)
    beta = P.real - P.imag / math.tan(math.radians(ang))
    assert beta == pytest.approx(0.641194, abs=2e-6)
    assert P.real - math.tan(math.radians(57.546652144655994)) * P.imag == pytest.approx(beta, abs=2e-6)


@erratum("000-K")
def test_000_eq20_was_computed_with_the_authors_K():
    P = 0.8655106224 + 0.1426489525j
    zs, ps = _seed000_plant_z()
    gz = ct.c2d(ct.tf([7239000.0], [1, 722.4, 78410, 7239000]), 1e-3, "zoh")
    alpha = ps[np.argmax(ps.imag)]
    beta = 0.6411941
    cg = (gz(P) * (P - alpha) * (P - np.conj(alpha)) / ((P - 1) * (P - beta)))
    K_exact = 1 / abs(cg)                                              # eq 19, evaluated exactly
    K_author = 4.148765765461027                                       # the printed K with its 4
    assert K_exact == pytest.approx(4.148568, abs=2e-6)
    assert K_author / K_exact - 1 == pytest.approx(4.8e-5, abs=0.1e-5)
    assert round(K_author * 2 * alpha.real, 3) == 7.825                # eq 20's coefficient of z
    assert round(K_exact * 2 * alpha.real, 3) == 7.824
    assert round(K_author, 3) == 4.149 and round(K_author * abs(alpha)**2, 3) == 3.722


@erratum("000-21")
def test_000_eq22_as_printed_is_unstable():
    a22 = [1, -5.95, 15.11, -21.21, 17.73, -8.818, 2.407, -0.277]
    r = np.roots(a22)
    assert max(abs(r)) == pytest.approx(1.473, abs=1e-3)
    assert sorted(abs(r), reverse=True)[:3] == pytest.approx([1.473, 1.206, 1.206], abs=2e-3)
    P = 0.865511 + 0.142649j
    zs, ps = _seed000_plant_z()
    alpha = ps[np.argmax(ps.imag)]
    assert min(abs(r - P)) == pytest.approx(0.296, abs=1e-3)
    assert min(abs(r - alpha)) == pytest.approx(0.389, abs=1e-3)


@erratum("000-fig11")
def test_000_fig11_raw_samples_against_the_fitted_peak():
    cap = _real("SCT_bloco1ord", "ALL0003")
    from labkit.metrics import step_metrics

    t, y = cap.t, cap["CH1"]
    raw = float(np.max(y[t > 0]))
    m = step_metrics(t, y, t0=0.0)                   # the levels (baseline, final value)
    y0, yinf = m.y0, m.yinf
    assert m.peak - raw == pytest.approx(0.7e-3, abs=0.1e-3)    # the fitted peak, above every sample
    assert raw == pytest.approx(1.5440, abs=1e-4)
    assert raw - 1.54 == pytest.approx(cap.meta["CH1"]["vertical_scale"] / 25, abs=1e-4)   # one step
    mp1, mp0 = 100 * (raw - yinf) / (yinf - 1.0), 100 * (raw - yinf) / (yinf - y0)
    assert 6.6 < mp1 < 6.8 and 6.7 < mp0 < 6.9
    assert mp1 == pytest.approx(6.74, abs=0.03) and mp0 == pytest.approx(6.83, abs=0.03)


@erratum("000-2.3")
def test_000_section23_list_is_block2s():
    vinf, vpk, mp, tpk, wn = 1.49, 1.57, 16.3265, 34.0e-3, 103.330164
    assert 100 * (vpk - vinf) / (vinf - 0.0) == pytest.approx(5.37, abs=0.005)      # its V0 = 0
    assert 100 * (vpk - vinf) / (vinf - 1.0) == pytest.approx(mp, abs=1e-3)       # needs V0 = 1
    lm = math.log(mp / 100)
    z = -lm / math.sqrt(math.pi**2 + lm**2)
    assert z == pytest.approx(0.4997062, abs=1e-6)
    assert math.pi / (tpk * math.sqrt(1 - z * z)) == pytest.approx(106.67, abs=0.01)
    assert math.pi / (wn * math.sqrt(1 - z * z)) == pytest.approx(35.10e-3, abs=0.01e-3)
    assert round(wn**2, -1) == 10680 and round(2 * z * wn, 1) == 103.3             # eq 12


@erratum("000-13list")
def test_000_eq13_simulated_list():
    g = ct.tf([7239000.0], [1, 722.4, 78410, 7239000])
    t = np.linspace(0, 0.3, 300001)
    y = np.squeeze(ct.step_response(g, t).outputs)
    t50 = t[np.argmax(y >= 0.5)]
    assert t50 == pytest.approx(13.54e-3, abs=0.01e-3)
    assert 1.0 + 0.5 * ct.dcgain(g) == pytest.approx(1.50, abs=1e-9)
    assert 1.0 + 0.5 * y.max() == pytest.approx(1.580, abs=5e-4)


@erratum("001-4.21b")
def test_001_eq421b_needs_the_column_of_ones():
    va = np.linspace(2.0, 8.0, 25)
    vt = 1.26 * (va - 0.70)                          # a linear region with the dead zone's offset
    A420 = np.column_stack([va, np.ones_like(va)])   # (4.20), q = 1
    A421 = va[:, None]                               # (4.21b) as printed
    x420 = np.linalg.lstsq(A420, vt, rcond=None)[0]
    x421 = np.linalg.lstsq(A421, vt, rcond=None)[0]
    assert x420.size == 2 and x421.size == 1         # (4.22) lists q + 1 = 2 coefficients
    assert x420 == pytest.approx([1.26, -1.26 * 0.70], abs=1e-12)
    assert abs(x421[0] - 1.26) > 0.05                # biased slope without the intercept
    assert np.linalg.norm(A421 @ x421 - vt) > 0.5


@erratum("001-4.31")
def test_001_eq431_condition_is_ra_f_against_ka_kg():
    from labkit.virtual.motor import MotorParams

    p = MotorParams()                                # the bench's motor (the handout gives none)
    K = p.Ka / (p.Ra * p.f + p.Ka * p.Kg)            # (4.30)
    assert p.Ra * p.f / p.Kg == pytest.approx(0.0125, abs=5e-4)        # "Ra f << Kg" holds
    assert p.Ra * p.f / (p.Ka * p.Kg) == pytest.approx(0.25, abs=0.005)  # Ra f << Ka Kg does not
    assert K * p.Kg == pytest.approx(0.80, abs=0.005)                  # (4.31) is 20 % off


@erratum("001-5.3")
def test_001_sec53_eigenvalues_not_eigenvectors():
    Af = np.array([[-2.0, 1.0], [0.0, -3.0]])        # a stable A - b k^t
    lam, V = np.linalg.eig(Af)
    assert np.all(lam.real < 0)
    for k in range(2):                                # v and -v are eigenvectors alike
        for v in (V[:, k], -V[:, k]):
            assert np.allclose(Af @ v, lam[k] * v)
    assert np.any(V.real > 0) and np.any((-V).real > 0)   # no sign for "eigenvectors' real part"


@erratum("001-5.7")
def test_001_sec57_cites_what_does_not_exist():
    import json

    items = json.loads((DOC.parent / "handout_items.json").read_text(encoding="utf-8"))["001"]
    ids = {i["id"]: i for i in items}
    assert "eq 2.112" not in ids
    assert not any(i.startswith("eq 2.") for i in ids)          # chapter 2 has no equations
    assert "Analog Output" in ids["fig 2.6"]["what"]            # "figura 2 6": a Simulink window
    assert "eq 5.35" in ids and "eq 5.34" in ids


def _bezout(A, B, P):
    """S = 1 + s1 z^-1 + s2 z^-2 with the integrator, R = r0 + r1 z^-1 + r2 z^-2: solve
    A (1 - z^-1) S' + B R = P by the Sylvester system (numpy only)."""
    Ap = np.convolve(A, [1, -1])
    n = len(P)
    M = np.zeros((n, 4))
    M[:, 0] = np.r_[0, Ap, np.zeros(n - len(Ap) - 1)][:n]          # s1' z^-1 A'
    for k in range(3):
        M[:, 1 + k] = np.r_[np.zeros(k), B, np.zeros(n)][:n]
    rhs = np.asarray(P, float) - np.r_[Ap, np.zeros(n)][:n]
    x = np.linalg.lstsq(M, rhs, rcond=None)[0]
    return np.convolve([1, -1], [1, x[0]]), x[1:]


def _padd(*polys):
    n = max(len(q) for q in polys)
    return sum(np.r_[np.asarray(q, float), np.zeros(n - len(q))] for q in polys)


@erratum("002-24")
def test_002_eq24_a2_not_a1():
    A, B = _seed002_AB()                               # eq 8: 1 + a1 z^-1 + a2 z^-2
    p = specs.z_poles(0.6914, 431.2, 50e-6)
    P = np.real(poly_from_poles([p, np.conj(p), 0.1, 0.0]))
    for Atry, ok in ((A, True), (np.array([1.0, A[1], A[1]]), False)):   # as printed: a1 twice
        S, R = _bezout(Atry, B, P)
        resid = _padd(np.convolve(A, S), np.convolve(B, R), -P)          # A S + B R - P, true plant
        assert bool(np.max(np.abs(resid)) < 1e-9) == ok
    assert abs(A[1] - A[2]) > 2.5                     # a1 = -1.972, a2 = 0.9786


@erratum("002-28")
def test_002_eq28_middle_form():
    A, B = _seed002_AB()
    S, R = np.array([1, -0.5006, -0.4994]), np.array([61.996, -122.714, 60.747])   # eq 26, {0, 0}
    pv = lambda c, z: np.polyval(np.asarray(c, float)[::-1], 1 / z)
    z = np.exp(1j * np.array([300.0, 3000.0, 30000.0]) * 50e-6)
    pid_, g = pv(R, z) / pv(S, z), pv(B, z) / pv(A, z)
    right = -pv(R, z) * pv(A, z) / (pv(S, z) * pv(A, z) + pv(R, z) * pv(B, z))
    assert np.allclose(-pid_ / (1 + pid_ * g), right, rtol=1e-12)
    assert np.min(np.abs(-pid_ / (1 + g) - right) / np.abs(right)) > 0.4     # off everywhere


@erratum("003-7")
def test_003_eq7_target_overshoots_by_its_zero():
    g = ct.tf([0.14, 0.02**2], [1, 0.14, 0.02**2])
    assert np.all(np.isreal(g.poles())) and np.all(g.poles().real < 0)   # zeta = 3.5: real poles
    assert g.zeros()[0].real == pytest.approx(-0.02 / (2 * 3.5), rel=1e-12)
    t = np.linspace(0, 3000, 300001)
    y = np.squeeze(ct.step_response(g, t).outputs)
    assert 100 * (y.max() - 1) == pytest.approx(1.80, abs=0.005)
    assert t[np.argmax(y)] == pytest.approx(57.4, abs=0.1)


@erratum("003-adc")
def test_003_adc_step_1024_not_1023():
    lsb = 1.1 / 2**10                                   # a 10-bit converter on 1.1 V
    assert lsb / 0.01 == pytest.approx(0.1074, abs=5e-5)
    assert (1.1 / 1023) / 0.01 == pytest.approx(0.1075, abs=5e-5)
    assert 100 * (1024 / 1023 - 1) == pytest.approx(0.098, abs=5e-4)
    assert (1.1 / 1023 - lsb) * 1023 / 0.01 == pytest.approx(0.11, abs=5e-3)
