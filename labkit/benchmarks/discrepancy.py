"""Chapter 7 benchmarks, from the seeded battery of :mod:`labkit.discrepancy.battery`:

- ``diagnose_case_s``: median wall time of one ``diagnose`` (5000 samples, the whole library,
  second-effect search included) over both tiers;
- ``diagnose_accuracy_tier1`` / ``diagnose_accuracy_tier2``: fraction of cases named right;
- ``diagnose_false_alarm_rate``: fraction of ``none`` cases (both tiers) given an effect;
- ``diagnose_gap_ratio_max``: largest gap_after / noise floor among correctly named cases.

The confusion matrices go in the ``detail`` key of the accuracy rows (and on stderr).
"""

from __future__ import annotations

import statistics
import sys
import time


def run(seed: int = 7):
    from labkit.discrepancy import diagnose
    from labkit.discrepancy.battery import battery, confusion, format_confusion

    times, nones, ratios, rows = [], [], [], []
    for tier in (1, 2):
        pairs = []
        for case in battery(tier, seed=seed):
            t0 = time.perf_counter()
            d = diagnose(case.model, case.t, case.u, case.y)
            times.append(time.perf_counter() - t0)
            pairs.append((case.effect, d.effect))
            if case.effect == "none":
                nones.append(d.effect != "none")
            elif d.effect == case.effect:
                ratios.append(d.gap_after / case.noise_floor)
        names, m = confusion(pairs)
        table = format_confusion(names, m)
        print(f"diagnose battery, tier {tier} (seed {seed}):\n{table}", file=sys.stderr)
        acc = sum(a == b for a, b in pairs) / len(pairs)
        rows.append({"name": f"diagnose_accuracy_tier{tier}", "value": round(acc, 4),
                     "unit": "fraction", "detail": f"{len(pairs)} cases\n{table}"})
    yield {"name": "diagnose_case_s", "value": round(statistics.median(times), 4), "unit": "s",
           "detail": f"median of {len(times)} cases of 5000 samples, max {max(times):.3f} s"}
    yield from rows
    yield {"name": "diagnose_false_alarm_rate", "value": round(sum(nones) / len(nones), 4),
           "unit": "fraction", "detail": f"{sum(nones)} of {len(nones)} 'none' cases"}
    yield {"name": "diagnose_gap_ratio_max", "value": round(max(ratios), 4), "unit": "x",
           "detail": "gap_after / noise floor, correctly named cases"}
