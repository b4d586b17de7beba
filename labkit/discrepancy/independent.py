"""An independent battery for chapter 7: records whose hidden effects come from physics.

Written without the fitting code: nothing here imports the effect library, the simulator or
the workflow of :mod:`labkit.discrepancy` (``tests/test_discrepancy_independent.py`` checks
it), so a high score is evidence, not self-consistency (:mod:`~labkit.discrepancy.battery`
builds its hidden effects with the same code the candidates are fitted with).

Where the effect lives in a virtual bench, the bench produces it:

- the motor bench's Coulomb friction torque (``labkit.virtual.motor``: the shaft sticks while
  ``|Ka i| <= Tc``), named ``dead_zone``; its amplifier's +/-15 V limit, ``saturation``;
- the seed-000 board (``labkit.virtual.circuit``): the RC block that eq 12 leaves out,
  ``extra_pole``;
- the thermal bench's dead time (``labkit.virtual.thermal``, seed 003), ``transport_delay``;
- the Arduino's 10-bit ADC (``labkit.boards.ARDUINO_UNO.quantize_adc``, the real step of
  4.9 mV), ``quantization``.

The others are physical mechanisms integrated here on a grid 16x finer than the record, with
``scipy.signal.lsim`` for the linear part: an op-amp that slews (``rate_limit``), a gear with
play (``backlash``), a conveyor (``transport_delay``), an RC sensor filter (``extra_pole``), a
sensor with an offset or a wrong gain, a driver with a threshold (``dead_zone``) or rails
(``saturation``). Records: staircases of several amplitudes and both signs or a PRBS around
levels; white noise of 0.2-0.8 % of the output range; optionally the time base of a serial
log (+/-3 % interval jitter, 1 % missing samples), simulated on the fine grid at the actual
sample times.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np
import scipy.signal

from labkit.boards import ARDUINO_UNO, F28335
from labkit.handouts import SEED000_EQ12
from labkit.handouts import SEED001_MOTOR_FIRST_ORDER as G
from labkit.virtual.circuit import CircuitParams, CircuitPlant
from labkit.virtual.motor import MotorParams, MotorPlant, staircase
from labkit.virtual.realworld import HeaterWithLosses, ambient_drift, mains_hum
from labkit.virtual.thermal import ThermalPlant, adc_to_degc_seed003, run_open_loop
from labkit.i18n import _

__all__ = ["PhysCase", "physics_case", "physics_battery", "single_step_third_order",
           "INPUT_EFFECTS", "OUTPUT_EFFECTS", "NEW_EFFECTS", "OUTSIDE", "heater_losses_case",
           "hum_case", "drift_case", "tach_ripple_case"]

#: Single effects of the battery (and ``none``).
SINGLE = ("none", "dead_zone", "saturation", "backlash", "rate_limit", "transport_delay",
          "extra_pole", "quantization", "offset", "gain_error")
#: The effects real benches add (issue 20): an operating-point-dependent gain, a periodic
#: disturbance, a slow output drift, a tachometer's commutator ripple (its frequency tied to
#: the speed); their own battery (``kind="new"``).
NEW_EFFECTS = ("gain_curve", "periodic", "drift", "commutator_ripple")
#: Mechanisms deliberately left out of the library (``kind="outside"``): a plant gain drifting
#: over the record, an unmodelled lightly damped resonance, an unmodelled lead (a zero).
OUTSIDE = ("gain_drift", "resonance", "lead_zero")
#: The index of a name here seeds its records: names added later go at the end, so the
#: records of the earlier names stay what they were.
ALL = SINGLE + NEW_EFFECTS[:3] + OUTSIDE + NEW_EFFECTS[3:]
#: Pairs: one on the input, one on the output or the dynamics.
INPUT_EFFECTS = ("dead_zone", "saturation", "backlash", "rate_limit")
OUTPUT_EFFECTS = ("quantization", "offset", "extra_pole", "transport_delay")
N = 4000
FINE = 16


@dataclass
class PhysCase:
    """One record: the truth (effect names), the linear model diagnose is given, the data."""

    name: str
    truth: tuple[str, ...]
    model: dict                      # MODEL.json: num, den (powers of s), u0, y0
    t: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    source: str = "physics"
    noise_std: float = 0.0
    jitter: bool = False

    @property
    def effect(self) -> str:
        return self.truth[0] if self.truth else "none"


# --------------------------------------------------------------------------- inputs
def _staircase(rng, n, dt, tau, u0, amp):
    u = np.full(n, u0)
    i = int(tau / dt)
    last = u0
    while i < n:
        seg = int(rng.uniform(3.0, 6.0) * tau / dt)
        while True:
            lvl = u0 + amp * rng.uniform(-1.0, 1.0)
            if abs(lvl - last) > 0.15 * amp:
                break
        u[i:i + seg] = lvl
        last = lvl
        i += seg
    return u


def _prbs(rng, n, dt, tau, u0, amp):
    u = np.full(n, u0)
    hold = max(int(rng.uniform(0.5, 1.0) * tau / dt), 2)
    means = rng.permutation([-0.5, -0.1, 0.1, 0.5])
    seg = n // 4
    sign = 1.0
    for j, m in enumerate(means):
        a = amp * rng.uniform(0.15, 0.35)
        for i in range(max(j * seg, int(tau / dt)), n if j == 3 else (j + 1) * seg, hold):
            if rng.random() < 0.5:
                sign = -sign
            u[i:i + hold] = u0 + amp * m + sign * a
    return u


def _time_base(rng, n, dt, jitter: bool):
    if not jitter:
        return np.arange(n) * dt
    h = dt * (1.0 + rng.uniform(-0.03, 0.03, n))
    return np.concatenate(([0.0], np.cumsum(h[:-1])))


# --------------------------------------------------------------------------- physics
def _fine(t, u, dt):
    """Fine grid over the record; the command held between the record's sample times."""
    tf = np.arange(0.0, t[-1] + dt, dt / FINE)
    idx = np.clip(np.searchsorted(t, tf, side="right") - 1, 0, t.size - 1)
    return tf, u[idx]


def _slew(x, rate, hf):
    out = np.empty_like(x)
    pos = x[0]
    step = rate * hf
    for i, v in enumerate(x.tolist()):
        d = v - pos
        pos = v if abs(d) <= step else pos + math.copysign(step, d)
        out[i] = pos
    return out


def _gear(x, play):
    out = np.empty_like(x)
    pos = x[0]
    half = 0.5 * play
    for i, v in enumerate(x.tolist()):
        if v - pos > half:
            pos = v - half
        elif pos - v > half:
            pos = v + half
        out[i] = pos
    return out


def _simulate(num, den, t, u, u0, y0, dt, effects: dict, rng, sigma):
    """The physical record: actuator mechanisms on the fine input, the linear plant by
    lsim, sensor mechanisms on its output, sampled at the record's times t."""
    tf, x = _fine(t, u, dt)
    hf = dt / FINE
    if "rate_limit" in effects:
        x = _slew(x, effects["rate_limit"], hf)
    if "saturation" in effects:
        lo, hi = effects["saturation"]
        x = np.clip(x, lo, hi)
    if "backlash" in effects:
        x = _gear(x, effects["backlash"])
    v = x - u0
    if "dead_zone" in effects:
        w = effects["dead_zone"]
        v = np.where(np.abs(v) > w, v - np.sign(v) * w, 0.0)
    if "gain_curve" in effects:            # an amplifier that compresses: v (1 - c |v|/A)
        c, a = effects["gain_curve"]
        v = v * (1.0 - c * np.abs(v) / a)
    if "transport_delay" in effects:
        k = int(round(effects["transport_delay"] / hf))
        v = np.concatenate((np.zeros(k), v[:v.size - k]))
    den_p = np.asarray(den, float)
    num_p = np.asarray(num, float)
    if "extra_pole" in effects:
        den_p = np.polymul(den_p, [effects["extra_pole"], 1.0])
    if "resonance" in effects:             # a lightly damped mode in series, unit DC gain
        wr, zr = effects["resonance"]
        den_p = np.polymul(den_p, [1.0 / wr ** 2, 2.0 * zr / wr, 1.0])
    if "lead_zero" in effects:             # an unmodelled zero (a lead), unit DC gain
        num_p = np.polymul(num_p, [effects["lead_zero"], 1.0])
    yf = scipy.signal.lsim((num_p, den_p), v, tf)[1]
    y = np.interp(t, tf, yf)
    if "commutator_ripple" in effects:     # a tachometer: the ripple's phase is the angle
        rel, cyc, ph = effects["commutator_ripple"]
        theta = np.concatenate(([0.0], np.cumsum(0.5 * (yf[1:] + yf[:-1]) * np.diff(tf))))
        y = y * (1.0 + rel * np.sin(2.0 * math.pi * cyc * np.interp(t, tf, theta) + ph))
    if "gain_drift" in effects:            # the plant's gain moves over the record
        y = y * (1.0 + effects["gain_drift"] * (t - t[0]) / max(float(t[-1] - t[0]), 1e-300))
    if "gain_error" in effects:
        y = y * effects["gain_error"]
    if "periodic" in effects:              # hum and its harmonics, random phases
        f, amp, ph = effects["periodic"]
        y = y + sum(amp * rel * np.sin(2 * math.pi * k * f * t + p)
                    for k, (rel, p) in enumerate(zip((1.0, 0.35, 0.15), ph), start=1))
    if "drift" in effects:                 # the ambient moving: a slow first-order approach
        total, tc = effects["drift"]
        y = y + total * (1.0 - np.exp(-(t - t[0]) / tc))
    y = y0 + y + effects.get("offset", 0.0)
    y = y + sigma * rng.standard_normal(t.size)
    if "quantization" in effects:
        q, o = effects["quantization"]
        y = o + q * np.round((y - o) / q)
    return y


def _plant(rng, order, tau):
    """(num, den) of a random stable plant whose slowest pole is at -1/tau."""
    k = rng.uniform(0.5, 4.0) * (-1.0 if rng.random() < 0.2 else 1.0)
    if order == 1:
        poles = [-1.0 / tau]
    elif order == 2:
        z = rng.uniform(0.4, 1.2)
        if z < 1.0:
            wn = 1.0 / (z * tau)
            wd = wn * math.sqrt(1.0 - z * z)
            poles = [complex(-1.0 / tau, wd), complex(-1.0 / tau, -wd)]
        else:
            poles = [-1.0 / tau, -rng.uniform(2.0, 5.0) / tau]
    else:
        z = rng.uniform(0.4, 0.9)
        wn = rng.uniform(2.0, 5.0) / tau
        wd = wn * math.sqrt(1.0 - z * z)
        poles = [-1.0 / tau, complex(-z * wn, wd), complex(-z * wn, -wd)]
    den = np.real(np.poly(poles))
    den = den / den[-1]
    return np.array([k]), den


def _draw(rng, name, u, u0, amp, tau, yr, dt):
    if name == "dead_zone":
        return rng.uniform(0.12, 0.25) * amp
    if name == "saturation":
        hi = u0 + rng.uniform(0.5, 0.8) * float(np.max(u) - u0)
        lo = u0 - rng.uniform(0.5, 0.8) * float(u0 - np.min(u)) if rng.random() < 0.5 \
            else -math.inf
        return (lo, hi)
    if name == "backlash":
        return rng.uniform(0.08, 0.16) * float(np.ptp(u))
    if name == "rate_limit":
        du = np.abs(np.diff(u))
        typical = float(np.median(du[du > 1e-9]))
        return typical / (rng.uniform(0.5, 1.2) * tau)
    if name == "transport_delay":
        return rng.uniform(0.12, 0.3) * tau
    if name == "extra_pole":
        return rng.uniform(0.12, 0.3) * tau
    if name == "offset":
        return rng.choice([-1.0, 1.0]) * rng.uniform(0.04, 0.10) * yr
    if name == "gain_error":
        return 1.0 + rng.choice([-1.0, 1.0]) * rng.uniform(0.18, 0.35)
    if name == "gain_curve":
        return (rng.uniform(0.15, 0.35), amp)
    if name == "periodic":
        return (rng.uniform(0.04, 0.3) / dt, rng.uniform(0.02, 0.05) * yr,
                tuple(rng.uniform(0.0, 2 * math.pi, 3)))
    if name == "drift":
        return (rng.choice([-1.0, 1.0]) * rng.uniform(0.04, 0.10) * yr,
                rng.uniform(1.0, 3.0) * N * dt)
    if name == "commutator_ripple":       # 3-10 % of the output (a few segments); at the
        return (rng.uniform(0.03, 0.10),   # largest output 0.04-0.3 cycles per sample
                rng.uniform(0.04, 0.3) / (dt * yr), float(rng.uniform(0.0, 2 * math.pi)))
    if name == "gain_drift":
        return rng.choice([-1.0, 1.0]) * rng.uniform(0.15, 0.35)
    if name == "resonance":
        return (rng.uniform(6.0, 12.0) / tau, rng.uniform(0.05, 0.12))
    if name == "lead_zero":
        return rng.uniform(0.3, 0.7) * tau
    raise ValueError(name)


def physics_case(seed: int, truth: tuple[str, ...], index: int, off: bool = False,
                 jitter: bool = False, n: int = N) -> PhysCase:
    """One generic case: a random 1st-3rd order plant, a staircase or PRBS, the mechanisms
    in ``truth`` (one or two), the nominal exact or (``off``) up to 7 % off in gain and 10 %
    in time scale, optionally a serial log's time base."""
    code = sum((ALL.index(e) + 1) * 11 ** i for i, e in enumerate(truth))
    rng = np.random.default_rng([seed, code, index, int(off), int(jitter)])
    order = 1 + index % 3
    tau = float(rng.uniform(0.5, 2.0))
    dt = tau / 80.0
    num, den = _plant(rng, order, tau)
    u0 = 0.0 if rng.random() < 0.6 else float(rng.uniform(-1.0, 1.0))
    y0 = float(rng.uniform(-2.0, 2.0))
    amp = float(rng.uniform(0.5, 5.0))
    u = (_staircase if (index // 3) % 2 == 0 else _prbs)(rng, n, dt, tau, u0, amp)
    t = _time_base(rng, n, dt, jitter)
    plain = _simulate(num, den, t, u, u0, y0, dt, {}, rng, 0.0)
    yr = float(np.ptp(plain))
    sigma = rng.uniform(0.002, 0.008) * yr
    eff = {}
    for name in truth:
        if name == "quantization":
            continue
        for _unused in range(20):
            eff[name] = _draw(rng, name, u, u0, amp, tau, yr, dt)
            y_e = _simulate(num, den, t, u, u0, y0, dt, eff, rng, 0.0)
            if np.sqrt(np.mean((y_e - plain) ** 2)) >= 4.0 * sigma:
                break
    if "quantization" in truth:         # a coarse ADC: noise below its step
        sigma = rng.uniform(0.001, 0.002) * yr
        eff["quantization"] = (rng.uniform(15.0, 30.0) * sigma, y0 + rng.uniform(0, 1) * sigma)
    y = _simulate(num, den, t, u, u0, y0, dt, eff, rng, sigma)
    if jitter:                          # the host misses 1 % of the frames
        keep = rng.random(n) > 0.01
        keep[:3] = True
        t, u, y = t[keep], u[keep], y[keep]
    if off:
        kg = 1.0 + rng.uniform(-0.07, 0.07)
        a = 1.0 + rng.uniform(-0.10, 0.10)
        num = num * kg
        den = den * a ** np.arange(den.size - 1, -1, -1)
    model = {"num": list(map(float, num)), "den": list(map(float, den)), "u0": u0, "y0": y0}
    tag = "+".join(truth) or "none"
    source = "outside the library" if set(truth) & set(OUTSIDE) else "physics"
    return PhysCase(f"phys-{tag}-{index}{'-off' if off else ''}{'-jit' if jitter else ''}",
                    tuple(e for e in truth if e != "none"), model, t, u, y, source, sigma,
                    jitter)


# --------------------------------------------------------------------------- the benches
def motor_case(seed: int, friction: bool = True, saturate: bool = False,
               h: float = 2e-3, hold: float = 0.6) -> PhysCase:
    """The motor bench (seed 001): Coulomb friction inside the shaft's torque balance
    (``dead_zone``) and/or the amplifier's +/-15 V rails (``saturation``: armature voltages
    beyond them asked for); tachometer ripple and noise, the PCI-1711's 12-bit ADC."""

    rng = np.random.default_rng([seed, 97])
    mp = MotorParams() if friction else MotorParams().replace(Tc=0.0)
    top = 24.0 if saturate else 8.0
    lo = 1.5 if friction else 0.5
    levels = [0.0]
    for _unused in range(10):
        while True:
            v = rng.choice([-1.0, 1.0]) * rng.uniform(lo, top)
            if abs(v - levels[-1]) > 1.0:
                break
        levels.append(float(v))
    # beyond the rails the tachometer exceeds the PCI-1711's +/-10 V: read it unclipped
    cap = MotorPlant(mp, seed=seed).record(staircase(levels, hold, h), Ts=h,
                                           quantize=not saturate)

    sys = control.ss2tf(mp.speed_model(amplifier=True))
    num, den = np.ravel(sys.num[0][0]), np.ravel(sys.den[0][0])
    num = np.trim_zeros(np.where(np.abs(num) < 1e-12 * np.max(np.abs(num)), 0.0, num), "f")
    truth = tuple(e for e, on in (("dead_zone", friction), ("saturation", saturate)) if on)
    return PhysCase(f"motor-{'+'.join(truth) or 'none'}-{seed}", truth,
                    {"num": list(map(float, num)), "den": list(map(float, den)),
                     "u0": 0.0, "y0": 0.0}, cap.t, cap["u"], cap["vt"], "motor bench",
                    mp.tach_noise)


def thermal_case(seed: int) -> PhysCase:
    """The thermal bench (seed 003): its 5 s dead time (and the LM35's lag) against the
    model without it; a staircase of PWM duties, 1 s sampling."""

    rng = np.random.default_rng([seed, 3])
    plant = ThermalPlant(seed=seed)
    duties = [0] + [int(v) for v in rng.integers(20, 230, 6)]
    pwm = np.repeat(duties, 500)
    t, u, adc = run_open_loop(plant, pwm)
    return PhysCase(f"thermal-delay-{seed}", ("transport_delay",),
                    {"num": [plant.k], "den": [plant.tau, 1.0], "u0": 0.0,
                     "y0": plant.ambient}, t, u, adc_to_degc_seed003(adc), "thermal bench",
                    0.0)


def circuit_case(seed: int, levels=None, dt: float = 2e-4, hold: float = 0.05) -> PhysCase:
    """The seed-000 board (RC block x Sallen-Key block) against eq 12: the RC block's pole
    is what the 2nd-order equivalent leaves out (``extra_pole``); F28335 12-bit ADC."""

    rng = np.random.default_rng([seed, 0])
    params = _seed000_board()
    if levels is None:
        levels = [1.0] + [float(v) for v in rng.uniform(0.5, 2.4, 12)]
    u = np.repeat(np.asarray(levels, float), int(round(hold / dt)))
    plant = CircuitPlant(params, section="AC", u_init=float(u[0]))
    y = np.empty(u.size)
    v = plant.output()
    for k, uk in enumerate(u):
        y[k] = F28335.quantize_adc(v + 2e-3 * rng.standard_normal())
        v = plant.step(float(uk), dt)
    return PhysCase(f"circuit-pole-{seed}", ("extra_pole",),
                    {"num": list(SEED000_EQ12.num), "den": list(SEED000_EQ12.den), "u0": 1.0,
                     "y0": 1.0}, np.arange(u.size) * dt, u, y, "circuit bench", 2e-3)


def adc_case(seed: int, n: int = N) -> PhysCase:
    """A plant read through the Arduino Uno's 10-bit ADC (its real 4.9 mV step, from
    ``labkit.boards``) with 1 mV of noise before it: ``quantization``."""

    rng = np.random.default_rng([seed, 10])
    tau = float(rng.uniform(0.2, 1.0))
    dt = tau / 80.0
    num, den = np.array([rng.uniform(0.8, 1.6)]), np.array([tau, 1.0])
    u = _staircase(rng, n, dt, tau, 1.0, 0.8)
    t = np.arange(n) * dt
    y_true = _simulate(num, den, t, u, 1.0, 2.0, dt, {}, rng, 1e-3)
    y = np.array([ARDUINO_UNO.quantize_adc(float(v)) for v in y_true])
    return PhysCase(f"adc-quant-{seed}", ("quantization",),
                    {"num": list(num), "den": list(den), "u0": 1.0, "y0": 2.0}, t, u, y,
                    _("Arduino 10-bit ADC"), 1e-3)


def _seed000_board():

    r1 = 33e3 * 39e3 / (33e3 + 39e3)
    c1 = (1.0 / r1 + 1.0 / 68e3) / 108.5
    return CircuitParams(C3=1.0 / (613.9 * 10e3), C1=c1, C2=1.0 / (r1 * 68e3 * c1 * 11792.0))


def single_step_third_order(seed: int = 0, noise_v: float = 2e-3, dt: float = 1e-4,
                            n: int = 1000) -> PhysCase:
    """The seed-000 board (3rd order) given one step, 1.0 -> 1.5 V at t = 0 after a
    pre-trigger tenth of the record (as the scope records it), against its 2nd-order
    equivalent eq 12: the record has one input change."""

    rng = np.random.default_rng([seed, 1])
    u = np.where(np.arange(n) >= n // 10, 1.5, 1.0)
    plant = CircuitPlant(_seed000_board(), section="AC", u_init=1.0)
    y = np.empty(n)
    v = plant.output()
    for k, uk in enumerate(u):
        y[k] = F28335.quantize_adc(v + noise_v * rng.standard_normal())
        v = plant.step(float(uk), dt)
    t = (np.arange(n) - n // 10) * dt
    return PhysCase(f"single-step-{seed}", ("extra_pole",),
                    {"num": list(SEED000_EQ12.num), "den": list(SEED000_EQ12.den),
                     "u0": 1.0, "y0": float(np.mean(y[: n // 10]))}, t, u, y,
                    _("circuit bench, one step"), noise_v)


def heater_losses_case(seed: int, n: int = 1500) -> PhysCase:
    """A heater whose losses rise with temperature (``labkit.virtual.realworld``), driven
    by a staircase of large swings (0-100 %), read every second through a 0.1 degC sensor
    with 0.03 degC of noise, against its small-signal first-order model: ``gain_curve``."""

    rng = np.random.default_rng([seed, 31])
    h = HeaterWithLosses(beta=float(rng.uniform(0.006, 0.012)))
    levels = [0.0] + [float(v) for v in rng.permutation([15.0, 35.0, 55.0, 75.0, 95.0])]
    u = np.repeat(levels, n // len(levels) + 1)[:n]
    t = np.arange(n) * 1.0
    y = h.simulate(t, u) + 0.03 * rng.standard_normal(n)
    num, den = h.small_signal
    return PhysCase(f"heater-losses-{seed}", ("gain_curve",),
                    {"num": num, "den": den, "u0": 0.0, "y0": h.ambient}, t, u, y,
                    _("heater with losses"), 0.03)


def hum_case(seed: int) -> PhysCase:
    """The seed-000 board (RC x Sallen-Key) against eq 13 (its exact product) on a scope
    record at 10 kHz with 50 or 60 Hz mains hum and harmonics (``realworld.mains_hum``),
    F28335 12-bit ADC: ``periodic``."""

    rng = np.random.default_rng([seed, 50])
    dt = 1e-4
    levels = [1.0] + [float(v) for v in rng.uniform(0.5, 2.4, 6)]
    u = np.repeat(np.asarray(levels, float), int(round(0.05 / dt)))
    plant = CircuitPlant(_seed000_board(), section="AC", u_init=1.0)
    t = np.arange(u.size) * dt
    hum = mains_hum(t, frequency=float(rng.choice([50.0, 60.0])),
                    amplitude=float(rng.uniform(0.015, 0.03)), rng=rng)
    y = np.empty(u.size)
    v = plant.output()
    for k, uk in enumerate(u):
        y[k] = F28335.quantize_adc(v + hum[k] + 2e-3 * rng.standard_normal())
        v = plant.step(float(uk), dt)
    from labkit.handouts import SEED000_EQ13

    return PhysCase(f"circuit-hum-{seed}", ("periodic",),
                    {"num": list(SEED000_EQ13.num), "den": list(SEED000_EQ13.den),
                     "u0": 1.0, "y0": 1.0}, t, u, y, _("circuit bench with mains hum"), 2e-3)


def drift_case(seed: int) -> PhysCase:
    """The thermal bench (seed 003, here without dead time and sensor lag) with the room
    warming or cooling by 1-2 degC over the record (``realworld.ambient_drift``), against its
    exact first-order model: ``drift``."""

    rng = np.random.default_rng([seed, 7])
    plant = ThermalPlant(seed=seed, delay=0.0, sensor_tau=0.0)
    duties = [0] + [int(v) for v in rng.integers(40, 230, 5)]
    pwm = np.repeat(duties, 600)
    t, u, adc = run_open_loop(plant, pwm)
    y = adc_to_degc_seed003(adc) + ambient_drift(
        t, float(rng.choice([-1.0, 1.0]) * rng.uniform(1.0, 2.0)), float(rng.uniform(1.0, 3.0) * t[-1]))
    return PhysCase(f"thermal-drift-{seed}", ("drift",),
                    {"num": [plant.k], "den": [plant.tau, 1.0], "u0": 0.0,
                     "y0": plant.ambient}, t, u, y, _("thermal bench with ambient drift"), 0.0)


def tach_ripple_case(seed: int, h: float = 1e-3, hold: float = 0.6) -> PhysCase:
    """The motor bench (seed 001) without dry friction, its tachometer's commutator ripple
    raised to 2-4 % of ``vt`` (``MotorParams.tach_ripple``; 8, 12 or 16
    ``commutator_segments`` per revolution: the ripple's frequency follows the speed, up to
    0.3 cycles per sample), a staircase of armature voltages of both signs (1.5-7.5 V, the
    tachometer within the ADC's +/-10 V), read at 1 kHz by the PCI-1711's 12-bit ADC,
    against the exact linear model: ``commutator_ripple``."""

    rng = np.random.default_rng([seed, 12])
    mp = MotorParams().replace(Tc=0.0, tach_ripple=float(rng.uniform(0.02, 0.04)),
                               commutator_segments=int(rng.choice([8, 12, 16])))
    levels = [0.0]
    for _unused in range(10):
        while True:
            v = rng.choice([-1.0, 1.0]) * rng.uniform(1.5, 7.5)   # vt within +/-10 V
            if abs(v - levels[-1]) > 1.0:
                break
        levels.append(float(v))
    # integrated in steps of 0.1 ms: the bench holds a shaft at rest for its first step
    # (its stiction check), which would shift the shaft's angle, and so the ripple's phase
    cap = MotorPlant(mp, seed=seed, max_dt=1e-4).record(staircase(levels, hold, h), Ts=h)
    sys = control.ss2tf(mp.speed_model(amplifier=True))
    num, den = np.ravel(sys.num[0][0]), np.ravel(sys.den[0][0])
    num = np.trim_zeros(np.where(np.abs(num) < 1e-12 * np.max(np.abs(num)), 0.0, num), "f")
    return PhysCase(f"motor-ripple-{seed}", ("commutator_ripple",),
                    {"num": list(map(float, num)), "den": list(map(float, den)),
                     "u0": 0.0, "y0": 0.0}, cap.t, cap["u"], cap["vt"],
                    _("motor bench with commutator ripple"), mp.tach_noise)


# --------------------------------------------------------------------------- batteries
def physics_battery(kind: str, seed: int = 11, per: int = 1) -> list[PhysCase]:
    """``kind``: ``"exact"`` (every single effect and ``none`` from generic physics, plus the
    benches), ``"off"`` (the generic ones with a nominal off by up to 7 % / 10 %; no
    gain_error), ``"two"`` (an input effect with an output/dynamics one), ``"jitter"``
    (every single effect on a serial log's time base). ``per``: cases per combination."""
    out: list[PhysCase] = []
    if kind == "exact":
        for i in range(per):
            for e in SINGLE:
                out.append(physics_case(seed, (e,) if e != "none" else (), i))
            out.append(physics_case(seed, (), per + i))
            out.append(motor_case(seed + i, friction=True))
            out.append(motor_case(seed + i + 50, friction=False, saturate=True))
            out.append(thermal_case(seed + i))
            out.append(circuit_case(seed + i))
            out.append(adc_case(seed + i))
    elif kind == "off":
        for i in range(per):
            for e in SINGLE:
                if e != "gain_error":
                    out.append(physics_case(seed, (e,) if e != "none" else (), i, off=True))
    elif kind == "two":
        for i in range(per):
            for j, a in enumerate(INPUT_EFFECTS):
                for k, b in enumerate(OUTPUT_EFFECTS):
                    if (j + k + i) % 2 == 0 or per > 1:
                        out.append(physics_case(seed, (a, b), i))
    elif kind == "new":
        for i in range(per):
            for e in NEW_EFFECTS:
                out.append(physics_case(seed, (e,), i))
            out.append(heater_losses_case(seed + i))
            out.append(hum_case(seed + i))
            out.append(drift_case(seed + i))
            out.append(tach_ripple_case(seed + i))
    elif kind == "outside":
        for i in range(per):
            for e in OUTSIDE:
                out.append(physics_case(seed, (e,), i))
    elif kind == "jitter":
        for i in range(per):
            for e in SINGLE:
                out.append(physics_case(seed, (e,) if e != "none" else (), i, jitter=True))
    else:
        raise ValueError(_(
                "kind must be exact, off, two, jitter, new or outside, got {kind!r}").format(
                kind=kind))
    return out


def correct(case: PhysCase, d) -> bool:
    """Single effects: the named effect is the truth (``none`` for none). Two effects: the
    named effects are exactly the pair, in any order."""
    if len(case.truth) >= 2:
        return set(d.effects) == set(case.truth)
    return d.effect == (case.truth[0] if case.truth else "none")


def long_record(n: int = 600_000, seed: int = 5, dt: float = 1e-3) -> PhysCase:
    """A long stream: ``n`` samples at 1 kHz (600,000: ten minutes) of the seed-001 motor's
    first-order model (1.2592/(0.21 s + 1)) behind a driver threshold (``dead_zone``, 0.3 V),
    a staircase of several amplitudes, 0.5 % noise; the linear part by ``scipy.signal.lsim``
    with the input held (ZOH) between samples."""

    rng = np.random.default_rng([seed, n])
    tau = float(G.den[0])
    u = _staircase(rng, n, dt, tau * 1.5, 0.0, 3.0)
    w = 0.3
    v = np.where(np.abs(u) > w, u - np.sign(u) * w, 0.0)
    t = np.arange(n) * dt
    y = scipy.signal.lsim((list(G.num), list(G.den)), v, t, interp=False)[1]
    sigma = 0.005 * float(np.ptp(y))
    y = y + sigma * rng.standard_normal(n)
    return PhysCase(f"long-{n}", ("dead_zone",), {"num": list(G.num), "den": list(G.den),
                                                   "u0": 0.0, "y0": 0.0},
                    t, u, y, "long stream", sigma)
