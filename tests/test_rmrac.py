"""RMRAC of seed 003 (eqs 9-14) on the thermal bench, and the code variant of the errata."""

from __future__ import annotations

import numpy as np
import pytest

from labkit import LabkitError
from labkit.design.rmrac import RMRAC, RMRACParams, run_rmrac_on_bench, theta_star

THETA_STAR = theta_star(6.068, 25.9, 32.0)      # the bench's k and ambient, ref = 32 degC


@pytest.fixture(scope="module")
def runs():
    return {
        "equations": run_rmrac_on_bench(RMRAC(variant="equations", y0=25.9), duration=4000),
        "code": run_rmrac_on_bench(RMRAC(variant="code"), duration=4000),
        "equations-code-init": run_rmrac_on_bench(RMRAC(variant="equations", init="code"),
                                                  duration=4000),
    }


def test_theta_star():
    assert THETA_STAR == pytest.approx(-0.96859, abs=1e-5)
    # at theta*, ref = ambient + k (theta* ref + ref)
    assert 25.9 + 6.068 * (THETA_STAR * 32 + 32) == pytest.approx(32.0, abs=1e-12)


@pytest.mark.parametrize("name", ["equations", "code", "equations-code-init"])
def test_it_regulates_and_tracks_the_reference_model(runs, name):
    cap = runs[name]
    y = cap["y"]
    assert np.mean(y[-300:]) == pytest.approx(32.0, abs=0.1)
    assert np.max(np.abs(y[-300:] - cap["ym"][-300:])) < 0.35      # ~3 ADC LSB
    assert cap["u"].min() >= 0.0 and cap["u"].max() <= 13.0
    # the applied voltage settles where the plant needs it: (32 - 25.9)/6.068 = 1.005 V
    assert np.mean(cap["u"][-300:]) == pytest.approx(6.1 / 6.068, abs=0.05)


@pytest.mark.parametrize("name", ["equations", "code", "equations-code-init"])
def test_parameter_converges(runs, name):
    theta = runs[name]["theta"]
    assert theta[-1] == pytest.approx(THETA_STAR, abs=0.02)
    assert np.ptp(theta[-1000:]) < 0.02
    # from theta0 = 0.3 the error shrank more than 50 times
    assert abs(theta[-1] - THETA_STAR) < abs(0.3 - THETA_STAR) / 50


def test_code_variant_normaliser_differs_as_errata_says(runs):
    """Same initial values: eq 13 settles at delta1(|u|+|y|+1)/delta0, the code at
    (delta1+|u|+|y|)/delta0 (about 11 % larger here)."""
    eq, code = runs["equations-code-init"], runs["code"]
    p = RMRACParams()
    for cap, formula in ((eq, lambda u, y: p.delta1 * (abs(u) + abs(y) + 1) / p.delta0),
                         (code, lambda u, y: (p.delta1 + abs(u) + abs(y)) / p.delta0)):
        u, y = np.mean(cap["u_law"][-100:]), np.mean(cap["y"][-100:])
        assert np.mean(cap["m"][-100:]) == pytest.approx(formula(u, y), rel=2e-3)
    ratio = np.mean(code["m"][-100:]) / np.mean(eq["m"][-100:])
    assert ratio == pytest.approx(1.107, abs=0.005)


def test_code_variant_v_filters_theta_zeta():
    """One step from the same state: eq 12 filters theta*y, the code theta*zeta(k+1)."""
    p = RMRACParams()
    a, b = RMRAC(variant="equations", init="code"), RMRAC(variant="code")
    y, ref = 30.0, 32.0
    v0, th0, z0, m0, xm0 = a.v, a.theta, a.zeta, a.m, a.xm
    u = a.step(y, ref)
    b.step(y, ref)
    z1 = (1 - p.am) * z0 + p.bm * y
    assert u == pytest.approx(th0 * y + p.c0 * ref, abs=1e-12)                  # eq 9
    eps1 = y - xm0 + th0 * z0 - v0                                             # eq 11
    assert a.eps1 == b.eps1 == pytest.approx(eps1, abs=1e-12)
    # eq 10 (sigma = 0 at |theta| < M0) and eq 13, forward Euler at Ts = 1 s
    assert a.theta == pytest.approx(th0 - p.gamma * eps1 * z0 / m0 ** 2, abs=1e-12)
    assert a.m == pytest.approx(m0 + (-p.delta0 * m0 + p.delta1 * (abs(u) + y + 1)), abs=1e-12)
    assert b.m == pytest.approx(m0 + (-p.delta0 * m0 + p.delta1 + abs(u) + y), abs=1e-12)
    assert a.v == pytest.approx((1 - p.am) * v0 + p.bm * th0 * y, abs=1e-12)
    assert b.v == pytest.approx((1 - p.am) * v0 + p.bm * th0 * z1, abs=1e-12)
    assert a.zeta == b.zeta == pytest.approx(z1, abs=1e-12)
    assert a.v != b.v


def test_transients_differ_between_variants(runs):
    eq, code = runs["equations-code-init"], runs["code"]
    assert np.max(np.abs(eq["v"] - code["v"])) > 1.0
    assert np.max(np.abs(eq["theta"] - code["theta"])) > 0.01


def test_switching_sigma():
    c = RMRAC()
    assert c.switching_sigma(1.9) == 0.0
    assert c.switching_sigma(-3.0) == pytest.approx(0.1 * (3.0 / 2.0 - 1))
    assert c.switching_sigma(5.0) == 0.1


def test_bad_arguments():
    with pytest.raises(LabkitError):
        RMRAC(variant="paper")
    with pytest.raises(LabkitError):
        RMRAC(init="warm")
    with pytest.raises(LabkitError):
        RMRACParams(am=-1.0)
    with pytest.raises(LabkitError):
        RMRACParams(Ts=200.0)
