"""``diagnose()``: where a nominal model and a measurement disagree, and which effect is missing.

The workflow (brief, "the discrepancy workflow"):

1. simulate the nominal model with the measured input (from rest at the operating point);
2. estimate the noise floor of the measurement from its second differences (white noise of
   standard deviation s has second differences of standard deviation s*sqrt(6); the largest
   10 % are dropped, they are the transients, and the trimmed RMS is corrected for the trim);
3. split the record into 40 blocks; of each consecutive pair, one (chosen pseudo-randomly)
   is used to fit and the other is held out to score, so every stretch of the record longer
   than two blocks (a step, a reversal, one fast ramp) is seen by both halves, and a
   periodic input cannot line up with the split;
4. re-calibrate the nominal model: a gain factor within +/-``gain_tol`` and a time scale within
   +/-``time_tol`` (``g G(a s)``), by least squares (the gain is solved in closed form, the time
   scale by ``scipy.optimize.least_squares``);
5. fit every candidate of :data:`~labkit.discrepancy.effects.LIBRARY` jointly with the
   re-calibration (a coarse grid of starting points, then ``least_squares``);
6. score each candidate on the held-out blocks::

       score = (MSE_0 - MSE_k (1 + 0.01 p_k)) / s_ref^2

   with MSE_0 the held-out mean-square gap of the re-calibrated nominal model, MSE_k that of
   the candidate, p_k its number of parameters (a 1 % parsimony penalty each: near-ties go to
   the simpler effect) and s_ref the noise floor (the smaller of the second-difference
   estimate and the best candidate's held-out RMS, so a floor over-estimated on fast data
   cannot hide an effect). A candidate is *significant* when it removes at least
   ``min_score`` (0.3) noise variances AND at least 8 % of MSE_0. Under the null hypothesis
   (the re-calibrated model is right), a fitted effect can only chase the noise of the fit
   blocks and does not improve the held-out ones, so neither test passes;
7. the best significant candidate is the answer (``none`` if there is none: the report
   then says whether the model is right -- the re-calibrated model within 1.5x the noise
   floor -- or whether the gap is one no effect of the library explains); when its
   held-out gap is still above 1.25x the noise floor, every other candidate is tried on top of
   it and added if it is significant against the one-effect model;
8. the chosen model is refitted on the whole record and the gap before/after is reported.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from labkit.discrepancy.effects import (EFFECT_NAMES, LIBRARY, Scales, apply_input_effects,
                                        estimate_quantization, quantize)
from labkit.discrepancy.simulate import (AugmentedModel, DiscrepancyError, LinearSim,
                                         NominalModel, uniform_time)

#: Candidates tried by default (every effect of the library).
CANDIDATES = tuple(n for n in EFFECT_NAMES if n != "none")

MIN_SCORE = 0.3          # noise variances an effect must remove (held-out)
MIN_REL = 0.08           # and this fraction of the re-calibrated nominal's held-out MSE
PARSIMONY = 0.01         # held-out MSE penalty per effect parameter
SECOND_EFFECT_RATIO = 1.25
UNEXPLAINED_RATIO = 1.5  # re-calibrated gap / noise floor above which "none" is not "right"
N_BLOCKS = 40


def noise_floor(y: np.ndarray) -> float:
    """Standard deviation of the white measurement noise on ``y``, from the trimmed RMS of
    its second differences (robust to the transients, which occupy few samples)."""
    y = np.asarray(y, float)
    if y.size < 5:
        return 0.0
    r = np.abs(np.diff(y, 2)) / math.sqrt(6.0)
    r.sort()
    keep = r[: max(1, int(0.9 * r.size))]
    # E[x^2 | |x| < 1.645 s] = 0.6231 s^2 for Gaussian x: undo the trim
    return float(math.sqrt(np.mean(keep ** 2) / 0.6231))


def holdout_mask(n: int, n_blocks: int = N_BLOCKS) -> np.ndarray:
    """True on the samples used to fit, False on the held-out ones: the record is cut into
    ``n_blocks`` equal blocks and half of them, in a fixed pseudo-random order, are held out
    (a strictly alternating pattern would line up with periodic test inputs, putting every
    transient on the same side)."""
    n_blocks = max(2, min(n_blocks, n // 10))
    n_blocks -= n_blocks % 2
    block = np.minimum((np.arange(n) * n_blocks) // n, n_blocks - 1)
    # one block of each consecutive pair fits, the other is held out, the choice pseudo-
    # random: every stretch of the record longer than two blocks is seen by both halves
    first = np.random.default_rng(20190).integers(0, 2, n_blocks // 2)
    fit_blocks = 2 * np.arange(n_blocks // 2) + first
    return np.isin(block, fit_blocks)


@dataclass
class Fit:
    """One fitted model (set of effects) on one mask."""

    effects: tuple[str, ...]
    x: np.ndarray                  # normalised search vector: [log a] + effect parameters
    a: float
    g: float
    c: float
    params: dict[str, dict[str, float]]
    yhat: np.ndarray
    mse_fit: float
    mse_held: float = math.nan

    def model(self, nominal: NominalModel) -> AugmentedModel:
        eff = {k: dict(v) for k, v in self.params.items()}
        gain = self.g
        if "gain_error" in eff:
            eff["gain_error"] = {"gain_factor": self.g}
            gain = 1.0
        return AugmentedModel(nominal, gain=gain, time_scale=self.a, effects=eff)


class _Problem:
    """One record + nominal model: simulation and fitting of effect sets."""

    def __init__(self, model: NominalModel, t, u, y, gain_tol: float, time_tol: float):
        self.model = model
        self.t, self.u, self.y = t, u, y
        self.dt = uniform_time(t)
        self.lin = LinearSim(model, self.dt)
        duration = self.dt * (t.size - 1)
        self.tau = model.dominant_time_constant(duration)
        self.sc = Scales.of(u, y, model.u0, self.dt, self.tau)
        self.gain_tol, self.time_tol = float(gain_tol), float(time_tol)
        self.retime = model.retimable and time_tol > 0
        self.quant = estimate_quantization(y)
        self.e = y - model.y0
        self.n_eval = 0

    # -- parameter vectors ------------------------------------------------------------
    def _layout(self, effects):
        """(effect, slice) of the normalised vector, and the bounds."""
        lo, hi, layout = [], [], []
        k = 0
        if self.retime:
            lo.append(math.log(1.0 - min(self.time_tol, 0.9)))
            hi.append(math.log(1.0 + self.time_tol))
            k = 1
        for name in effects:
            eff = LIBRARY[name]
            if not eff.lower:
                continue
            blo, bhi = eff.bounds(self.sc)
            layout.append((name, slice(k, k + len(blo))))
            lo += blo
            hi += bhi
            k += len(blo)
        return layout, np.array(lo), np.array(hi)

    def unpack(self, effects, x, layout):
        a = math.exp(x[0]) if self.retime else 1.0
        params = {name: LIBRARY[name].physical(x[sl], self.sc) for name, sl in layout}
        return a, params

    def _response(self, effects, x, layout):
        """(a, params, s): the unit-gain response of the nominal with ``effects``."""
        self.n_eval += 1
        a, params = self.unpack(effects, x, layout)
        v = apply_input_effects(self.u, self.model.u0, self.dt, params)
        tau2 = params.get("extra_pole", {}).get("tau", 0.0)
        return a, params, self.lin.response(v, a, tau2)

    def _simulate(self, effects, x, layout, mask):
        """Prediction without quantisation, with (g, c) solved on ``mask``."""
        a, params, s = self._response(effects, x, layout)
        g, c = self._profile(s, mask, "offset" in effects, "gain_error" in effects)
        return a, params, g, c, self.model.y0 + c + g * s

    def _refine_quantized(self, fitted, x, layout, lo, hi, mask, g, c):
        """Refit (x, g, c) for a quantised output with the interval loss: a sample read as
        level y says only that the true output lies in [y - q/2, y + q/2], so the residual
        is the distance to that interval (plain least squares on the staircase is biased)."""
        q = self.quant[0]
        h = 0.5 * q
        free = "gain_error" in fitted
        glo, ghi = (-np.inf, np.inf) if free else (1.0 - self.gain_tol, 1.0 + self.gain_tol)
        with_c = "offset" in fitted
        z0 = np.concatenate((x, [g] + ([c] if with_c else [])))
        zlo = np.concatenate((lo, [glo] + ([-np.inf] if with_c else [])))
        zhi = np.concatenate((hi, [ghi] + ([np.inf] if with_c else [])))
        z0 = np.clip(z0, zlo + 1e-12 * np.abs(zlo), zhi - 1e-12 * np.abs(zhi))
        k = x.size

        def resid(z):
            s = self._response(fitted, z[:k], layout)[2]
            e = (self.y - (self.model.y0 + (z[k + 1] if with_c else 0.0) + z[k] * s))[mask]
            return e - np.clip(e, -h, h)

        sol = least_squares(resid, z0, bounds=(zlo, zhi), method="trf", diff_step=1e-4,
                            max_nfev=60 + 15 * z0.size, xtol=1e-8, ftol=1e-10)
        z = sol.x
        a, params, s = self._response(fitted, z[:k], layout)
        c2 = z[k + 1] if with_c else 0.0
        return z[:k], a, params, z[k], c2, self.model.y0 + c2 + z[k] * s

    def _profile(self, s, mask, with_offset: bool, free_gain: bool):
        sm, em = s[mask], self.e[mask]
        n = sm.size
        ss, se = float(sm @ sm), float(sm @ em)
        lo, hi = 1.0 - self.gain_tol, 1.0 + self.gain_tol
        if with_offset:
            s1, e1 = float(sm.sum()), float(em.sum())
            det = ss * n - s1 * s1
            g = (se * n - s1 * e1) / det if det > 1e-12 * max(ss * n, 1e-300) else 1.0
            if not free_gain:
                g = min(max(g, lo), hi)
            return g, (e1 - g * s1) / n
        g = se / ss if ss > 0 else 1.0
        if not free_gain:
            g = min(max(g, lo), hi)
        return g, 0.0

    # -- fitting ----------------------------------------------------------------------
    def fit(self, effects: tuple[str, ...], mask: np.ndarray, start: Fit | None = None) -> Fit:
        effects = tuple(effects)
        layout, lo, hi = self._layout(effects)
        fitted = tuple(e for e in effects if e != "quantization")

        def resid(x):
            return (self.y - self._simulate(fitted, x, layout, mask)[4])[mask]

        x0 = self._starts(effects, layout, lo, hi, mask, start)
        if x0.size:
            sol = least_squares(resid, x0, bounds=(lo, hi), method="trf", x_scale=1.0,
                                diff_step=1e-4, max_nfev=40 + 15 * x0.size,
                                xtol=1e-7, ftol=1e-9)
            x = sol.x
        else:
            x = x0
        a, params, g, c, yhat = self._simulate(fitted, x, layout, mask)
        if "quantization" in effects:
            x, a, params, g, c, yhat = self._refine_quantized(fitted, x, layout, lo, hi,
                                                              mask, g, c)
            q, o = self.quant
            params["quantization"] = {"step": q, "origin": o}
            yhat = quantize(yhat, q, o)
        if "offset" in effects:
            params["offset"] = {"offset": c}
        if "gain_error" in effects:
            params["gain_error"] = {"gain_factor": g}
        r = self.y - yhat
        return Fit(effects, x, a, g, c, params, yhat, float(np.mean(r[mask] ** 2)),
                   float(np.mean(r[~mask] ** 2)) if (~mask).any() else math.nan)

    def _starts(self, effects, layout, lo, hi, mask, start: Fit | None) -> np.ndarray:
        """Best starting vector: known values from ``start`` and a coarse grid for the
        parameters of effects not in it."""
        base = np.clip(np.zeros(lo.size), lo, hi)
        known = {}
        if start is not None:
            if self.retime:
                base[0] = math.log(start.a)
            for name, sl in layout:
                if name in start.params:
                    known[name] = np.asarray(LIBRARY[name].normalised(start.params[name],
                                                                       self.sc))
        elif self.retime:
            base[0] = 0.0
        fitted = tuple(e for e in effects if e != "quantization")
        grids = []
        for name, sl in layout:
            if name in known:
                base[sl] = known[name]
            else:
                grids.append((sl, LIBRARY[name].grid))
        if self.retime and start is None and not layout:
            grids.append((slice(0, 1), tuple((math.log(1 + f * self.time_tol),)
                                             for f in (-0.8, -0.4, 0.0, 0.4, 0.8))))
        elif self.retime and grids and abs(base[0]) > 1e-3:
            # the re-calibrated time scale may be compensating for the very effect being
            # fitted (e.g. slowed down to mimic a rate limit): also start from a = 1
            grids.append((slice(0, 1), ((float(base[0]),), (0.0,))))
        if not grids:
            return np.clip(base, lo, hi)
        best, best_sse = None, math.inf
        import itertools

        for combo in itertools.product(*[g for _, g in grids]):
            x = base.copy()
            for (sl, _), val in zip(grids, combo):
                x[sl] = val
            x = np.clip(x, lo, hi)
            yhat = self._simulate(fitted, x, layout, mask)[4]
            sse = float(np.sum((self.y - yhat)[mask] ** 2))
            if sse < best_sse:
                best, best_sse = x, sse
        return best


@dataclass
class Diagnosis:
    """What ``diagnose`` found (``to_dict()`` is the CLI's JSON)."""

    effect: str
    params: dict[str, float]
    gap_before: float
    gap_after: float
    noise_floor: float
    ranking: list[dict]
    explanation: str
    model: AugmentedModel
    effects: list[str]
    recalibration: dict[str, float]
    holdout: dict[str, float]
    localisation: dict
    t: np.ndarray = field(repr=False, default=None)
    u: np.ndarray = field(repr=False, default=None)
    y: np.ndarray = field(repr=False, default=None)
    y_nominal: np.ndarray = field(repr=False, default=None)
    y_recalibrated: np.ndarray = field(repr=False, default=None)
    y_after: np.ndarray = field(repr=False, default=None)
    elapsed_s: float = 0.0
    units: dict = field(default_factory=dict)

    @property
    def model_right(self) -> bool:
        """True when the re-calibrated nominal model alone leaves no more than 1.5x the noise
        floor on held-out data (``effect == "none"`` with a gap the library cannot explain
        is *not* a right model: its linear part is off)."""
        return self.holdout["recalibrated"] <= UNEXPLAINED_RATIO * self.noise_floor

    def to_dict(self) -> dict:
        d = {"effect": self.effect, "params": self.params, "gap_before": self.gap_before,
             "gap_after": self.gap_after, "ranking": self.ranking,
             "explanation": self.explanation, "noise_floor": self.noise_floor,
             "effects": [{"effect": e, "params": self.model.effects.get(e, {})}
                         for e in self.effects],
             "model_right": self.effect == "none" and self.model_right,
             "recalibration": self.recalibration, "holdout": self.holdout,
             "regions": self.localisation.get("regions", [])}
        return _jsonable(d)

    def plot(self, **kw):
        """Measured, nominal and augmented responses; residual before and after with the
        flagged regions shaded (see :func:`labkit.discrepancy.report.plot_diagnosis`)."""
        from labkit.discrepancy.report import plot_diagnosis

        return plot_diagnosis(self, **kw)


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, (np.integer,)):
        return int(obj)
    return obj


def _as_model(model, u0, y0) -> NominalModel:
    if isinstance(model, NominalModel):
        if u0 is not None or y0 is not None:
            return NominalModel(model.num, model.den, model.u0 if u0 is None else u0,
                                model.y0 if y0 is None else y0, model.dt, model.name)
        return model
    if isinstance(model, dict):
        d = dict(model)
        if u0 is not None:
            d["u0"] = u0
        if y0 is not None:
            d["y0"] = y0
        return NominalModel.from_dict(d)
    if hasattr(model, "ninputs") and hasattr(model, "noutputs"):
        return NominalModel.from_lti(model, 0.0 if u0 is None else u0, 0.0 if y0 is None else y0)
    raise DiscrepancyError(
        f"model must be a NominalModel, a python-control LTI system or a dict with num/den, "
        f"got {type(model).__name__}")


def _record(t, u, y):
    arrs = []
    for name, a in (("t", t), ("u", u), ("y", y)):
        try:
            a = np.asarray(a, dtype=float).ravel()
        except (TypeError, ValueError):
            raise DiscrepancyError(f"record column {name} is not numeric") from None
        if not np.all(np.isfinite(a)):
            k = int(np.argmax(~np.isfinite(a)))
            raise DiscrepancyError(f"record column {name} has a NaN/Inf at sample {k}")
        arrs.append(a)
    if not arrs[0].size == arrs[1].size == arrs[2].size:
        raise DiscrepancyError(
            f"record columns differ in length: t {arrs[0].size}, u {arrs[1].size}, "
            f"y {arrs[2].size}")
    if arrs[0].size > 1 and not np.all(np.diff(arrs[0]) > 0):
        raise DiscrepancyError("record time t is not strictly increasing")
    return arrs


def _check_stable(m: NominalModel) -> None:
    """An unstable nominal model diverges when simulated open loop with the measured input:
    no record can be compared with it (integrators, poles at s = 0 / z = 1, are fine)."""
    p = np.roots(m.den)
    if m.dt is None:
        bad = p[p.real > 1e-9 * max(1.0, float(np.max(np.abs(p), initial=0.0)))]
        where = "s"
    else:
        bad = p[np.abs(p) > 1.0 + 1e-9]
        where = "z"
    if bad.size:
        poles = ", ".join(f"{where} = {complex(z).real:.4g}"
                          + (f"{complex(z).imag:+.4g}j" if abs(complex(z).imag) > 0 else "")
                          for z in bad)
        hint = ("num [K], den [tau, 1]" if m.dt is None else
                "in powers of z, num [K (1 - p)], den [1, -p] with 0 < p < 1")
        raise DiscrepancyError(
            f"the nominal model is unstable (pole(s) at {poles}): its open-loop simulation "
            f"diverges and cannot be compared with a record; check the signs of den "
            f"(a stable first-order lag is {hint})")


def _rms(r) -> float:
    return float(np.sqrt(np.mean(np.square(r))))


def diagnose(model, t, u=None, y=None, *, u0: float | None = None, y0: float | None = None,
             gain_tol: float = 0.10, time_tol: float = 0.20, candidates=CANDIDATES,
             second_effect: bool = True, units: dict | None = None) -> Diagnosis:
    """Compare ``model`` with the measured record (t, u, y); name the missing effect.

    ``model``: a :class:`NominalModel`, a python-control SISO system (with ``u0``, ``y0``) or
    the MODEL.json dict. ``t`` may also be a :class:`labkit.io.capture.Capture` with channels
    ``u`` and ``y``. ``gain_tol``/``time_tol``: how far the nominal gain and time scale may be
    re-calibrated (a gain off by more is the ``gain_error`` effect). ``candidates``: the
    effects to try (default: the whole library); ``second_effect``: look for a second one.
    See the module docstring for the criterion.

    The model is simulated from rest at the operating point, as ``y - y0 = G (u - u0)``
    says: the record should start with the plant at rest at (u0, y0), or with an input
    step from u0 at its first sample (a record starting mid-transient shows up as a
    discrepancy of the start).
    """
    t0 = time.perf_counter()
    if u is None and y is None and hasattr(t, "channels"):
        cap = t
        units = units or {k: cap.units.get(k, "") for k in ("t", "u", "y")}
        t, u, y = cap.t, cap["u"], cap["y"]
    if u is None or y is None:
        raise DiscrepancyError("diagnose needs the record: t, u and y (or a Capture)")
    for nm, tol in (("gain_tol", gain_tol), ("time_tol", time_tol)):
        if not (0.0 <= tol < 1.0):
            raise DiscrepancyError(f"{nm} must be in [0, 1), got {tol!r}")
    candidates = (candidates,) if isinstance(candidates, str) else tuple(candidates)
    unknown = [c for c in candidates if c not in CANDIDATES]
    if unknown:
        raise DiscrepancyError(f"unknown candidate effect(s) {unknown}; choose from {CANDIDATES}")
    if not candidates:
        raise DiscrepancyError(f"candidates is empty; give at least one of {CANDIDATES}")
    nominal = _as_model(model, u0, y0)
    _check_stable(nominal)
    t, u, y = _record(t, u, y)
    P = _Problem(nominal, t, u, y, gain_tol, time_tol)
    if float(np.max(np.abs(u - nominal.u0))) <= 1e-12 * max(1.0, abs(nominal.u0)):
        raise DiscrepancyError(
            f"the input never leaves the operating point u0 = {nominal.u0:g}: the record "
            "does not excite the model, so it can neither confirm nor refute it (wrong input "
            "column?)")
    cands = [c for c in candidates if c != "quantization" or P.quant is not None]

    sigma = noise_floor(y)
    if P.quant is not None:   # a continuous model cannot do better than the grid's q/sqrt(12)
        sigma = math.sqrt(sigma ** 2 + P.quant[0] ** 2 / 12.0)
    mask = holdout_mask(y.size)
    y_nom = LinearSim(nominal, P.dt).response(u - nominal.u0) + nominal.y0
    base = P.fit((), mask)
    fits = {c: P.fit((c,), mask, start=base) for c in cands}

    best_rms = math.sqrt(min([base.mse_held] + [f.mse_held for f in fits.values()]))
    s_ref = max(min(sigma, best_rms), 1e-12 * max(1.0, P.sc.y_range))

    def score(f: Fit, ref: Fit) -> tuple[float, bool]:
        p = sum(len(LIBRARY[e].params) for e in f.effects if e not in ref.effects)
        pen = f.mse_held * (1.0 + PARSIMONY * p)
        sc = (ref.mse_held - pen) / s_ref ** 2
        return sc, (sc >= MIN_SCORE and pen <= (1.0 - MIN_REL) * ref.mse_held)

    ranking = []
    for c, f in fits.items():
        sc, sig = score(f, base)
        ranking.append({"effect": c, "gap_after": math.sqrt(f.mse_held), "score": sc,
                        "significant": sig, "params": f.params.get(c, {})})
    for c in candidates:
        if c not in fits:
            ranking.append({"effect": c, "gap_after": math.sqrt(base.mse_held), "score": 0.0,
                            "significant": False, "params": {},
                            "note": "not applicable: the output shows no quantisation grid"})
    ranking.sort(key=lambda r: ("note" in r, -r["score"]))
    winners = [r for r in ranking if r["significant"]]
    chosen = base
    if winners:
        chosen = fits[winners[0]["effect"]]
        if second_effect and math.sqrt(chosen.mse_held) > SECOND_EFFECT_RATIO * s_ref:
            best2 = None
            for c in cands:
                if c == chosen.effects[0]:
                    continue
                f2 = P.fit(chosen.effects + (c,), mask, start=chosen)
                sc2, sig2 = score(f2, chosen)
                if sig2 and (best2 is None or sc2 > best2[0]):
                    best2 = (sc2, f2)
            if best2 is not None:
                chosen = best2[1]
    full = np.ones(y.size, bool)
    final = P.fit(chosen.effects, full, start=chosen)
    recal = P.fit((), full, start=base)
    aug = final.model(nominal)
    effect = chosen.effects[0] if chosen.effects else "none"
    params = dict(aug.effects.get(effect, {}))

    from labkit.discrepancy.report import explain, localise

    loc = localise(t, u, y, recal.yhat, sigma, P.sc)
    diag = Diagnosis(
        effect=effect, params=params, gap_before=_rms(y - y_nom), gap_after=_rms(y - final.yhat),
        noise_floor=sigma, ranking=ranking, explanation="", model=aug,
        effects=list(chosen.effects),
        recalibration={"gain": recal.g, "time_scale": recal.a,
                       "gap": _rms(y - recal.yhat), "gain_tol": gain_tol, "time_tol": time_tol},
        holdout={"nominal": math.sqrt(_held(y - y_nom, mask)),
                 "recalibrated": math.sqrt(base.mse_held),
                 "augmented": math.sqrt(chosen.mse_held), "noise_ref": s_ref},
        localisation=loc, t=t, u=u, y=y, y_nominal=y_nom, y_recalibrated=recal.yhat,
        y_after=final.yhat, units=dict(units or {}))
    diag.explanation = explain(diag)
    diag.elapsed_s = time.perf_counter() - t0
    return diag


def _held(r, mask) -> float:
    return float(np.mean(r[~mask] ** 2))


def first_order_model(t, u, y, u0: float = 0.0, y0: float | None = None,
                      name: str = "G1") -> NominalModel:
    """The least-squares first-order, no-delay model ``K/(tau s + 1)`` of a record with any
    input, around the operating point (u0, y0) (``y0`` defaults to the first sample: the
    plant at rest when the record starts). This is the kind of model a student fits first
    (seed 003 without its dead time); chapter 7 then asks what it misses."""
    t, u, y = _record(t, u, y)
    y0 = float(y[0]) if y0 is None else float(y0)
    dt = uniform_time(t)
    v = u - u0
    if not np.any(v):
        raise DiscrepancyError("the input never leaves u0: no response to fit a model to")
    e = y - y0

    def resid(p):
        tau = math.exp(p[0])
        s = LinearSim(NominalModel([1.0], [tau, 1.0]), dt).response(v)
        k = float(s @ e) / float(s @ s)
        return e - k * s

    span = dt * (t.size - 1)
    grid = np.log(np.geomspace(2 * dt, span, 12))
    p0 = min(grid, key=lambda g: float(np.sum(resid([g]) ** 2)))
    sol = least_squares(resid, [p0], bounds=([math.log(dt / 10)], [math.log(10 * span)]))
    tau = math.exp(sol.x[0])
    s = LinearSim(NominalModel([1.0], [tau, 1.0]), dt).response(v)
    k = float(s @ e) / float(s @ s)
    return NominalModel([k], [tau, 1.0], u0=u0, y0=y0, name=name)
