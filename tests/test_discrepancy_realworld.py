"""Chapter 7 in the real world (issue 20): no internal errors, the effects real benches have,
a readable verdict, parsimony, and the stages of ``diagnose`` one by one."""

from __future__ import annotations

import math

import numpy as np
import pytest

from labkit.discrepancy import (AugmentedModel, DiscrepancyError, NominalModel, cases, diagnose,
                                independent, stress)
from labkit.discrepancy import workflow as wf
from labkit.discrepancy.effects import (angle, output_columns, output_disturbance,
                                        output_params, periodic_starts, ripple_starts)
from labkit.discrepancy.independent import correct, physics_battery


# ------------------------------------------------------------------ 1. no internal errors
def test_inside_bounds_does_no_arithmetic_on_infinite_bounds():
    lo = np.array([-np.inf, 0.0, -1.0, 2.0])
    hi = np.array([np.inf, np.inf, 1.0, 2.0])
    z = wf.inside_bounds(np.array([5.0, -3.0, np.nan, 7.0]), lo, hi)
    assert np.all(np.isfinite(z))
    assert z[0] == 5.0 and 0.0 < z[1] < 1e-9 and -1.0 < z[2] < 1.0 and z[3] == 2.0


def test_property_no_internal_error_over_pairs_quantised_jittered_edges():
    """A seeded sample of every pair of effects x quantised or not x jittered or not x
    parameters at their edges (plus an unknown output offset and gain): each record is
    answered or refused (DiscrepancyError), never an internal error. The benchmark runs more
    (``diagnose_internal_errors``)."""
    results = [(c.name, stress.run_case(c)) for c in stress.stress_cases(seed=2020, count=14)]
    internal = [(n, r) for n, r in results if r.startswith("internal")]
    assert internal == []
    names = " ".join(n for n, _ in results)
    assert "-q" in names and "-jit" in names and "-edge" in names


def test_quantised_output_with_offset_and_gain_error_candidates():
    """The class of the real-log internal errors: a quantised output (0.1 degC steps) fitted
    with offset and gain_error among the candidates (unbounded coefficients)."""
    rng = np.random.default_rng(7)
    t = np.arange(1500) * 1.0
    u = np.repeat([0.0, 40.0, 10.0, 70.0, 30.0], 300)
    m = NominalModel([0.6], [150.0, 1.0], y0=21.0)
    y = AugmentedModel(m, gain=1.4, effects={"offset": {"offset": 0.7}}).simulate(t, u)
    y = 0.1 * np.round((y + 0.03 * rng.standard_normal(t.size)) / 0.1)
    d = diagnose(m, t, u, y, candidates=("offset", "gain_error", "quantization"))
    assert {"offset", "gain_error"} & set(d.effects)
    assert all(math.isfinite(v) for v in d.params.values())


def test_every_real_record_is_answered_or_refused():
    recs = cases.real_records()
    assert len(recs) >= 15
    for name, model, rec in recs:
        if model is None:
            continue
        try:
            d = diagnose(model, rec)
        except DiscrepancyError:
            continue
        assert d.explained in ("fully", "partly", "no"), name
        assert len(d.effects) <= 3, name


# ------------------------------------------------------------------ 2. the new effects
def test_output_columns_and_params_round_trip():
    t = np.arange(200) * 0.001
    labels, X = output_columns(("offset", "drift", "periodic"), t, {"periodic": {"frequency": 50.0}})
    assert labels[:2] == ["offset", "drift"] and X.shape == (200, 8)
    p = output_params(labels, [0.5, 2.0, 1.0, 0.0, 0.0, 0.3, 0.0, 0.0], t,
                      {"periodic": {"frequency": 50.0}})
    assert p["offset"]["offset"] == 0.5 and p["drift"]["rate"] == 2.0
    assert p["periodic"]["amplitude1"] == pytest.approx(1.0)
    assert p["periodic"]["amplitude2"] == pytest.approx(0.3)


def test_periodic_starts_find_the_hum():
    rng = np.random.default_rng(1)
    t = np.arange(4000) * 1e-4
    r = 0.01 * np.sin(2 * np.pi * 60.0 * t + 0.3) + 0.01 * rng.standard_normal(t.size)
    f = periodic_starts(r, 1e-4, float(t[-1]))
    assert abs(f[0] - 60.0) < 2.0


@pytest.fixture(scope="module")
def new_effects():
    return [(c, diagnose(c.model, c.t, c.u, c.y)) for c in physics_battery("new", seed=23)]


def test_new_effects_are_named_on_the_independent_battery(new_effects):
    """Fresh seed (the benchmark uses 11): the generic physics and the benches (heater with
    losses, mains hum on the circuit bench, the room drifting under the thermal bench)."""
    assert {c.effect for c, _ in new_effects} == set(independent.NEW_EFFECTS)
    assert {"heater with losses", "circuit bench with mains hum",
            "thermal bench with ambient drift",
            "motor bench with commutator ripple"} <= {c.source for c, _ in new_effects}
    good = [correct(c, d) for c, d in new_effects]
    assert np.mean(good) >= 0.95, [(c.name, d.effects) for c, d in new_effects]
    hum = [d for c, d in new_effects if c.source == "circuit bench with mains hum"][0]
    assert hum.params["frequency"] in (pytest.approx(50.0, abs=0.5), pytest.approx(60.0, abs=0.5))


# ------------------------------------------------------------------ the commutator ripple
def _speeds(n=3000, dt=1e-3):
    t = np.arange(n) * dt
    s = np.repeat([0.0, 2.0, -3.0, 5.0, 1.0, -1.5], n // 6)
    return t, s


def test_commutator_ripple_regressors_and_parameters_round_trip():
    """The two regressors (the output times the sine and cosine of its angle), their fitted
    coefficients on a unit-gain response, and the physical parameters on the output
    ``g s`` give back the same ripple: amplitude and cycles per unit x s of the output."""
    t, s = _speeds()
    labels, X = output_columns(("offset", "commutator_ripple"), t,
                               {"commutator_ripple": {"cycles_unit_gain": 25.0}}, s)
    assert labels == ["offset", "rsin", "rcos"] and X.shape == (t.size, 3)
    g = 1.25
    p = output_params(labels, [0.1, 0.03, -0.04], t,
                      {"commutator_ripple": {"cycles_unit_gain": 25.0}}, gain=g)
    r = p["commutator_ripple"]
    assert r["amplitude"] == pytest.approx(0.05 / g) and r["cycles_per_unit"] == pytest.approx(20.0)
    np.testing.assert_allclose(output_disturbance(t, {"commutator_ripple": r}, g * s),
                               X[:, 1:] @ [0.03, -0.04], atol=1e-12)
    with pytest.raises(ValueError, match="output deviation"):
        output_columns(("commutator_ripple",), t, {"commutator_ripple": {"cycles_unit_gain": 1.0}})


def test_ripple_starts_find_the_rate_whatever_the_speed():
    """Order analysis: a ripple at 25 cycles per volt-second is a line over the angle, while
    its frequency in time moves with every speed (and reverses with it)."""
    rng = np.random.default_rng(4)
    t, s = _speeds()
    r = 0.04 * s * np.sin(2 * np.pi * 25.0 * angle(s, t) + 0.7) + 0.02 * rng.standard_normal(t.size)
    c = ripple_starts(r, s, t, 0.1, 100.0)
    assert c and c[0] == pytest.approx(25.0, rel=2e-3)
    assert ripple_starts(r, np.zeros_like(s), t, 0.1, 100.0) == []   # no motion, no angle


def _ripple_cases(seeds, n=2000):
    out = []
    for seed in seeds:
        out += [independent.physics_case(seed, ("commutator_ripple",), i, n=n) for i in range(3)]
        out.append(independent.physics_case(seed, ("commutator_ripple",), 1, jitter=True, n=n))
        out.append(independent.physics_case(seed, ("commutator_ripple",), 2, off=True, n=n))
        out += [independent.tach_ripple_case(seed + i) for i in range(2)]
    return out


def test_commutator_ripple_is_named_on_fresh_seeds():
    """Fresh seeds (the benchmark uses 11): generic physics (exact, a serial log's time
    base, a nominal up to 7 %/10 % off) and the motor bench's tachometer. At least 95 %
    named ``commutator_ripple``, never mistaken for a fixed-frequency ``periodic``; on the
    bench the rate is the tachometer's k / (2 pi Kt) and the amplitude its ``tach_ripple``."""
    cases = _ripple_cases((47, 53))
    got = [(c, diagnose(c.model, c.t, c.u, c.y)) for c in cases]
    good = [d.effect == "commutator_ripple" for _, d in got]
    assert np.mean(good) >= 0.95, [(c.name, d.effects) for c, d in got]
    assert not any("periodic" in d.effects for _, d in got)
    from labkit.virtual.motor import MotorParams
    kt = MotorParams().Kt
    for c, d in got:
        if c.source == "motor bench with commutator ripple":
            rng = np.random.default_rng([int(c.name.rsplit("-", 1)[1]), 12])
            rel, k = rng.uniform(0.02, 0.04), int(rng.choice([8, 12, 16]))
            assert d.params["cycles_per_unit"] == pytest.approx(k / (2 * np.pi * kt), rel=2e-3)
            assert d.params["amplitude"] == pytest.approx(rel, rel=0.15)
            assert "commutator ripple" in d.explanation


def test_no_ripple_on_records_without_it_and_hum_stays_periodic():
    """No false alarm on ``none`` (exact, jittered, nominal off); fixed-frequency hum (the
    circuit bench's mains, generic periodic disturbances) is ``periodic``, not a ripple."""
    for c in [independent.physics_case(61, (), i) for i in range(3)] + \
             [independent.physics_case(61, (), 0, jitter=True),
              independent.physics_case(61, (), 1, off=True)]:
        d = diagnose(c.model, c.t, c.u, c.y)
        assert "commutator_ripple" not in d.effects, (c.name, d.effects)
        assert d.effect == "none", (c.name, d.effects)
    for c in [independent.hum_case(61), independent.hum_case(67),
              independent.physics_case(61, ("periodic",), 0),
              independent.physics_case(61, ("periodic",), 1)]:
        d = diagnose(c.model, c.t, c.u, c.y)
        assert d.effect == "periodic", (c.name, d.effects)
        assert "commutator_ripple" not in set(d.effects) | set(d.indistinguishable)


def test_ripple_and_hum_are_told_apart_by_several_levels():
    """Tied, a ripple and a hum ask for a staircase (the ripple moves with the level)."""
    from labkit.discrepancy.experiment import _needs

    assert _needs({"periodic", "commutator_ripple"}) == ["amplitudes"]


def test_property_no_internal_error_with_the_ripple():
    """Every pair of effects with ``commutator_ripple`` (quantised or not, jittered or not,
    parameters at their edges: a ripple as large as the output at the sampling rate)."""
    import itertools

    pairs = [p for p in itertools.combinations(stress.EFFECTS, 2) if "commutator_ripple" in p]
    assert len(pairs) == len(stress.EFFECTS) - 1
    results = [stress.run_case(stress.stress_case(5, p, quantised=i % 2 == 0,
                                                  jitter=i % 3 == 0, edge=i % 2 == 1))
               for i, p in enumerate(pairs)]
    assert [r for r in results if r.startswith("internal")] == []


# ------------------------------------------------------------------ 3, 4. verdict, parsimony
def test_outside_the_library_is_never_fully_explained():
    """Mechanisms deliberately left out of the library (a plant gain drifting over the
    record, an unmodelled resonance, an unmodelled zero), fresh seed: never "fully", and no
    more than two effects named."""
    for c in physics_battery("outside", seed=29):
        d = diagnose(c.model, c.t, c.u, c.y)
        assert d.explained != "fully", (c.name, d.effects)
        assert len(d.effects) <= 2, (c.name, d.effects)
        assert d.to_dict()["explained"] == d.explained
        # a gain that moves slowly is not a ripple (fewer than RIPPLE_MIN_CYCLES cycles)
        assert "commutator_ripple" not in d.effects, (c.name, d.effects)


@pytest.mark.parametrize("held,recal,white,coloured,named,want", [
    (1.0, 5.0, True, False, True, "fully"),
    (1.0, 5.0, False, True, True, "fully"),
    (1.0, 5.0, False, False, True, "partly"),
    (3.0, 5.0, True, False, True, "partly"),
    (4.5, 5.0, True, False, True, "no"),
    (3.0, 3.0, True, False, False, "no"),
])
def test_explained_verdict(held, recal, white, coloured, named, want):
    assert wf.explained_verdict(held, recal, 1.0, white, coloured, named) == want


# ------------------------------------------------------------------ 6. the stages
def _record(seed=3, effect=None):
    rng = np.random.default_rng(seed)
    t = np.arange(3000) * 0.01
    u = np.repeat([0.0, 1.0, -0.5, 2.0, 0.5, -1.5], 500)
    m = NominalModel([1.5], [0.4, 1.0], name="G")
    eff = {} if effect is None else effect
    y = AugmentedModel(m, effects=eff).simulate(t, u) + 0.005 * rng.standard_normal(t.size)
    return m, t, u, y


def test_stage_prepare_record_checks_and_splits():
    m, t, u, y = _record()
    rec = wf.prepare_record(m, t, u, y)
    assert rec.mask.sum() == pytest.approx(rec.mask.size / 2, rel=0.1)
    assert rec.reduction == {} and "quantization" not in rec.cands
    with pytest.raises(DiscrepancyError, match="out of scale"):
        wf.prepare_record(NominalModel([1e15], [1e-15, 1.0]), t, u, y)
    with pytest.raises(DiscrepancyError, match="unknown candidate"):
        wf.prepare_record(m, t, u, y, candidates=("friction",))


def test_stages_noise_candidates_selection_refit_report():
    m, t, u, y = _record(effect={"transport_delay": {"delay": 0.12}})
    rec = wf.prepare_record(m, t, u, y)
    noise = wf.noise_stage(rec)
    assert noise["floor"] == pytest.approx(0.005, rel=0.2)
    cand = wf.fit_candidates(rec, noise["floor"])
    assert cand.ranking[0]["effect"] in ("transport_delay", "extra_pole", "rate_limit")
    sel = wf.select_effects(rec, cand)
    assert "transport_delay" in sel.chosen.effects or "transport_delay" in sel.ties
    chosen, linear = wf.refit_linear_part(rec, cand, sel.chosen)
    assert "applied" in linear
    d = wf.build_report(rec, noise, cand, sel, chosen, linear, 0.0)
    assert d.explained == "fully" and d.gap_after < 1.3 * 0.005
    js = d.to_dict()
    assert js["effect"] == d.headline and js["leading"] == d.effect


def test_a_tie_has_no_headline_and_the_text_says_undecided():
    c = independent.single_step_third_order()
    d = diagnose(c.model, c.t, c.u, c.y)
    assert d.indistinguishable
    assert d.headline is None and d.to_dict()["effect"] is None
    assert d.undecided[0] == d.effect and set(d.undecided) == {d.effect, *d.indistinguishable}
    assert "Verdict: undecided between" in d.explanation
