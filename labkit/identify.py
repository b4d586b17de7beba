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

scipy is imported when fitting; python-control only when a ``tf`` is asked for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from labkit import LabkitError
from labkit import specs

MODELS = ("first", "fopdt", "second", "third")


class IdentifyError(LabkitError):
    """Bad arguments to an identification (unknown model, no step, bad levels)."""


# ----------------------------------------------------------- equivalents (eqs 6-12) ----

def first_order_from_band_time(t_band: float, band: float = 0.05, gain: float = 1.0):
    """First-order equivalent ``gain p / (s + p)`` from the time to enter the band
    (seed 000 eqs 6-7, corrected: tau = 1.629 ms and ``613.9/(s + 613.9)`` for
    t95% = 4.88 ms; the seed prints "613.9 [s]" and a numerator of 631.9)."""
    import control as ct

    p = 1.0 / specs.tau_from_band_time(t_band, band)
    return ct.tf([gain * p], [1.0, p], name="H_AB")


def second_order_from_figures(overshoot: float, peak_time: float, gain: float = 1.0,
                              name: str = "H_BC"):
    """Second-order equivalent ``gain wn^2/(s^2 + 2 zeta wn s + wn^2)`` from the overshoot
    [%] and peak time [s] (seed 000 eqs 8-11, corrected: no ``2 pi`` factor on wn; with
    Mp = 16.3265 % and t_pk = 33.4 ms it is 11792/(s^2 + 108.5 s + 11792)). Applied to the
    whole plant it gives eq 12. Returns (tf, zeta, wn)."""
    import control as ct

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

    @property
    def residuals(self) -> np.ndarray:
        return self.y - self.yhat

    def tf(self, name: str | None = None):
        """The fitted transfer function (python-control, delay not included)."""
        import control as ct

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
        lines = [f"model {self.model}: rms {self.rms:.5f} {unit}, fit {self.fit_percent:.2f} %"]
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
    from labkit.metrics import MetricsError, step_metrics

    try:
        m = step_metrics(t, y, t0=t0)
    except MetricsError as exc:
        raise IdentifyError(f"cannot fit a step model: {exc}") from None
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
    the initial level ``b``). Gain ``K`` is in output units per input unit.
    """
    from scipy.optimize import least_squares

    if model not in MODELS:
        raise IdentifyError(f"unknown model {model!r}; choose one of {', '.join(MODELS)}")
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.shape != y.shape or t.ndim != 1 or t.size < 10:
        raise IdentifyError(f"t and y must be 1-D arrays of the same length (>= 10), got "
                            f"{t.shape} and {y.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(y))):
        raise IdentifyError("t and y must not contain NaN or Inf")
    if u1 == u0:
        raise IdentifyError(f"input levels u0 and u1 are equal ({u0}): no step to fit")
    if model == "fopdt":
        delay = True
    elif model == "first":
        if delay:
            raise IdentifyError("model 'first' has no delay; use model 'fopdt'")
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

    def residual(theta):
        b, K, dyn, d = _split(model, theta)
        h = unit_step_from_poles(spec.poles(*dyn), t - t0 - d)
        return (b + K * (u1 - u0) * h - y) / yscale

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
    fit = float(100.0 * (1.0 - np.linalg.norm(e) / max(np.linalg.norm(y - y.mean()), 1e-300)))
    stderr = _stderr(best, model, spec, delay, e, yscale)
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
    import control as ct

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
    from labkit.metrics import model_step_metrics, step_metrics

    t = np.asarray(t, float)
    y = np.asarray(y, float)
    meas = step_metrics(t, y, t0=t0, band=band)
    out = {"measured": {"rms": 0.0, "fit_percent": 100.0, "metrics": meas, "y": y}}
    norm = max(np.linalg.norm(y - y.mean()), 1e-300)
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
            "fit_percent": float(100 * (1 - np.linalg.norm(e) / norm)),
            "metrics": model_step_metrics(sysm, band=band, u0=u0, u1=u1, delay=dly),
            "y": yhat,
        }
    return out
