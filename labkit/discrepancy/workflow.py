"""``diagnose()``: where a nominal model and a measurement disagree, and which effect is missing.

The workflow (brief, "the discrepancy workflow"):

0. take the record's own time base (:class:`~labkit.discrepancy.simulate.TimeBase`: jitter and
   missing samples are simulated over each actual interval; only a time that does not
   increase is refused, naming the sample); a record longer than MAX_FIT_SAMPLES is
   decimated to SAMPLES_PER_TAU samples per dominant time constant and, if still long,
   fitted on its first MAX_FIT_SAMPLES samples (the report says so; the gaps are measured on
   the whole record);
1. simulate the nominal model with the measured input (from rest at the operating point);
2. estimate the noise floor of the measurement (:func:`noise_estimate`): from its second
   differences (white noise of standard deviation s has second differences of standard
   deviation s*sqrt(6); the largest 10 % are dropped, they are the transients, and the
   trimmed RMS is corrected for the trim), or the pre-trigger segment's RMS when it is larger
   (slow, coloured noise), plus q/sqrt(12) when the output sits on a quantiser's grid; the
   final residual gets a whiteness (Ljung-Box) test;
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
   floor -- or whether the gap is one no effect of the library explains). Candidates whose
   held-out MSE is within TIE_Z block standard errors and TIE_RATIO of the winner's (also
   compared with the linear part re-fitted) are ``indistinguishable`` from it: the report
   names the set, states only what the record shows, and gives the ``next_experiment``
   (:mod:`~labkit.discrepancy.experiment`);
8. while the held-out gap is above 1.25x the noise floor, the candidate most significant on
   top of the current set is added (at most MAX_EFFECTS); then an effect the others make
   redundant is dropped (backward elimination); an output on a grid whose q^2/12 is at least
   QUANT_SHARE of what is left is named ``quantization`` (the lattice of the samples);
9. the linear part is re-fitted with the effects in (:mod:`~labkit.discrepancy.linear`:
   each pole and zero within +/-30 % of the nominal) and kept when significant on held-out
   data; what moved is reported;
10. the chosen model is refitted on the whole record and the gap before/after is reported.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares
from scipy.stats import chi2

from labkit.discrepancy.effects import (
    EFFECT_NAMES,
    LIBRARY,
    Scales,
    apply_input_effects,
    estimate_quantization,
    output_columns,
    output_params,
    periodic_starts,
    quantize,
    ripple_starts,
)
from labkit.discrepancy.experiment import separating_input, suggest
from labkit.discrepancy.linear import LinearParams
from labkit.discrepancy.report import explain, localise, plot_diagnosis
from labkit.discrepancy.simulate import (
    AugmentedModel,
    DiscrepancyError,
    LinearSim,
    NominalModel,
    TimeBase,
)
from labkit.i18n import _

#: Candidates tried by default (every effect of the library).
CANDIDATES = tuple(n for n in EFFECT_NAMES if n != "none")

MIN_SCORE = 0.3          # noise variances an effect must remove (held-out)
MIN_REL = 0.08           # and this fraction of the re-calibrated nominal's held-out MSE
PARSIMONY = 0.01         # held-out MSE penalty per effect parameter
SECOND_EFFECT_RATIO = 1.25
UNEXPLAINED_RATIO = 1.5  # re-calibrated gap / noise floor above which "none" is not "right"
N_BLOCKS = 40
QUANT_SHARE = 0.25       # q^2/12 over the held-out MSE above which a grid is named
MAX_EFFECTS = 2          # effects stacked at most (the lattice of a quantised output besides)
DETERMINED_REL = 0.3     # an effect joins only if its parameters' uncertainty is below this
                         # fraction of their distance from "no effect"
EXPLAINED_RATIO = 1.25   # held-out gap / noise floor up to which a record is fully explained
TIE_Z = 2.0              # held-out MSE differences within this many standard errors tie
PAIR_SEARCH = 4          # leading candidates paired when greedy stacking stays far off
TIE_REFIT = 3            # close candidates also compared with the linear part re-fitted
TIE_RATIO = 1.5          # ... and within this factor of the best held-out MSE
MAX_FIT_SAMPLES = 12000  # longer records are decimated / fitted on a prefix
SAMPLES_PER_TAU = 40     # decimation keeps at least this many per dominant time constant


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


def inside_bounds(z: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``z`` moved just inside [lo, hi] (a relative 1e-12 from a finite bound, nothing from
    an infinite one: no arithmetic on an infinite bound, which gave NaN starts)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    margin_lo = np.where(np.isfinite(lo), 1e-12 * np.maximum(np.abs(lo), 1.0), 0.0)
    margin_hi = np.where(np.isfinite(hi), 1e-12 * np.maximum(np.abs(hi), 1.0), 0.0)
    a = np.where(np.isfinite(lo), lo + margin_lo, lo)
    b = np.where(np.isfinite(hi), hi - margin_hi, hi)
    narrow = a > b                      # a bound pair closer than the margins: its middle
    mid = 0.5 * (np.where(np.isfinite(lo), lo, 0.0) + np.where(np.isfinite(hi), hi, 0.0))
    a, b = np.where(narrow, mid, a), np.where(narrow, mid, b)
    z = np.where(np.isfinite(z), z, np.where(np.isfinite(a), a, np.where(np.isfinite(b), b, 0.0)))
    return np.clip(z, a, b)


@dataclass
class Fit:
    """One fitted model (set of effects) on one mask."""

    effects: tuple[str, ...]
    x: np.ndarray                  # normalised search vector: [log a] + effect parameters
    a: float
    g: float
    c: dict                        # output-side linear coefficients by regressor label
    params: dict[str, dict[str, float]]
    yhat: np.ndarray
    mse_fit: float
    mse_held: float = math.nan
    nominal: NominalModel | None = None      # set when the linear part was re-fitted
    lin_x: np.ndarray | None = None
    held_sq: np.ndarray | None = None        # squared held-out residual, per sample

    def model(self, nominal: NominalModel) -> AugmentedModel:
        nominal = self.nominal if self.nominal is not None else nominal
        eff = {k: dict(v) for k, v in self.params.items()}
        gain = self.g
        if "gain_error" in eff:
            eff["gain_error"] = {"gain_factor": self.g}
            gain = 1.0
        return AugmentedModel(nominal, gain=gain, time_scale=self.a, effects=eff)


class _Problem:
    """One record + nominal model: simulation and fitting of effect sets."""

    def __init__(self, model: NominalModel, tb: TimeBase, u, y, gain_tol: float,
                 time_tol: float):
        self.model = model
        self.tb = tb
        self.t, self.u, self.y = tb.t, u, y
        self.dt = tb.dt
        self.h = None if tb.uniform else tb.h
        self.lin = LinearSim(model, tb)
        duration = tb.duration
        self.tau = model.dominant_time_constant(duration)
        self.sc = Scales.of(u, y, model.u0, self.dt, self.tau, model.y0)
        self.gain_tol, self.time_tol = float(gain_tol), float(time_tol)
        self.retime = model.retimable and time_tol > 0
        self.quant = estimate_quantization(y)
        self.e = y - model.y0
        self.n_eval = 0
        self._pgrid = None
        self._rgrid = None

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
        v = apply_input_effects(self.u, self.model.u0, self.dt, params, h=self.h)
        tau2 = params.get("extra_pole", {}).get("tau", 0.0)
        return a, params, self.lin.response(v, a, tau2)

    def _simulate(self, effects, x, layout, mask):
        """Prediction without quantisation, with the gain and the output-side linear
        coefficients (offset, drift, periodic) solved on ``mask``: (a, params, g, lin, yhat),
        ``lin`` the coefficients by regressor label."""
        a, params, s = self._response(effects, x, layout)
        g, lin, add = self._profile(s, mask, effects, params)
        return a, params, g, lin, self.model.y0 + add + g * s

    def _refine_quantized(self, fitted, x, layout, lo, hi, mask, g, lin):
        """Refit (x, g, linear coefficients) for a quantised output with the interval loss:
        a sample read as level y says only that the true output lies in [y - q/2, y + q/2],
        so the residual is the distance to that interval (plain least squares on the
        staircase is biased)."""
        q = self.quant[0]
        h = 0.5 * q
        free = "gain_error" in fitted
        glo, ghi = (-np.inf, np.inf) if free else (1.0 - self.gain_tol, 1.0 + self.gain_tol)
        labels = list(lin)
        m = len(labels)
        z0 = np.concatenate((x, [g], [lin[k] for k in labels]))
        zlo = np.concatenate((lo, [glo], np.full(m, -np.inf)))
        zhi = np.concatenate((hi, [ghi], np.full(m, np.inf)))
        z0 = inside_bounds(z0, zlo, zhi)
        k = x.size

        def predict(z):
            _unused, params, s = self._response(fitted, z[:k], layout)
            X = output_columns(fitted, self.t, params, s)[1]
            return params, self.model.y0 + z[k] * s + X @ z[k + 1:]

        def resid(z):
            e = (self.y - predict(z)[1])[mask]
            return e - np.clip(e, -h, h)

        sol = least_squares(resid, z0, bounds=(zlo, zhi), method="trf", diff_step=1e-4,
                            max_nfev=60 + 15 * z0.size, xtol=1e-8, ftol=1e-10)
        z = sol.x
        a = math.exp(z[0]) if self.retime else 1.0
        params, yhat = predict(z)
        return z[:k], a, params, float(z[k]), dict(zip(labels, z[k + 1:])), yhat

    def _profile(self, s, mask, effects, params):
        """The gain (within the tolerance unless ``gain_error``) and the coefficients of the
        output-side linear effects, by least squares on ``mask``: (g, {label: coef},
        their sum on every sample)."""
        labels, X = output_columns(effects, self.t, params, s)
        free_gain = "gain_error" in effects
        sm, em = s[mask], self.e[mask]
        lo, hi = 1.0 - self.gain_tol, 1.0 + self.gain_tol
        if not labels:
            ss = float(sm @ sm)
            g = float(sm @ em) / ss if ss > 0 else 1.0
            if not free_gain:
                g = min(max(g, lo), hi)
            return g, {}, 0.0
        Xm = X[mask]
        coef = np.linalg.lstsq(np.column_stack((sm, Xm)), em, rcond=None)[0]
        g = float(coef[0])
        if not math.isfinite(g) or not float(sm @ sm) > 0:
            g = 1.0
        if (not free_gain and not lo <= g <= hi) or g != float(coef[0]):
            g = min(max(g, lo), hi) if not free_gain else g
            cx = np.linalg.lstsq(Xm, em - g * sm, rcond=None)[0]
        else:
            cx = coef[1:]
        return g, dict(zip(labels, (float(v) for v in cx))), X @ cx

    def periodic_grid(self) -> tuple[tuple[float, ...], ...]:
        """Starting frequencies of ``periodic`` (normalised): the periodogram lines of what
        the nominal model leaves (:func:`~labkit.discrepancy.effects.periodic_starts`)."""
        if self._pgrid is None:
            s = self.lin.response(self.u - self.model.u0)
            ss = float(s @ s)
            r = self.e - (float(s @ self.e) / ss if ss > 0 else 0.0) * s
            fs = periodic_starts(r, self.dt, self.sc.duration)
            lo, hi = LIBRARY["periodic"].bounds(self.sc)
            grid = [(min(max(math.log(f * self.sc.duration), lo[0]), hi[0]),) for f in fs]
            self._pgrid = tuple(grid) or ((0.5 * (lo[0] + hi[0]),),)
        return self._pgrid

    def ripple_grid(self) -> tuple[tuple[float, ...], ...]:
        """Starting rates of ``commutator_ripple`` (normalised: cycles over the record): the
        lines of the order spectrum of what the nominal model leaves, over its own output's
        angle (:func:`~labkit.discrepancy.effects.ripple_starts`)."""
        if self._rgrid is None:
            s = self.lin.response(self.u - self.model.u0)
            ss = float(s @ s)
            r = self.e - (float(s @ self.e) / ss if ss > 0 else 0.0) * s
            lo, hi = LIBRARY["commutator_ripple"].bounds(self.sc)
            area = self.sc.y_area
            cs = ripple_starts(r, s, self.t, lo[0] / area, hi[0] / area)
            grid = [(min(max(c * area, lo[0]), hi[0]),) for c in cs]
            self._rgrid = tuple(grid) or ((math.sqrt(lo[0] * hi[0]),),)
        return self._rgrid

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
        params.update(output_params(list(c), list(c.values()), self.t, params, g))
        if "quantization" in effects:
            q, o = self.quant
            # the noise before the quantiser: what the unquantised prediction leaves, less
            # the quantiser's own q^2/12 (Sheppard)
            mse_u = float(np.mean((self.y - yhat)[mask] ** 2))
            sig = math.sqrt(max(mse_u - q * q / 12.0, 0.0))
            params["quantization"] = {"step": q, "origin": o, "noise": sig}
            yhat = quantize(yhat, q, o, sig)
        if "gain_error" in effects:
            params["gain_error"] = {"gain_factor": g}
        r = self.y - yhat
        return Fit(effects, x, a, g, c, params, yhat, float(np.mean(r[mask] ** 2)),
                   float(np.mean(r[~mask] ** 2)) if (~mask).any() else math.nan,
                   held_sq=r[~mask] ** 2)

    def fit_linear(self, start: Fit, mask: np.ndarray, lp) -> Fit:
        """Re-fit the linear part (poles, zeros: :class:`~labkit.discrepancy.linear.
        LinearParams`) jointly with the effects of ``start``; the time scale of ``start`` is
        folded into the poles (so the reported moves are against the nominal as given)."""
        effects = start.effects
        layout, lo, hi = self._layout(effects)
        fitted = tuple(e for e in effects if e != "quantization")
        a0 = start.a
        k0 = 1 if self.retime else 0
        llo, lhi = lp.bounds()
        nl = lp.size
        zlo = np.concatenate((llo, lo[k0:]))
        zhi = np.concatenate((lhi, hi[k0:]))
        z0 = inside_bounds(np.concatenate((lp.x0, start.x[k0:])), zlo, zhi)
        saved = self.lin

        def x_of(z):
            return np.concatenate(([0.0] if self.retime else [], z[nl:]))

        def resid(z):
            self.lin = LinearSim(lp.model(z[:nl], a0), self.tb)
            return (self.y - self._simulate(fitted, x_of(z), layout, mask)[4])[mask]

        try:
            sol = least_squares(resid, z0, bounds=(zlo, zhi), method="trf", diff_step=1e-4,
                                max_nfev=30 + 10 * z0.size, xtol=1e-7, ftol=1e-9)
            z = sol.x
            nominal = lp.model(z[:nl], a0)
            self.lin = LinearSim(nominal, self.tb)
            _unused, params, g, c, yhat = self._simulate(fitted, x_of(z), layout, mask)
        finally:
            self.lin = saved
        params.update(output_params(list(c), list(c.values()), self.t, params, g))
        if "quantization" in effects:
            q, o = self.quant
            qn = start.params.get("quantization", {}).get("noise", 0.0)
            params["quantization"] = {"step": q, "origin": o, "noise": qn}
            yhat = quantize(yhat, q, o, qn)
        if "gain_error" in effects:
            params["gain_error"] = {"gain_factor": g}
        r = self.y - yhat
        return Fit(effects, x_of(z), 1.0, g, c, params, yhat, float(np.mean(r[mask] ** 2)),
                   float(np.mean(r[~mask] ** 2)) if (~mask).any() else math.nan,
                   nominal=nominal, lin_x=z[:nl], held_sq=r[~mask] ** 2)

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
                grids.append((sl, self.periodic_grid() if name == "periodic"
                               else self.ripple_grid() if name == "commutator_ripple"
                               else LIBRARY[name].grid))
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

        for combo in itertools.product(*[g for _unused, g in grids]):
            x = base.copy()
            for (sl, _unused), val in zip(grids, combo):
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
    #: candidates the record cannot separate from ``effect`` (empty when it can)
    indistinguishable: list[str] = field(default_factory=list)
    #: each indistinguishable candidate -> the named effect it cannot be told from
    ties: dict = field(default_factory=dict)
    #: the experiment that would separate them, in plain words ("" when nothing is ambiguous)
    next_experiment: str = ""
    #: the re-fit of the linear part: {"applied", "moves": [...], "gap_held": ...}
    linear: dict = field(default_factory=dict)
    #: how the record's time base was simulated, and any decimation (plain words)
    time_base: str = ""
    #: whether the record is uniformly sampled (else simulated over each actual interval)
    time_base_uniform: bool = True
    data_reduction: dict = field(default_factory=dict)
    #: the noise floor's estimates and the whiteness test of the final residual
    noise: dict = field(default_factory=dict)
    #: what the record contains (number and sizes of input changes, reversals...)
    record_features: dict = field(default_factory=dict)
    nominal: NominalModel | None = field(repr=False, default=None)
    #: how much of the record the final model explains: "fully", "partly" or "no"
    explained: str = "no"

    @property
    def headline(self) -> str | None:
        """The effect the report heads with: ``effect``, or None when the record cannot tell
        it from other candidates (then the report reads "undecided between ...")."""
        return None if self.indistinguishable else self.effect

    @property
    def undecided(self) -> list[str]:
        """The tied set in ranking order (the named effect and the candidates it ties with),
        empty when the record decides."""
        if not self.indistinguishable:
            return []
        names = {self.effect, *self.indistinguishable}
        return [r["effect"] for r in self.ranking if r["effect"] in names]

    @property
    def model_right(self) -> bool:
        """True when the re-calibrated nominal model alone leaves no more than 1.5x the noise
        floor on held-out data (``effect == "none"`` with a gap the library cannot explain
        is *not* a right model: its linear part is off)."""
        return self.holdout["recalibrated"] <= UNEXPLAINED_RATIO * self.noise_floor

    def to_dict(self) -> dict:
        d = {"effect": self.headline, "leading": self.effect, "explained": self.explained,
             "undecided": self.undecided, "params": self.params, "gap_before": self.gap_before,
             "gap_after": self.gap_after, "ranking": self.ranking,
             "explanation": self.explanation, "noise_floor": self.noise_floor,
             "effects": [{"effect": e, "params": self.model.effects.get(e, {})}
                         for e in self.effects],
             "model_right": self.effect == "none" and self.model_right,
             "recalibration": self.recalibration, "holdout": self.holdout,
             "regions": self.localisation.get("regions", []),
             "indistinguishable": list(self.indistinguishable), "ties": dict(self.ties),
             "next_experiment": self.next_experiment,
             "linear_refit": self.linear, "time_base": self.time_base,
             "data_reduction": self.data_reduction, "noise": self.noise}
        return _jsonable(d)

    def plot(self, **kw):
        """Measured, nominal and augmented responses; residual before and after with the
        flagged regions shaded (see :func:`labkit.discrepancy.report.plot_diagnosis`)."""

        return plot_diagnosis(self, **kw)

    def experiment(self, **kw):
        """The input that separates the tied candidates, for the board (see
        :func:`labkit.discrepancy.experiment.separating_input`)."""

        return separating_input(self, **kw)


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
        _(
                "model must be a NominalModel, a python-control LTI system or a dict with "
                "num/den, got {type_model___name}").format(type_model___name=type(model).__name__))


def _record(t, u, y):
    arrs = []
    for name, a in (("t", t), ("u", u), ("y", y)):
        try:
            a = np.asarray(a, dtype=float).ravel()
        except (TypeError, ValueError):
            raise DiscrepancyError(_("record column {name} is not numeric").format(name=name)) from None
        if not np.all(np.isfinite(a)):
            k = int(np.argmax(~np.isfinite(a)))
            raise DiscrepancyError(_(
                    "record column {name} has a NaN/Inf at sample {k}").format(name=name, k=k))
        arrs.append(a)
    if not arrs[0].size == arrs[1].size == arrs[2].size:
        raise DiscrepancyError(
            _(
                    "record columns differ in length: t {arrs_0_size}, u {arrs_1_size}, y "
                    "{arrs_2_size}").format(
                    arrs_0_size=arrs[0].size, arrs_1_size=arrs[1].size, arrs_2_size=arrs[2].size))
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
        hint = (_("num [K], den [tau, 1]") if m.dt is None else
                _("in powers of z, num [K (1 - p)], den [1, -p] with 0 < p < 1"))
        raise DiscrepancyError(
            _(
                    "the nominal model is unstable (pole(s) at {poles}): its open-loop simulation "
                    "diverges and cannot be compared with a record; check the signs of den (a "
                    "stable first-order lag is {hint})").format(poles=poles, hint=hint))


def _rms(r) -> float:
    return float(np.sqrt(np.mean(np.square(r))))


def _pre_trigger(u: np.ndarray, y: np.ndarray, u0: float) -> np.ndarray | None:
    """The samples before the first input change when the record starts at rest at u0 (a
    scope's pre-trigger segment): the model is at rest there, so y is noise alone."""
    amp = float(np.max(np.abs(u - u0)))
    if abs(u[0] - u0) > 1e-9 * max(amp, 1e-300):
        return None
    moved = np.flatnonzero(np.abs(u - u[0]) > 1e-9 * max(amp, 1e-300))
    k = int(moved[0]) if moved.size else u.size
    if k < 20:
        return None
    return y[:k]


def noise_estimate(u: np.ndarray, y: np.ndarray, u0: float, quant=None) -> dict:
    """The noise floor and how it was found: the white estimate from second differences
    (:func:`noise_floor`), the RMS of the pre-trigger segment where there is one (it sees
    slow or coloured noise the second differences do not), and the quantiser's
    ``q/sqrt(12)`` when the output sits on a grid. ``floor`` is the largest of the
    estimates: a right model is not blamed for coloured noise."""
    white = noise_floor(y)
    pre = _pre_trigger(u, y, u0)
    pre_rms = float(np.std(pre)) if pre is not None else None
    floor = max(white, pre_rms or 0.0)
    coloured = pre_rms is not None and pre_rms > white
    how = _("second differences (white noise)")
    if coloured:
        how = _("the pre-trigger segment ({n} samples at rest): the noise is not white").format(
            n=pre.size)
    if quant is not None:
        floor = math.sqrt(floor ** 2 + quant[0] ** 2 / 12.0)
        how += _(", with the output quantiser's q/sqrt(12) (q = {q:.4g})").format(q=quant[0])
    return {"floor": floor, "white": white, "pre_trigger": pre_rms, "coloured": coloured,
            "pre_trigger_samples": 0 if pre is None else int(pre.size), "method": how}


def whiteness(r: np.ndarray, lags: int = 20) -> dict:
    """Ljung-Box test of a residual: is what the model leaves white noise? (``white``:
    Q below the 99 % point of chi-square with ``lags`` degrees of freedom)."""

    r = np.asarray(r, float) - float(np.mean(r))
    n = r.size
    den = float(r @ r)
    lags = int(min(lags, max(1, n // 5)))
    if den <= 0 or n < 3 * lags:
        return {"lag1": 0.0, "Q": 0.0, "white": True, "lags": lags}
    rho = np.array([float(r[:-k] @ r[k:]) / den for k in range(1, lags + 1)])
    q = float(n * (n + 2) * np.sum(rho ** 2 / (n - np.arange(1, lags + 1))))
    return {"lag1": float(rho[0]), "Q": q, "white": bool(q < chi2.ppf(0.99, lags)),
            "lags": lags}


def record_features(u: np.ndarray, u0: float) -> dict:
    """What the input of a record contains: the number of input changes (a ramp counts as
    one), their sizes, reversals, and whether it visits small inputs around u0 -- so that
    the report never states a pattern the record does not contain."""
    amp = max(float(np.max(np.abs(u - u0))), 1e-300)
    du = np.diff(u)
    moving = np.abs(du) > 1e-9 * amp
    # group consecutive moving samples into one change (ramps)
    starts = np.flatnonzero(moving & ~np.concatenate(([False], moving[:-1])))
    ends = np.flatnonzero(moving & ~np.concatenate((moving[1:], [False])))
    sizes = np.array([float(np.sum(du[a:b + 1])) for a, b in zip(starts, ends)])
    if abs(u[0] - u0) > 1e-9 * amp:
        sizes = np.concatenate(([u[0] - u0], sizes))
    big = sizes[np.abs(sizes) > 0.05 * amp]
    mags = np.abs(big)
    rev = int(np.sum(np.sign(big[1:]) * np.sign(big[:-1]) < 0)) if big.size > 1 else 0
    dev = np.abs(u - u0)
    small = bool(np.mean((dev > 0.02 * amp) & (dev < 0.35 * amp)) > 0.05)
    return {"changes": int(big.size),
            "amplitudes": bool(mags.size >= 2 and mags.max() > 1.5 * mags.min()),
            "reversals": rev, "small_inputs": small,
            "both_signs": bool(np.any(u - u0 > 0.05 * amp) and np.any(u - u0 < -0.05 * amp))}


def _block_ids(n: int, n_blocks: int = N_BLOCKS) -> np.ndarray:
    n_blocks = max(2, min(n_blocks, n // 10))
    n_blocks -= n_blocks % 2
    return np.minimum((np.arange(n) * n_blocks) // n, n_blocks - 1)


def _tied(best: Fit, other: Fit, blocks: np.ndarray, pen_best: float, pen_other: float) -> bool:
    """True when ``other``'s held-out gap is within the noise of ``best``'s: the difference
    of their (penalised) held-out MSE is below TIE_Z standard errors of the difference of
    the block means of the squared residuals, and below TIE_RATIO times the best's."""
    if pen_other > TIE_RATIO * pen_best:
        return False
    d = other.held_sq - best.held_sq
    ids = np.unique(blocks)
    means = np.array([float(np.mean(d[blocks == b])) for b in ids])
    if means.size < 3:
        return False
    se = float(np.std(means, ddof=1) / math.sqrt(means.size))
    return (pen_other - pen_best) <= TIE_Z * se


def _reduce(tb: TimeBase, u: np.ndarray, y: np.ndarray, tau: float):
    """A long record, reduced to what the fits need: decimated to keep SAMPLES_PER_TAU
    samples per dominant time constant (the input averaged over each new interval, the
    output sampled), then, if still longer than MAX_FIT_SAMPLES, its first MAX_FIT_SAMPLES
    samples (the model starts from rest, so a prefix is a valid record). Returns
    (timebase, u, y, info); info is empty when the record is used whole."""
    n = tb.n
    if n <= MAX_FIT_SAMPLES:
        return tb, u, y, {}
    m = int(max(1, min(math.floor(tau / (SAMPLES_PER_TAU * tb.dt)),
                       math.ceil(n / MAX_FIT_SAMPLES))))
    if m > 1:
        k = n // m
        idx = np.arange(k) * m
        hh = tb.h[:k * m].reshape(k, m)
        uu = (u[:k * m].reshape(k, m) * hh).sum(axis=1) / hh.sum(axis=1)
        t2, u2, y2 = tb.t[idx], uu, y[idx]
    else:
        t2, u2, y2 = tb.t, u, y
    keep = min(t2.size, MAX_FIT_SAMPLES)
    t2, u2, y2 = t2[:keep], u2[:keep], y2[:keep]
    span = float(t2[-1] - t2[0])
    text = (_("the record has {n} samples: fitted on ").format(n=n) + (
        _(
                "every {m}th sample (the input averaged over each interval, {SAMPLES_PER_TAU} or "
                "more samples per dominant time constant of {tau:.3g} s)").format(
                m=m, SAMPLES_PER_TAU=SAMPLES_PER_TAU, tau=tau) if m > 1 else _("the samples"))
        + (_(", its first {span:.4g} s ({keep} samples)").format(span=span, keep=keep) if keep < n // m else "")
        + _("; the gaps are measured on the whole record"))
    return TimeBase(t2), u2, y2, {"samples": n, "decimation": m, "fit_samples": int(keep),
                                  "fit_span_s": span, "text": text}


def diagnose(model, t, u=None, y=None, **kw) -> Diagnosis:
    """Compare ``model`` with the measured record (t, u, y); name the missing effect(s).
    (See :func:`_diagnose` for the arguments.) The fits call small dense-matrix routines
    thousands of times: they run with one BLAS thread (threadpoolctl), which on a busy
    machine is 10-30x faster than letting each tiny call spread over all cores."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _diagnose(model, t, u, y, **kw)


@dataclass
class Record:
    """Stage 1, the time base and the record: the checked inputs of one diagnosis, the
    record reduced for the fits (:func:`_reduce`), the fitting problem and the hold-out
    split."""

    nominal: NominalModel
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    tb_full: TimeBase
    tau: float
    tb: TimeBase
    uw: np.ndarray
    yw: np.ndarray
    reduction: dict
    problem: "_Problem"
    candidates: tuple[str, ...]          # as asked
    cands: list[str]                     # those that apply to this record
    mask: np.ndarray
    blocks: np.ndarray
    gain_tol: float
    time_tol: float
    units: dict


def prepare_record(model, t, u=None, y=None, *, u0=None, y0=None, gain_tol: float = 0.10,
                   time_tol: float = 0.20, candidates=CANDIDATES,
                   units: dict | None = None) -> Record:
    """Stage 1: check the arguments, the model and the record; take the record's own time
    base; reduce a long record; set up the fitting problem and the hold-out split. Every
    error a user can cause is a :class:`DiscrepancyError` naming it."""
    if u is None and y is None and hasattr(t, "channels"):
        cap = t
        units = units or {k: cap.units.get(k, "") for k in ("t", "u", "y")}
        t, u, y = cap.t, cap["u"], cap["y"]
    if u is None or y is None:
        raise DiscrepancyError(_("diagnose needs the record: t, u and y (or a Capture)"))
    for nm, tol in (("gain_tol", gain_tol), ("time_tol", time_tol)):
        if not (0.0 <= tol < 1.0):
            raise DiscrepancyError(_(
                    "{nm} must be in [0, 1), got {tol!r}").format(nm=nm, tol=tol))
    candidates = (candidates,) if isinstance(candidates, str) else tuple(candidates)
    unknown = [c for c in candidates if c not in CANDIDATES]
    if unknown:
        raise DiscrepancyError(_(
                "unknown candidate effect(s) {unknown}; choose from {CANDIDATES}").format(
                unknown=unknown, CANDIDATES=CANDIDATES))
    if not candidates:
        raise DiscrepancyError(_(
                "candidates is empty; give at least one of {CANDIDATES}").format(
                CANDIDATES=CANDIDATES))
    nominal = _as_model(model, u0, y0)
    _check_stable(nominal)
    t, u, y = _record(t, u, y)
    tb_full = TimeBase(t)
    if float(np.max(np.abs(u - nominal.u0))) <= 1e-12 * max(1.0, abs(nominal.u0)):
        raise DiscrepancyError(
            _(
                    "the input never leaves the operating point u0 = {nominal_u0:g}: the record "
                    "does not excite the model, so it can neither confirm nor refute it (wrong "
                    "input column?)").format(nominal_u0=nominal.u0))
    _check_scale(nominal, tb_full, u, y)
    tau = nominal.dominant_time_constant(tb_full.duration)
    tb, uw, yw, reduction = _reduce(tb_full, u, y, tau)
    P = _Problem(nominal, tb, uw, yw, gain_tol, time_tol)
    cands = [c for c in candidates if c != "quantization" or P.quant is not None]
    mask = holdout_mask(yw.size)
    return Record(nominal, t, u, y, tb_full, tau, tb, uw, yw, reduction, P, candidates, cands,
                  mask, _block_ids(yw.size)[~mask], float(gain_tol), float(time_tol),
                  dict(units or {}))


def _check_scale(m: NominalModel, tb: TimeBase, u, y) -> None:
    """A model whose poles or gain are out of all proportion with the record (coefficients
    in the wrong units, a typo of 15 orders of magnitude) cannot be simulated in floating
    point: refuse it, naming what is out of scale."""
    poles = np.abs(m.poles) if m.dt is None else np.array([0.0])
    fast = float(np.max(poles, initial=0.0))
    if fast * tb.dt > 1e9:
        raise DiscrepancyError(
            _(
                    "the nominal model has a pole at |s| = {fast:.3g} rad/s, {fast_tb_dt:.3g} "
                    "times faster than the record's sampling (every {tb_dt:.3g} s): its "
                    "coefficients are out of scale (num/den in powers of s, time in seconds?)").format(
                    fast=fast, fast_tb_dt=fast * tb.dt, tb_dt=tb.dt))
    k = m.dc_gain()
    y_span = max(float(np.max(np.abs(y))), float(np.ptp(y)), 1e-300)
    u_amp = float(np.max(np.abs(u - m.u0)))
    if math.isfinite(k) and abs(k) * u_amp > 1e12 * y_span:     # (integrators: inf)
        raise DiscrepancyError(
            _(
                    "the nominal model's static gain {k:.3g} predicts outputs up to "
                    "{abs_k_u_amp:.3g}, more than 1e12 times the record's (max |y| = "
                    "{y_span:.3g}): its coefficients are out of scale").format(
                    k=k, abs_k_u_amp=abs(k) * u_amp, y_span=y_span))
    with np.errstate(all="ignore"):
        try:
            y_nom = AugmentedModel(m).simulate_dt(tb, u)
        except (np.linalg.LinAlgError, ValueError, FloatingPointError):
            y_nom = np.array([math.nan])
    if not np.all(np.isfinite(y_nom)):
        raise DiscrepancyError(
            _(
                    "the nominal model cannot be simulated in floating point on this record (its "
                    "response overflows: num {m_num_tolist}, den {m_den_tolist}); check its "
                    "coefficients and units").format(
                    m_num_tolist=m.num.tolist(), m_den_tolist=m.den.tolist()))


@dataclass
class Candidates:
    """Stage 3, every candidate fitted alone: the re-calibrated nominal (``base``), each
    candidate's fit, the ranking on held-out data and the noise reference of the scores."""

    base: Fit
    fits: dict
    ranking: list
    s_ref: float

    def penalised(self, f: Fit, ref: Fit) -> float:
        """Held-out MSE of ``f`` with the parsimony penalty for what it adds to ``ref``."""
        p = sum(len(LIBRARY[e].params) for e in f.effects if e not in ref.effects)
        if f.lin_x is not None and ref.lin_x is None:
            p += f.lin_x.size
        return f.mse_held * (1.0 + PARSIMONY * p)

    def score(self, f: Fit, ref: Fit) -> tuple[float, bool]:
        """(score, significant) of ``f`` against ``ref`` (module docstring, step 6)."""
        pen = self.penalised(f, ref)
        sc = (ref.mse_held - pen) / self.s_ref ** 2
        return sc, (sc >= MIN_SCORE and pen <= (1.0 - MIN_REL) * ref.mse_held)


def noise_stage(rec: Record) -> dict:
    """Stage 2: the noise floor of the (reduced) record (:func:`noise_estimate`)."""
    return noise_estimate(rec.uw, rec.yw, rec.nominal.u0, rec.problem.quant)


def fit_candidates(rec: Record, sigma: float) -> Candidates:
    """Stage 3: the re-calibrated nominal, every candidate alone, the ranking (a candidate
    that does not apply to the record is listed last with a note)."""
    P, mask = rec.problem, rec.mask
    base = P.fit((), mask)
    fits = {c: P.fit((c,), mask, start=base) for c in rec.cands}
    best_rms = math.sqrt(min([base.mse_held] + [f.mse_held for f in fits.values()]))
    s_ref = max(min(sigma, best_rms), 1e-12 * max(1.0, P.sc.y_range))
    out = Candidates(base, fits, [], s_ref)
    for c, f in fits.items():
        sc, sig = out.score(f, base)
        out.ranking.append({"effect": c, "gap_after": math.sqrt(f.mse_held), "score": sc,
                            "significant": sig, "params": f.params.get(c, {})})
    for c in rec.candidates:
        if c not in fits:
            out.ranking.append({"effect": c, "gap_after": math.sqrt(base.mse_held),
                                "score": 0.0, "significant": False, "params": {},
                                "note": _(
                                        "not applicable: the output shows no quantisation grid")})
    out.ranking.sort(key=lambda r: ("note" in r, -r["score"]))
    for r in out.ranking:
        if r["significant"] and r["effect"] == "periodic" and not stationary(
                fits["periodic"], base, rec.blocks):
            r["significant"] = False
            r["note"] = (_(
                    "not a stationary disturbance: it helps only some stretches of the record "
                    "(ringing after input changes, not hum)"))
        if r["significant"]:
            rel = determination(P, fits[r["effect"]], r["effect"], mask)
            r["determined"] = rel <= DETERMINED_REL
            r["uncertainty"] = rel
            if not r["determined"]:
                r["significant"] = False
                r["note"] = (_(
                        "not determined by the record: its parameters' uncertainty is {rel:.2g} "
                        "of their value").format(rel=rel))
    return out


def stationary(f: Fit, ref: Fit, blocks: np.ndarray, share: float = 2.0 / 3.0) -> bool:
    """True when ``f`` improves on ``ref`` in at least ``share`` of the held-out blocks: a
    disturbance that is there all the time (hum) helps everywhere; a sinusoid fitted to
    ringing after the input changes helps only the blocks that hold them."""
    d = ref.held_sq - f.held_sq
    ids = np.unique(blocks)
    better = [float(np.mean(d[blocks == b])) > 0 for b in ids]
    return bool(np.mean(better) >= share) if better else False


def determination(P: "_Problem", fit: Fit, effect: str, mask: np.ndarray) -> float:
    """How well the record determines ``effect``'s parameters in ``fit``: the largest
    ratio of a parameter's standard uncertainty to its distance from "no effect" (a width of
    0, a limit never reached, a rate or a frequency's amplitude of 0, a gain factor of 1).
    The nonlinear parameters by the Jacobian of the (profiled) residual, the linear ones by
    the regression; both scaled by the fit's residual variance. Quantisation, read off the
    lattice of the samples, is always determined."""
    if effect == "quantization":
        return 0.0
    s2 = max(fit.mse_fit, 1e-300)
    rels = []
    layout, lo, hi = P._layout(fit.effects)
    fitted = tuple(e for e in fit.effects if e != "quantization")
    sl = dict(layout).get(effect)
    if sl is not None and fit.nominal is None:
        x = np.asarray(fit.x, float)
        cols = []
        for i in range(x.size):
            step = 1e-4 * max(1.0, abs(x[i]))
            xp, xm = x.copy(), x.copy()
            xp[i] = min(x[i] + step, hi[i])
            xm[i] = max(x[i] - step, lo[i])
            if xp[i] == xm[i]:
                cols.append(np.zeros(int(mask.sum())))
                continue
            yp = P._simulate(fitted, xp, layout, mask)[4][mask]
            ym = P._simulate(fitted, xm, layout, mask)[4][mask]
            cols.append((yp - ym) / (xp[i] - xm[i]))
        J = np.column_stack(cols)
        cov = s2 * np.linalg.pinv(J.T @ J)
        sd = np.sqrt(np.maximum(np.diag(cov), 0.0))[sl]
        xv = x[sl]
        if effect == "saturation":
            for v, d in zip(xv, sd):
                if v < 0.999:
                    rels.append(d / max(1.0 - v, 1e-12))
            if not rels:
                return math.inf
        elif effect == "rate_limit":
            rels.append(float(sd[0]) / 2.0)        # log-rate: an e-fold is the value's size
        else:
            rels += [float(d) / max(abs(float(v)), 1e-300) for v, d in zip(xv, sd)]
    if effect in ("offset", "drift", "periodic", "commutator_ripple", "gain_error"):
        if fit.nominal is not None:       # re-fitted linear part: judged when it was added
            return float(max(rels)) if rels else 0.0
        sresp = P._response(fitted, fit.x, layout)[2]
        labels, X = output_columns(fitted, P.t, fit.params, sresp)
        A = np.column_stack((sresp, X))[mask]
        cov = s2 * np.linalg.pinv(A.T @ A)
        sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
        coef = [fit.g] + [fit.c[k] for k in labels]
        if effect == "gain_error":
            rels.append(sd[0] / max(abs(fit.g - 1.0), 1e-300))
        else:
            idx = [i + 1 for i, k in enumerate(labels)
                   if (effect == "offset" and k == "offset") or (effect == "drift" and k == "drift")
                   or (effect == "periodic" and k[:3] in ("sin", "cos"))
                   or (effect == "commutator_ripple" and k in ("rsin", "rcos"))]
            z = [abs(coef[i]) / max(sd[i], 1e-300) for i in idx]
            rels.append(1.0 / max(max(z), 1e-300))
    return float(max(rels)) if rels else 0.0


@dataclass
class Selection:
    """Stage 4: the chosen set of effects and the candidates tied with its members."""

    chosen: Fit
    ties: dict                      # tied candidate -> the chosen effect it cannot be told from


def select_effects(rec: Record, cand: Candidates, second_effect: bool = True,
                   refit_linear: bool = True) -> Selection:
    """Stage 4: the best significant, determined candidate; the candidates tied with it
    (also compared with the linear part re-fitted); further effects while the held-out gap is
    above SECOND_EFFECT_RATIO x the floor (at most MAX_EFFECTS, each significant and
    determined on top of the others), a pair search when greedy stacking stays far off,
    backward elimination, and the lattice of a quantised output."""
    P, mask, blocks = rec.problem, rec.mask, rec.blocks
    fits, base, s_ref = cand.fits, cand.base, cand.s_ref
    penalised, score = cand.penalised, cand.score
    winners = [r for r in cand.ranking if r["significant"]]
    lp0 = LinearParams.of(rec.nominal) if refit_linear else None
    if winners and lp0 is not None and lp0.size:
        # a nominal whose linear part is off (a damping error) is not a missing effect: when
        # re-fitting the poles and zeros alone does better on held-out data than the best
        # candidate, no effect is named (the linear re-fit of stage 5 then reports it)
        lin_only = P.fit_linear(base, mask, lp0)
        if penalised(lin_only, base) < penalised(fits[winners[0]["effect"]], base):
            winners = []
    chosen = base
    tied: list[str] = []
    tied_more: list = []
    if winners:
        first = fits[winners[0]["effect"]]
        chosen = first
        pen0 = penalised(first, base)
        lp = LinearParams.of(rec.nominal) if refit_linear else None
        refits = {}
        if lp is not None and lp.size and math.sqrt(first.mse_held) > SECOND_EFFECT_RATIO * s_ref:
            # a model whose linear part is off can favour the wrong look-alike: compare the
            # close runners-up with the linear part re-fitted too
            for r in winners[:TIE_REFIT]:
                if fits[r["effect"]].mse_held <= 2.0 * first.mse_held:
                    refits[r["effect"]] = P.fit_linear(fits[r["effect"]], mask, lp)
        for r in winners[1:]:
            f = fits[r["effect"]]
            c = r["effect"]
            if _tied(first, f, blocks, pen0, penalised(f, base)):
                tied.append(c)
            elif c in refits and first.effects[0] in refits:
                a, b = refits[first.effects[0]], refits[c]
                if b.mse_held <= a.mse_held or _tied(a, b, blocks, a.mse_held, b.mse_held):
                    tied.append(c)
        while (second_effect and len(chosen.effects) < MAX_EFFECTS
               and math.sqrt(chosen.mse_held) > SECOND_EFFECT_RATIO * s_ref):
            tried = []
            for c in rec.cands:
                if c in chosen.effects:
                    continue
                f2 = P.fit(chosen.effects + (c,), mask, start=chosen)
                sc2, sig2 = score(f2, chosen)
                if sig2 and determination(P, f2, c, mask) <= DETERMINED_REL:
                    tried.append((sc2, c, f2))
            if not tried:
                break
            tried.sort(key=lambda r: -r[0])
            best2 = tried[0][2]
            pen_b = penalised(best2, chosen)
            for _unused, c, f2 in tried[1:]:
                if _tied(best2, f2, blocks, pen_b, penalised(f2, chosen)):
                    tied_more.append((c, tried[0][1]))
            chosen = best2
        if (second_effect and len(winners) >= 2
                and math.sqrt(chosen.mse_held) > UNEXPLAINED_RATIO * s_ref):
            lead = [r["effect"] for r in winners[:PAIR_SEARCH]]
            best_pair = None
            for i, a in enumerate(lead):
                for b in lead[i + 1:]:
                    if {a, b} <= set(chosen.effects):
                        continue
                    fp = P.fit((a, b), mask, start=fits[a])
                    if best_pair is None or fp.mse_held < best_pair.mse_held:
                        best_pair = fp
            if best_pair is not None and best_pair.mse_held < (1.0 - MIN_REL) * chosen.mse_held:
                chosen = best_pair
                tied_more.clear()
    # backward elimination: an effect the others make redundant (or that they leave
    # undetermined) is dropped when the rest do as well on held-out data
    while len(chosen.effects) > 1:
        worst = None
        for e in chosen.effects:
            rest = tuple(x for x in chosen.effects if x != e)
            fr = P.fit(rest, mask, start=chosen)
            sc_e, sig_e = score(chosen, fr)
            if sig_e and determination(P, chosen, e, mask) > DETERMINED_REL:
                sig_e = False
            if not sig_e and (worst is None or sc_e < worst[0]):
                worst = (sc_e, fr)
        if worst is None:
            break
        chosen = worst[1]
    ties = {c: first.effects[0] for c in tied} if winners else {}
    ties.update({c: partner for c, partner in tied_more if c not in ties})
    ties = {c: p for c, p in ties.items() if c not in chosen.effects and p in chosen.effects}
    # the lattice of the samples: an output on a grid whose q^2/12 is a sizeable part of what
    # the model leaves is quantised, whether or not rounding the prediction helps the MSE
    if (P.quant is not None and "quantization" in rec.cands
            and "quantization" not in chosen.effects
            and (second_effect or not chosen.effects)
            and P.quant[0] ** 2 / 12.0 >= QUANT_SHARE * chosen.mse_held):
        fq = P.fit(chosen.effects + ("quantization",), mask, start=chosen)
        if fq.mse_held <= 1.02 * chosen.mse_held:
            chosen = fq
    return Selection(chosen, ties)


def refit_linear_part(rec: Record, cand: Candidates, chosen: Fit,
                      refit_linear: bool = True) -> tuple[Fit, dict]:
    """Stage 5: re-fit the linear part with the effects in (each pole and zero within the
    tolerance of :mod:`~labkit.discrepancy.linear`); kept when significant on held-out data.
    Returns (chosen, what moved)."""
    linear = {"applied": False, "moves": []}
    lp = LinearParams.of(rec.nominal) if refit_linear else None
    if (lp is not None and lp.size
            and math.sqrt(chosen.mse_held) > SECOND_EFFECT_RATIO * cand.s_ref):
        fl = rec.problem.fit_linear(chosen, rec.mask, lp)
        sc_l, sig_l = cand.score(fl, chosen)
        linear.update({"tried": True, "score": sc_l, "gap_held": math.sqrt(fl.mse_held),
                       "tolerance": lp.tol})
        if sig_l:
            linear.update({"applied": True, "moves": lp.moves(fl.lin_x, chosen.a)})
            chosen = fl
    return chosen, linear


def explained_verdict(held_aug: float, held_recal: float, floor: float, white: bool,
                      noise_coloured: bool, named: bool) -> str:
    """How much of the record the final model explains: ``"fully"`` when its held-out gap is
    within EXPLAINED_RATIO x the noise floor and what it leaves is white (or the noise is
    known to be coloured, from the pre-trigger segment); ``"partly"`` when named effects
    remove at least half the re-calibrated model's held-out mean-square gap but not all of
    it; ``"no"`` otherwise (nothing named, or what is named removes too little)."""
    floor = max(floor, 1e-300)
    if held_aug <= EXPLAINED_RATIO * floor and (white or noise_coloured):
        return "fully"
    if named and held_aug ** 2 <= 0.5 * held_recal ** 2:
        return "partly"
    return "no"


def build_report(rec: Record, noise: dict, cand: Candidates, sel: Selection, chosen: Fit,
                 linear: dict, t_start: float) -> Diagnosis:
    """Stage 6: refit the chosen model on the whole record, measure the gaps on every sample
    of the original time base, the whiteness of what is left, the localisation, the verdict
    (``explained``, the ties) and the plain-language report."""
    P, nominal, tb = rec.problem, rec.nominal, rec.tb
    t, u, y = rec.t, rec.u, rec.y
    full = np.ones(rec.yw.size, bool)
    if chosen.nominal is not None:
        P_final = _Problem(chosen.nominal, tb, rec.uw, rec.yw, rec.gain_tol, 0.0)
        final = P_final.fit(chosen.effects, full, start=chosen)
        final.nominal = chosen.nominal
    else:
        final = P.fit(chosen.effects, full, start=chosen)
    recal = P.fit((), full, start=cand.base)
    aug = final.model(nominal)
    effect = chosen.effects[0] if chosen.effects else "none"
    params = dict(aug.effects.get(effect, {}))
    recal_model = recal.model(nominal)
    y_nom = AugmentedModel(nominal).simulate_dt(rec.tb_full, u)
    y_rec = recal_model.simulate_dt(rec.tb_full, u) if rec.reduction else recal.yhat
    y_aft = aug.simulate_dt(rec.tb_full, u) if rec.reduction else final.yhat
    noise["whiteness"] = whiteness(y - y_aft)
    sigma = noise["floor"]
    sc_full = Scales.of(u, y, nominal.u0, rec.tb_full.dt, rec.tau, nominal.y0)
    loc = localise(t, u, y, y_rec, sigma, sc_full)
    held_aug = math.sqrt(chosen.mse_held)
    held_recal = math.sqrt(cand.base.mse_held)
    explained = explained_verdict(
        held_aug, held_recal, sigma, noise["whiteness"]["white"],
        bool(noise.get("coloured")),
        bool(chosen.effects))
    diag = Diagnosis(
        effect=effect, params=params, gap_before=_rms(y - y_nom), gap_after=_rms(y - y_aft),
        noise_floor=sigma, ranking=cand.ranking, explanation="", model=aug,
        effects=list(chosen.effects),
        recalibration={"gain": recal.g, "time_scale": recal.a,
                       "gap": _rms(y - y_rec), "gain_tol": rec.gain_tol,
                       "time_tol": rec.time_tol},
        holdout={"nominal": math.sqrt(_held(rec.yw - AugmentedModel(nominal).simulate_dt(
                     tb, rec.uw), rec.mask)),
                 "recalibrated": held_recal, "augmented": held_aug,
                 "noise_ref": cand.s_ref},
        localisation=loc, t=t, u=u, y=y, y_nominal=y_nom, y_recalibrated=y_rec,
        y_after=y_aft, units=rec.units, indistinguishable=list(sel.ties), ties=dict(sel.ties),
        linear=linear, time_base=rec.tb_full.describe(),
        time_base_uniform=bool(rec.tb_full.uniform), data_reduction=rec.reduction,
        noise=noise, record_features=record_features(u, nominal.u0), nominal=nominal,
        explained=explained)
    diag.next_experiment = suggest(diag) if sel.ties else ""
    diag.explanation = explain(diag)
    diag.elapsed_s = time.perf_counter() - t_start
    return diag


def _diagnose(model, t, u=None, y=None, *, u0: float | None = None, y0: float | None = None,
              gain_tol: float = 0.10, time_tol: float = 0.20, candidates=CANDIDATES,
              second_effect: bool = True, refit_linear: bool = True,
              units: dict | None = None) -> Diagnosis:
    """Compare ``model`` with the measured record (t, u, y); name the missing effect(s).

    ``model``: a :class:`NominalModel`, a python-control SISO system (with ``u0``, ``y0``) or
    the MODEL.json dict. ``t`` may also be a :class:`labkit.io.capture.Capture` with channels
    ``u`` and ``y``. ``gain_tol``/``time_tol``: how far the nominal gain and time scale may be
    re-calibrated (a gain off by more is the ``gain_error`` effect). ``candidates``: the
    effects to try (default: the whole library); ``second_effect``: keep adding effects while
    one is significant on held-out data; ``refit_linear``: re-fit the nominal's poles and
    zeros (within +/-30 %) once the effects are in. See the module docstring.

    The stages, each a function: :func:`prepare_record` (time base and record),
    :func:`noise_stage`, :func:`fit_candidates`, :func:`select_effects` (with ties),
    :func:`refit_linear_part`, :func:`build_report`.

    The model is simulated from rest at the operating point, as ``y - y0 = G (u - u0)``
    says: the record should start with the plant at rest at (u0, y0), or with an input
    step from u0 at its first sample (a record starting mid-transient shows up as a
    discrepancy of the start).
    """
    t_start = time.perf_counter()
    rec = prepare_record(model, t, u, y, u0=u0, y0=y0, gain_tol=gain_tol, time_tol=time_tol,
                         candidates=candidates, units=units)
    noise = noise_stage(rec)
    cand = fit_candidates(rec, noise["floor"])
    sel = select_effects(rec, cand, second_effect, refit_linear)
    chosen, linear = refit_linear_part(rec, cand, sel.chosen, refit_linear)
    return build_report(rec, noise, cand, sel, chosen, linear, t_start)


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
    dt = TimeBase(t)
    v = u - u0
    if not np.any(v):
        raise DiscrepancyError(_("the input never leaves u0: no response to fit a model to"))
    e = y - y0

    def resid(p):
        tau = math.exp(p[0])
        s = LinearSim(NominalModel([1.0], [tau, 1.0]), dt).response(v)
        k = float(s @ e) / float(s @ s)
        return e - k * s

    span = dt.duration
    grid = np.log(np.geomspace(2 * dt.dt, span, 12))
    p0 = min(grid, key=lambda g: float(np.sum(resid([g]) ** 2)))
    sol = least_squares(resid, [p0], bounds=([math.log(dt.dt / 10)], [math.log(10 * span)]))
    tau = math.exp(sol.x[0])
    s = LinearSim(NominalModel([1.0], [tau, 1.0]), dt).response(v)
    k = float(s @ e) / float(s @ s)
    return NominalModel([k], [tau, 1.0], u0=u0, y0=y0, name=name)
