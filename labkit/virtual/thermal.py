"""Thermal virtual bench of seed 003: a power resistor heated through a PWM stage, an LM35.

Model (all parameters in :class:`ThermalPlant`, a dataclass, so other chapters can read and
change them):

- heater: first order + dead time, ``T_h = ambient + k/(tau s + 1) e^{-delay s} u`` with u the
  PWM *average* voltage (duty x 13 V; with PWM the mean power is proportional to the duty, so
  the model is linear in the average voltage). Seed 003 eq 3 says k = 6 degC/V, tau = 189 s,
  delay = 5 s; the errata's k = 6.068 degC/V is what the seed's own data give
  ((72.3 - 25.9)/(150/255 x 13)).
- sensor: the LM35 lags the resistor (first order, ``sensor_tau``) and puts 10 mV/degC on the
  ADC pin, with a calibration offset (``lm35_offset_v``: the seed's C code adds 0.02 V before
  scaling, ``t = (v + 0.02)*100``, so the bench's sensor chain reads 20 mV low) and white noise
  (``noise_v``, seeded).
- board (:data:`THERMAL_BOARD`): Arduino Uno, 10-bit ADC on the internal 1.1 V reference,
  8-bit PWM of the 13 V supply, Ts = 1 s (the seed's control period).

The simulation is exact for piecewise-constant inputs (matrix exponential per segment of the
delayed input), so it runs much faster than real time: a 1500 s step takes milliseconds.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path

import control
import numpy as np

from labkit import LabkitError
from labkit.boards import BoardSpec
from labkit.io import load
from labkit.io.capture import Capture
from labkit.io.paths import data_path
from labkit.virtual.base import Plant
from labkit.virtual import spread
from labkit.virtual.lti import zoh
from labkit.i18n import _

#: Arduino Uno of seed 003: 10-bit ADC with the 1.1 V internal reference (an LSB of
#: 1.075 mV = 0.1075 degC), 8-bit PWM of a 13 V supply (LSB 13/255 = 0.0510 V, errata eq 1),
#: controller period 1 s.
THERMAL_BOARD = BoardSpec("arduino-uno-thermal", 10, 0.0, 1.1, 8, 0.0, 13.0, rate_hz=1.0)

#: LM35 scale factor [V/degC].
LM35_V_PER_DEGC = 0.01


class ThermalBenchError(LabkitError):
    """A bad thermal-bench parameter or call."""


def pin_to_degc(v, offset_v: float = -0.02):
    """ADC-pin volts -> degC, undoing the LM35 scale and the bench's sensor offset
    (the seed's ``(v + 0.02)*100`` for the default offset)."""
    return (np.asarray(v, float) - offset_v) / LM35_V_PER_DEGC


def degc_to_pin(temp, offset_v: float = -0.02):
    """degC -> the ADC-pin volts the bench's LM35 produces (the firmware's reference units)."""
    return np.asarray(temp, float) * LM35_V_PER_DEGC + offset_v


def adc_to_degc_seed003(code) -> np.ndarray:
    """Seed 003's conversion as in its C code: ``((float)lm35*1.1/1023 + 0.02)*100``."""
    return (np.asarray(code, float) * 1.1 / 1023 + 0.02) * 100


@dataclass
class ThermalPlant(Plant):
    """The seed-003 heater + LM35 as a :class:`labkit.virtual.base.Plant`.

    ``step(u, dt)`` takes the actuator voltage (0..13 V, the PWM average; the board quantises
    it to 8 bits before) and returns the LM35 voltage on the ADC pin after ``dt`` seconds.
    ``temperature`` / ``sensor_temperature`` give the true heater and sensor temperatures.
    """

    k: float = 6.068            # degC/V (errata; seed 003 eq 2 rounds to 6)
    tau: float = 189.0          # s
    delay: float = 5.0          # s, transport delay (seed 003 III.C)
    sensor_tau: float = 2.0     # s, LM35 lag behind the resistor
    ambient: float = 25.9       # degC
    lm35_offset_v: float = -0.02  # V, the sensor chain reads 20 mV low (seed code adds 0.02)
    noise_v: float = 0.0004     # V rms on the ADC pin (0.04 degC)
    seed: int = 2019
    name: str = "thermal"
    board: BoardSpec = THERMAL_BOARD
    safe_u: float = 0.0
    _x: np.ndarray = field(init=False, repr=False)
    _hist: deque = field(init=False, repr=False)
    _time: float = field(init=False, repr=False)
    _rng: np.random.Generator = field(init=False, repr=False)
    _cache: dict = field(init=False, repr=False)

    def __post_init__(self):
        for name in ("k", "tau"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ThermalBenchError(_(
                        "ThermalPlant.{name} must be positive, got {v!r}").format(name=name, v=v))
        for name in ("delay", "sensor_tau", "noise_v"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ThermalBenchError(_(
                        "ThermalPlant.{name} must be >= 0, got {v!r}").format(name=name, v=v))
        self._cache = {}
        self.reset()

    # -- Plant interface -------------------------------------------------------------------
    def reset(self) -> None:
        """Back to ambient at rest, time 0, noise generator re-seeded (reproducible runs)."""
        self._x = np.zeros(2)  # [heater, sensor] rise above ambient, degC
        self._hist = deque([(-math.inf, 0.0)])  # (time the input took this value, value)
        self._time = 0.0
        self._rng = np.random.default_rng(self.seed)

    def step(self, u: float, dt: float) -> float:
        u = float(u)
        dt = float(dt)
        if not math.isfinite(u):
            raise ThermalBenchError(_(
                    "ThermalPlant.step: u must be finite, got {u!r}").format(u=u))
        if not (math.isfinite(dt) and dt > 0):
            raise ThermalBenchError(_(
                    "ThermalPlant.step: dt must be positive, got {dt!r}").format(dt=dt))
        u = min(max(u, self.board.u_min), self.board.u_max)  # the PWM stage cannot do more
        if u != self._hist[-1][1]:
            self._hist.append((self._time, u))
        t0, t1 = self._time - self.delay, self._time + dt - self.delay
        # integrate over the pieces of the delayed input inside [t0, t1]
        hist = list(self._hist)
        for i, (ts, val) in enumerate(hist):
            te = hist[i + 1][0] if i + 1 < len(hist) else math.inf
            a, b = max(ts, t0), min(te, t1)
            if b > a:
                self._advance(val, b - a)
        # forget inputs that can no longer be reached by the delay line
        while len(self._hist) > 1 and self._hist[1][0] <= t1:
            self._hist.popleft()
        self._time += dt
        return self.pin_voltage()

    def output(self) -> float:
        """The LM35 voltage on the ADC pin now (with a fresh noise sample)."""
        return self.pin_voltage()

    def outputs(self) -> dict[str, float]:
        """The noise-free LM35 voltage (``lm35_clean``), for checks."""
        return {"lm35_clean": self.sensor_temperature * LM35_V_PER_DEGC + self.lm35_offset_v}

    # -- helpers ---------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self._time

    @property
    def temperature(self) -> float:
        """True resistor temperature [degC]."""
        return self.ambient + float(self._x[0])

    @property
    def sensor_temperature(self) -> float:
        """True LM35 die temperature [degC] (lags the resistor by sensor_tau)."""
        return self.ambient + float(self._x[1] if self.sensor_tau > 0 else self._x[0])

    def pin_voltage(self) -> float:
        """LM35 voltage on the ADC pin now, with noise."""
        v = self.sensor_temperature * LM35_V_PER_DEGC + self.lm35_offset_v
        if self.noise_v > 0:
            v += float(self._rng.normal(0.0, self.noise_v))
        return v

    def transfer_function(self, delay: bool = True, sensor: bool = True):
        """The bench's linear model u [V] -> sensor temperature rise [degC] (python-control);
        the dead time as a 5th-order Pade approximant when ``delay``."""
        g = control.tf([self.k], [self.tau, 1.0])
        if sensor and self.sensor_tau > 0:
            g = g * control.tf([1.0], [self.sensor_tau, 1.0])
        if delay and self.delay > 0:
            num, den = control.pade(self.delay, 5)
            g = g * control.tf(num, den)
        return control.tf(g, name="G_thermal")

    def _advance(self, u: float, dt: float) -> None:
        key = round(dt, 12)
        m = self._cache.get(key)
        if m is None:
            a = np.array([[-1.0 / self.tau, 0.0],
                          [1.0 / self.sensor_tau if self.sensor_tau > 0 else 0.0,
                           -1.0 / self.sensor_tau if self.sensor_tau > 0 else 0.0]])
            b = np.array([self.k / self.tau, 0.0])
            m = zoh(a, b, dt)
            if len(self._cache) < 64:
                self._cache[key] = m
        self._x = m[0] @ self._x + m[1] * u


def adc_code(v: float, board: BoardSpec = THERMAL_BOARD) -> int:
    """The ADC code the board reads for pin voltage ``v`` (nearest, saturating)."""
    return int(round((board.quantize_adc(v) - board.adc_min) / board.adc_step))


def pwm_volts(code, board: BoardSpec = THERMAL_BOARD):
    """PWM duty code -> average actuator voltage."""
    n = (1 << board.pwm_bits) - 1
    return board.u_min + np.asarray(code, float) * (board.u_max - board.u_min) / n


def run_open_loop(plant: ThermalPlant, pwm_codes, Ts: float | None = None):
    """Drive the bench through its board with a sequence of PWM codes (one per period Ts,
    default the board's) and read the ADC each period, as the seed's step test did.

    Returns ``(t, u_volts, adc_codes)``: ``adc_codes[k]`` is read at ``t[k]``, before
    ``pwm_codes[k]`` is written.
    """
    board = plant.board
    Ts = 1.0 / board.rate_hz if Ts is None else float(Ts)
    codes = np.asarray(pwm_codes)
    n_pwm = (1 << board.pwm_bits) - 1
    if codes.ndim != 1 or np.any(codes < 0) or np.any(codes > n_pwm):
        raise ThermalBenchError(_(
                "pwm_codes must be a 1-D sequence of integers 0..{n_pwm}").format(n_pwm=n_pwm))
    u = pwm_volts(codes, board)
    adc = np.empty(len(codes), dtype=int)
    v = plant.pin_voltage()
    for k in range(len(codes)):
        adc[k] = adc_code(v, board)
        v = plant.step(u[k], Ts)
    return np.arange(len(codes)) * Ts, u, adc


def step_capture(plant: ThermalPlant | None = None, duty: int = 150, t_step: float = 1.0,
                 duration: float = 1500.0):
    """The seed-003 step test (section III.B): PWM duty ``duty``/255 applied at ``t_step``,
    1 s sampling. Returns a ``labkit.io.capture.Capture`` with t [s], u [V], y [degC] (read as the
    seed's code does), adc and pwm codes; meta records the bench parameters."""
    plant = ThermalPlant() if plant is None else plant
    plant.reset()
    Ts = 1.0 / plant.board.rate_hz
    n = int(round(duration / Ts)) + 1
    t = np.arange(n) * Ts
    pwm = np.where(t >= t_step, int(duty), 0)
    t, u, adc = run_open_loop(plant, pwm, Ts)
    params = {f.name: getattr(plant, f.name) for f in fields(plant)
              if f.init and f.name != "board"}
    meta = {"bench": "thermal", "source": "labkit.virtual.thermal.step_capture",
            "experiment": f"open-loop step, PWM {duty}/255 at t = {t_step:g} s",
            "plant": params, "board": asdict(plant.board),
            "y_conversion": "seed 003: (adc*1.1/1023 + 0.02)*100"}
    return Capture.from_arrays(
        t, {"u": u, "y": adc_to_degc_seed003(adc), "adc": adc.astype(float),
            "pwm": pwm.astype(float)},
        units={"u": "V", "y": "degC", "adc": "code", "pwm": "code"}, meta=meta)


def generate_data(outdir, seed: int) -> list[Path]:
    """Write ``outdir/thermal/step.csv`` (the seed-003 step test on the bench, noise seeded
    with ``seed``). Called by ``python -m labkit data regenerate``."""
    folder = Path(outdir) / "thermal"
    folder.mkdir(parents=True, exist_ok=True)
    k = spread.factors(seed, ("k", "tau", "delay"), "thermal")   # this seed's unit
    nominal = ThermalPlant(seed=int(seed))
    cap = step_capture(ThermalPlant(seed=int(seed), k=nominal.k * k["k"],
                                    tau=nominal.tau * k["tau"], delay=nominal.delay * k["delay"]))
    path = cap.save(folder / "step.csv")
    return [Path(path)]


def unit(seed: int) -> ThermalPlant:
    """The heater unit of ``seed`` (:mod:`labkit.virtual.spread`: its k, tau and delay a few
    percent from the handout's; the shipped seed gives the handout's bench), as
    :func:`generate_data` builds it for ``data/thermal/step.csv``."""
    f = spread.factors(int(seed), ("k", "tau", "delay"), "thermal")
    nominal = ThermalPlant(seed=int(seed))
    return ThermalPlant(seed=int(seed), k=nominal.k * f["k"], tau=nominal.tau * f["tau"],
                        delay=nominal.delay * f["delay"])


def unit_of_data(path=None) -> ThermalPlant:
    """The bench whose step test is ``path`` (default: ``thermal/step.csv`` of the data folder
    in use, ``$LABKIT_DATA`` or the shipped ``data/``): the unit the record's meta names (its
    seed, :func:`unit`), checked against the parameters the record carries. A record that is
    not the virtual bench's (no meta, or parameters that are not its seed's unit) raises
    :class:`ThermalBenchError` naming the file."""
    path = Path(path) if path is not None else data_path("thermal", "step.csv")
    rec = load(path)
    meta = getattr(rec, "meta", None) or {}
    params = meta.get("plant") if isinstance(meta, dict) else None
    if meta.get("bench") != "thermal" or not isinstance(params, dict) or "seed" not in params:
        raise ThermalBenchError(
            _(
                    "{path}: not a step test of the virtual thermal bench (its meta names no "
                    "bench 'thermal' with a plant and its seed); the simulations of chapter 2b "
                    "need the unit the record was taken on: regenerate the data (python -m labkit "
                    "data regenerate --seed N) or give the unit's parameters to ThermalPlant(...)").format(
                    path=path))
    try:
        seed = int(params["seed"])
    except (TypeError, ValueError):
        raise ThermalBenchError(_(
                "{path}: the record's seed {params_seed!r} is not an integer").format(
                path=path, params_seed=params['seed'])) from None
    plant = unit(seed)
    for name in ("k", "tau", "delay"):
        have, want = params.get(name), getattr(plant, name)
        if not isinstance(have, (int, float)) or not math.isclose(float(have), want,
                                                                  rel_tol=1e-9):
            raise ThermalBenchError(
                _(
                        "{path}: the record says {name} = {have!r}, but the unit of its seed "
                        "{seed} has {name} = {want:.6g}: the file was not written by this bench's "
                        "generator").format(path=path, name=name, have=have, seed=seed, want=want))
    extra = {f.name: params[f.name] for f in fields(ThermalPlant)
             if f.init and f.name in params and f.name not in ("k", "tau", "delay", "seed",
                                                               "name", "board")}
    return ThermalPlant(seed=seed, k=plant.k, tau=plant.tau, delay=plant.delay, **extra)
