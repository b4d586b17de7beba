"""Lead-lag by cancellation (seed 000 eqs 16-25, errata 000)."""

from __future__ import annotations

import numpy as np
import pytest

import control as ct

from labkit import LabkitError
from labkit.design import leadlag_cancel
from labkit.design.leadlag import LeadLagError, scale_frequency, simulate_recursive
from labkit.boards import ARDUINO_UNO, F28335

TS = 1e-3
P_SEED = 0.8655106224 + 0.1426489525j   # errata 000, eq 17 with wd


@pytest.fixture(scope="module")
def plant():
    return ct.tf([7239000], [1, 722.4, 78410, 7239000], name="G")   # eq 13 = eq 15


@pytest.fixture(scope="module")
def Gz(plant):
    return ct.c2d(plant, TS, "zoh")                                  # eq 16


@pytest.fixture(scope="module")
def design(Gz):
    return leadlag_cancel(Gz, P_SEED)


def _sampled_info(T, t_end=0.3):
    t = np.arange(0, t_end, T.dt)
    return ct.step_info(T, T=t, SettlingTimeThreshold=0.05)


def test_zoh_plant_eq16(Gz):
    num = np.asarray(Gz.num[0][0])
    den = np.asarray(Gz.den[0][0])
    np.testing.assert_allclose(num, [0.001013, 0.003403, 0.000706], atol=1e-6)
    np.testing.assert_allclose(den, [1, -2.427244, 1.917951, -0.485585], atol=1e-6)


def test_seed000_alpha_beta_K(design):
    assert design.Ts == TS
    assert design.alpha == pytest.approx(0.942999 + 0.088965j, abs=1e-5)   # seed: 0.942996+0.088960j
    assert design.beta == pytest.approx(0.6411941, abs=1e-6)
    assert design.K == pytest.approx(4.148568, abs=1e-6)      # exact; seed's 4.148766 is minreal
    assert design.C.dt == TS
    num, den = design.controller_coefficients()
    # eq 20: 4.149 z^2 - 7.825 z + 3.722 over z^2 - 1.641 z + 0.6412
    np.testing.assert_allclose(num, [4.149, -7.825, 3.722], atol=2e-3)
    np.testing.assert_allclose(den, [1, -1.641, 0.6412], atol=1e-3)
    assert design.warnings == ()


def test_seed000_closed_loop_is_non_minimal(design):
    T = design.closed_loop()
    assert len(T.poles()) == 5                  # the cancelled pair is still in there
    Tm = design.minimal_closed_loop()
    poles = np.sort_complex(Tm.poles())
    np.testing.assert_allclose(poles, np.sort_complex(
        [0.865511 + 0.142649j, 0.865511 - 0.142649j, 0.447218]), atol=2e-6)
    assert ct.dcgain(Tm) == pytest.approx(1.0, abs=1e-9)    # the pole at z = 1


def test_seed000_closed_loop_metrics(design):
    info = _sampled_info(design.closed_loop())
    assert info["Overshoot"] == pytest.approx(7.70, rel=0.01)
    assert info["SettlingTime"] == pytest.approx(0.026, rel=0.01)
    assert info["RiseTime"] == pytest.approx(0.009, rel=0.01)
    assert info["PeakTime"] == pytest.approx(0.021, rel=0.01)


def test_design_is_general_random_plants():
    rng = np.random.default_rng(4)
    designed = 0
    for _ in range(20):
        wn = rng.uniform(50, 400)
        zeta = rng.uniform(0.05, 0.7)
        a = rng.uniform(100, 1500)
        G = ct.tf([a * wn ** 2], np.polymul([1, a], [1, 2 * zeta * wn, wn ** 2]))
        Ts = rng.choice([5e-4, 1e-3, 2e-3])
        Gz = ct.c2d(G, Ts, "zoh")
        zc, wc = rng.uniform(0.5, 0.9), rng.uniform(0.8, 2.0) * wn
        p = np.exp(Ts * (-zc * wc + 1j * wc * np.sqrt(1 - zc ** 2)))
        try:
            d = leadlag_cancel(Gz, p)
        except LeadLagError as exc:
            assert "angle condition" in str(exc)
            continue
        # characteristic polynomial of the loop vanishes at p and p*: 1 + C(p) G(p) = 0
        for q in (p, np.conj(p)):
            L = d.C(q) * Gz(q)
            assert abs(1 + L) < 1e-8 * max(1.0, abs(L))
        np.testing.assert_allclose(sorted(np.abs(d.alpha - Gz.poles()))[0], 0, atol=1e-12)
        assert ct.dcgain(d.closed_loop()) == pytest.approx(1.0, abs=1e-8)
        designed += 1
    assert designed >= 10


def test_cancel_chooses_the_pair():
    # two complex pairs: default cancels the slowest (largest |z|), `cancel=` picks another
    G = ct.tf([1.0], np.polymul([1, 40, 400 ** 2 * 0 + 100 ** 2], [1, 300, 600 ** 2]))
    Gz = ct.c2d(G, 1e-3, "zoh")
    poles = Gz.poles()
    upper = sorted([q for q in poles if q.imag > 0], key=abs)
    p = np.exp(1e-3 * (-0.7 * 150 + 1j * 150 * np.sqrt(1 - 0.49)))
    d = leadlag_cancel(Gz, p)
    assert d.alpha == pytest.approx(upper[-1], abs=1e-12)
    d2 = leadlag_cancel(Gz, np.conj(p), cancel=upper[0])
    assert d2.alpha == pytest.approx(upper[0], abs=1e-12)
    assert d2.p == pytest.approx(p)                 # either member of the pair is accepted


@pytest.mark.parametrize("p, msg", [
    (1.2 + 0.1j, "outside"),
    (0.6 + 0.8j, "outside"),     # |p| = 1 exactly
    (0.8, "is real"),
    ("abc", "complex number"),
    (complex(np.nan, 0.1), "finite"),
])
def test_bad_target_pole(Gz, p, msg):
    with pytest.raises(LeadLagError, match=msg):
        leadlag_cancel(Gz, p)


def test_errors_are_labkit_errors(plant, Gz):
    with pytest.raises(LabkitError, match="continuous-time"):
        leadlag_cancel(plant, P_SEED)
    with pytest.raises(LeadLagError, match="no complex pole pair"):
        leadlag_cancel(ct.c2d(ct.tf([1], [1, 3, 2]), 0.01), 0.9 + 0.05j)
    with pytest.raises(LeadLagError, match="no complex pole pair"):    # a triple real pole
        leadlag_cancel(ct.tf([0.001, 0.002], np.poly([0.9, 0.9, 0.9]), 0.01), 0.9 + 0.05j)
    with pytest.raises(LeadLagError, match="TransferFunction"):
        leadlag_cancel([1, 2, 3], P_SEED)
    with pytest.raises(LeadLagError, match="SISO"):
        leadlag_cancel(ct.rss(3, 2, 1, dt=0.001), P_SEED)
    with pytest.raises(LeadLagError, match="unspecified sampling"):
        leadlag_cancel(ct.tf([1], [1, -1.8, 0.9], True), 0.9 + 0.1j)
    with pytest.raises(LeadLagError, match="coincides"):
        leadlag_cancel(Gz, complex(Gz.poles()[0]))


def test_unstable_closed_loop_is_reported():
    """p, p* are placed exactly, but with two complex pairs the uncancelled one can be pushed
    out of the unit circle: the design must say so, not return it silently."""
    from labkit.specs import z_poles

    G2 = ct.tf([1], [1, 0.2, 1]) * ct.tf([4], [1, 0.4, 4])
    Ts = 0.05
    p = z_poles(0.7, 1.5, Ts)
    d = leadlag_cancel(ct.c2d(G2, Ts, "zoh"), p)
    cl = ct.poles(d.closed_loop())
    assert np.min(np.abs(cl - p)) < 1e-8                 # the designed pole is there
    worst = float(np.max(np.abs(cl)))
    assert worst > 1.0                                   # and the loop is unstable
    assert len(d.warnings) == 1 and "closed loop UNSTABLE" in d.warnings[0]
    assert f"|z| {worst:.4f}" in d.warnings[0]
    # the same plant with a slower target is stable and warning-free
    ok = leadlag_cancel(ct.c2d(G2, Ts, "zoh"), z_poles(0.7, 0.8, Ts))
    assert np.max(np.abs(ct.poles(ok.closed_loop()))) < 1.0 and ok.warnings == ()


def test_angle_condition_unreachable(Gz):
    # a fast pole near the origin lies on the complementary locus of this structure
    with pytest.raises(LeadLagError, match="angle condition"):
        leadlag_cancel(Gz, 0.3 * np.exp(0.2j))


def test_recursive_equations_match_transfer_function(Gz, design):
    n = 150
    rec = simulate_recursive(Gz, design.C, np.ones(n))
    t = np.arange(n) * TS
    _, y = ct.step_response(design.closed_loop(), T=t)
    _, u = ct.step_response(design.effort(), T=t)
    np.testing.assert_allclose(rec.y, np.squeeze(y), atol=1e-10)
    np.testing.assert_allclose(rec.u, np.squeeze(u), atol=1e-9)
    assert rec.u[0] == pytest.approx(design.K)       # u[0] = b0 e[0] = K
    assert not rec.saturated.any()


def test_recursive_with_quantisation_and_saturation(Gz, design):
    # the seed's start-up step 0 -> 1 V then 1 -> 1.5 V, on the F28335 converters
    r = np.r_[np.ones(150), 1.5 * np.ones(150)]
    rec = simulate_recursive(Gz, design.C, r, board=F28335)
    assert rec.v[0] == pytest.approx(design.K)            # v = K*1 V = 4.15 V > 3.3 V
    assert rec.saturated[0]
    assert rec.u.max() == pytest.approx(F28335.u_max)
    assert rec.u.min() >= F28335.u_min
    lsb = F28335.adc_step
    # ADC readings are on the LSB grid, the loop settles within a couple of LSB (integrator)
    np.testing.assert_allclose(np.round(rec.ym / lsb) * lsb, rec.ym, atol=1e-12)
    assert abs(rec.ym[-20:].mean() - 1.5) < 2 * lsb
    assert not rec.saturated[160:].any()                 # the 0.5 V step stays linear
    # an 8-bit PWM of 0..5 V quantises u by 19.6 mV steps: that is not saturation, and
    # the start-up 4.15 V fits in its range
    rec8 = simulate_recursive(Gz, design.C, r, board=ARDUINO_UNO)
    assert not rec8.saturated.any()
    assert np.max(np.abs(rec8.u[1:] - rec8.v[1:])) <= 0.5 * 5.0 / 255 + 1e-12
    with pytest.raises(LeadLagError, match="umin < umax"):
        simulate_recursive(Gz, design.C, r, u_limits=(1, 0))
    with pytest.raises(LeadLagError, match="finite"):
        simulate_recursive(Gz, design.C, [np.nan])


def test_scale_frequency_and_drift(plant, design):
    G9 = scale_frequency(plant, 0.9)
    assert ct.dcgain(G9) == pytest.approx(ct.dcgain(plant))
    np.testing.assert_allclose(np.sort_complex(G9.poles()),
                               np.sort_complex(0.9 * plant.poles()), rtol=1e-9)
    Gd = ct.c2d(G9, TS, "zoh")
    T = design.closed_loop(Gd)
    # the cancellation is no longer exact: the pole pair near alpha stays in the loop
    assert min(abs(T.poles() - design.alpha)) > 5e-3
    info = _sampled_info(T)
    assert info["Overshoot"] > 12.0                     # well above the 8.05 % spec
    assert ct.dcgain(T) == pytest.approx(1.0, abs=1e-8)   # the integrator still does its job
    with pytest.raises(LeadLagError, match="factor"):
        scale_frequency(plant, -1)


def test_design_hands_over_a_controller_with_its_period(Gz, design):
    c = design.to_controller(umin=0.0, umax=3.3)
    assert c.Ts == TS == design.transfer().dt
    tf = c.transfer()
    assert tf.dt == TS
    # the float32 biquads are C(z) of the design (to float32 rounding)
    w = np.exp(1j * np.linspace(0.01, 3.0, 25))
    np.testing.assert_allclose(tf(w), design.C(w), rtol=1e-4)
