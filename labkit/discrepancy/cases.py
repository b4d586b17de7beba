"""The records of chapter 7's stories, from the virtual benches and the real TCLab step.

Each function returns a :class:`labkit.io.capture.Capture` with channels ``u`` and ``y`` (and
what the bench logs besides), ready for ``diagnose(model, cap)``.
"""

from __future__ import annotations

import numpy as np

from labkit.boards import F28335
from labkit.handouts import SEED000_EQ12, SEED000_EQ13
from labkit.io import Capture, load
from labkit.io.paths import real_data_path
from labkit.virtual.circuit import CircuitParams, CircuitPlant
from labkit.virtual.motor import MotorParams, MotorPlant, staircase
from labkit.virtual.thermal import ThermalPlant, adc_to_degc_seed003, run_open_loop

#: Seed 000 eq 12, the 2nd-order equivalent of the whole plant (from :mod:`labkit.handouts`).
EQ12 = (list(SEED000_EQ12.num), list(SEED000_EQ12.den))
#: Seed 000 eq 13 (= 15), the product of the blocks (eq 6 x corrected eq 11, see the errata).
EQ13 = (list(SEED000_EQ13.num), list(SEED000_EQ13.den))

#: The input staircase of the circuit stories [V at node A], around u0 = 1.0 V (the seed's
#: 1.0 -> 1.5 V step is the first one).
CIRCUIT_LEVELS = (1.0, 1.5, 1.0, 2.0, 0.6, 1.8, 1.2, 2.4, 0.8, 1.6, 1.1, 2.2, 0.7, 1.4, 1.9, 1.0)


def seed000_board():
    """A virtual board whose blocks are exactly those the seed identified: block 1 with
    1/tau = 613.9 rad/s (eq 6, corrected) and the Sallen-Key block of the corrected eq 11
    (11792/(s^2 + 108.5 s + 11792)). Only C3, C1 and C2 differ from the nominal parts (by
    +8.6 %, -7.0 % and +7.1 %, inside their 20 % tolerance); no op-amp offsets."""

    r1 = 33e3 * 39e3 / (33e3 + 39e3)
    r2 = 68e3
    c1 = (1.0 / r1 + 1.0 / r2) / 108.5
    c2 = 1.0 / (r1 * r2 * c1 * 11792.0)
    return CircuitParams(C3=1.0 / (613.9 * 10e3), C1=c1, C2=c2)


def circuit_record(params=None, levels=CIRCUIT_LEVELS, hold: float = 0.06, dt: float = 2e-4,
                   noise_v: float = 2e-3, seed: int = 0):
    """Drive the seed-000 circuit bench (node A -> node C) with a staircase held ``hold``
    seconds per level, sampled every ``dt`` through the F28335's 12-bit ADC with
    ``noise_v`` V rms of white noise before it (seeded)."""
    u = np.repeat(np.asarray(levels, float), int(round(hold / dt)))
    return circuit_run(u, dt, params, noise_v=noise_v, seed=seed)


def circuit_run(u, dt: float, params=None, noise_v: float = 2e-3, seed: int = 0, t=None):
    """Run any input ``u`` (node A, volts, one sample per ``dt``; or on the sample times
    ``t``, held between them) on the seed-000 circuit bench from rest at ``u[0]``; the output
    (node C) is read through the F28335's 12-bit ADC with ``noise_v`` V rms of white noise
    before it (seeded). The input of a generated experiment
    (:func:`labkit.discrepancy.experiment.separating_input`) runs here as on the board."""

    params = seed000_board() if params is None else params
    u = np.asarray(u, float)
    t = np.arange(u.size) * dt if t is None else np.asarray(t, float)
    h = np.append(np.diff(t), dt)
    plant = CircuitPlant(params, section="AC", u_init=float(u[0]))
    rng = np.random.default_rng(seed)
    y = np.empty(u.size)
    v = plant.output()
    for k, uk in enumerate(u):
        y[k] = F28335.quantize_adc(v + noise_v * rng.standard_normal())
        v = plant.step(float(uk), float(h[k]))
    return Capture.from_arrays(t, {"u": u, "y": y}, units={"u": "V", "y": "V"},
                               meta={"bench": "circuit", "seed": seed, "noise_v": noise_v})


def seed000_reference_record():
    """The real whole-plant step of seed 000 (``SCT_bloco1ord/ALL0003``, the scope's stored
    reference waveform REFA; PWM average 1.0 -> 1.5 V at t = 0, the trigger), or None when
    the real captures are not on this machine. ``u`` is the plant input the report states
    (the trigger channel shows the edge, not the level); ``meta["y0"]`` is the output at
    rest, the mean of the pre-trigger segment."""

    path = real_data_path("sct2_projeto1", "SCT_bloco1ord", "ALL0003")
    if path is None:
        path = real_data_path("SCT_bloco1ord", "ALL0003")
    if path is None:
        return None
    cap = load(path)
    t, y = cap.t, cap["REFA"]
    u = np.where(t >= 0.0, 1.5, 1.0)
    return Capture.from_arrays(t, {"u": u, "y": y}, units={"u": "V", "y": "V"},
                               meta={"source": str(path), "y0": float(np.mean(y[t < 0.0])),
                                     "u0": 1.0}, source=str(path))


#: Armature-voltage staircase of the motor story [V], both signs, several amplitudes.
MOTOR_VA = (0.0, 2.0, 4.0, 1.0, -1.5, -4.0, -0.8, 3.0, 6.0, 0.5, -2.5, -6.0)


def motor_record(seed: int = 3, hold: float = 0.8, h: float = 2e-3):
    """The motor bench driven through the amplifier (gain -5) with a staircase of armature
    voltages; ``u`` is the board output [V], ``y`` the tachometer voltage [V]."""

    plant = MotorPlant(MotorParams(), seed=seed)
    cap = plant.record(staircase(MOTOR_VA, hold, h), Ts=h)

    return Capture.from_arrays(cap.t, {"u": cap["u"], "y": cap["vt"], "va": cap["va"]},
                               units={"u": "V", "y": "V", "va": "V"}, meta=cap.meta)


#: PWM codes (of 255) of the thermal story, 600 s each.
THERMAL_PWM = (0, 150, 60, 200, 100, 30, 180)


def thermal_record(seed: int = 2019, hold: float = 600.0):
    """The seed-003 thermal bench (heater + LM35, 1 s sampling) driven by a staircase of PWM
    duties; ``u`` is the PWM average [V], ``y`` the temperature the seed's code computes."""

    plant = ThermalPlant(seed=seed)
    pwm = np.repeat(THERMAL_PWM, int(round(hold)))
    t, u, adc = run_open_loop(plant, pwm)
    return Capture.from_arrays(t, {"u": u, "y": adc_to_degc_seed003(adc)},
                               units={"u": "V", "y": "degC"},
                               meta={"bench": "thermal", "seed": seed, "k": plant.k,
                                     "tau": plant.tau, "delay": plant.delay,
                                     "sensor_tau": plant.sensor_tau,
                                     "ambient": plant.ambient})


def tclab_record():
    """The real TCLab step (Q1 = 50 % from t = 0, T1 in degC), shipped in data/real/tclab."""

    path = real_data_path("tclab", "tclab_step_test.csv")
    cap = load(path)
    return Capture.from_arrays(cap.t, {"u": cap["Q1"], "y": cap["T1"]},
                               units={"u": "%", "y": "degC"}, meta={"source": str(path)},
                               source=str(path))


def _tek_output_channel(folder: str, cap) -> str:
    """The plant output of a real seed-000 capture (data/real/README.md's table): CH2 on the
    SCT2_* series, CH1 on the SCT_* series, the stored reference REFA where there is one."""
    if "REFA" in cap:
        return "REFA"
    want = "CH2" if folder.startswith("SCT2_") else "CH1"
    return want if want in cap else cap.names[0]


def real_records():
    """Every real record shipped in data/real (or LABKIT_REAL_DATA) as chapter 7 would be
    given it: ``(name, model, capture)`` with channels ``u`` and ``y``. The seed-000 scope
    captures: the stated input step 1.0 -> 1.5 V at the trigger (t = 0) and the plant output
    channel; the TCLab step: Q1 -> T1 and Q1 -> T2 (T2's heater is off: a record whose output
    the input does not drive). The model is the least-squares first-order model a student
    fits first (:func:`~labkit.discrepancy.workflow.first_order_model`), or None when the
    record cannot give one (then ``diagnose`` must refuse it clearly too)."""
    from labkit.discrepancy.simulate import DiscrepancyError
    from labkit.discrepancy.workflow import first_order_model

    out = []
    root = real_data_path("sct2_projeto1")
    if root is not None:
        for series in sorted(p for p in root.iterdir() if p.is_dir()):
            for folder in sorted(p for p in series.iterdir() if p.is_dir()):
                cap = load(folder)
                ch = _tek_output_channel(series.name, cap)
                t, y = cap.t, cap[ch]
                u = np.where(t >= 0.0, 1.5, 1.0)
                pre = y[t < 0.0]
                y0 = float(np.mean(pre)) if pre.size >= 5 else float(y[0])
                rec = Capture.from_arrays(t, {"u": u, "y": y}, units={"u": "V", "y": "V"},
                                          meta={"source": str(folder), "channel": ch})
                out.append((f"{series.name}/{folder.name}:{ch}", rec, 1.0, y0))
    path = real_data_path("tclab", "tclab_step_test.csv")
    if path is not None:
        cap = load(path)
        for ch in ("T1", "T2"):
            rec = Capture.from_arrays(cap.t, {"u": cap["Q1"], "y": cap[ch]},
                                      units={"u": "%", "y": "degC"}, meta={"source": str(path)})
            out.append((f"tclab:Q1->{ch}", rec, 0.0, None))
    records = []
    for name, rec, u0, y0 in out:
        try:
            model = first_order_model(rec.t, rec["u"], rec["y"], u0=u0, y0=y0, name="G1")
        except DiscrepancyError:
            model = None
        records.append((name, model, rec))
    return records
