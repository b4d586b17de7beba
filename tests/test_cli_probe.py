"""Issue 21, "Done means" 3, the file side: a small seeded subset of the CLI probe
(labkit.benchmarks.cli_probe) gives 0 exit-1 results for user input, and the probe counts
an exit 1 when one is planted (so its zero means something)."""

from __future__ import annotations

from labkit.benchmarks import cli_probe as CP
from labkit.commands import metrics

N = 42                                 # six rounds of the seven families


def test_no_exit_1_for_malformed_inputs():
    res = CP.probe(N, seed=CP.SEED)
    assert res["cases"] == N and res["exit1"] == 0, res["failures"]
    assert set(res["by_family"]) == set(CP.FAMILIES)
    assert all(v == N // len(CP.FAMILIES) for v in res["by_family"].values())
    assert res["exit2"] >= N // 3 and res["exit0"] >= 5     # refusals and answers both seen


def test_the_probe_counts_a_planted_internal_error(monkeypatch):
    def broken(args):
        raise ZeroDivisionError("planted")
    monkeypatch.setattr(metrics, "run", broken)
    res = CP.probe(14, seed=CP.SEED)
    assert res["exit1"] >= 2
    assert any("planted" in f[2][0] for f in res["failures"])
