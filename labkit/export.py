"""Controller coefficients for the firmware: C headers and DESIGN.json (firmware/EXPORT.md).

>>> from labkit.design import pid_controller
>>> from labkit import export
>>> pi = pid_controller(Kp=0.3335, Ti=0.21, Ts=1e-3, umin=0.0, umax=5.0)
>>> text = export.header(pi, target="arduino", plant=([1.2592], [0.21, 1.0]))
>>> export.save_design(pi, "pi.json", plant=([1.2592], [0.21, 1.0]))  # doctest: +SKIP

The period is the controller's own (``controller.Ts``): no function here takes a period.
The header holds the float32 parameter vector (``LK_PARAMS``, each value printed with
``%.9g`` and an ``f`` suffix), the controller type and period, a comment block with the plant,
Ts, the poles and the design (no timestamps: the same design gives the same bytes), and a
golden input/output vector (``LK_GOLDEN_R``/``_Y``/``_U``) that the firmware ``SELFTEST``
replays. Export refuses: a design without its plant (unless ``plant_check=False``), a
malformed plant, a closed loop that is unstable or that rounding to float32 makes unstable
(naming the pole), a period the target cannot run (``TARGET_RATES``). Text copied into the
header's comments is made safe (``_c_text``); files are written atomically.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import control as ct
import numpy as np

from labkit import PROTOCOL_VERSION, LabkitError
from labkit import controllers as ctl
from labkit.boards import ARDUINO_UNO, F28335, BoardSpec
from labkit.fixedpoint import FixedPointError, export_header
from labkit.io.jsonfile import JsonFileError, loads_strict, read_json
from labkit.io.output import output_problem, write_atomic
from labkit.loop import DiscretePlant, simulate
from labkit.virtual.lti import tf_to_ss
from labkit.i18n import _

FORMAT = "labkit-design"
FORMAT_VERSION = 1
GOLDEN_N = 32
GOLDEN_SEED = 2019

#: Targets: board converters (golden-vector range) and the comment line.
TARGETS = {
    "arduino": (ARDUINO_UNO, "LK_TARGET_ARDUINO",
                "arduino (ATmega328P @ 16 MHz; ADC 10 bit 0..5 V; PWM 8 bit 0..5 V)"),
    "f28335": (F28335, "LK_TARGET_F28335",
               "f28335 (TMS320F28335 @ 150 MHz; ADC 12 bit 0..3 V on ADCINA2; ePWM1)"),
}


class ExportError(LabkitError, ValueError):
    """A design that cannot be exported (unstable, breaks in float32, too big, bad file)."""


# ---------------------------------------------------------------------------- numbers --
def c_float(x) -> str:
    """A float32 as a C literal: ``%.9g`` plus ``f`` (``.0`` added to integers: ``8.0f``)."""
    v = float(np.float32(x))
    if not math.isfinite(v):
        raise ExportError(_("cannot export the non-finite value {v!r}").format(v=v))
    s = f"{v:.9g}"
    if not any(ch in s for ch in ".e"):
        s += ".0"
    return s + "f"


def _g(x, digits: int = 6) -> str:
    if isinstance(x, complex) or np.iscomplexobj(x):
        z = complex(x)
        if abs(z.imag) < 1e-12 * max(1.0, abs(z)):
            return _g(z.real, digits)
        return f"{z.real:.{digits}g}{z.imag:+.{digits}g}j"
    return f"{float(x):.{digits}g}"


def _pole(z) -> complex:
    """A z-plane pole with the parts below 1e-6 (the resolution the header prints |z| with)
    set to zero: a multiple pole at the origin comes out of the root finder as a cluster of
    radius ~1e-9 whose digits change with the machine."""
    z = complex(z)
    return complex(z.real if abs(z.real) >= 1e-6 else 0.0, z.imag if abs(z.imag) >= 1e-6 else 0.0)


def _poly_text(c, var: str) -> str:
    c = [float(x) for x in c]
    n = len(c) - 1
    terms = []
    for i, a in enumerate(c):
        p = n - i
        if a == 0.0:
            continue
        mag = abs(a)
        coef = "" if (mag == 1.0 and p > 0) else _g(mag)
        mono = "" if p == 0 else (var if p == 1 else f"{var}^{p}")
        body = f"{coef} {mono}".strip() if coef and mono else (coef or mono)
        terms.append(("-" if a < 0 else "+", body))
    if not terms:
        return "0"
    out = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    for sign, body in terms[1:]:
        out += f" {sign} {body}"
    return out


# ---------------------------------------------------------------------------- plants --
#: Largest plant order (and coefficient count) export accepts.
MAX_PLANT_ORDER = 12
#: Largest magnitude of a plant or vector coefficient.
MAX_COEF = 1e15


def _real_list(value, what: str, max_len: int = MAX_PLANT_ORDER + 1) -> list[float]:
    """A non-empty list of finite real numbers (not strings, not booleans)."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (int, float, np.number)) and not isinstance(value, bool):
        value = [value]
    if not isinstance(value, (list, tuple)) or not value:
        raise ExportError(_(
                "{what} must be a non-empty list of numbers, got {short_value}").format(
                what=what, short_value=_short(value)))
    if len(value) > max_len:
        raise ExportError(_(
                "{what} has {len_value} coefficients (at most {max_len})").format(
                what=what, len_value=len(value), max_len=max_len))
    out = []
    for x in value:
        if isinstance(x, (bool, np.bool_)) or not isinstance(x, (int, float, np.number)):
            raise ExportError(_(
                    "{what}: {short_x} is not a number").format(what=what, short_x=_short(x)))
        if isinstance(x, (complex, np.complexfloating)):
            raise ExportError(_(
                    "{what}: {short_x} is not a real number").format(what=what, short_x=_short(x)))
        try:
            v = float(x)
        except OverflowError:
            raise ExportError(_(
                    "{what}: {short_x} is out of range").format(what=what, short_x=_short(x))) from None
        if not math.isfinite(v) or abs(v) > MAX_COEF:
            raise ExportError(_(
                    "{what}: {short_x} is not a finite number of magnitude <= {MAX_COEF:g}").format(
                    what=what, short_x=_short(x), MAX_COEF=MAX_COEF))
        out.append(v)
    return out


def _short(x) -> str:
    text = repr(x)
    return text if len(text) <= 40 else text[:40] + "..."


def _check_plant(p: dict) -> dict:
    """Refuse a plant the loop check cannot use: zero or improper denominator, zero
    numerator, bad dt, bad matrices."""
    num = np.trim_zeros(np.asarray(p["num"], float), "f")
    den = np.trim_zeros(np.asarray(p["den"], float), "f")
    var = "z" if p["dt"] else "s"
    if den.size == 0:
        raise ExportError(_("the plant denominator is zero"))
    if num.size == 0:
        raise ExportError(_("the plant numerator is zero: no loop to check"))
    if num.size > den.size:
        raise ExportError(
            _(
                    "the plant is improper (numerator of degree {num_size_1} in {var} over a "
                    "denominator of degree {den_size_1}): not a physical plant").format(
                    num_size_1=num.size - 1, var=var, den_size_1=den.size - 1))
    for k in ("A", "B", "C", "D"):
        if k in p:
            try:
                m = np.asarray(p[k], dtype=float)
            except (TypeError, ValueError):
                raise ExportError(_("plant matrix {k} is not a matrix of numbers").format(k=k)) from None
            if m.ndim > 2 or m.size > MAX_PLANT_ORDER ** 2 or not np.all(np.isfinite(m)):
                raise ExportError(_(
                        "plant matrix {k} must be a finite matrix of at most {MAX_PLANT_ORDER} x "
                        "{MAX_PLANT_ORDER}").format(k=k, MAX_PLANT_ORDER=MAX_PLANT_ORDER))
            p[k] = m.tolist()
    return p


#: Longest plant dead time export models, in sampling periods (each is a pole at z = 0).
MAX_DELAY_PERIODS = 200


def _delay_entry(delay) -> dict:
    """``{"delay": seconds}`` for a dead time > 0, ``{}`` for none (DESIGN.json without a
    delay stays as it was); ExportError unless it is a finite number >= 0 [s]."""
    if isinstance(delay, bool) or not isinstance(delay, (int, float, np.floating)) \
            or not math.isfinite(delay) or delay < 0:
        raise ExportError(_(
                "plant delay must be a dead time >= 0 [s], got {short_delay}").format(
                short_delay=_short(delay)))
    return {"delay": float(delay)} if delay > 0 else {}


def plant_dict(plant) -> dict | None:
    """Normalise a plant (python-control LTI, ``(num, den)`` in s, a dict, or None) to the
    DESIGN.json form ``{"num", "den", "dt", "name"}`` (+ ``"delay"`` [s] for a dead time,
    + ``A, B, C, D`` for state space).
    Refuses (ExportError) anything malformed: non-numbers, NaN/Inf, a zero denominator, an
    improper plant, a bad ``dt``."""
    if plant is None:
        return None
    if isinstance(plant, dict):
        if "num" not in plant or "den" not in plant:
            raise ExportError(_("plant dict needs 'num' and 'den'"))
        dt = plant.get("dt", 0) or 0
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not math.isfinite(dt) \
                or dt < 0:
            raise ExportError(_(
                    "plant dt must be 0 (continuous) or a period > 0 [s], got {short_dt}").format(
                    short_dt=_short(dt)))
        name = plant.get("name", "G")
        if not isinstance(name, str) or not name or len(name) > 40:
            raise ExportError(_(
                    "plant name must be a short string, got {short_name}").format(
                    short_name=_short(name)))
        return _check_plant({"name": name, "num": _real_list(plant["num"], "plant num"),
                             "den": _real_list(plant["den"], "plant den"), "dt": float(dt),
                             **_delay_entry(plant.get("delay", 0.0)),
                             **{k: plant[k] for k in ("A", "B", "C", "D") if k in plant}})
    if hasattr(plant, "ninputs"):

        if plant.ninputs != 1 or plant.noutputs != 1:
            raise ExportError(_("the plant must be SISO"))
        tf = ct.tf(plant)
        pname = str(getattr(plant, "name", "") or "G")
        out = {"name": "G" if pname.startswith("sys[") else pname[:40],
               "num": _real_list(np.real(np.atleast_1d(tf.num[0][0])), "plant num"),
               "den": _real_list(np.real(np.atleast_1d(tf.den[0][0])), "plant den"),
               "dt": float(plant.dt or 0) if plant.dt is not True else 0.0}
        if hasattr(plant, "A"):
            for k in ("A", "B", "C", "D"):
                out[k] = np.asarray(getattr(plant, k), dtype=float).tolist()
        return _check_plant(out)
    if hasattr(plant, "tf") and hasattr(plant, "den") and hasattr(plant, "delay"):
        return {**plant_dict(plant.tf()), **_delay_entry(plant.delay)}   # IdentifiedPlant
    if isinstance(plant, (list, tuple)) and len(plant) == 2:
        num, den = plant
        return _check_plant({"name": "G", "num": _real_list(num, "plant num"),
                             "den": _real_list(den, "plant den"), "dt": 0.0})
    raise ExportError(_(
            "cannot use {short_plant} as a plant: give a python-control system, (num, den) or a "
            "dict").format(short_plant=_short(plant)))


def plant_text(p: dict) -> str:
    var = "z" if p.get("dt") else "s"
    return (f"{p.get('name', 'G')}({var}) = ({_poly_text(p['num'], var)}) / "
            f"({_poly_text(p['den'], var)})" + (f", dt = {_g(p['dt'])} s" if p.get("dt") else "")
            + (f", dead time {_g(p['delay'])} s" if p.get("delay") else ""))


def _plant_z(p: dict, Ts: float):
    """Numerator and denominator of the plant in z (ZOH at Ts for a continuous plant), its
    dead time included (:func:`_delayed_zoh`). A static gain stays a static gain (c2d
    would give it an uncancelled pole and zero at z = 1)."""
    num = np.trim_zeros(np.asarray(p["num"], float), "f")
    den = np.trim_zeros(np.asarray(p["den"], float), "f")
    delay = float(p.get("delay", 0.0))
    if p.get("dt"):
        if not np.isclose(p["dt"], Ts):
            raise ExportError(_(
                    "the plant is discrete with dt = {p_dt!r} but Ts = {Ts!r}").format(
                    p_dt=p['dt'], Ts=Ts))
        periods = _delay_periods(delay, Ts)
        if not float(periods).is_integer():
            raise ExportError(_(
                    "the discrete plant's dead time {delay:g} s is not a whole number of periods "
                    "Ts = {Ts:g} s").format(delay=delay, Ts=Ts))
        return num, np.concatenate([den, np.zeros(int(periods))])
    Gz = _delayed_zoh(ct.tf(num, den), Ts, delay)
    bz = np.trim_zeros(np.atleast_1d(np.asarray(Gz.num[0][0], float)), "f")
    return (bz if bz.size else np.zeros(1)), np.atleast_1d(np.asarray(Gz.den[0][0], float))


def _delay_periods(delay: float, Ts: float) -> float:
    """The dead time in periods (a whole number when within 1e-9 of one)."""
    periods = delay / Ts
    if periods > MAX_DELAY_PERIODS:
        raise ExportError(_(
                "the plant's dead time {delay:g} s is {periods:.0f} periods of Ts = {Ts:g} s: "
                "more than the {MAX_DELAY_PERIODS} export models").format(
                delay=delay, periods=periods, Ts=Ts, MAX_DELAY_PERIODS=MAX_DELAY_PERIODS))
    return float(round(periods)) if abs(periods - round(periods)) < 1e-9 else periods


def _delayed_zoh(G, Ts: float, delay: float):
    """ZOH discretisation of ``G(s) e^(-delay s)``, exact (Astrom & Wittenmark, sampling a
    system with time delay): with ``delay = d Ts + f``, 0 < f < Ts,
    ``x+ = Phi(Ts) x + Phi(Ts - f) Gamma(f) u[k-d-1] + Gamma(Ts - f) u[k-d]`` and
    ``y = C x + D u[k-d-1]``, times ``z^-d``; python-control's c2d gives each Phi, Gamma.
    A static gain has no states: it is ``D z^-d`` (``z^-(d+1)`` when f > 0)."""
    periods = _delay_periods(delay, Ts)
    d = int(periods)
    frac = (periods - d) * Ts
    sys = ct.ss(G)
    n = sys.nstates
    if n == 0:
        Gz = ct.tf(sys.D[0, 0], [1.0] + [0.0] * (frac > 0), Ts)
    elif frac == 0.0:
        Gz = ct.c2d(G, Ts, method="zoh")
    else:
        full = ct.c2d(sys, Ts, method="zoh")
        late, early = ct.c2d(sys, Ts - frac, method="zoh"), ct.c2d(sys, frac, method="zoh")
        A = np.block([[full.A, late.A @ early.B], [np.zeros((1, n + 1))]])
        B = np.vstack([late.B, np.ones((1, 1))])
        C = np.hstack([sys.C, sys.D])
        Gz = ct.tf(ct.ss(A, B, C, np.zeros((1, 1)), Ts))
    return Gz * ct.tf([1.0], [1.0] + [0.0] * d, Ts) if d else Gz


# ------------------------------------------------------------------------ controller --
def closed_loop_poles(ctype: str, vector, plant: dict, Ts: float) -> np.ndarray:
    """Poles of the loop (clamps ignored): ``ct.feedback(G(z), C_y(z)).poles()`` with the
    plant G (ZOH at Ts) and the controller's measurement path C_y
    (:func:`labkit.controllers.feedback_polys`)."""

    B, A = _plant_z(plant, Ts)
    ny, dy = ctl.feedback_polys(ctype, vector)
    ny, dy = np.trim_zeros(np.atleast_1d(ny), "f"), np.trim_zeros(np.atleast_1d(dy), "f")
    if ny.size == 0:                                   # no feedback: the plant's own poles
        return np.roots(A) if A.size > 1 else np.zeros(0, complex)
    loop = ct.feedback(ct.tf(B, A, Ts), ct.tf(ny, dy, Ts))
    return np.atleast_1d(loop.poles())


#: Control rates each target can run, from its firmware's timer (firmware/EXPORT.md 1):
#: (lowest Hz, highest Hz, timer clock Hz: the period must be a whole number of its ticks).
#: Arduino Uno: Timer1 (16 bit) in CTC mode with prescaler 8 at 16 MHz (2 MHz ticks, TOP at
#: most 65535: 31 Hz and up), or prescaler 256 below 31 Hz (62.5 kHz ticks: seed 003's 1 Hz
#: thermal loop), up to 4 kHz, the limit firmware/arduino/labkit_fw.ino states (the 104 us ADC
#: conversion and the step must fit a period; `python -m labkit bench` measures the steps).
#: F28335: CPU timer 0 (32 bit) at SYSCLK 150 MHz, 1 Hz up to 20 kHz (seed 002 eq. 6 runs
#: its RST loop at 20 kSPS; above, the ePWM1 carrier of 10 kHz would hold one duty cycle
#: over more than two control periods).
TARGET_RATES = {"arduino": (1.0, 4000.0, 2e6), "f28335": (1.0, 20000.0, 150e6)}
#: Below this rate the Uno's Timer1 counts 16 us ticks (prescaler 256; board.h) instead of 0.5 us.
ARDUINO_SLOW_HZ, ARDUINO_SLOW_CLOCK = 31, 62500.0


def controller_period(controller: ctl.Controller) -> float:
    """The sampling period [s] the controller's coefficients were computed for: its ``Ts``
    (every labkit controller carries one), else the ``h``/``Ts`` of its design record.
    ExportError when there is none, it is not a positive finite number, or they disagree."""
    found = []
    ts = getattr(controller, "Ts", None)
    if ts is not None:
        found.append(("Ts", ts))
    design = controller.design if isinstance(controller.design, dict) else {}
    for key in ("h", "Ts"):
        v = design.get(key)
        if v is not None:
            found.append((f"design[{key!r}]", v))
    if not found:
        raise ExportError(_(
                "the {controller_TYPE} controller has no sampling period (no .Ts, no "
                "design['h']): build it with a labkit design function that records Ts").format(
                controller_TYPE=controller.TYPE))
    for where, v in found:
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating)) \
                or not math.isfinite(v) or v <= 0:
            raise ExportError(_(
                    "the controller's sampling period {where} = {short_v} must be a number > 0 [s]").format(
                    where=where, short_v=_short(v)))
    where0, ts0 = found[0]
    for where, v in found[1:]:
        if not math.isclose(float(v), float(ts0), rel_tol=1e-9):
            raise ExportError(
                _(
                        "the {controller_TYPE} coefficients were computed for a sampling period "
                        "{where} = {float_v!r} s but {where0} = {float_ts0!r} s: redesign at one "
                        "period (discrete coefficients do not carry over)").format(
                        controller_TYPE=controller.TYPE, where=where, float_v=float(v), where0=where0, float_ts0=float(ts0)))
    return float(ts0)


def check_rate(Ts: float, target: str) -> int:
    """``LK_RATE_HZ`` for a period the target can run, or ExportError stating its range."""
    lo, hi, clock = TARGET_RATES[target]
    rate = 1.0 / Ts
    if not lo <= rate <= hi:
        raise ExportError(_(
                "Ts = {Ts:g} s ({rate:g} Hz) is outside what the {target} firmware runs: {lo:g} "
                "Hz .. {hi:g} Hz (firmware/EXPORT.md section 1)").format(
                Ts=Ts, rate=rate, target=target, lo=lo, hi=hi))
    n = round(rate)
    if not math.isclose(rate, n, rel_tol=1e-9):
        raise ExportError(_(
                "Ts = {Ts!r} s is {rate:.9g} Hz: the firmware's LK_RATE_HZ is a whole number of "
                "Hz; design at a period of 1/N s").format(Ts=Ts, rate=rate))
    if target == "arduino" and n < ARDUINO_SLOW_HZ:
        clock = ARDUINO_SLOW_CLOCK
    ticks = clock / n
    if not math.isclose(ticks, round(ticks), rel_tol=0, abs_tol=1e-6):
        raise ExportError(_(
                "{n} Hz is not a whole number of {target} timer ticks ({clock:g} Hz / {n} = "
                "{ticks:.6g}): the board would run at another period").format(
                n=n, target=target, clock=clock, ticks=ticks))
    return int(n)


def check_export(controller: ctl.Controller, plant=None, plant_check: bool = True) -> dict:
    """All export checks; returns ``{"poles": ..., "loop_poles": ..., "Ts": ...}``.

    The float32 vector must pass the firmware's COMMIT check; SS also needs its nominal
    closed loop stable. The plant is required (``plant_check=False`` skips the loop check
    on purpose): the closed loop must be stable in double precision (the design) and still
    with the float32 coefficients (else: rounding breaks it).
    """
    Ts = controller_period(controller)
    vec = controller.vector()
    try:
        ctl.from_vector(controller.TYPE, vec)
        if isinstance(controller, ctl.SS):
            controller.check_loop()
    except ctl.CoefficientError as exc:
        raise ExportError(_(
                "cannot export this {controller_TYPE} controller: {exc}").format(
                controller_TYPE=controller.TYPE, exc=exc)) from None
    out = {"poles": controller.poles(), "loop_poles": None, "Ts": Ts}
    p = plant_dict(plant)
    if p is None:
        if plant_check:
            raise ExportError(
                _(
                        "no plant given: export checks the closed loop with the plant the "
                        "controller was designed for (plant=..., the \"plant\" of DESIGN.json); "
                        "to export without that check say so: plant_check=False (python -m labkit "
                        "export --no-plant-check)"))
        return out
    v64 = controller.vector64 if controller.vector64 is not None else vec
    lp64 = closed_loop_poles(controller.TYPE, v64, p, Ts)
    lp32 = closed_loop_poles(controller.TYPE, vec.astype(np.float64), p, Ts)
    r64 = float(np.max(np.abs(lp64))) if lp64.size else 0.0
    r32 = float(np.max(np.abs(lp32))) if lp32.size else 0.0
    if not (math.isfinite(r64) and math.isfinite(r32)):
        raise ExportError(_(
                "the closed loop with {c_text_p_get_name_the_plant} has no finite poles "
                "(coefficients out of range)").format(
                c_text_p_get_name_the_plant=_c_text(p.get('name', 'the plant'))))
    if r64 >= 1.0:
        raise ExportError(_(
                "the closed loop with {c_text_p_get_name_the_plant} is unstable: pole radius "
                "{r64:.9g} >= 1 (in double precision)").format(
                c_text_p_get_name_the_plant=_c_text(p.get('name', 'the plant')), r64=r64))
    if r32 >= 1.0:
        raise ExportError(
            _(
                    "rounding the coefficients to float32 breaks stability of the closed loop: "
                    "largest pole radius {r64:.9g} in double precision, {r32:.9g} in float32").format(
                    r64=r64, r32=r32))
    out["loop_poles"] = lp32
    return out


def _golden_model(controller: ctl.Controller, plant, Ts: float | None):
    """(A, B, C, D) of the discrete model that closes the golden loop, or None."""
    p = plant_dict(plant)
    if p is not None and Ts:

        B, A = _plant_z(p, Ts)
        Am, Bm, Cm, Dm, _unused = tf_to_ss((B, A))
        return Am, Bm, Cm, Dm
    if isinstance(controller, ctl.SS):                    # the observer's own model
        return (controller.Ad.astype(float), controller.Bd.astype(float),
                controller.Cd.astype(float), 0.0)
    return None


def golden_vectors(controller: ctl.Controller, board: BoardSpec = ARDUINO_UNO,
                   n: int = GOLDEN_N, seed: int = GOLDEN_SEED, plant=None,
                   Ts: float | None = None):
    """Seeded (r, y) in the board's ADC range and the u of the float32 reference, from reset.

    r: four levels (uniform in 20..80 % of the ADC range) held n/4 samples each. y: with a
    plant (ZOH at the controller's Ts, or ``Ts``), or for SS the observer's model (Ad, Bd,
    Cd), the output of that model in closed loop with the controller (from rest), run by the
    kit's one sampled loop (:func:`labkit.loop.simulate`: noise added, the reading clipped to
    the ADC range, not quantised); otherwise a first-order follower of r (0.3 per sample).
    Noise of 0.5 % of the range is added and y is clipped to the range. All three are
    float32; u is what ``labkit.controllers.run`` gives for (r, y).
    """
    rng = np.random.default_rng(seed)
    lo, hi = float(board.adc_min), float(board.adc_max)
    span = hi - lo
    levels = lo + span * rng.uniform(0.2, 0.8, 4)
    r32 = np.repeat(levels, -(-n // 4))[:n].astype(np.float32)
    noise = 0.005 * span * rng.standard_normal(n)
    if Ts is None:
        Ts = controller.Ts
    model = _golden_model(controller, plant, Ts)
    if model is None:
        y32 = np.empty(n, dtype=np.float32)
        prev = lo + 0.1 * span
        for k in range(n):
            prev = prev + 0.3 * (float(r32[k]) - prev)
            y32[k] = min(max(prev + noise[k], lo), hi)
    else:
        run = simulate(controller.copy(), DiscretePlant(*model), r32, Ts=Ts or 1.0,
                       y_limits=(lo, hi), noise=noise)
        y32 = run.ym.astype(np.float32)
    u = ctl.run(controller.copy(), r32, y32)
    return r32, y32, u


def _array(name: str, size: str, values) -> str:
    items = [c_float(v) for v in values]
    lines = []
    for i in range(0, len(items), 6):
        lines.append("    " + ", ".join(items[i:i + 6]) + ",")
    if lines:
        lines[-1] = lines[-1].rstrip(",")
    return (f"static const float {name}[{size}] LK_PROGMEM = {{\n" + "\n".join(lines)
            + "\n};\n")


#: Longest text copied into one comment line of the header.
MAX_COMMENT = 200


def _c_text(text, limit: int = MAX_COMMENT) -> str:
    """``text`` made safe inside a C block comment: printable ASCII only (anything else,
    and the backslash, becomes ``<U+XXXX>``), no ``*/`` or ``/*`` (a space goes between),
    no ``??`` (trigraphs), at most ``limit`` characters (then ``...``)."""
    out = []
    for ch in str(text):
        o = ord(ch)
        out.append(ch if 0x20 <= o < 0x7F and ch != "\\" else f"<U+{o:04X}>")
    s = "".join(out)
    while "*/" in s or "/*" in s or "??" in s:
        s = s.replace("*/", "* /").replace("/*", "/ *").replace("??", "? ?")
    return s if len(s) <= limit else s[:limit] + "..."


def _value_text(v) -> str:
    if isinstance(v, (bool, str)) or v is None:
        return str(v)
    if isinstance(v, (int, float, np.number)) and not isinstance(v, complex):
        return _g(v) if isinstance(v, (float, np.floating)) else str(v)
    if isinstance(v, (list, tuple, np.ndarray)):
        try:
            flat = np.asarray(v, dtype=float).ravel()
            if flat.size <= 64:
                return "[" + ", ".join(_g(x) for x in flat) + "]"
        except (TypeError, ValueError, OverflowError):
            pass
    try:
        return json.dumps(v, default=str, sort_keys=True)[:MAX_COMMENT]
    except (TypeError, ValueError, RecursionError):
        return type(v).__name__


def _design_lines(design: dict) -> list[str]:
    out = []
    for k in sorted(design, key=str)[:64]:
        v = design[k]
        if v is None:
            continue
        out.append(_c_text(f"{k} = {_value_text(v)}"))
    return out


def header(controller: ctl.Controller, target: str = "arduino", plant=None, notes: str = "",
           name: str = "labkit_params.h", golden_n: int = GOLDEN_N, seed: int = GOLDEN_SEED,
           plant_check: bool = True) -> str:
    """The C header text for ``target`` ("arduino" or "f28335"); see firmware/EXPORT.md.

    The period is the controller's own (``controller.Ts``; see :func:`controller_period`)
    and must be one the target runs (:data:`TARGET_RATES`). ``plant`` is required for the
    closed-loop check unless ``plant_check=False``."""
    if target not in TARGETS:
        raise ExportError(_(
                "unknown target {c_text_target_40!r}; choose one of {join_TARGETS}").format(
                c_text_target_40=_c_text(target, 40), join_TARGETS=', '.join(TARGETS)))
    if not isinstance(golden_n, int) or not 4 <= golden_n <= 4096:
        raise ExportError(_(
                "golden_n must be an integer in 4..4096, got {short_golden_n}").format(
                short_golden_n=_short(golden_n)))
    board, target_macro, target_text = TARGETS[target]
    checks = check_export(controller, plant, plant_check=plant_check)
    Ts = checks["Ts"]
    rate = check_rate(Ts, target)
    vec = controller.vector()
    r, y, u = golden_vectors(controller, board, golden_n, seed, plant=plant, Ts=Ts)
    ctype = controller.TYPE
    c = ["/* " + _c_text(f"{name} -- generated by labkit (python -m labkit export); do not "
                         "edit.", 300),
         f"target:     {target_text}"]
    p = plant_dict(plant)
    c.append("plant:      " + (_c_text(plant_text(p), 400) if p else
                               "(not given: closed loop not checked, --no-plant-check)"))
    c.append(f"Ts:         {_g(Ts, 9)} s ({1.0 / Ts:g} Hz)")
    c.append(f"controller: {ctype}, {vec.size} parameters (firmware/PROTOCOL.md section 3)")
    for line in _design_lines(controller.design):
        c.append("    " + line)
    poles = checks["poles"]
    c.append("controller poles: " + (", ".join(_g(z) for z in _sorted(poles)) or "none"))
    if checks["loop_poles"] is not None:
        lp = _sorted(checks["loop_poles"])
        c.append("closed-loop poles (float32 coefficients, clamps ignored):")
        for i in range(0, len(lp), 4):
            c.append("    " + ", ".join(f"{_g(_pole(z))} (|z| {abs(z):.6f})"
                                        for z in lp[i:i + 4]))
    if notes:
        for line in str(notes).splitlines()[:50]:
            c.append("notes: " + _c_text(line))
    c.append(f"golden vector: {golden_n} samples, seed {seed}, replayed from reset by SELFTEST")
    comment = "\n * ".join(c) + "\n */\n"
    out = [comment,
           "#ifndef LABKIT_PARAMS_H\n#define LABKIT_PARAMS_H\n\n",
           f"#define LK_PROTOCOL_VERSION {PROTOCOL_VERSION}\n",
           f"#define {target_macro} 1\n",
           f"#define LK_CTRL_TYPE {ctl.TYPE_CODES[ctype]}  /* 0 OPEN, 1 PID, 2 SOS, 3 RST, 4 SS */\n",
           f"#define LK_CTRL_NAME \"{ctype}\"\n",
           f"#define LK_TS {c_float(Ts)}\n",
           f"#define LK_RATE_HZ {rate}\n",
           f"#define LK_PARAMS_N {vec.size}\n",
           f"#define LK_GOLDEN_N {golden_n}\n\n",
           "#ifndef LK_PROGMEM\n#define LK_PROGMEM\n#endif\n\n",
           _array("LK_PARAMS", "LK_PARAMS_N", vec),
           _array("LK_GOLDEN_R", "LK_GOLDEN_N", r),
           _array("LK_GOLDEN_Y", "LK_GOLDEN_N", y),
           _array("LK_GOLDEN_U", "LK_GOLDEN_N", u),
           "\n#endif /* LABKIT_PARAMS_H */\n"]
    text = "".join(out)
    text.encode("ascii")                    # every user text went through _c_text
    return text


def _sorted(z) -> list[complex]:
    z = np.asarray(z, dtype=complex)
    z = np.where(np.abs(z.imag) < 1e-12, z.real + 0j, z)
    return sorted((complex(x) for x in z), key=lambda w: (-abs(w), w.real, w.imag))


def _atomic_write(path: Path, text: str, encoding: str, what: str) -> None:
    """Write ``text`` atomically (``labkit.io.output.write_atomic``: an interrupted or failed
    write leaves the previous file untouched), creating its folder."""
    try:
        data = text.encode(encoding)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, data)
    except UnicodeEncodeError as exc:
        raise ExportError(_(
                "cannot write the {what} {path}: {exc_reason}").format(
                what=what, path=path, exc_reason=exc.reason)) from None
    except OSError as exc:
        raise ExportError(_(
                "cannot write the {what} {path}: {exc_strerror_or_exc}").format(
                what=what, path=path, exc_strerror_or_exc=exc.strerror or exc)) from None


def _output_path(path, what: str, example: str) -> Path:
    path = Path(path)
    problem = output_problem(path)
    if problem and path.is_dir():
        raise ExportError(_(
                "{what} {path} is a folder: give the file name, e.g. {path_example}").format(
                what=what, path=path, path_example=path / example))
    if problem:
        raise ExportError(f"{what} {path} {problem}")
    return path


def write_header(controller: ctl.Controller, path, target: str = "arduino", **kw) -> Path:
    """Write :func:`header` to ``path`` (LF line ends, atomically: a failed export leaves an
    existing header as it was); returns the path."""
    path = _output_path(path, "output", "labkit_params.h")
    text = header(controller, target=target, name=path.name, **kw)
    _atomic_write(path, text, "ascii", "header")
    return path


# ------------------------------------------------------------------------ DESIGN.json --
def _json_default(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, complex):
        return [x.real, x.imag]
    raise TypeError(_(
            "design value of type {type_x___name} is not JSON-serialisable").format(
            type_x___name=type(x).__name__))


def _text_non_finite(x):
    """Non-finite floats of a design record as the strings "inf", "-inf", "nan" (strict
    JSON has no such numbers; ``Ti = inf`` means no integral action)."""
    if isinstance(x, float) and not math.isfinite(x):
        return str(x)
    if isinstance(x, dict):
        return {k: _text_non_finite(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_text_non_finite(v) for v in x]
    return x


def _jsonable(x):
    try:
        plain = json.loads(json.dumps(x, default=_json_default, allow_nan=True))
        return _text_non_finite(plain)
    except (TypeError, ValueError, RecursionError) as exc:
        raise ExportError(_(
                "the design information cannot be saved as JSON: {exc}").format(exc=exc)) from None


def design_dict(controller: ctl.Controller, plant=None, notes: str = "") -> dict:
    """The DESIGN.json content of a controller (see firmware/EXPORT.md section 3); ``Ts``
    is the controller's own period."""
    Ts = controller_period(controller)
    if not isinstance(controller.design, dict):
        raise ExportError(_(
                "controller.design must be a dict, got {value0}").format(
                value0=type(controller.design).__name__))
    return {"format": FORMAT, "version": FORMAT_VERSION, "type": controller.TYPE,
            "vector": [float(v) for v in controller.vector()], "Ts": Ts,
            "vector64": None if controller.vector64 is None
            else [float(v) for v in controller.vector64],
            "plant": plant_dict(plant), "design": _jsonable(controller.design),
            "notes": str(notes)}


def save_design(controller: ctl.Controller, path, plant=None, notes: str = "") -> Path:
    """Write DESIGN.json for ``controller`` (checked like an export, atomically; the period
    is the controller's ``Ts``); returns the path. Without a plant the file is written with
    ``"plant": null`` and its export then needs ``--no-plant-check``."""
    d = design_dict(controller, plant, notes)
    check_export(controller, plant, plant_check=plant is not None)
    path = _output_path(path, "design path", "DESIGN.json")
    text = json.dumps(d, indent=2, sort_keys=True, allow_nan=False) + "\n"
    try:                                   # what load_design would refuse is not written
        design_from_dict(loads_strict(text, str(path), max_abs=MAX_COEF), path)
    except JsonFileError as exc:
        raise ExportError(_("cannot save the design: {exc}").format(exc=exc)) from None
    _atomic_write(path, text, "utf-8", "design file")
    return path


def _design_error(path, msg):
    return ExportError(f"{path}: {msg}")


def load_design(path) -> tuple[ctl.Controller, dict]:
    """Read DESIGN.json strictly (``labkit.io.read_json``; every field checked): the
    controller rebuilt from its vector, carrying the file's ``Ts``, and the whole dict."""
    path = Path(path)
    try:
        d = read_json(path, _("design file"), max_abs=MAX_COEF)
    except JsonFileError as exc:
        if exc.kind == "missing":
            raise ExportError(_("{path}: no such design file").format(path=path)) from None
        bad = exc.kind in ("syntax", "encoding", "empty")
        raise ExportError(f"{exc}{_(' (not a JSON design file)') if bad else ''}") from None
    return design_from_dict(d, path)


def design_from_dict(d, path) -> tuple[ctl.Controller, dict]:
    """The controller of a parsed DESIGN.json ``d`` (every field checked; errors name
    ``path``) and the dict, its plant normalised (:func:`plant_dict`)."""
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise _design_error(path, _(
                "not a labkit design (\"format\": \"{FORMAT}\" missing)").format(FORMAT=FORMAT))
    if d.get("version") != FORMAT_VERSION or isinstance(d.get("version"), bool):
        raise _design_error(path, _(
                "design format version {short_d_get_version}; this labkit reads version "
                "{FORMAT_VERSION}").format(
                short_d_get_version=_short(d.get('version')), FORMAT_VERSION=FORMAT_VERSION))
    for key in ("type", "vector", "Ts"):
        if key not in d:
            raise _design_error(path, _("missing key {key!r}").format(key=key))
    if not isinstance(d["type"], str) or d["type"].upper() not in ctl.TYPE_CODES \
            or d["type"].upper() == "OPEN":
        raise _design_error(path, _(
                "\"type\" must be one of PID, SOS, RST, SS, got {short_d_type}").format(
                short_d_type=_short(d['type'])))
    ts = d["Ts"]
    if isinstance(ts, bool) or not isinstance(ts, (int, float)) or not ts > 0:
        raise _design_error(path, _(
                "\"Ts\" must be a period > 0 [s], got {short_ts}").format(short_ts=_short(ts)))
    try:
        vec = _real_list(d["vector"], "\"vector\"", max_len=256)
        v64 = d.get("vector64")
        if v64 is not None:
            v64 = _real_list(v64, "\"vector64\"", max_len=256)
            if len(v64) != len(vec):
                raise ExportError(_(
                        "\"vector64\" has {len_v64} values, \"vector\" {len_vec}").format(
                        len_v64=len(v64), len_vec=len(vec)))
        design = d.get("design")
        if design is None:
            design = {}
        if not isinstance(design, dict):
            raise ExportError(_(
                    "\"design\" must be an object, got a {type_design___name}").format(
                    type_design___name=type(design).__name__))
        notes = d.get("notes", "")
        if notes is None:
            notes = ""
        if not isinstance(notes, str):
            raise ExportError(_(
                    "\"notes\" must be a string, got a {type_notes___name}").format(
                    type_notes___name=type(notes).__name__))
        d["plant"] = plant_dict(d.get("plant"))
    except ExportError as exc:
        raise _design_error(path, str(exc)) from None
    try:
        c = ctl.from_vector(d["type"], vec)
    except (ctl.CoefficientError, ValueError, IndexError) as exc:
        raise _design_error(path, _("\"vector\": {exc}").format(exc=exc)) from None
    c.design = dict(design)
    try:
        c.Ts = float(ts)
    except AttributeError:               # a controller class whose Ts is read-only
        pass
    if v64 is not None:
        c.vector64 = np.asarray(v64, dtype=np.float64)
    return c, d


def export_design_file(design_path, target: str, out_path, plant_check: bool = True) -> Path:
    """``python -m labkit export``: DESIGN.json -> header (refused without the design's
    plant unless ``plant_check=False``)."""
    c, d = load_design(design_path)
    try:
        return write_header(c, out_path, target=target, plant=d.get("plant"),
                            notes=d.get("notes", ""), plant_check=plant_check)
    except ExportError as exc:
        if str(design_path) in str(exc) or str(out_path) in str(exc):
            raise
        raise ExportError(f"{design_path}: {exc}") from None


# ------------------------------------------------------------------------ fixed point --
def export_fixed_design_file(design_path, target: str, out_path, tol: float = 0.1) -> Path:
    """``python -m labkit export DESIGN.json --target arduino --fixed-point -o FILE.h``: the
    Q15 header of :func:`labkit.fixedpoint.export_header` (firmware/core/lk_q15.h), written
    atomically. The quantisation check closes the loop with the design's plant (ZOH at the
    design's Ts), so a design without one is refused, as is one whose quantised coefficients
    move a closed-loop pole by more than ``tol`` of its distance to the unit circle (the
    reason in the error). Only the Arduino has a fixed-point path (the F28335's FPU keeps
    float)."""


    if target != "arduino":
        raise ExportError(_(
                "--fixed-point: only the arduino target has a Q15 path (the F28335 has a float "
                "unit: export {design_path} without --fixed-point)").format(
                design_path=design_path))
    c, d = load_design(design_path)
    plant = d.get("plant")
    if plant is None:
        raise ExportError(_(
                "{design_path}: --fixed-point needs the design's \"plant\": the quantisation "
                "check closes the loop with it").format(design_path=design_path))
    out = _output_path(out_path, "output", "labkit_q15.h")
    try:
        check_export(c, plant, plant_check=True)
        Ts = controller_period(c)
        num, den = _plant_z(plant, Ts)
        Gz = ct.tf(num, den, Ts, name="plant_z")
        body = export_header(c, Gz, ARDUINO_UNO, tol=tol)
    except (ExportError, FixedPointError) as exc:
        if str(design_path) in str(exc):
            raise ExportError(str(exc)) from None
        raise ExportError(f"{design_path}: {exc}") from None
    rate = round(1.0 / Ts)
    # the words in flash on the AVR (the sketch defines LK_PROGMEM as PROGMEM before the
    # include, and reads them with pgm_read_word), in memory elsewhere
    body = re.sub(r"(static const int16_t \w+_PARAMS\[\d+\]) = ", r"\1 LK_PROGMEM = ", body,
                  count=1)
    text = (f"/* {_c_text(out.name)} -- generated by labkit (python -m labkit export "
            f"--fixed-point); do not edit. */\n#ifndef LABKIT_Q15_PARAMS_H\n"
            f"#define LABKIT_Q15_PARAMS_H\n#include <stdint.h>\n#ifndef LK_PROGMEM\n"
            f"#define LK_PROGMEM\n#endif\n#define LK_Q15_RATE_HZ {rate}\n{body}#endif\n")
    _atomic_write(out, text, "ascii", "header")
    return out
