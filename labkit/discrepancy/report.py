"""The report of a diagnosis: where the gap is (``localise``), what it means in plain words
with numbers (``explain``), and the figure (``plot_diagnosis``)."""

from __future__ import annotations

import math

import numpy as np

from labkit.discrepancy.effects import Scales
from labkit.i18n import _


def _moving_rms(r: np.ndarray, w: int) -> np.ndarray:
    k = np.ones(w) / w
    return np.sqrt(np.convolve(r * r, k, mode="same"))


def _input_events(u: np.ndarray, sc: Scales):
    """Indices of input changes (steps, or the starts of ramps) and whether each reverses the
    direction of the previous change."""
    du = np.diff(u)
    thr = 0.02 * sc.u_range
    big = np.flatnonzero(np.abs(du) > thr) + 1
    moving = np.abs(du) > 1e-12 * sc.u_range
    starts = np.flatnonzero(moving[1:] & ~moving[:-1]) + 2 if du.size > 1 else np.array([], int)
    if moving.size and moving[0]:
        starts = np.concatenate(([1], starts))
    first = [0] if abs(u[0] - sc.u0) > thr else []     # the record starts with a step
    idx = np.unique(np.concatenate((first, big, starts))).astype(int)
    if idx.size:   # merge events closer than 2 samples
        keep = np.concatenate(([True], np.diff(idx) > 2))
        idx = idx[keep]
    signs = np.sign(du[np.clip(idx - 1, 0, du.size - 1)]) if du.size else np.zeros(idx.size)
    if first:
        signs[0] = np.sign(u[0] - sc.u0)
    rev = np.zeros(idx.size, bool)
    if idx.size > 1:
        rev[1:] = signs[1:] * signs[:-1] < 0
    return idx, rev


def _level_gains(u, y, yhat, sc: Scales) -> list[str]:
    """Compare, where the model has settled, the measured deviation from the model's final
    value at small and at large inputs (a dead zone shrinks the small ones, saturation the
    large ones)."""
    y0 = yhat[0] if abs(u[0] - sc.u0) <= 0.02 * sc.u_range else None
    if y0 is None:
        return []
    settled = np.abs(np.gradient(yhat)) * (sc.tau / sc.dt) < 0.01 * sc.y_range
    m = yhat - y0
    v = np.abs(u - sc.u0)
    big = settled & (np.abs(m) > 0.05 * sc.y_range)
    if big.sum() < 20:
        return []
    lo_cut, hi_cut = np.quantile(v[big], [1 / 3, 2 / 3])
    out = []
    ratios = []
    for sel in (big & (v <= lo_cut), big & (v >= hi_cut)):
        if sel.sum() < 10:
            return []
        ratios.append(float(np.sum((y[sel] - y0) * m[sel]) / np.sum(m[sel] ** 2)))
    if abs(ratios[0] - ratios[1]) > 0.05:
        out.append(_(
                "where the model has settled, the output reaches {value0:.0f} % of the model's "
                "value at small inputs and {value1:.0f} % at large inputs").format(
                value0=100 * ratios[0], value1=100 * ratios[1]))
    return out


def _worst_events(t, u, r, events, settle: int, k: int = 3) -> list[str]:
    """'t = 0.42 s (1 -> 1.5)' for the (at most k) input changes followed by the largest
    RMS residual, when a few stand out from a long list."""
    if events.size < 2:
        return []
    n = u.size
    rms = np.array([np.sqrt(np.mean(r[e:min(e + settle, n)] ** 2)) for e in events])
    order = np.argsort(rms)[::-1][:k]
    if events.size > k and rms[order[-1]] < 1.2 * np.median(rms):
        return []                    # nothing stands out
    out = []
    for i in sorted(order):
        e = int(events[i])
        before = u[max(e - 1, 0)] if e > 0 else u[0]
        after = u[min(e + max(settle // 10, 1), n - 1)]
        out.append(f"t = {t[e]:.4g} s ({before:.3g} -> {after:.3g})")
    return out


def localise(t, u, y, yhat, sigma: float, sc: Scales) -> dict:
    """Where the residual ``y - yhat`` of the re-calibrated nominal exceeds twice the noise
    floor: regions, and plain sentences about them (after which input changes, transient or
    steady state, small or large inputs, after reversals, lag or lead)."""
    n = y.size
    r = y - yhat
    w = int(min(max(round(0.3 * sc.tau / sc.dt), 3), max(3, n // 20)))
    lrms = _moving_rms(r, w)
    thr = 2.0 * max(sigma, 1e-12 * sc.y_range)
    flag = lrms > thr
    # runs of flagged samples, merging gaps shorter than the window
    regions = []
    i = 0
    while i < n:
        if not flag[i]:
            i += 1
            continue
        j = i
        while j < n and (flag[j] or (j + w < n and flag[j:j + w].any())):
            j += 1
        if j - i >= w:
            regions.append((i, j))
        i = j + 1
    events, rev = _input_events(u, sc)
    settle = max(int(round(3.0 * sc.tau / sc.dt)), 1)
    dyh = np.gradient(yhat)
    out = []
    trans_samples = 0
    ev_hit = np.zeros(events.size, bool)
    for a, b in regions:
        seg = slice(a, b)
        prior = events[events <= b]
        in_trans = np.zeros(b - a, bool)
        for e in events[(events <= b) & (events + settle >= a)]:
            lo, hi = max(e, a), min(e + settle, b)
            in_trans[lo - a:hi - a] = True
        for k, e in enumerate(events):
            if a - w <= e <= b and np.any(flag[e:min(e + settle, n)]):
                ev_hit[k] = True
        trans_samples += int(in_trans.sum())
        rr = r[seg]
        level = float(np.mean(np.abs(u[seg] - sc.u0)) / sc.u_amp)
        kind = "transient" if in_trans.mean() > 0.5 else "steady state"
        out.append({"t_start": float(t[a]), "t_end": float(t[min(b, n - 1)]),
                    "rms": float(np.sqrt(np.mean(rr ** 2))), "kind": kind,
                    "mean_residual": float(np.mean(rr)), "input_level": level,
                    "after_event": bool(prior.size)})
    flagged = int(flag.sum())
    sentences = []
    if not regions:
        sentences.append(
            _(
                    "the residual of the re-calibrated model stays within twice the noise floor "
                    "({thr_2:.3g}) everywhere").format(thr_2=thr / 2))
    else:
        sentences.append(
            _(
                    "the residual exceeds twice the noise floor ({thr_2:.3g}) during {value1:.0f} "
                    "% of the record, in {len_regions} region(s)").format(
                    thr_2=thr / 2, value1=100.0 * flagged / n, len_regions=len(regions)))
        if events.size:
            sentences.append(_(
                    "{int_ev_hit_sum} of {events_size} input changes are followed by a gap").format(
                    int_ev_hit_sum=int(ev_hit.sum()), events_size=events.size))
            top = _worst_events(t, u, r, events, settle)
            if top:
                sentences.append(_("the largest after the change(s) at ") + ", ".join(top))
            nrev = int(rev.sum())
            if nrev:
                sentences.append(_(
                        "{int_ev_hit_rev_sum} of the {nrev} reversals of the input direction are "
                        "followed by a gap").format(
                        int_ev_hit_rev_sum=int((ev_hit & rev).sum()), nrev=nrev))
        frac_t = trans_samples / max(sum(b - a for a, b in regions), 1)
        if frac_t > 0.6:
            text = (_(
                    "the gap sits at the start of transients ({value0:.0f} % of the flagged time "
                    "within 3 time constants of an input change)").format(value0=100 * frac_t))
            # lag/lead only when the residual looks like the model's own motion (timing)
            sel = np.zeros(n, bool)
            for a, b in regions:
                sel[a:b] = True
            rr, dd = r[sel], dyh[sel]
            den = float(np.sqrt(np.sum(rr ** 2) * np.sum(dd ** 2)))
            corr = float(np.sum(-rr * dd)) / den if den > 0 else 0.0
            if abs(corr) > 0.5:
                text += (_("; there the output lags the model") if corr > 0 else
                         _("; there the output runs ahead of the model"))
            sentences.append(text)
        elif frac_t < 0.4:
            m = float(np.mean([reg["mean_residual"] for reg in out]))
            sentences.append(_(
                    "the gap sits in steady state, where the output is {above_if_m_0_else_below} "
                    "the model on average").format(
                    above_if_m_0_else_below=_('above') if m > 0 else _('below')))
        sentences += _level_gains(u, y, yhat, sc)
    return {"regions": out, "sentences": sentences, "window_s": w * sc.dt,
            "threshold": thr, "flag": flag}


def _fmt_params(effect: str, p: dict, units: dict) -> str:
    uu, yu = units.get("u", ""), units.get("y", "")
    uu = f" {uu}" if uu else ""
    yu = f" {yu}" if yu else ""
    if effect == "dead_zone":
        return _(
                "a dead zone of +/-{p_width:.4g}{uu} around u0").format(p_width=p['width'], uu=uu)
    if effect == "saturation":
        sides = [f"{p[key]:.4g}{uu} ({side})" for key, side in (("lower", _("lower")),
                                                                 ("upper", _("upper")))
                 if math.isfinite(p[key])]
        return _("input saturation at ") + (_(" and ").join(sides) or _("no reachable limit"))
    if effect == "backlash":
        return _("a backlash (play) of {width:.4g}{uu}").format(width=p["width"], uu=uu)
    if effect == "rate_limit":
        return _("an input rate limit of {p_rate:.4g}{uu}/s").format(p_rate=p['rate'], uu=uu)
    if effect == "transport_delay":
        return _("a transport delay of {delay}").format(delay=_fmt_time(p["delay"]))
    if effect == "extra_pole":
        return _(
                "a first-order lag of {fmt_time_p_tau} in series").format(
                fmt_time_p_tau=_fmt_time(p['tau']))
    if effect == "quantization":
        return _(
                "output quantisation in steps of {p_step:.4g}{yu}").format(p_step=p['step'], yu=yu)
    if effect == "offset":
        return _("an output offset of {offset:+.4g}{yu}").format(offset=p["offset"], yu=yu)
    if effect == "gain_error":
        return _(
                "a gain {value0:+.1f} % off the nominal").format(
                value0=100 * (p['gain_factor'] - 1))
    if effect == "gain_curve":
        return (_(
                "a gain that depends on the operating point (v/(1 + "
                "{p_k:.3g}|v|{uu_and_uu_strip}): the incremental gain at the largest input is "
                "{value2:.0f} % of the small-signal gain)").format(
                p_k=p['k'], uu_and_uu_strip=uu and '/' + uu.strip(), value2=100 * p['gain_at_max']))
    if effect == "periodic":
        return (_(
                "a periodic disturbance at {p_frequency:.4g} Hz (with its 2nd and 3rd harmonics), "
                "{p_rms:.3g}{yu} RMS").format(p_frequency=p['frequency'], p_rms=p['rms'], yu=yu))
    if effect == "commutator_ripple":
        return (_(
                "a commutator ripple of {value0:.3g} % of the output, {p_cycles_per_unit:.4g} "
                "cycles per{yu_or_unit} x s of the output (its frequency follows the output, as a "
                "tachometer's does the speed)").format(
                value0=100 * p['amplitude'], p_cycles_per_unit=p['cycles_per_unit'], yu_or_unit=yu or _(' unit')))
    if effect == "drift":
        return _(
                "an output drift of {p_rate:+.3g}{yu}/s ({p_total:+.3g}{yu} over the record)").format(
                p_rate=p['rate'], yu=yu, p_total=p['total'])
    return effect


def _fmt_time(s: float) -> str:
    if s < 1e-3:
        return f"{s * 1e6:.3g} us"
    if s < 1.0:
        return f"{s * 1e3:.3g} ms"
    return f"{s:.3g} s"


def symptom(effect: str, f: dict) -> str:
    """What the effect does to *this* record: only patterns the record contains (``f``:
    :func:`~labkit.discrepancy.workflow.record_features`)."""
    many = f.get("changes", 0) > 1
    every = _("every input change") if many else _("the input change")
    if effect == "rate_limit":
        if f.get("amplitudes"):
            return _SYMPTOM["rate_limit"]
        return (_(
                "the output leaves its level more slowly than the model after {every}, as if the "
                "input arrived as a ramp").format(every=every))
    if effect == "dead_zone" and not f.get("small_inputs"):
        return _("the output moves less than the model predicts, by a constant amount of input")
    if effect == "saturation" and not f.get("amplitudes"):
        return _("the output settles short of the model's level, as if the input were clipped")
    if effect == "backlash" and not f.get("reversals"):
        return _("the output waits before it follows the input")
    if effect == "transport_delay":
        return _("the output starts later than the model after {every}").format(every=every)
    if effect == "extra_pole":
        return (_(
                "the output lags the model at the start of {value0} and rounds its start").format(
                value0=_('every transient') if many else _('the transient')))
    return _SYMPTOM[effect]


_SYMPTOM = {
    "dead_zone": _("small inputs move the output less than the model predicts"),
    "saturation": _("the largest inputs move the output less than the model predicts"),
    "backlash": _("after each reversal of the input the output waits before it follows"),
    "rate_limit": _("the output follows large input changes more slowly than small ones"),
    "transport_delay": _("the output starts later than the model after every input change"),
    "extra_pole": _(
            "the output lags the model at the start of every transient and rounds its start"),
    "quantization": _("the output moves on a grid of levels the model does not have"),
    "offset": _("the output sits at a constant distance from the model"),
    "gain_error": _("the output is everywhere proportionally larger or smaller than the model"),
    "gain_curve": _(
            "the gain changes smoothly with the operating point: large input deviations move the "
            "output less (or more) than in proportion"),
    "periodic": _("a periodic ripple rides on the output, whatever the input does"),
    "drift": _("the output moves away from the model steadily over the record"),
    "commutator_ripple": _(
            "a ripple rides on the output whose frequency and amplitude grow with the output "
            "(faster and larger at high speed, none at rest)"),
}


def explain(d) -> str:
    """Plain-language summary of a :class:`~labkit.discrepancy.workflow.Diagnosis`."""
    yu = d.units.get("y", "")
    yu = f" {yu}" if yu else ""
    h = d.holdout
    rc = d.recalibration
    parts = []
    loc = "; ".join(d.localisation["sentences"])
    parts.append(_("Where: {loc}.").format(loc=loc))
    if d.time_base and not d.time_base_uniform:
        parts.append(_("Time base: {d_time_base}.").format(d_time_base=d.time_base))
    if d.data_reduction:
        parts.append(_(
                "Long record: {d_data_reduction_text}.").format(
                d_data_reduction_text=d.data_reduction['text']))
    noise = d.noise or {}
    if noise.get("coloured"):
        parts.append(_("Noise floor from {noise_method}.").format(noise_method=noise['method']))
    parts.append(
        _(
                "Re-calibration: gain x{rc_gain:.3f}, time scale x{rc_time_scale:.3f} (tolerance "
                "+/-{value2:.0f} % and +/-{value3:.0f} %).").format(
                rc_gain=rc['gain'], rc_time_scale=rc['time_scale'], value2=100 * rc['gain_tol'], value3=100 * rc['time_tol']))
    runner = [r for r in d.ranking if r["effect"] not in d.effects[:1]]
    if d.effect == "none" and not d.model_right:
        best = d.ranking[0]
        parts.append(
            _(
                    "Verdict: no effect of the library explains the gap. The re-calibrated "
                    "nominal model leaves {h_recalibrated:.3g}{yu} RMS on held-out data, "
                    "{value2:.1f}x the noise floor of {d_noise_floor:.3g}{yu}, and no candidate "
                    "removes a significant part of it (best: {best_effect}, score "
                    "{best_score:.2f}): the linear part itself is off (pole or zero locations, "
                    "damping), beyond a gain and a time scale; re-identify it rather than add an "
                    "effect. (Or the noise is not white: the floor is estimated from "
                    "sample-to-sample differences, which do not see slow noise or drift; if the "
                    "residual wanders without following the input changes, the model may be "
                    "right.)").format(
                    h_recalibrated=h['recalibrated'], yu=yu, value2=h['recalibrated'] / max(d.noise_floor, 1e-300), d_noise_floor=d.noise_floor, best_effect=best['effect'], best_score=best['score']))
        parts += _linear_sentences(d, yu)
        return " ".join(parts)
    if d.effect == "none":
        best = d.ranking[0]
        parts.append(
            _(
                    "Verdict: the model is right within the noise. The re-calibrated nominal "
                    "model leaves {h_recalibrated:.3g}{yu} RMS on held-out data against a noise "
                    "floor of {d_noise_floor:.3g}{yu}; the best candidate, {best_effect}, would "
                    "leave {best_gap_after:.3g}{yu} (score {best_score:.2f}, not significant). "
                    "Whole record: {d_gap_before:.3g}{yu} as given, {d_gap_after:.3g}{yu} "
                    "re-calibrated.").format(
                    h_recalibrated=h['recalibrated'], yu=yu, d_noise_floor=d.noise_floor, best_effect=best['effect'], best_gap_after=best['gap_after'], best_score=best['score'], d_gap_before=d.gap_before, d_gap_after=d.gap_after))
        return " ".join(parts)
    ratio = d.gap_before / d.gap_after if d.gap_after > 0 else math.inf
    ratio_h = h["recalibrated"] / h["augmented"] if h["augmented"] > 0 else math.inf
    win = d.ranking[[r["effect"] for r in d.ranking].index(d.effect)]
    what = _fmt_params(d.effect, d.params, d.units)
    if len(d.effects) > 1:        # the whole-record numbers are those of both effects
        e2 = d.effects[1]
        what += _(" (with {effect}, below)").format(
            effect=_fmt_params(e2, d.model.effects[e2], d.units))
    feats = d.record_features or {}
    if d.indistinguishable:
        ties = d.ties or {c: d.effect for c in d.indistinguishable}
        groups = {}
        for c, p in ties.items():
            groups.setdefault(p, []).append(c)
        tie = _("; nor ").join(_("{p} from {join_cs}").format(p=p, join_cs=', '.join(cs)) for p, cs in groups.items())
        n_ch = feats.get("changes", 0)
        parts.append(
            _(
                    "Tie: on held-out data this record ({n_ch} input change{s_if_n_ch_1_else}) "
                    "cannot tell {tie}: their gaps are within the noise of each other. What the "
                    "record shows: {shown_d_n_ch}; which mechanism does it is not decided. Next "
                    "experiment: {d_next_experiment}").format(
                    n_ch=n_ch, s_if_n_ch_1_else='s' if n_ch != 1 else '', tie=tie, shown_d_n_ch=_shown(d, n_ch), d_next_experiment=d.next_experiment))
    if d.indistinguishable:
        names = getattr(d, "undecided", None) or [d.effect, *d.indistinguishable]
        parts.append(_(
                "Verdict: undecided between {and_names} (the leading candidate's numbers follow).").format(
                and_names=_and(names)))
    parts.append(
        _(
                "{value0} ({d_effect}{value2}): {symptom_d_effect_feats}. Adding {what} cuts the "
                "RMS gap from {d_gap_before:.3g}{yu} to {d_gap_after:.3g}{yu} over the record "
                "({ratio:.1f}x); on held-out data").format(
                value0=_('Leading') if d.indistinguishable else _('Verdict'), d_effect=d.effect, value2=_(', tied') if d.effect in (d.ties or {}).values() else '', symptom_d_effect_feats=symptom(d.effect, feats), what=what, d_gap_before=d.gap_before, yu=yu, d_gap_after=d.gap_after, ratio=ratio)
        + (_(", {d_effect} alone takes it").format(d_effect=d.effect) if len(d.effects) > 1 else "")
        + _(
                " from {h_recalibrated:.3g}{yu} (re-calibrated nominal) to "
                "{win_gap_after:.3g}{yu} ({value3:.1f}x, score {win_score:.1f}); noise floor "
                "{d_noise_floor:.3g}{yu}.").format(
                h_recalibrated=h['recalibrated'], yu=yu, win_gap_after=win['gap_after'], value3=h['recalibrated'] / max(win['gap_after'], 1e-300), win_score=win['score'], d_noise_floor=d.noise_floor))
    parts.append(_(
            "Fitted jointly: gain x{d_model_gain:.3f}, time scale x{d_model_time_scale:.3f}.").format(
            d_model_gain=d.model.gain, d_model_time_scale=d.model.time_scale))
    parts += _linear_sentences(d, yu)
    wt = (d.noise or {}).get("whiteness")
    if wt is not None and not wt["white"]:
        if d.gap_after <= 1.2 * d.noise_floor:
            parts.append(_(
                    "What is left is at the noise floor but not white (Ljung-Box Q = {wt_Q:.0f} "
                    "over {wt_lags} lags): the noise is coloured.").format(
                    wt_Q=wt['Q'], wt_lags=wt['lags']))
        else:
            parts.append(_(
                    "What is left is not white noise (Ljung-Box Q = {wt_Q:.0f} over {wt_lags} "
                    "lags): some structure remains.").format(wt_Q=wt['Q'], wt_lags=wt['lags']))
    left = h["augmented"] / max(d.noise_floor, 1e-300)
    if getattr(d, "explained", "fully") != "fully":
        parts.append(
            _(
                    "Explained: {d_explained}. The augmented model still leaves {left:.1f}x the "
                    "noise floor on held-out data").format(d_explained=d.explained, left=left) + (_(", and what it leaves is not white") if
                                         wt is not None and not wt["white"] else "")
            + f": {' + '.join(d.effects)} "
            + (_(
                    "explains most of the gap, not all of it (the physics may be close to, but "
                    "not exactly, this; or a mechanism outside the library acts too)")
               if d.explained == "partly" else _("does not explain the gap")) + ".")
    if runner:
        r = runner[0]
        rp = _fmt_params(r["effect"], r["params"], d.units) if r["params"] else r["effect"]
        parts.append(_(
                "Runner-up: {rp}, {r_gap_after:.3g}{yu} held out (score {r_score:.1f}).").format(
                rp=rp, r_gap_after=r['gap_after'], yu=yu, r_score=r['score']))
    if len(d.effects) > 1:
        more = [_fmt_params(e, d.model.effects[e], d.units) for e in d.effects[1:]]
        parts.append(_(
                "Still significant on top of it: {and_join_more} (held-out, all effects: "
                "{h_augmented:.3g}{yu}, {ratio_h:.1f}x below the re-calibrated model; both "
                "effects together).").format(
                and_join_more=' and '.join(more), h_augmented=h['augmented'], yu=yu, ratio_h=ratio_h))
    return " ".join(parts)


def _and(names) -> str:
    names = list(names)
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


_TIMING = {"rate_limit", "transport_delay", "extra_pole", "backlash"}


def _shown(d, n_ch: int) -> str:
    """What a tied set has in common, in words the record supports."""
    ties = d.ties or {c: d.effect for c in d.indistinguishable}
    names = set(ties) | set(ties.values())
    after = _(
            "after the input change{s_if_n_ch_1_else}").format(
            s_if_n_ch_1_else='s' if n_ch != 1 else '')
    if names <= _TIMING:
        return _("the output falls behind the model {after}").format(after=after)
    if not names & _TIMING:
        return _("the output settles at levels other than the model's")
    return _("the output differs from the model {after}").format(after=after)


def _linear_sentences(d, yu: str) -> list[str]:
    lin = d.linear or {}
    if not lin.get("applied"):
        return []
    moves = "; ".join(m["text"] for m in lin["moves"]) or _("nothing moved more than 0.5 %")
    return [_(
            "Linear part re-fitted (each pole and zero within +/-{value0:.0f} % of the nominal): "
            "{moves}; held-out gap {lin_gap_held:.3g}{yu}.").format(
            value0=100 * lin['tolerance'], moves=moves, lin_gap_held=lin['gap_held'], yu=yu)]


def plot_diagnosis(d, ax=None, title: str | None = None):
    """Two panels: measured, nominal and augmented outputs; residual before (nominal as
    given) and after (augmented), with the regions the re-calibrated residual flags shaded."""
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(2, 1, figsize=(7.5, 4.6), sharex=True)
    else:
        fig = ax[0].figure
    t = d.t
    yu = d.units.get("y", "")
    ax[0].plot(t, d.y, color="0.55", lw=0.8, label="measured")
    ax[0].plot(t, d.y_nominal, "C0--", lw=1.2, label="nominal")
    lab = "augmented (" + " + ".join(d.effects) + ")" if d.effects else "re-calibrated"
    ax[0].plot(t, d.y_after, "C3", lw=1.2, label=lab)
    ax[0].set_ylabel(f"y [{yu}]" if yu else "y")
    ax[0].legend(fontsize=7, loc="best")
    ax[0].set_title(title or f"diagnosis: {d.effect}", fontsize=9)
    ax[1].plot(t, d.y - d.y_nominal, "C0", lw=0.8,
               label=f"before, RMS {d.gap_before:.3g}")
    ax[1].plot(t, d.y - d.y_after, "C3", lw=0.8, label=f"after, RMS {d.gap_after:.3g}")
    for reg in d.localisation["regions"]:
        ax[1].axvspan(reg["t_start"], reg["t_end"], color="C1", alpha=0.18, lw=0)
    for a_ in ax:
        a_.grid(True, lw=0.3)
    ax[1].set_ylabel(f"residual [{yu}]" if yu else "residual")
    ax[1].set_xlabel("t [s]")
    ax[1].legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig
