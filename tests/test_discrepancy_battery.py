"""The seeded battery of hidden effects (issue 6, "done means"), both tiers in one module.

Tier 1: the exact nominal model; tier 2: the nominal off by up to +/-7 % in gain and +/-10 %
in time scale. Accuracy >= 95 % (tier 1) and >= 90 % (tier 2), false alarms on ``none``
<= 5 %, and for correctly named cases the gap after within 1.5x of the noise floor (the RMS the
true noise-free output leaves).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from labkit.discrepancy import diagnose
from labkit.discrepancy.battery import EFFECT_NAMES  # the battery's effects (the new ones: independent)
from labkit.discrepancy.battery import battery, confusion, format_confusion


@pytest.fixture(scope="module")
def results():
    out = {}
    for tier in (1, 2):
        rows = []
        for case in battery(tier):
            t0 = time.perf_counter()
            d = diagnose(case.model, case.t, case.u, case.y)
            rows.append((case, d, time.perf_counter() - t0))
        out[tier] = rows
    return out


def test_battery_covers_the_issue(results):
    for tier, rows in results.items():
        cases = [c for c, _, _ in rows]
        names = {c.effect for c in cases}
        expected = set(EFFECT_NAMES) - ({"gain_error"} if tier == 2 else set())
        assert names == expected
        assert len(cases) >= 60
        assert {c.order for c in cases} == {1, 2, 3}
        assert {c.input_kind for c in cases} == {"steps", "prbs", "ramps"}
        rel = [c.noise_rel for c in cases]
        assert 0.002 <= min(rel) and max(rel) <= 0.008
        signs = np.concatenate([np.sign(np.diff(c.u)) for c in cases if c.input_kind == "steps"])
        assert (signs > 0).any() and (signs < 0).any()
        # every effect (and none) meets every input kind and every plant order in each tier
        for e in expected:
            mine = [c for c in cases if c.effect == e]
            assert {c.input_kind for c in mine} == {"steps", "prbs", "ramps"}, e
            assert {c.order for c in mine} == {1, 2, 3}, e
        # steps of several amplitudes on both sides of the operating point
        for c in cases:
            if c.input_kind == "steps":
                levels = np.unique(c.u) - c.model.u0
                assert (levels > 0).any() and (levels < 0).any(), c.name
                jumps = np.abs(np.diff(c.u))
                jumps = jumps[jumps > 0]
                assert jumps.max() > 2.0 * jumps.min(), c.name


@pytest.mark.parametrize("tier,minimum", [(1, 0.95), (2, 0.90)])
def test_accuracy(results, tier, minimum):
    rows = results[tier]
    pairs = [(c.effect, d.effect) for c, d, _ in rows]
    acc = np.mean([a == b for a, b in pairs])
    names, m = confusion(pairs)
    print(f"\ntier {tier}: accuracy {acc:.3f}\n" + format_confusion(names, m))
    assert acc >= minimum


def test_false_alarms_on_none(results):
    nones = [d for rows in results.values() for c, d, _ in rows if c.effect == "none"]
    assert len(nones) >= 20
    assert np.mean([d.effect != "none" for d in nones]) <= 0.05
    # and a right model is called right (not "a gap nothing explains")
    assert all(d.model_right for d in nones if d.effect == "none")


def test_gap_after_within_noise_floor_when_named(results):
    ratios = [d.gap_after / c.noise_floor for rows in results.values()
              for c, d, _ in rows if d.effect == c.effect]
    assert max(ratios) <= 1.5, sorted(ratios)[-5:]


def test_gap_shrinks_where_an_effect_is_hidden(results):
    for rows in results.values():
        for c, d, _ in rows:
            if c.effect != "none" and d.effect == c.effect:
                assert d.gap_after < d.gap_before


def test_time_per_case(results):
    times = [el for rows in results.values() for _, _, el in rows]
    assert np.median(times) < 2.0
