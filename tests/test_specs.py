"""labkit.specs: analytic answers of seed 000 (eqs 8, 9, 17) and the errata."""

import math

import pytest

from labkit import LabkitError, specs


def test_zeta_from_overshoot_seed_eq8():
    assert specs.zeta_from_overshoot(16.3265) == pytest.approx(0.499706, abs=1e-6)


def test_overshoot_roundtrip():
    for z in (0.1, 0.4997062, 0.7):
        assert specs.zeta_from_overshoot(specs.overshoot_from_zeta(z)) == pytest.approx(z)


def test_wn_from_peak_time_errata_eq9():
    # 108.5895 rad/s needs t_pk = 33.4 ms (the seed prints 34.0 ms)
    assert specs.wn_from_peak_time(33.4e-3, 0.4997062) == pytest.approx(108.5895, abs=5e-4)
    assert specs.wn_from_peak_time(34.0e-3, 0.4997062) == pytest.approx(106.67, abs=0.01)
    assert specs.peak_time(0.4997062, 108.5895) == pytest.approx(33.4e-3, rel=1e-6)


def test_wn_from_settling_time_exact_envelope():
    assert specs.wn_from_settling_time(24.7579e-3, 0.625736) == pytest.approx(209.409, abs=1e-3)
    assert specs.settling_time(0.625736, 209.409) == pytest.approx(24.7579e-3, rel=1e-5)


def test_settling_rule_of_thumb():
    assert specs.wn_from_settling_time_rule(0.02, 0.5) == pytest.approx(400.0)
    assert specs.wn_from_settling_time_rule(0.02, 0.5, k=3.0) == pytest.approx(300.0)
    # exact 5 % envelope vs the 3/(zeta wn) rule at the seed's design zeta: 8.1 % apart
    ratio = specs.wn_from_settling_time(1.0, 0.6257) / specs.wn_from_settling_time_rule(1.0, 0.6257, 3)
    assert ratio == pytest.approx(1.0814, abs=1e-4)


def test_z_pole_seed_eq17_uses_wd():
    wn = specs.wn_from_settling_time(24.7579e-3, 0.625736)
    p = specs.z_poles(0.625736, wn, 1e-3)
    assert p.real == pytest.approx(0.8655106, abs=2e-7)
    assert p.imag == pytest.approx(0.1426490, abs=2e-7)
    assert p.imag > 0
    # the printed formula (angle Ts*wn) would give a different pole
    wrong = math.exp(-1e-3 * 0.625736 * wn) * math.sin(1e-3 * wn)
    assert abs(wrong - p.imag) > 0.02


def test_first_order_from_band_time_errata_eq6():
    tau = specs.tau_from_band_time(4.88e-3, 0.05)
    assert tau == pytest.approx(1.629e-3, abs=1e-6)
    assert 1 / tau == pytest.approx(613.9, abs=0.05)
    assert specs.tau_from_rise_time(math.log(9) * 2e-3) == pytest.approx(2e-3)


@pytest.mark.parametrize("call", [
    lambda: specs.zeta_from_overshoot(0),
    lambda: specs.zeta_from_overshoot(120),
    lambda: specs.wn_from_peak_time(-1, 0.5),
    lambda: specs.wn_from_peak_time(0.01, 1.2),
    lambda: specs.wn_from_settling_time(0.01, 0.5, band=1.5),
    lambda: specs.z_poles(0.5, 10, 0),
])
def test_bad_specs_raise_labkit_errors(call):
    with pytest.raises(LabkitError):
        call()
