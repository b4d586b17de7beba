"""Plant identification from a step record (seed 000 section 2.2, seed 003 section 2).

Two routes, as in the seed:

1. **Equivalents from figures of merit** (seed 000 eqs 6-12, corrected per the errata):
   ``first_order_from_band_time`` (eqs 6-7), ``second_order_from_figures`` (eqs 8-11; eq 12
   is the same recipe applied to the whole plant).
2. **Least-squares fits** (``fit_step``, scipy.optimize.least_squares) of a model to a step
   of known input levels ``u0 -> u1`` at ``t0``:

   ============  ====================================================================
   ``first``     ``K / (tau s + 1)``
   ``fopdt``     ``K e^{-theta s} / (tau s + 1)`` (seed 003's thermal model)
   ``second``    ``K wn^2 / (s^2 + 2 zeta wn s + wn^2)`` (``delay=True`` adds e^{-theta s})
   ``third``     ``K a/(s + a) * wn^2/(s^2 + 2 zeta wn s + wn^2)`` (eq 13: RC block x
                 Sallen-Key block)
   ============  ====================================================================

   The record is modelled as ``y(t) = b + K (u1 - u0) h(t - t0 - theta)`` where ``h`` is the
   unit-DC-gain step response and ``b`` the (fitted) initial level, so a plant that settles
   a few mV off its input (op-amp offsets) is fitted without bias. The step response is
   evaluated in closed form from the poles, so a fit takes a few tens of milliseconds.

``FitReport`` holds the parameters, the transfer function (``num``/``den``, seconds), the
RMS residual, fit % = ``100 (1 - ||e|| / ||y - mean(y)||)`` and a residual plot.

Around the fit: :func:`fit_percent` (the one definition of fit %, used by every chapter),
:func:`input_step` (u0, u1 and t0 read from a recorded input column), :func:`pick_output`
(which channel of a capture is the plant output, and why; a trigger channel is refused),
:func:`identify_capture` (all of it on one capture) and :func:`board_from_fit` (the board
file, ``labkit.plant.IdentifiedPlant``, of a fit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control as ct
import numpy as np
from scipy.optimize import least_squares

from labkit import LabkitError
from labkit import specs
from labkit.metrics import MetricsError, model_step_metrics, step_metrics
from labkit.io.capture import INPUT_NAMES, Capture
from labkit.io.tektronix import trigger_reason
from labkit.plant import IdentifiedPlant
from labkit.i18n import _

MODELS = ("first", "fopdt", "second", "third")

#: a record longer than this is fitted on every k-th sample (k = ceil(n / FIT_SAMPLES)); the
#: RMS residual and fit % are computed on every sample
FIT_SAMPLES = 20_000


class IdentifyError(LabkitError, ValueError):
    """Bad arguments to an identification (unknown model, no step, bad levels, a trigger
    channel as output)."""


def fit_percent(measured, predicted) -> float:
    """Normalised fit ``100 (1 - ||y - yhat|| / ||y - mean(y)||)`` [%] (100: perfect; 0: no
    better than the mean; negative: worse). The one definition every chapter uses."""
    y = np.asarray(measured, dtype=float)
    yh = np.asarray(predicted, dtype=float)
    if y.shape != yh.shape:
        raise IdentifyError(_(
                "fit %: measured and predicted differ in shape, {y_shape} and {yh_shape}").format(
                y_shape=y.shape, yh_shape=yh.shape))
    den = float(np.linalg.norm(y - y.mean()))
    if den == 0.0:
        raise IdentifyError(_("fit % undefined: the measured signal is constant"))
    return 100.0 * (1.0 - float(np.linalg.norm(y - yh)) / den)


# ----------------------------------------------------------- equivalents (eqs 6-12) ----

def first_order_from_band_time(t_band: float, band: float = 0.05, gain: float = 1.0):
    """First-order equivalent ``gain p / (s + p)`` from the time to enter the band
    (seed 000 eqs 6-7, corrected: tau = 1.629 ms and ``613.9/(s + 613.9)`` for
    t95% = 4.88 ms; the seed prints "613.9 [s]" and a numerator of 631.9)."""
    p = 1.0 / specs.tau_from_band_time(t_band, band)
    return ct.tf([gain * p], [1.0, p], name="H_AB")


def second_order_from_figures(overshoot: float, peak_time: float, gain: float = 1.0,
                              name: str = "H_BC"):
    """Second-order equivalent ``gain wn^2/(s^2 + 2 zeta wn s + wn^2)`` from the overshoot
    [%] and peak time [s] (seed 000 eqs 8-11, corrected: no ``2 pi`` factor on wn; with
    Mp = 16.3265 % and t_pk = 33.4 ms it is 11792/(s^2 + 108.5 s + 11792)). Applied to the
    whole plant it gives eq 12. Returns (tf, zeta, wn)."""
    zeta = specs.zeta_from_overshoot(overshoot)
    wn = specs.wn_from_peak_time(peak_time, zeta)
    return ct.tf([gain * wn ** 2], [1.0, 2 * zeta * wn, wn ** 2], name=name), zeta, wn


# ------------------------------------------------------------ step response kernels ----

def unit_step_from_poles(poles, tau) -> np.ndarray:
    """Step response of the all-pole, unit-DC-gain system with these (stable) poles at
    times ``tau`` (zero for tau < 0): ``1 + sum_i c_i exp(p_i tau)`` with the residues
    ``c_i = prod(-p) / (p_i prod_{j != i}(p_i - p_j))``. Poles closer than 1e-6 (relative)
    are separated by that much (error of order 1e-6 at a double or triple pole)."""
    p = np.array(poles, dtype=complex)
    scale = max(np.abs(p).max(), 1e-300)
    for i in range(p.size):  # separate (near-)coincident poles
        for j in range(i):
            if abs(p[i] - p[j]) < 1e-6 * scale:
                p[i] = p[i] * (1 + 2e-6 * (i + 1)) + 1e-6j * scale * (i - j)
    tau = np.asarray(tau, dtype=float)
    pos = np.maximum(tau, 0.0)
    prod_all = np.prod(-p)
    y = np.ones_like(pos, dtype=complex)
    for i, pi in enumerate(p):
        others = np.delete(p, i)
        c = prod_all / (pi * np.prod(pi - others))
        y += c * np.exp(pi * pos)
    out = np.real(y)
    out[tau <= 0] = 0.0
    return out


def _second_poles(wn: float, zeta: float) -> list[complex]:
    d = complex(zeta * zeta - 1.0) ** 0.5
    return [wn * (-zeta + d), wn * (-zeta - d)]


@dataclass
class _Spec:
    names: tuple[str, ...]          # dynamic parameter names (after b, K)
    poles: callable                 # params -> poles
    den: callable                   # params -> (den coefficients, DC numerator)
    log: tuple[bool, ...]           # parameter fitted in log scale


def _den_first(tau):
    return [tau, 1.0], 1.0


def _den_second(wn, zeta):
    return [1.0, 2 * zeta * wn, wn * wn], wn * wn


def _den_third(a, wn, zeta):
    den = np.polymul([1.0, a], [1.0, 2 * zeta * wn, wn * wn])
    return list(den), a * wn * wn


_SPECS = {
    "first": _Spec(("tau",), lambda tau: [-1.0 / tau], _den_first, (True,)),
    "second": _Spec(("wn", "zeta"), _second_poles, _den_second, (True, False)),
    "third": _Spec(("a", "wn", "zeta"),
                   lambda a, wn, zeta: [-a] + _second_poles(wn, zeta), _den_third,
                   (True, True, False)),
}


# --------------------------------------------------------------------- the report ----

@dataclass
class FitReport:
    """Result of ``fit_step``: parameters, model, residual and goodness of fit."""

    model: str
    params: dict
    num: list
    den: list
    delay: float
    rms: float
    fit_percent: float
    t: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    yhat: np.ndarray = field(repr=False)
    u0: float = 0.0
    u1: float = 1.0
    t0: float = 0.0
    stderr: dict = field(default_factory=dict)
    #: where the input levels u0, u1, t0 came from: "recorded" (the input column), "given"
    #: (arguments), "assumed" (seed 000's step: neither recorded nor given)
    levels: str = "given"

    @property
    def residuals(self) -> np.ndarray:
        return self.y - self.yhat

    def tf(self, name: str | None = None):
        """The fitted transfer function (python-control, delay not included)."""
        return ct.tf(self.num, self.den, name=name or f"G_{self.model}")

    def predict(self, t, u0: float | None = None, u1: float | None = None,
                t0: float | None = None) -> np.ndarray:
        """The fitted model's response at times ``t`` to a step u0 -> u1 at t0."""
        u0 = self.u0 if u0 is None else u0
        u1 = self.u1 if u1 is None else u1
        t0 = self.t0 if t0 is None else t0
        return _model_response(self.model, self.params, np.asarray(t, float), u0, u1, t0)

    def as_dict(self) -> dict:
        """``{"num", "den", "delay", "rms", "fit_percent", "model", "params"}``."""
        return {"num": [float(x) for x in self.num], "den": [float(x) for x in self.den],
                "delay": float(self.delay), "rms": float(self.rms),
                "fit_percent": float(self.fit_percent), "model": self.model,
                "params": {k: float(v) for k, v in self.params.items()}}

    def summary(self, unit: str = "V") -> str:
        """Parameters and fit quality, fixed format."""
        lines = [_(
                "model {model}: rms {rms:.5f} {unit}, fit {fit_percent:.2f} %").format(
                model=self.model, rms=self.rms, unit=unit, fit_percent=self.fit_percent)]
        for k, v in self.params.items():
            err = self.stderr.get(k)
            pm = f" +/- {err:.3g}" if err is not None and math.isfinite(err) else ""
            lines.append(f"  {k:<6} = {v:.6g}{pm}")
        return "\n".join(lines)

    def plot(self, ax=None, title: str | None = None, scale: float = 1e3, unit: str = "V"):
        """Data, fit and residual (two stacked axes, residual in milli-``unit``); returns the
        figure. Times in ms by default (``scale = 1e3``; 1.0 for seconds)."""
        import matplotlib.pyplot as plt

        if ax is None:
            fig, (a1, a2) = plt.subplots(2, 1, sharex=True, figsize=(6, 4),
                                         gridspec_kw={"height_ratios": [2, 1]})
        else:
            a1, a2 = ax
            fig = a1.figure
        a1.plot(self.t * scale, self.y, ".", ms=2, label="data")
        a1.plot(self.t * scale, self.yhat, "-", lw=1.2, label=f"{self.model} fit")
        a1.legend(loc="lower right", fontsize=8)
        a1.set_ylabel(f"y [{unit}]")
        if title:
            a1.set_title(title)
        a2.plot(self.t * scale, self.residuals * 1e3, lw=0.8)
        a2.axhline(0, color="k", lw=0.5)
        a2.set_ylabel(f"residual [m{unit}]")
        a2.set_xlabel("t [ms]" if scale == 1e3 else "t [s]" if scale == 1.0 else "t")
        fig.tight_layout()
        return fig

    plot_residuals = plot


# ----------------------------------------------------------------------- fitting ----

def _split(model: str, theta):
    """params vector -> (b, K, dynamic params tuple, delay)."""
    spec = _SPECS["first" if model == "fopdt" else model]
    n = len(spec.names)
    b, K = theta[0], theta[1]
    dyn = tuple(math.exp(v) if lg else v for v, lg in zip(theta[2:2 + n], spec.log))
    delay = theta[2 + n] if len(theta) > 2 + n else 0.0
    return b, K, dyn, delay


def _model_response(model, params, t, u0, u1, t0):
    spec = _SPECS["first" if model == "fopdt" else model]
    dyn = tuple(params[k] for k in spec.names)
    h = unit_step_from_poles(spec.poles(*dyn), t - t0 - params.get("delay", 0.0))
    return params["b"] + params["K"] * (u1 - u0) * h


def _initial_guesses(model, t, y, u0, u1, t0):
    """Starting points from the figures of merit of the record (several for 'third')."""
    try:
        m = step_metrics(t, y, t0=t0)
    except MetricsError as exc:
        raise IdentifyError(_("cannot fit a step model: {exc}").format(exc=exc)) from None
    K = (m.yinf - m.y0) / (u1 - u0)
    tr = max(m.rise_time, 1e-12)
    t50 = max(m.delay_time, 1e-12)
    if m.overshoot > 0.5:
        zeta = specs.zeta_from_overshoot(min(m.overshoot, 95.0))
        wn = specs.wn_from_peak_time(max(m.peak_time, 1e-12), zeta)
    else:
        zeta, wn = 0.9, 2.0 / tr
    tau = tr / math.log(9.0)
    theta = max(t50 - tau * math.log(2.0), 0.0)
    if model in ("first", "fopdt"):
        starts = [[m.y0, K, math.log(tau)]]
        if model == "fopdt":
            starts = [[m.y0, K, math.log(tau), theta], [m.y0, K, math.log(tau * 1.5), theta * .5]]
    elif model == "second":
        starts = [[m.y0, K, math.log(wn), zeta]]
    else:
        starts = [[m.y0, K, math.log(f * wn), math.log(wn), zeta] for f in (3.0, 6.0, 15.0)]
    return starts, m


def fit_step(t, y, model: str = "second", u0: float = 0.0, u1: float = 1.0,
             t0: float = 0.0, delay: bool | None = None) -> FitReport:
    """Least-squares fit of ``model`` (see the module table) to the record ``(t, y)`` of a
    step ``u0 -> u1`` applied at ``t0``.

    ``delay``: fit a dead time too (always for ``fopdt``, never for ``first``; optional for
    ``second`` and ``third``). The pre-step samples (t < t0) take part in the fit (they pin
    the initial level ``b``). Gain ``K`` is in output units per input unit. Records longer
    than :data:`FIT_SAMPLES` are fitted on every k-th sample (the residual and fit % on all).
    """
    if model not in MODELS:
        raise IdentifyError(_(
                "unknown model {model!r}; choose one of {join_MODELS}").format(
                model=model, join_MODELS=', '.join(MODELS)))
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1 or t.size < 10:
        raise IdentifyError(_(
                "t and y must be 1-D arrays of the same length (>= 10), got {t_shape} and "
                "{y_shape}").format(t_shape=t.shape, y_shape=y.shape))
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise IdentifyError(_("t and y must not contain NaN or Inf"))
    for name, v in (("u0", u0), ("u1", u1), ("t0", t0)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise IdentifyError(_(
                    "{name} must be a finite number, got {v!r}").format(name=name, v=v))
    if u1 == u0:
        raise IdentifyError(_(
                "input levels u0 and u1 are equal ({u0}): no step to fit").format(u0=u0))
    if model == "fopdt":
        delay = True
    elif model == "first":
        if delay:
            raise IdentifyError(_("model 'first' has no delay; use model 'fopdt'"))
        delay = False
    delay = bool(delay)
    starts, m0 = _initial_guesses(model, t, y, u0, u1, t0)
    spec = _SPECS["first" if model == "fopdt" else model]
    span = float(t[-1] - t0)
    dtmin = float(np.min(np.diff(t)))
    full = max(float(t[-1] - t[0]), dtmin)
    # time constants between dt/100 and 1000 x the record; rates (wn, a) the inverse
    lo, hi = [-np.inf, -np.inf], [np.inf, np.inf]
    for name, lg in zip(spec.names, spec.log):
        if not lg:                      # zeta
            lo.append(1e-3), hi.append(20.0)
        elif name == "tau":
            lo.append(math.log(dtmin / 100)), hi.append(math.log(1000 * full))
        else:
            lo.append(math.log(1 / (1000 * full))), hi.append(math.log(100 / dtmin))
    if delay:
        lo.append(0.0)
        hi.append(max(span, 1e-12))
    yscale = max(float(np.std(y)), 1e-12)
    # long records: fit on every k-th sample (at most FIT_SAMPLES), judge on all of them
    k = max(1, math.ceil(t.size / FIT_SAMPLES))
    tf, yf = t[::k], y[::k]

    def residual(theta):
        b, K, dyn, d = _split(model, theta)
        h = unit_step_from_poles(spec.poles(*dyn), tf - t0 - d)
        return (b + K * (u1 - u0) * h - yf) / yscale

    best = None
    for x0 in starts:
        x0 = list(x0)
        if delay and len(x0) == 2 + len(spec.names):
            x0.append(0.0)
        x0 = np.clip(x0, np.array(lo) + 1e-9, np.array(hi) - 1e-9)
        sol = least_squares(residual, x0, bounds=(lo, hi), x_scale="jac", method="trf",
                            xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=2000)
        if best is None or sol.cost < best.cost:
            best = sol
    b, K, dyn, d = _split(model, best.x)
    params = {"b": b, "K": K}
    params.update(dict(zip(spec.names, dyn)))
    if delay:
        params["delay"] = d
    den, dcnum = spec.den(*dyn)
    num = [K * dcnum]
    yhat = _model_response(model, params, t, u0, u1, t0)
    e = y - yhat
    rms = float(np.sqrt(np.mean(e ** 2)))
    fit = fit_percent(y, yhat)
    stderr = _stderr(best, model, spec, delay, e[::k], yscale)
    return FitReport(model=model, params=params, num=[float(v) for v in num],
                     den=[float(v) for v in den], delay=float(d if delay else 0.0), rms=rms,
                     fit_percent=fit, t=t, y=y, yhat=yhat, u0=float(u0), u1=float(u1),
                     t0=float(t0), stderr=stderr)


def _stderr(sol, model, spec, delay, e, yscale) -> dict:
    """Standard errors from the Jacobian (white-noise assumption: optimistic for
    correlated residuals such as averaged scope records)."""
    J = sol.jac * yscale
    dof = max(e.size - J.shape[1], 1)
    s2 = float(e @ e) / dof
    try:
        cov = np.linalg.inv(J.T @ J) * s2
    except np.linalg.LinAlgError:
        return {}
    sd = np.sqrt(np.abs(np.diag(cov)))
    names = ["b", "K"] + list(spec.names) + (["delay"] if delay else [])
    out = {}
    for i, name in enumerate(names):
        if 2 <= i < 2 + len(spec.names) and spec.log[i - 2]:
            out[name] = float(sd[i] * math.exp(sol.x[i]))  # d(exp x) = exp(x) dx
        else:
            out[name] = float(sd[i])
    return out


def fit_capture(cap, channel: str, model: str = "second", u0: float = 1.0, u1: float = 1.5,
                t0: float = 0.0, delay: bool | None = None) -> FitReport:
    """``fit_step`` on one channel of a ``labkit.io.capture.Capture``."""
    return fit_step(cap.t, cap[channel], model=model, u0=u0, u1=u1, t0=t0, delay=delay)


# ------------------------------------------------------------- model comparisons ----

def simulate_step(sys, t, u0: float = 1.0, u1: float = 1.5, t0: float = 0.0,
                  baseline: float | None = None, delay: float = 0.0) -> np.ndarray:
    """Response of a python-control model to a step u0 -> u1 at t0, sampled at ``t``.

    Starts from steady state: ``baseline`` (default ``G(0) u0``) before the step. Used to
    set eq 12, eq 13 and fitted models beside a measured record.
    """
    t = np.asarray(t, dtype=float)
    dc = float(np.real(ct.dcgain(sys)))
    y0 = dc * u0 if baseline is None else baseline
    tau = t - t0 - delay
    out = np.full(t.shape, y0, dtype=float)
    post = tau >= 0
    if post.any():
        tt = tau[post]
        grid = np.linspace(0.0, tt.max(), max(2001, 4 * tt.size))
        h = np.squeeze(ct.step_response(sys, T=grid).outputs)
        out[post] = y0 + (u1 - u0) * np.interp(tt, grid, h)
    return out


def compare_models(t, y, models: dict, u0: float = 1.0, u1: float = 1.5, t0: float = 0.0,
                   band: float = 0.05) -> dict:
    """RMS error and figures of merit of each model against a measured step.

    ``models`` maps a label to a python-control model (or to a ``FitReport``). Each model
    starts from the record's own pre-step level (so a constant offset is not counted as
    model error). Returns {label: {"rms", "fit_percent", "metrics", "y"}} plus the
    record's own metrics under "measured".
    """
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    meas = step_metrics(t, y, t0=t0, band=band)
    out = {"measured": {"rms": 0.0, "fit_percent": 100.0, "metrics": meas, "y": y}}
    for label, mdl in models.items():
        if isinstance(mdl, FitReport):
            yhat = mdl.predict(t, u0, u1, t0)
            sysm, dly = mdl.tf(), mdl.delay
        else:
            sysm, dly = mdl, 0.0
            yhat = simulate_step(mdl, t, u0, u1, t0, baseline=meas.y0)
        e = y - yhat
        out[label] = {
            "rms": float(np.sqrt(np.mean(e ** 2))),
            "fit_percent": fit_percent(y, yhat),
            "metrics": model_step_metrics(sysm, band=band, u0=u0, u1=u1, delay=dly),
            "y": yhat,
        }
    return out


# ------------------------------------------------------ from a capture to a board ----

#: the step of seed 000 (section 2.2: the square wave 1.0 -> 1.5 V at the trigger), used
#: when a capture does not record its input (the scope channels are outputs and trigger)
SEED000_STEP = (1.0, 1.5, 0.0)



@dataclass(frozen=True)
class StepInput:
    """Input levels of a step and where they came from (``how``, one line)."""

    u0: float
    u1: float
    t0: float
    how: str
    end: int | None = None   #: index of the first sample after the step's plateau (or None)


def input_step(t, u, name: str = "u") -> StepInput:
    """``u0``, ``u1`` and ``t0`` of the first step in a recorded input ``u``.

    ``u0`` is the input's first value, ``t0`` the time of the first sample at which it has
    moved by more than half the step (a logged ZOH input holds from its sample's time on),
    ``u1`` the median of the plateau that follows (up to the next change of more than half
    the step, whose index is ``end``)."""
    t = np.asarray(t, dtype=float)
    u = np.asarray(u, dtype=float)
    if u.shape != t.shape or u.size < 3 or not np.all(np.isfinite(u)):
        raise IdentifyError(_(
                "input column {name!r}: needs >= 3 finite samples beside t").format(name=name))
    u_start = float(u[0])
    span = float(np.max(np.abs(u - u_start)))
    if span == 0.0:
        raise IdentifyError(_(
                "input column {name!r} is constant ({u_start:g}): no step to fit; give "
                "--u0/--u1/--t0 if the input was not recorded here").format(
                name=name, u_start=u_start))
    k = int(np.flatnonzero(np.abs(u - u_start) > 0.5 * span)[0])
    pre = u[:k]
    u0 = float(np.median(pre))
    level = float(u[k])
    away = np.flatnonzero(np.abs(u[k:] - level) > 0.5 * abs(level - u0))
    end = int(k + away[0]) if away.size else None
    u1 = float(np.median(u[k:end]))
    how = (_(
            "from the input column {name!r}: u0 = {u0:.6g}, u1 = {u1:.6g}, t0 = {t_k:.6g} s").format(
            name=name, u0=u0, u1=u1, t_k=t[k])
           + (_(
                   " (fitted up to t = {t_end:.6g} s, where the input changes again)").format(
                   t_end=t[end])
              if end is not None else ""))
    return StepInput(u0, u1, float(t[k]), how, end)


def pick_output(cap, channel: str | None = None) -> tuple[str, str]:
    """``(channel, why)``: the plant output of a capture. Given ``channel``: that one (an
    unknown or trigger channel is refused). Otherwise ``y`` for tables and logs, else the
    first channel (CH1, CH2, ...) that is not the trigger; no silent fallback: ``why`` says
    which was chosen and why, and several candidates with none named ``y`` or CH1 are refused.
    """
    names = list(cap.names)
    src = cap.source or "capture"
    if channel is not None:
        if channel not in names:
            raise IdentifyError(_(
                    "{src}: no channel {channel!r}; channels: {join_names}").format(
                    src=src, channel=channel, join_names=', '.join(names)))
        trig = trigger_reason(cap, channel)
        if trig:
            raise IdentifyError(_(
                    "{src}: channel {channel} cannot be the output: {trig}").format(
                    src=src, channel=channel, trig=trig))
        return channel, f"channel {channel} (--channel)"
    if "y" in names:
        return "y", _("channel y (the output column of the table)")
    inputs = [n for n in names if n in INPUT_NAMES]
    cands = [n for n in names if n not in inputs and not trigger_reason(cap, n)]
    skipped = [f"{n}: {trigger_reason(cap, n)}" for n in names
               if n not in inputs and trigger_reason(cap, n)]
    note = _("; not {skipped}").format(skipped="; ".join(skipped)) if skipped else ""
    if len(cands) == 1:
        return cands[0], _(
                "channel {cands_0} (the only channel that is not an input or the trigger{note})").format(
                cands_0=cands[0], note=note)
    if "CH1" in cands:
        return "CH1", (_(
                "channel CH1 (the first scope channel; others: {value0}; say --channel{note})").format(
                value0=', '.join(c for c in cands if c != 'CH1'), note=note))
    if not cands:
        raise IdentifyError(_(
                "{src}: no output channel: {join_skipped_or_only_inputs}").format(
                src=src, join_skipped_or_only_inputs=', '.join(skipped) or _('only inputs')))
    raise IdentifyError(_(
            "{src}: which channel is the output? choose one with --channel among: {join_cands}").format(
            src=src, join_cands=', '.join(cands)))


def identify_capture(cap, model: str, channel: str | None = None, u0: float | None = None,
                     u1: float | None = None, t0: float | None = None,
                     delay: bool | None = None, input_channel: str | None = None):
    """Fit ``model`` to one capture: the output from :func:`pick_output`; the input levels
    given, else from the input column (``input_channel``, or ``u``/``Q1``/``va``) when the
    capture has one, else seed 000's step (1.0 -> 1.5 V at t = 0, the trigger). Returns
    ``(FitReport, channel, notes)`` where ``notes`` says which channel and levels were used.
    """
    ch, why = pick_output(cap, channel)
    notes = [f"output: {why}"]
    t, y = np.asarray(cap.t), np.asarray(cap[ch])
    given = {k: v for k, v in (("u0", u0), ("u1", u1), ("t0", t0)) if v is not None}
    inp = input_channel or next((n for n in INPUT_NAMES if n in cap.names and n != ch), None)
    if input_channel is not None and input_channel not in cap.names:
        raise IdentifyError(_(
                "{cap_source}: no input column {input_channel!r}; channels: {join_cap_names}").format(
                cap_source=cap.source, input_channel=input_channel, join_cap_names=', '.join(cap.names)))
    if len(given) < 3 and inp is not None:
        st = input_step(t, cap[inp], inp)
        if st.end is not None:
            t, y = t[:st.end], y[:st.end]
        levels = {"u0": st.u0, "u1": st.u1, "t0": st.t0, **given}
        notes.append(f"input: {st.how}" + (f"; given: {', '.join(given)}" if given else ""))
    else:
        levels = dict(zip(("u0", "u1", "t0"), SEED000_STEP)) | given
        if len(given) == 3:
            notes.append(_("input: levels given (--u0, --u1, --t0)"))
        else:
            notes.append(_(
                    "input: not recorded in the capture; u0 = {levels_u0:g}, u1 = {levels_u1:g}, "
                    "t0 = {levels_t0:g} s (").format(
                    levels_u0=levels['u0'], levels_u1=levels['u1'], levels_t0=levels['t0'])
                         + ("given: " + ", ".join(given) + "; " if given else "")
                         + _("otherwise seed 000's step at the trigger)"))
    rep = fit_step(t, y, model=model, delay=delay, **levels)
    rep.levels = ("given" if len(given) == 3 else "recorded" if inp is not None
                  else "assumed")
    return rep, ch, notes


def capture_units(cap, channel: str, input_channel: str | None = None) -> dict:
    """``{"u": ..., "y": ...}``: the units a capture gives its input column (the one
    :func:`identify_capture` reads) and its output ``channel``; unknown ones left out."""
    inp = input_channel or next((n for n in INPUT_NAMES if n in cap.names and n != channel),
                                None)
    out = {"u": cap.units.get(inp, "") if inp else "", "y": cap.units.get(channel, "")}
    return {k: v for k, v in out.items() if v}


#: a parameter whose standard error exceeds this share of its value is not determined
UNDETERMINED = 1.0
#: the model with fewer parameters to try when a fit is not determined
SIMPLER = {"third": "second", "second": "first", "fopdt": "first", "first": "first"}


def board_problems(rep: FitReport) -> list[str]:
    """Why a fit should not become a board file: parameters the record does not determine
    (standard error above ``UNDETERMINED`` x their value), an unstable identified plant.
    Empty when it may."""
    return [why for _kind, why in board_findings(rep)]


def board_findings(rep: FitReport) -> list[tuple[str, str]]:
    """:func:`board_problems` with what each is: ``("undetermined", why)`` or
    ``("unstable", why)`` (the command line allows the second with --allow-unstable)."""
    out = []
    loose = [f"{k} = {v:.3g} +/- {rep.stderr[k]:.3g}" for k, v in rep.params.items()
             if k != "b" and k in rep.stderr and
             not rep.stderr[k] <= UNDETERMINED * abs(v)]          # NaN counts as loose
    if loose:
        kind = {"fopdt": "FOPDT", "first": _("first-order"), "second": _("second-order"),
                "third": _("third-order")}.get(rep.model, rep.model)
        out.append(("undetermined", _(
                "this record cannot determine a {kind} model ({loose}); try --model "
                "{simpler}").format(kind=kind, loose=', '.join(loose),
                                    simpler=SIMPLER.get(rep.model, 'first'))
                   + (_(" or fopdt") if rep.model != "fopdt" else "")))
    poles = np.roots(rep.den) if len(rep.den) > 1 else np.zeros(0)
    if np.any(poles.real >= 0):
        out.append(("unstable", _("the identified plant is unstable (poles {poles})").format(
            poles=", ".join(f"{p:.3g}" for p in poles))))
    return out


def board_from_fit(rep: FitReport, source: str, name: str = "G", target: str | None = None,
                   notes: str = "", units: dict | None = None, **extra) -> IdentifiedPlant:
    """The board file of a fit: ``G(s)`` (num/den, seconds), its dead time, the operating
    point (``u0``, and ``y0`` = the fitted initial level ``b``), the source capture, the
    model, fit % and residual RMS, the units (``{"u": ..., "y": ...}``; time is s) and where
    the input levels came from (``levels``: recorded, given or assumed)."""
    return IdentifiedPlant(tuple(rep.num), tuple(rep.den), delay=rep.delay, u0=rep.u0,
                           y0=float(rep.params["b"]), source=str(source), model=rep.model,
                           fit_percent=float(rep.fit_percent), residual_rms=float(rep.rms),
                           name=name, target=target, notes=notes,
                           units={k: str(v) for k, v in (units or {}).items() if v},
                           extra={"levels": rep.levels, **extra})


def record_step(bench, Ts: float, u0: float, u1: float, t_step: float, duration: float,
                board=None, settle: float = 0.0, name: str = "step record") -> Capture:
    """An open-loop step record ``t, u, y`` of a virtual plant (``labkit.virtual`` ``Plant``:
    ``step(u, dt)`` returns the output ``dt`` later), sampled every ``Ts`` as a board would:
    at ``t_k`` the ADC reads ``y`` (``board.quantize_adc`` when a ``board`` is given), then
    ``u_k`` (``board.quantize_u``) is held for ``Ts``. The plant is first held at ``u0`` for
    ``settle`` seconds (not recorded; make it long against the slowest time constant so the
    record starts in steady state); the step u0 -> u1 is at ``t_step``. The input levels are in the
    record, so :func:`identify_capture` reads them from it (seed 002 section IV)."""
    if not (Ts > 0 and duration > t_step >= 0):
        raise IdentifyError(_(
                "record_step: need Ts > 0 and duration > t_step >= 0, got Ts = {Ts}, t_step = "
                "{t_step}, duration = {duration}").format(Ts=Ts, t_step=t_step, duration=duration))
    n = int(round(duration / Ts))
    t = np.arange(n) * Ts
    u = np.where(t >= t_step - 1e-12, float(u1), float(u0))
    if board is not None:
        u = np.array([board.quantize_u(v) for v in u])
    y = np.empty(n)
    yk = float(getattr(bench, "y", 0.0))
    for _unused in range(int(round(settle / Ts))):
        yk = bench.step(float(u[0]), Ts)
    for k in range(n):
        y[k] = board.quantize_adc(yk) if board is not None else yk
        yk = bench.step(float(u[k]), Ts)
    meta = {"experiment": name, "Ts": Ts, "u0": u0, "u1": u1, "t_step": t_step,
            "bench": getattr(bench, "name", type(bench).__name__),
            "board": getattr(board, "name", None)}
    return Capture.from_arrays(t, {"u": u, "y": y}, units={"t": "s", "u": "V", "y": "V"},
                               meta=meta, source=name)
