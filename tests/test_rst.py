"""RST by the Bezout equation (seed 002) — the numbers of issue 5 and errata 002."""

from __future__ import annotations

import numpy as np
import pytest

control = pytest.importorskip("control")

from labkit import LabkitError
from labkit.design import rst_place
from labkit.design.rst import (NotCoprimeError, RSTError, pid_to_rst, poly_from_poles,
                               adc_board, rst_to_pid, simulate_rst)

TS = 50e-6


def sallen_key_model():
    """Seed 002 eq 8 computed by ZOH c2d of the Sallen-Key model (eqs 1-4), not typed in."""
    R1, R2, R3, R4, C1, C2 = 1e3, 1.5e3, 1e3, 1.45e3, 0.5e-6, 0.5e-6
    wn = np.sqrt(1 / (C1 * C2 * R1 * R2))
    kg = 1 + R4 / R3
    zeta = (1 / (C2 * R2) + 1 / (C2 * R1) + (1 - kg) / (C1 * R1)) / (2 * wn)
    G = control.tf([kg * wn**2], [1, 2 * zeta * wn, wn**2])
    Gd = control.c2d(G, TS, "zoh")
    A = np.asarray(Gd.den[0][0], float)
    B = np.concatenate([[0.0], np.asarray(Gd.num[0][0], float)])
    return A, B


def desired_poles():
    D = control.tf([185953], [1, 596.3, 185953])
    return np.roots(control.c2d(D, TS, "zoh").den[0][0])


@pytest.fixture(scope="module")
def plant():
    return sallen_key_model()


def test_model_matches_eq8(plant):
    A, B = plant
    np.testing.assert_allclose(A, [1, -1.972, 0.9786], atol=6e-4)
    np.testing.assert_allclose(B, [0, 0.008104, 0.008045], atol=6e-7)
    np.testing.assert_allclose(desired_poles()[np.argmax(desired_poles().imag)],
                               0.9851 + 0.0153j, atol=1e-4)


def test_aux_01_0_matches_eq26_and_closed_loop(plant):
    A, B = plant
    P = poly_from_poles(list(desired_poles()) + [0.1, 0.0])
    d = rst_place(A, B, P, Ts=TS)
    np.testing.assert_allclose(d.S, [1, -0.5503, -0.4497], rtol=2e-3)
    np.testing.assert_allclose(d.R, [55.788, -110.465, 54.702], rtol=2e-3)
    assert d.residual() < 1e-10
    assert d.T.shape == (1,) and d.T[0] == pytest.approx(np.sum(d.R), rel=1e-12)  # T = R(1)
    cl = d.closed_loop()
    assert control.dcgain(cl) == pytest.approx(1.0, abs=1e-9)
    info = control.step_info(cl, T=np.arange(0, 0.05, TS))
    assert info["Overshoot"] == pytest.approx(4.95, abs=0.02)
    assert info["RiseTime"] == pytest.approx(4.85e-3, abs=TS)
    # closed-loop poles are exactly the ones asked for
    np.testing.assert_allclose(np.sort_complex(d.poles()),
                               np.sort_complex(np.r_[desired_poles(), 0.1, 0.0]), atol=1e-7)


def test_aux_origin_errata(plant):
    A, B = plant
    d = rst_place(A, B, poly_from_poles(list(desired_poles()) + [0.0, 0.0]))
    np.testing.assert_allclose(d.S, [1, -0.5006, -0.4994], rtol=2e-3)
    np.testing.assert_allclose(d.R, [61.996, -122.714, 60.747], rtol=2e-3)
    # appendix code (aux 0.5, 0.5)
    d2 = rst_place(A, B, poly_from_poles(list(desired_poles()) + [0.5, 0.5]))
    np.testing.assert_allclose(d2.S, [1, -1.1227, 0.1227], rtol=2e-3)
    np.testing.assert_allclose(d2.R, [15.362, -30.595, 15.240], rtol=2e-3)


def test_eq27_identified_model_unstable_controller_pole():
    # iv221 model, eq 10; errata: S has a root at 1.169 (outside the unit circle)
    A, B = [1, -1.972, 0.9783], [0, 0.03943, -0.02246]
    d = rst_place(A, B, poly_from_poles(list(desired_poles()) + [0.1, 0.0]))
    np.testing.assert_allclose(d.S, [1, -2.169, 1.169], atol=2e-3)
    assert np.max(np.abs(d.controller_poles())) == pytest.approx(1.169, abs=2e-3)


def test_general_degrees_delay_and_fixed_parts(plant):
    A, B = plant
    rng = np.random.default_rng(5)
    for d in (0, 1, 3):
        for Hr in ((1,), (1, 1), np.convolve([1, 0.6], [1, 0.6])):
            Hs = (1, -1)
            na = len(A) - 1 + len(Hs) - 1
            nb = d + len(B) - 1 + len(Hr) - 1
            aux = list(rng.uniform(-0.3, 0.5, na + nb - 1 - 2))
            P = poly_from_poles(list(desired_poles()) + aux)
            des = rst_place(A, B, P, d=d, Hs=Hs, Hr=Hr, Ts=TS)
            assert des.residual() < 1e-10
            assert des.S[0] == 1.0
            # fixed parts are factors: Hs(1)=0 -> S(1)=0; Hr roots are roots of R
            assert abs(np.sum(des.S)) < 1e-12
            for root in np.roots(np.asarray(Hr, float)) if len(Hr) > 1 else []:
                assert abs(np.polyval(des.R, root)) < 1e-8
            assert len(des.R) - 1 == na - 1 + len(Hr) - 1          # minimum degree of R
            assert control.dcgain(des.closed_loop()) == pytest.approx(1.0, abs=1e-8)
    # more poles than the minimum degree: deg S' grows, still exact
    P = poly_from_poles(list(desired_poles()) + [0.1, 0.2, 0.3, 0.0])
    des = rst_place(A, B, P)
    assert des.residual() < 1e-10 and len(des.S) == 4 and des.meta["deg_S'"] == 2


def test_third_order_plant_with_delay():
    G = control.tf([1.0], [1, 3, 3, 1])
    Gd = control.c2d(G, 0.1)
    A = Gd.den[0][0]
    B = np.r_[0, Gd.num[0][0]]
    P = poly_from_poles([0.8, 0.7 + 0.1j, 0.7 - 0.1j] + [0.2] * 4)
    des = rst_place(A, B, P, d=2, Ts=0.1)
    assert des.residual() < 1e-10
    y = control.step_response(des.closed_loop(), T=np.arange(0, 20, 0.1)).outputs
    assert y[:3] == pytest.approx([0, 0, 0], abs=1e-12)        # z^-1 of B plus d = 2
    assert y[-1] == pytest.approx(1.0, abs=1e-6)


def test_not_coprime_raises(plant):
    A, B = plant
    # plant with a pole-zero cancellation at z = 0.5: A and B share (1 - 0.5 z^-1)
    A2 = np.convolve(A, [1, -0.5])
    B2 = np.convolve(B, [1, -0.5])
    with pytest.raises(NotCoprimeError, match=r"not coprime.*z = 0\.5"):
        rst_place(A2, B2, poly_from_poles(list(desired_poles()) + [0, 0, 0]))
    # plant zero at z = 1 clashes with the integrator of Hs
    with pytest.raises(NotCoprimeError, match="z = 1"):
        rst_place(A, np.convolve(B, [1, -1]), poly_from_poles(list(desired_poles()) + [0] * 3))
    # Hr sharing a root with A
    Ar = np.convolve([1, 0.8], [1, -0.9])
    with pytest.raises(NotCoprimeError, match=r"z = -0\.8"):
        rst_place(Ar, [0, 1.0], poly_from_poles([0.5, 0.5, 0.1]), Hr=(1, 0.8))
    assert issubclass(NotCoprimeError, LabkitError)


def test_bad_arguments(plant):
    A, B = plant
    P = poly_from_poles(list(desired_poles()) + [0.1, 0])
    with pytest.raises(RSTError, match="monic"):
        rst_place(2 * A, B, P)
    with pytest.raises(RSTError, match="P must be monic"):
        rst_place(A, B, 2 * P)
    with pytest.raises(RSTError, match="delay"):
        rst_place(A, B, P, d=-1)
    with pytest.raises(RSTError, match="non-finite"):
        rst_place(A, [0, np.nan], P)
    with pytest.raises(RSTError, match='"R1", "R", "tracking"'):
        rst_place(A, B, P, T="bogus")
    with pytest.raises(RSTError, match="does not divide"):
        rst_place(A, B, P, T="tracking", Am=poly_from_poles([0.9, 0.9]))
    with pytest.raises(RSTError, match="conjugate"):
        poly_from_poles([0.9 + 0.1j])


def test_t_modes(plant):
    A, B = plant
    pd = desired_poles()
    Pd = poly_from_poles(pd)
    P = poly_from_poles(list(pd) + [0.5, 0.5])
    dR = rst_place(A, B, poly_from_poles(list(pd) + [0.1, 0.0]), T="R", Ts=TS)
    np.testing.assert_allclose(dR.T, dR.R)
    # T = R puts the controller zeros in the tracking path: y jumps at the first samples,
    # the rise time is nowhere near the designed 4.85 ms (seed 002 sec. VI conclusions)
    info_R = control.step_info(dR.closed_loop(), T=np.arange(0, 0.05, TS))
    assert info_R["RiseTime"] < 0.5 * 4.85e-3
    y_R = control.step_response(dR.closed_loop(), T=np.arange(0, 1e-3, TS)).outputs
    assert y_R[1] > 0.1
    # independent tracking: y/r = B Pd(1) / (B(1) Pd): the auxiliary poles cancel
    dT = rst_place(A, B, P, T="tracking", Am=Pd, Ts=TS)
    ref = control.tf(B * np.sum(Pd) / np.sum(B), Pd, TS)
    t = np.arange(0, 0.03, TS)
    y1 = control.step_response(dT.closed_loop(), T=t).outputs
    y2 = control.step_response(ref, T=t).outputs
    np.testing.assert_allclose(y1, y2, atol=1e-9)
    # custom T
    dC = rst_place(A, B, P, T=[2.0, -1.0])
    np.testing.assert_allclose(dC.T, [2.0, -1.0])


def test_noise_to_control_corrected_eq28(plant):
    A, B = plant
    d = rst_place(A, B, poly_from_poles(list(desired_poles()) + [0.1, 0.0]), Ts=TS)
    H = d.noise_to_control()
    w = 3000.0
    mag_db = 20 * np.log10(abs(H(np.exp(1j * w * TS))))
    assert mag_db == pytest.approx(-0.2, abs=0.1)        # errata: not ~30 dB
    nyq = 20 * np.log10(abs(H(-1.0)))
    assert nyq == pytest.approx(46.0, abs=1.0)           # 46 dB only near Nyquist
    # eq 31 form -R/(S + R G) is the same transfer function
    zz = np.exp(1j * 1234.0 * TS)
    G = d.plant()(zz)
    from labkit.design.rst import polyval_zinv
    eq31 = -polyval_zinv(d.R, zz) / (polyval_zinv(d.S, zz) + polyval_zinv(d.R, zz) * G)
    assert H(zz) == pytest.approx(eq31, rel=1e-9)


def test_pid_rst_round_trip_and_frequency_response():
    K, Ti, Td, N, Ts = 2.0, 0.01, 0.002, 10.0, 1e-5
    R, S = pid_to_rst(K, Ti, Td, N, Ts)
    back = rst_to_pid(R, S, Ts)
    assert back["K"] == pytest.approx(K, rel=1e-9)
    assert back["Ti"] == pytest.approx(Ti, rel=1e-9)
    assert back["Td"] == pytest.approx(Td, rel=1e-9)
    assert back["N"] == pytest.approx(N, rel=1e-9)
    # at a frequency well below Nyquist the discrete R/S equals the continuous PID (eq 16)
    w = 200.0
    s = 1j * w
    cont = K * (1 + 1 / (s * Ti) + Td * s / (1 + s * Td / N))
    zz = np.exp(s * Ts)
    from labkit.design.rst import polyval_zinv
    disc = polyval_zinv(R, zz) / polyval_zinv(S, zz)
    assert abs(disc - cont) / abs(cont) < 1e-2


def test_eq26_is_not_a_physical_pid(plant):
    A, B = plant
    d = rst_place(A, B, poly_from_poles(list(desired_poles()) + [0.1, 0.0]))
    pid = rst_to_pid(d.R, d.S, TS)
    assert pid["s1p"] == pytest.approx(0.4497, abs=2e-4)      # S = (1 - z^-1)(1 + 0.4497 z^-1)
    assert pid["N"] < 0                                       # no positive-N filter gives it
    R, S = pid_to_rst(pid["K"], pid["Ti"], pid["Td"], pid["N"], TS)
    np.testing.assert_allclose(R, d.R, rtol=1e-9)
    np.testing.assert_allclose(S, d.S, rtol=1e-9, atol=1e-12)


def test_simulation_matches_closed_loop_and_adc(plant):
    A, B = plant
    d = rst_place(A, B, poly_from_poles(list(desired_poles()) + [0.1, 0.0]), Ts=TS)
    r = np.ones(400)
    sim = simulate_rst(d, r)
    y = control.forced_response(d.closed_loop(), T=np.arange(400) * TS, U=r).outputs
    np.testing.assert_allclose(sim["y"], y, atol=1e-10)
    # ADC in the loop: the quantisation noise in u grows as the resolution drops
    # (seed 002 figs 19-20); the output still tracks within about one LSB
    r = np.full(2000, 1.0)
    u_float = simulate_rst(d, r)["u"]
    noise = []
    for bits in (10, 12, 16):
        s = simulate_rst(d, r, adc_bits=bits, adc_range=(0, 5))
        noise.append(np.sqrt(np.mean((s["u"] - u_float) ** 2)))
        assert abs(np.mean(s["y"][1000:]) - 1.0) < 2 * 5 / 2**bits
    assert noise[0] > 4 * noise[1] > 16 * noise[2] > 0
    # clamping
    s = simulate_rst(d, np.full(200, 1.0), u_limits=(0, 2.0))
    assert s["u"].max() <= 2.0 and s["u"].min() >= 0.0


def test_adc_is_the_board_quantiser():
    b = adc_board(10, 0, 5)
    top = 1023 * 5 / 1024  # the highest code reads Vref - 1 LSB (Vref / 1024 per code)
    assert [b.quantize_adc(v) for v in (0.0, 5.0, 6.0, -1.0)] == [0, top, top, 0]
    np.testing.assert_allclose(b.quantize_adc_array([0.0, 5.0, 6.0, -1.0]), [0, top, top, 0])
    assert b.quantize_adc(2.6) == pytest.approx(round(2.6 / (5 / 1024)) * 5 / 1024)
    assert b.adc_step == pytest.approx(5 / 1024)
    with pytest.raises(RSTError):
        adc_board(0, 0, 5)
    # adc_bits/adc_range is the same converter as board=
    A = [1.0, -0.9]
    d = rst_place(A, [0.0, 0.1], poly_from_poles([0.5, 0.4]), Ts=1e-3)
    r = np.full(50, 1.0)
    np.testing.assert_array_equal(simulate_rst(d, r, adc_bits=10, adc_range=(0, 5))["u"],
                                  simulate_rst(d, r, board=adc_board(10, 0, 5))["u"])


def test_sylvester_matrix_is_eq25(plant):
    A, B = plant
    a = np.convolve(A, [1, -1])          # A' = A H_S: a'1, a'2, a'3 of eq 25
    b1, b2 = B[1], B[2]
    want = np.array([[1, 0, 0, 0, 0],
                     [a[1], 1, b1, 0, 0],
                     [a[2], a[1], b2, b1, 0],
                     [a[3], a[2], 0, b2, b1],
                     [0, a[3], 0, 0, b2]])
    from labkit.design.rst import sylvester_matrix
    np.testing.assert_allclose(sylvester_matrix(a, B, 1, 2), want)


def test_firmware_controller_matches_simulation(plant):
    """The float32 RST of labkit.controllers (PROTOCOL.md) runs the same law as simulate_rst:
    fed the simulated y, it returns the simulated u to float32 precision."""
    from labkit.controllers import RST, run
    A, B = plant
    d = rst_place(A, B, poly_from_poles(list(desired_poles()) + [0.5, 0.5]), Hr=(1, 1), Ts=TS)
    c = d.to_controller(umin=0.0, umax=3.3)
    assert isinstance(c, RST)
    assert c.Ts == TS and c.transfer().dt == TS == d.transfer().dt
    np.testing.assert_allclose(c.R, d.R, rtol=1e-6)
    r = np.where(np.arange(400) >= 50, 1.0, 0.5)
    sim = simulate_rst(d, r, u_limits=(0.0, 3.3))
    u32 = run(c, r, sim["y"])
    np.testing.assert_allclose(u32, sim["u"], atol=1e-4)
