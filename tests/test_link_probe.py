"""Issue 21, "Done means" 3 on a small seeded subset of the link probe
(labkit.benchmarks.link_probe): 0 silent wrong runs, 0 index errors, 0 internal errors; and
the probe sees a hole when one is planted (so its zeros mean something)."""

from __future__ import annotations

import pytest

from labkit import device as D
from labkit.benchmarks import link_probe as LP
from labkit.virtual.firmware import VirtualFirmware

#: sessions of the subset: every kind and controller type drawn (checked below)
N = 60


@pytest.fixture(scope="module")
def subset():
    return LP.probe(N, seed=LP.SEED)


def test_no_silent_wrong_run_no_index_error_no_internal_error(subset):
    res = subset
    assert res.sessions == N
    assert res.silent_wrong == 0, res.cases
    assert res.index_errors == 0 and res.index_error_sessions == 0, res.cases
    assert res.internal_errors == 0 and res.hangs == 0, res.cases
    assert res.misnamed_faults == 0, res.cases          # a fault mid-run is a fault
    assert res.completed + res.clear_errors == N
    # the faults were there: bits flipped, samples compared, most sessions completed
    assert res.bits_flipped >= 50 and res.samples_checked >= 20000
    assert res.completed >= N * 0.8


def test_the_subset_draws_every_kind_and_type():
    import numpy as np
    kinds, types = set(), set()
    for i in range(N):
        rng = np.random.default_rng([LP.SEED, i])
        kinds.add(LP.KINDS[int(rng.integers(len(LP.KINDS)))])
        types.add(LP.TYPES[int(rng.integers(len(LP.TYPES)))])
    assert kinds == set(LP.KINDS) and types == set(LP.TYPES)


def test_the_probe_counts_a_planted_index_shift(monkeypatch):
    """L1 as it was: samples re-based on the first frame received."""
    orig = D.Device._on_frame

    class Shifted:
        def __init__(self, f):
            self.__dict__.update(f.__dict__)
            self.k = f.k + 1
    monkeypatch.setattr(D.Device, "_on_frame", lambda self, f, rows: orig(self, Shifted(f),
                                                                          rows))
    res = LP.probe(3, seed=LP.SEED)
    assert res.index_error_sessions >= 2 and res.index_errors > 500


def test_the_probe_counts_a_planted_silent_wrong_run(monkeypatch):
    """A board that acknowledges REF but keeps the old reference: the run returns normally
    with the step never applied."""
    def deaf_ref(self, args):
        return "OK REF"
    monkeypatch.setattr(VirtualFirmware, "_COMMANDS",
                        {**VirtualFirmware._COMMANDS, "REF": deaf_ref})
    res = LP.probe(4, seed=LP.SEED)
    assert res.silent_wrong >= 3
    assert any("never reached the board" in c[-1] for c in res.cases)


def test_the_bench_rows():
    rows = {r["name"]: r for r in LP.run(sessions=3, seed=LP.SEED)}
    assert {"link_probe_sessions", "link_probe_clear_errors", "link_probe_silent_wrong",
            "link_probe_index_errors", "link_probe_internal_errors"} <= set(rows)
    assert rows["link_probe_sessions"]["value"] == 3
    assert all("detail" in r for r in rows.values())
