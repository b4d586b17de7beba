"""Chapter 7 benchmarks.

From the seeded self-consistency battery of :mod:`labkit.discrepancy.battery`:

- ``diagnose_case_s``: median wall time of one ``diagnose`` (5000 samples, the whole library,
  second-effect search included) over both tiers;
- ``diagnose_accuracy_tier1`` / ``diagnose_accuracy_tier2``: fraction of cases named right;
- ``diagnose_false_alarm_rate``: fraction of ``none`` cases (both tiers) given an effect;
- ``diagnose_gap_ratio_max``: largest gap_after / noise floor among correctly named cases.

From the independent physics battery of :mod:`labkit.discrepancy.independent` (hidden effects
produced by the virtual benches and by mechanisms integrated on a finer grid, never by the
fitting code), three cases per combination:

- ``diagnose_accuracy_independent``: exact nominal model (every single effect, ``none``, the
  motor, thermal and circuit benches, the Arduino ADC);
- ``diagnose_accuracy_independent_off``: nominal off by up to 7 % in gain, 10 % in time scale;
- ``diagnose_accuracy_two_effects``: an input effect with an output or dynamics one (the
  named effects must be exactly the pair);
- ``diagnose_accuracy_jitter``: serial-log time bases (+/-3 % jitter, 1 % missing samples);
- ``diagnose_false_alarm_independent``: ``none`` cases of those batteries given an effect;
- ``diagnose_accuracy_new_effects``: the effects real benches add (issue 20: ``gain_curve``,
  ``periodic``, ``drift``, ``commutator_ripple``) from generic physics and from the benches (a
  heater whose losses rise with temperature, mains hum on the circuit bench, the room
  drifting under the thermal bench, the motor bench's tachometer ripple);
- ``diagnose_outside_honest``: share of records whose mechanism is outside the library (a
  gain drifting over the record, an unmodelled resonance, an unmodelled zero) *not* reported
  as fully explained, with at most two effects named;
- ``diagnose_internal_errors``: internal errors (exit 1) over the property records of
  :mod:`labkit.discrepancy.stress` (pairs of effects x quantised x jittered x edges) and every
  real record of data/real;
- ``diagnose_cost_ratio_600k``: CPU time of ``diagnose`` on a 600,000-sample record (ten
  minutes at 1 kHz) over that on a 5,000-sample one, same generator, same run.

The confusion matrices and misses go in the ``detail`` key of the accuracy rows (and on
stderr).
"""

from __future__ import annotations

import statistics
import sys
import time

from labkit.discrepancy import diagnose
from labkit.discrepancy.battery import battery, confusion, format_confusion
from labkit.discrepancy.independent import correct, long_record, physics_battery


def _self_battery(seed: int):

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


_NAMES = {"exact": "diagnose_accuracy_independent",
          "off": "diagnose_accuracy_independent_off",
          "two": "diagnose_accuracy_two_effects",
          "jitter": "diagnose_accuracy_jitter"}


def _independent(seed: int, per: int):

    nones = []
    for kind, name in _NAMES.items():
        good, misses = 0, []
        cases = physics_battery(kind, seed=seed, per=per)
        for case in cases:
            d = diagnose(case.model, case.t, case.u, case.y)
            ok = correct(case, d)
            good += ok
            if not ok:
                misses.append(f"{case.name} -> {'+'.join(d.effects) or 'none'}")
            if not case.truth:
                nones.append(d.effect != "none")
        detail = f"{good} of {len(cases)} cases (seed {seed}, {per} per combination)" + (
            "; misses: " + "; ".join(misses) if misses else "")
        print(f"{name}: {detail}", file=sys.stderr)
        yield {"name": name, "value": round(good / len(cases), 4), "unit": "fraction",
               "detail": detail}
    yield {"name": "diagnose_false_alarm_independent",
           "value": round(sum(nones) / len(nones), 4), "unit": "fraction",
           "detail": f"{sum(nones)} of {len(nones)} 'none' cases of the independent batteries"}


def _realworld(seed: int, per: int, stress_count: int):
    from labkit.discrepancy import DiscrepancyError, cases, stress

    cases_new = physics_battery("new", seed=seed, per=per)
    good, misses = 0, []
    for case in cases_new:
        d = diagnose(case.model, case.t, case.u, case.y)
        ok = correct(case, d)
        good += ok
        if not ok:
            misses.append(f"{case.name} -> {'+'.join(d.effects) or 'none'}")
    detail = f"{good} of {len(cases_new)} cases (seed {seed}, {per} per kind)" + (
        "; misses: " + "; ".join(misses) if misses else "")
    print(f"diagnose_accuracy_new_effects: {detail}", file=sys.stderr)
    yield {"name": "diagnose_accuracy_new_effects", "value": round(good / len(cases_new), 4),
           "unit": "fraction", "detail": detail}
    outside = physics_battery("outside", seed=seed, per=per)
    honest, verdicts = 0, []
    for case in outside:
        d = diagnose(case.model, case.t, case.u, case.y)
        ok = d.explained != "fully" and len(d.effects) <= 2
        honest += ok
        verdicts.append(f"{case.name}: {d.explained} ({'+'.join(d.effects) or 'none'})")
    detail = f"{honest} of {len(outside)} not fully explained with <= 2 effects; " + \
        "; ".join(verdicts)
    print(f"diagnose_outside_honest: {detail}", file=sys.stderr)
    yield {"name": "diagnose_outside_honest", "value": round(honest / len(outside), 4),
           "unit": "fraction", "detail": detail}
    internal, total, refused = [], 0, 0
    for case in stress.stress_cases(seed, count=stress_count):
        r = stress.run_case(case)
        total += 1
        refused += r.startswith("refused")
        if r.startswith("internal"):
            internal.append(f"{case.name}: {r}")
    for name, model, rec in cases.real_records():
        total += 1
        if model is None:
            refused += 1
            continue
        try:
            diagnose(model, rec)
        except DiscrepancyError:
            refused += 1
        except Exception as exc:  # noqa: BLE001 - what the figure counts
            internal.append(f"{name}: {type(exc).__name__}: {exc}")
    yield {"name": "diagnose_internal_errors", "value": len(internal), "unit": "count",
           "detail": f"{total} records ({stress_count} property records, the rest real), "
                     f"{refused} refused with a clear error" + (
                         "; " + "; ".join(internal) if internal else "")}


def _cost_ratio():

    out = {}
    for n in (5000, 600_000):
        c = long_record(n)
        t0 = time.process_time()
        d = diagnose(c.model, c.t, c.u, c.y)
        out[n] = (time.process_time() - t0, d)
    (ts, ds), (tl, dl) = out[5000], out[600_000]
    yield {"name": "diagnose_cost_ratio_600k", "value": round(tl / ts, 3), "unit": "x",
           "detail": f"CPU {tl:.2f} s on 600,000 samples vs {ts:.2f} s on 5,000 (named "
                     f"{dl.effect} / {ds.effect}); {dl.data_reduction.get('text', '')}"}


def run(seed: int = 7, independent_seed: int = 11, per: int = 3, stress_count: int = 120):
    yield from _self_battery(seed)
    yield from _independent(independent_seed, per)
    yield from _realworld(independent_seed, per, stress_count)
    yield from _cost_ratio()
