"""Virtual bench of chapter 1: the seed-000 circuit (RC block + Sallen-Key block).

Node A is driven by the average of a PWM output (the F28335's ePWM, 3.3 V); block 1 (A->B)
is an RC low-pass (R3 = 10 k, C3 = 150 nF) buffered by an op-amp follower; block 2 (B->C) is
a unity-gain Sallen-Key low-pass (R1 = 33 k || 39 k, R2 = 68 k, C1 = 700 nF, C2 = 100 nF).
Jumpers on the PCB let each block be driven on its own (seed 000 section 2.2).

Transfer functions (seed 000 eqs 1-3)::

    H_AB = p / (s + p),            p = 1 / (R3 C3)
    H_BC = wn^2 / (s^2 + 2 zeta wn s + wn^2),
           wn^2 = 1 / (R1 R2 C1 C2),  2 zeta wn = 1/(R1 C1) + 1/(R2 C1)

Note on eq 2: the seed prints ``1/(R1 C1) + 1/(R2 C2)`` for the s coefficient, which gives
zeta = 1.05 (no overshoot) with these parts and contradicts the seed's own table 1 ("Bloco 2
nominal": Mp 19.25 %). The unity-gain Sallen-Key denominator is
``R1 R2 C1 C2 s^2 + C2 (R1 + R2) s + 1`` with C1 the feedback capacitor, i.e.
``1/(R1 C1) + 1/(R2 C1)``: zeta = 0.466, Mp = 19.2 %, as the table says.

Imperfections of a real board, all seeded:

- tolerances: resistors +/- 10 %, capacitors +/- 20 % (uniform); ``CircuitParams.manufactured``
  draws one instance (what was soldered on *this* board);
- op-amp input offsets (a few mV: the plant settles a few mV away from its input) and output
  swing of a single 5 V USB supply (LM358-class: 0 V .. 3.5 V); outputs clamp at the rails;
- the PWM average: input clamped to 0 .. V_OH, the PWM high level under load (a little below
  3.3 V, so the effective gain from the commanded average is slightly under 1).

``CircuitPlant`` (a ``labkit.virtual.base.Plant``) steps the circuit exactly (matrix
exponential) while the op-amps are away from their rails and integrates the nonlinear circuit
(RK4, substeps <= 50 us) near them, so the virtual device can drive it in closed loop
(chapter 4).
``generate_data`` writes the chapter-1 scope captures through ``labkit.virtual.scope``.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import control as ct
import matplotlib.pyplot as plt
import numpy as np

from labkit import LabkitError
from labkit.boards import F28335
from labkit.identify import unit_step_from_poles
from labkit.metrics import step_metrics
from labkit.virtual.base import Plant
from labkit.virtual.lti import zoh
from labkit.virtual.scope import Scope
from labkit.i18n import _

#: Nominal parts (seed 000 figure 1).
NOMINAL = {"R1a": 33e3, "R1b": 39e3, "R2": 68e3, "C1": 700e-9, "C2": 100e-9,
           "R3": 10e3, "C3": 150e-9}
#: Relative tolerances: resistors 10 %, capacitors 20 %.
TOLERANCE = {"R1a": 0.10, "R1b": 0.10, "R2": 0.10, "C1": 0.20, "C2": 0.20,
             "R3": 0.10, "C3": 0.20}

SECTIONS = ("AB", "BC", "AC")


class CircuitError(LabkitError):
    """Bad circuit/bench arguments."""


@dataclass(frozen=True)
class CircuitParams:
    """Component values of one board (SI units) and its non-idealities."""

    R1a: float = NOMINAL["R1a"]
    R1b: float = NOMINAL["R1b"]
    R2: float = NOMINAL["R2"]
    C1: float = NOMINAL["C1"]
    C2: float = NOMINAL["C2"]
    R3: float = NOMINAL["R3"]
    C3: float = NOMINAL["C3"]
    offset1: float = 0.0      # op-amp 1 input offset [V]
    offset2: float = 0.0      # op-amp 2 input offset [V]
    v_low: float = 0.0        # op-amp output swing on the 5 V supply [V]
    v_high: float = 3.5
    v_pwm: float = 3.3        # PWM high level under load [V] (the input clamps to 0..v_pwm)
    v_pwm_nominal: float = 3.3

    # -- derived ------------------------------------------------------------------------
    @property
    def R1(self) -> float:
        """33 k || 39 k."""
        return self.R1a * self.R1b / (self.R1a + self.R1b)

    @property
    def p1(self) -> float:
        """Pole of block 1 [rad/s]: 1 / (R3 C3)."""
        return 1.0 / (self.R3 * self.C3)

    @property
    def wn(self) -> float:
        return 1.0 / math.sqrt(self.R1 * self.R2 * self.C1 * self.C2)

    @property
    def zeta(self) -> float:
        return (1.0 / (self.R1 * self.C1) + 1.0 / (self.R2 * self.C1)) / (2.0 * self.wn)

    @property
    def input_gain(self) -> float:
        """Actual PWM average per commanded volt (v_pwm / v_pwm_nominal)."""
        return self.v_pwm / self.v_pwm_nominal

    # -- construction -------------------------------------------------------------------
    @classmethod
    def manufactured(cls, seed: int, offset_sigma: float = 3e-3,
                     pwm_drop: tuple[float, float] = (0.0, 0.03)) -> "CircuitParams":
        """One board: every part drawn uniformly within its tolerance, op-amp offsets
        ~ N(0, offset_sigma), PWM high level 3.3 V x (1 - U(pwm_drop)). Same seed, same
        board."""
        rng = np.random.default_rng(seed)
        parts = {k: v * (1.0 + TOLERANCE[k] * rng.uniform(-1.0, 1.0))
                 for k, v in NOMINAL.items()}
        os1, os2 = rng.normal(0.0, offset_sigma, 2)
        v_pwm = 3.3 * (1.0 - rng.uniform(*pwm_drop))
        return cls(**parts, offset1=float(os1), offset2=float(os2), v_pwm=float(v_pwm))

    def with_parts(self, **parts) -> "CircuitParams":
        """A copy with some values changed (e.g. a 10 % drift: ``C1=1.1*p.C1``)."""
        return replace(self, **parts)

    def as_dict(self) -> dict:
        d = asdict(self)
        d.update(R1=self.R1, p1=self.p1, wn=self.wn, zeta=self.zeta,
                 input_gain=self.input_gain)
        return d

    # -- linear models ------------------------------------------------------------------
    def poles(self, section: str = "AC") -> list[complex]:
        """Poles of a section's transfer function (unit DC gain, all-pole)."""
        _check_section(section)
        d = complex(self.zeta ** 2 - 1.0) ** 0.5
        sk = [self.wn * (-self.zeta + d), self.wn * (-self.zeta - d)]
        return {"AB": [-self.p1], "BC": sk, "AC": [-self.p1] + sk}[section]

    def gain(self, section: str = "AC") -> float:
        """Small-signal gain from the commanded input of a section (the PWM average only
        feeds node A; the block-2 capture is driven at node B by the same PWM)."""
        _check_section(section)
        return self.input_gain

    def tf(self, section: str = "AC", name: str | None = None):
        """python-control transfer function of a section (linear part, with input gain)."""
        k = self.gain(section)
        p1, wn, z = self.p1, self.wn, self.zeta
        sk_den = [1.0, 2 * z * wn, wn * wn]
        if section == "AB":
            num, den = [k * p1], [1.0, p1]
        elif section == "BC":
            num, den = [k * wn * wn], sk_den
        else:
            num, den = [k * p1 * wn * wn], list(np.polymul([1.0, p1], sk_den))
        return ct.tf(num, den, name=name or f"H_{section}")

    def step(self, t, section: str = "AC", u0: float = 1.0, u1: float = 1.5) -> np.ndarray:
        """Linear step response of a section at times t (step at t = 0, offsets included,
        no saturation): fast closed form, used by the Monte Carlo."""
        t = np.asarray(t, dtype=float)
        off = self._offset(section)
        k = self.gain(section)
        return k * u0 + off + k * (u1 - u0) * unit_step_from_poles(self.poles(section), t)

    def _offset(self, section: str) -> float:
        return {"AB": self.offset1, "BC": self.offset2,
                "AC": self.offset1 + self.offset2}[section]


def _check_section(section: str) -> None:
    if section not in SECTIONS:
        raise CircuitError(_(
                "unknown section {section!r}; choose one of {join_SECTIONS} (AB = RC block, BC = "
                "Sallen-Key block, AC = whole plant)").format(
                section=section, join_SECTIONS=', '.join(SECTIONS)))


class CircuitPlant(Plant):
    """The seed-000 board as a virtual-bench plant.

    ``step(u, dt)``: apply the PWM average ``u`` [V] at node A (or at node B when
    ``section == "BC"``) for ``dt`` seconds; returns the voltage at the section's output
    node (C, or B for ``"AB"``). The op-amp outputs clamp at ``v_low``/``v_high``; the
    input clamps at 0 .. ``v_pwm``. ``outputs()`` gives every node voltage.
    States: the C3 voltage, the C1 voltage (node M minus output) and the C2 voltage.
    """

    name = "circuit"
    board = F28335
    safe_u = 0.0
    max_substep = 5e-5

    def __init__(self, params: CircuitParams | None = None, section: str = "AC",
                 u_init: float = 0.0):
        _check_section(section)
        self.params = params or CircuitParams()
        self.section = section
        self.u_init = float(u_init)
        self.reset()

    # -- model --------------------------------------------------------------------------
    def _clamp(self, v: float) -> float:
        p = self.params
        return p.v_low if v < p.v_low else p.v_high if v > p.v_high else v

    def _vin(self, u: float) -> float:
        p = self.params
        v = u * p.input_gain
        return 0.0 if v < 0 else p.v_pwm if v > p.v_pwm else v

    def _nodes(self, x, vin):
        """(vB, vC, vM) from the state and the input of the section."""
        p = self.params
        vc3, q1, v2 = x
        vB = self._clamp(vc3 + p.offset1) if self.section != "BC" else vin
        vC = self._clamp(v2 + p.offset2)
        return vB, vC, q1 + vC

    def _deriv(self, x, vin):
        p = self.params
        vc3, q1, v2 = x
        vB, vC, vM = self._nodes(x, vin)
        d_vc3 = (vin - vc3) / (p.R3 * p.C3)
        i_r1 = (vB - vM) / p.R1
        i_r2 = (vM - v2) / p.R2
        return (d_vc3, (i_r1 - i_r2) / p.C1, i_r2 / p.C2)

    def equilibrium(self, u: float):
        """State at rest with a constant input u."""
        p = self.params
        vin = self._vin(u)
        vc3 = vin
        vB = self._clamp(vc3 + p.offset1) if self.section != "BC" else vin
        v2 = vB
        vC = self._clamp(v2 + p.offset2)
        return (vc3, v2 - vC, v2)

    # -- Plant interface ----------------------------------------------------------------
    def reset(self, u: float | None = None) -> None:
        """Rest state at input ``u`` (default ``u_init``)."""
        self.x = self.equilibrium(self.u_init if u is None else u)
        self._vin_last = self._vin(self.u_init if u is None else u)

    def step(self, u: float, dt: float) -> float:
        if not dt > 0:
            raise CircuitError(_("dt must be positive, got {dt!r}").format(dt=dt))
        vin = self._vin(float(u))
        x = self._linear_step(self.x, vin, dt)
        if x is None:
            x = self._rk4(self.x, vin, dt)
        self.x = x
        self._vin_last = vin
        return self.output()

    #: Node voltages closer than this to a rail use the nonlinear integration.
    rail_margin = 0.05

    def _inside(self, x, vin) -> bool:
        p = self.params
        lo, hi = p.v_low + self.rail_margin, p.v_high - self.rail_margin
        vc3, _unused, v2 = x
        ok = lo < v2 + p.offset2 < hi
        if self.section != "BC":
            ok = ok and lo < vc3 + p.offset1 < hi
        return ok

    def _linear_step(self, x, vin, dt):
        """Exact (matrix-exponential) step of the circuit while no op-amp is near a rail;
        None when a rail is close at either end of the interval (then RK4 is used)."""
        if not self._inside(x, vin):
            return None
        phi, gam = self._zoh(dt)
        xn = phi @ np.array(x) + gam @ np.array([vin, 1.0])
        xn = (float(xn[0]), float(xn[1]), float(xn[2]))
        return xn if self._inside(xn, vin) else None

    def _zoh(self, dt):
        """(Phi, Gamma) of the affine linear model over dt, cached per dt."""
        cache = self.__dict__.setdefault("_zoh_cache", {})
        key = round(dt, 15)
        if key not in cache:
            # the linear region is affine in (x, vin, 1): read A, b, c off the derivative
            base, v0 = np.array([1.5, 0.0, 1.5]), 1.5
            f0 = np.array(self._deriv(tuple(base), v0))
            A = np.column_stack([np.array(self._deriv(tuple(base + 0.1 * e), v0)) - f0
                                 for e in np.eye(3)]) / 0.1
            b = (np.array(self._deriv(tuple(base), v0 + 0.1)) - f0) / 0.1
            c = f0 - A @ base - b * v0
            cache[key] = zoh(A, np.column_stack([b, c]), dt)
        return cache[key]

    def _rk4(self, x, vin, dt):
        n = max(1, int(math.ceil(dt / self.max_substep - 1e-9)))
        h = dt / n
        f = self._deriv
        for _unused in range(n):
            k1 = f(x, vin)
            k2 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k1)), vin)
            k3 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k2)), vin)
            k4 = f(tuple(a + h * b for a, b in zip(x, k3)), vin)
            x = tuple(a + h / 6.0 * (b1 + 2 * b2 + 2 * b3 + b4)
                      for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4))
        return x

    def output(self) -> float:
        vB, vC, _unused = self._nodes(self.x, self._vin_last)
        return vB if self.section == "AB" else vC

    def outputs(self) -> dict[str, float]:
        vB, vC, vM = self._nodes(self.x, self._vin_last)
        return {"A": self._vin_last, "B": vB, "C": vC, "M": vM}

    def simulate(self, t, u) -> np.ndarray:
        """Response at times ``t`` to the input samples ``u`` held between samples
        (``u[k]`` applies on [t[k], t[k+1])). Starts from the current state; the first
        output is the output at t[0]."""
        t = np.asarray(t, dtype=float)
        u = np.broadcast_to(np.asarray(u, dtype=float), t.shape)
        y = np.empty_like(t)
        self._vin_last = self._vin(float(u[0]))
        y[0] = self.output()
        for k in range(t.size - 1):
            y[k + 1] = self.step(float(u[k]), float(t[k + 1] - t[k]))
        return y


# ------------------------------------------------------------ tolerance analysis ----

@dataclass
class ToleranceResult:
    """Step responses of many boards: ``responses[i]`` belongs to ``params[i]``."""

    t: np.ndarray
    responses: np.ndarray
    params: list
    nominal: np.ndarray
    metrics: dict          # name -> np.ndarray over the boards (overshoot, rise_time, ...)
    section: str

    def envelope(self):
        """(min, max) over the boards at each time."""
        return self.responses.min(axis=0), self.responses.max(axis=0)

    def plot(self, ax=None, max_lines: int = 60):
        """Seed 000 fig. 2: the family of step responses, nominal in black; returns the
        figure."""
        if ax is None:
            fig, ax = plt.subplots(figsize=(6, 3.2))
        fig = ax.figure
        idx = np.linspace(0, len(self.responses) - 1, min(max_lines, len(self.responses)))
        for i in idx.astype(int):
            ax.plot(self.t * 1e3, self.responses[i], color="tab:blue", lw=0.4, alpha=0.4)
        lo, hi = self.envelope()
        ax.fill_between(self.t * 1e3, lo, hi, color="tab:blue", alpha=0.12, label="envelope")
        ax.plot(self.t * 1e3, self.nominal, "k", lw=1.5, label="nominal")
        ax.set_xlabel("t [ms]")
        ax.set_ylabel(f"v_{self.section[-1]} [V]")
        ax.legend(loc="lower right", fontsize=8)
        fig.tight_layout()
        return fig


def _metrics_of(t, responses, u0, u1, params, section):
    names = ("rise_time", "delay_time", "peak_time", "overshoot", "settling_time")
    out = {k: np.empty(len(responses)) for k in names}
    for i, (y, p) in enumerate(zip(responses, params)):
        k = p.gain(section)
        off = p._offset(section)
        m = step_metrics(t, y, t0=0.0, y0=k * u0 + off, yinf=k * u1 + off, peak_window=0.0)
        for name in names:
            out[name][i] = getattr(m, name)
    return out


def _tolerance_run(boards, section, t, u0, u1):
    t = np.linspace(0.0, 0.25, 2501) if t is None else np.asarray(t, float)
    responses = np.array([b.step(t, section, u0, u1) for b in boards])
    nominal = CircuitParams().step(t, section, u0, u1)
    return ToleranceResult(t, responses, list(boards), nominal,
                           _metrics_of(t, responses, u0, u1, boards, section), section)


def tolerance_monte_carlo(n: int = 500, seed: int = 0, section: str = "AC", t=None,
                          u0: float = 1.0, u1: float = 1.5) -> ToleranceResult:
    """Monte Carlo of the component tolerances (seed 000 fig. 2): ``n`` boards drawn
    uniformly within the tolerances (ideal op-amps and PWM), their linear step responses
    u0 -> u1 and figures of merit."""
    _check_section(section)
    if n < 1:
        raise CircuitError(_("n must be >= 1, got {n}").format(n=n))
    rng = np.random.default_rng(seed)
    boards = []
    for _unused in range(int(n)):
        parts = {k: v * (1 + TOLERANCE[k] * rng.uniform(-1, 1)) for k, v in NOMINAL.items()}
        boards.append(CircuitParams(**parts))
    return _tolerance_run(boards, section, t, u0, u1)


def tolerance_corners(section: str = "AC", t=None, u0: float = 1.0,
                      u1: float = 1.5) -> ToleranceResult:
    """The seed's combinational analysis: every part at its minimum, nominal and maximum
    value (3^7 = 2187 boards for the whole plant; only the parts of the section vary)."""
    _check_section(section)
    used = {"AB": ("R3", "C3"), "BC": ("R1a", "R1b", "R2", "C1", "C2"),
            "AC": tuple(NOMINAL)}[section]
    boards = []
    for combo in itertools.product((-1.0, 0.0, 1.0), repeat=len(used)):
        parts = dict(NOMINAL)
        for name, s in zip(used, combo):
            parts[name] = NOMINAL[name] * (1 + s * TOLERANCE[name])
        boards.append(CircuitParams(**parts))
    return _tolerance_run(boards, section, t, u0, u1)


# ------------------------------------------------------------------ shipped data ----

#: Scope set-ups of the shipped captures (as the seed's author used the TDS1012C-EDU).
CAPTURES = {
    "block1": {"section": "AB", "horizontal_scale": 1e-3, "vertical_scale": 0.08},
    "block2": {"section": "BC", "horizontal_scale": 25e-3, "vertical_scale": 0.09},
    "plant": {"section": "AC", "horizontal_scale": 25e-3, "vertical_scale": 0.09},
}


def bench_capture(params: CircuitParams, section: str, horizontal_scale: float,
                  vertical_scale: float, rng, u0: float = 1.0, u1: float = 1.5,
                  scope=None):
    """Simulate one step experiment u0 -> u1 (PWM average) and acquire it with the scope.
    Returns ``(t, channels)`` ready for ``Scope.write``: CH1 the section output, CH2 the
    trigger (the step edge 0.8 V -> 1.8 V, as on the real bench)."""
    scope = scope or Scope(horizontal_scale=horizontal_scale,
                           vertical_scale={"CH1": vertical_scale, "CH2": 0.1})
    t_fine = scope.time_fine()
    plant = CircuitPlant(params, section=section, u_init=u0)
    u = np.where(t_fine >= 0.0, u1, u0)
    y = plant.simulate(t_fine, u)
    trig = np.where(t_fine >= 0.0, 1.8, 0.8)
    center = 0.5 * (u0 + u1) + params._offset(section)
    return scope, scope.acquire({"CH1": y, "CH2": trig}, rng,
                                centers={"CH1": center, "CH2": 1.3})


def generate_data(outdir, seed: int) -> list[Path]:
    """Write ``outdir/ch1/``: one manufactured board (seeded), its block-1, block-2 and
    whole-plant step captures (``block1/ALL0000`` ...) as Tektronix folders, and
    ``truth.json`` (the board's parts and the true transfer functions). Returns the paths."""
    root = Path(outdir) / "ch1"
    root.mkdir(parents=True, exist_ok=True)
    params = CircuitParams.manufactured(seed)
    rng = np.random.default_rng(seed + 1)
    written: list[Path] = []
    truth = {"seed": seed, "u0": 1.0, "u1": 1.5, "board": params.as_dict(), "sections": {}}
    for name, cfg in CAPTURES.items():
        scope, chans = bench_capture(params, cfg["section"], cfg["horizontal_scale"],
                                     cfg["vertical_scale"], rng)
        folder = scope.write(root / name, 0, chans)
        written.extend(sorted(folder.iterdir()))
        sysm = params.tf(cfg["section"])
        truth["sections"][name] = {
            "section": cfg["section"], "folder": f"{name}/{folder.name}", "channel": "CH1",
            "num": [float(v) for v in np.atleast_1d(sysm.num[0][0])],
            "den": [float(v) for v in np.atleast_1d(sysm.den[0][0])],
            "gain": params.gain(cfg["section"]), "offset": params._offset(cfg["section"]),
            "poles": [[float(p.real), float(p.imag)] for p in params.poles(cfg["section"])],
        }
    tpath = root / "truth.json"
    tpath.write_text(json.dumps(truth, indent=2, sort_keys=True) + "\n", encoding="utf-8")
    written.append(tpath)
    return written
