"""DC motor virtual bench of seed 001 (chapter 4): armature-controlled motor + tachometer.

The physics is the model of seed 001, eqs (4.14)-(4.18), plus what the linear model leaves out:

- armature: ``La di/dt = va - Ra i - Kg w``                                    (4.14a, 4.15a)
- shaft:    ``J dw/dt = Ka i - f w - Tc sign(w) - td``                           (4.14b, 4.15b)
  with Coulomb (dry) friction ``Tc``: at rest the shaft sticks while ``|Ka i - td| <= Tc``,
  which is the dead zone of section 4.3 (half-width ``Ra Tc / Ka`` volts of armature voltage);
  ``td`` is an optional load (disturbance) torque, constant or stepped (chapter 5);
- tachometer: ``vt = Kt w`` (4.17) + commutator ripple + white noise;
- optical tachometer: the speed in rpm as a hand-held instrument shows it (1 rpm resolution);
- power amplifier: ``va = sat(-5 u + offset, +/-15 V)`` (seed 001 obs. 2.1 and section 3.2.2);
- current sensor (Hall board): ``v_i = ia / 2.8633`` (obs. 4.5: ``ia = 2.8633 v_i``);
- acquisition board (PCI-1711, section 2.1): 12-bit converters on +/-10 V, ``PCI1711``.

``MotorPlant.step(u, dt)`` takes the board's analogue output ``u`` (volts at the amplifier
input) and returns the tachometer voltage at the ADC pin; ``outputs()`` gives the other
channels. Within a step the input is held (ZOH) and the motion is integrated exactly (matrix
exponential of the linear part with the friction torque of the current direction), so on
records that stay inside the linear region the sampled data obey the discretised (4.18)
to rounding error. ``MotorParams.linear_model()`` is the named python-control model (4.18)
for design (chapters 5 and 7).

The default parameters are those of a small laboratory motor chosen to be consistent with the
handout's first-order model of section 3.2.2 (K-bar = 1.2592, tau = 0.21 s): here K-bar =
1.2596 V/V and tau = 0.208 s, a dead zone of 0.70 V, and Ra f = 0.25 Ka Kg (so the
approximation (4.31) is visibly approximate). ``MotorParams.replace(...)`` changes them.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import control
import numpy as np

from labkit import LabkitError
from labkit.boards import BoardSpec
from labkit.io.capture import Capture
from labkit.virtual.base import Plant
from labkit.virtual import spread
from labkit.virtual.lti import zoh
from labkit.i18n import N_, _

#: Acquisition board of seed 001 section 2.1 (Advantech PCI-1711): 12-bit ADC on +/-10 V and a
#: 12-bit analogue output. The handout's +5 V offset of the board output is nulled with the
#: amplifier's offset adjustment (chapter 2, experiment 2), so the output is modelled bipolar.
PCI1711 = BoardSpec("pci-1711", 12, -10.0, 10.0, 12, -10.0, 10.0, rate_hz=1000.0)

#: Seed 001 obs. 4.5: armature current [A] = 2.8633 x current-sensor voltage [V].
CURRENT_SENSOR_GAIN = 2.8633

RAD_S_PER_RPM = 2.0 * math.pi / 60.0


class MotorBenchError(LabkitError):
    """Bad motor-bench parameter or experiment argument."""


@dataclass(frozen=True)
class MotorParams:
    """Physical parameters of the motor bench (SI units). Change them with ``replace``.

    Ka = Kg numerically in SI units (seed 001 eq 4.31 context, obs. 4.4): keep them equal
    unless a chapter deliberately breaks that assumption.
    """

    Ra: float = 2.6          #: armature resistance [ohm]
    La: float = 5.0e-3       #: armature inductance [H]
    J: float = 2.5e-4        #: rotor + load inertia [kg m^2]
    f: float = 2.4e-4        #: viscous friction (bearings + ventilation) [N m s/rad]
    Kg: float = 0.05         #: back-emf constant [V s/rad]                    (4.15a)
    Ka: float = 0.05         #: torque constant [N m/A]                         (4.15b)
    Kt: float = 0.0787       #: tachometer constant [V s/rad]                   (4.17)
    Tc: float = 0.0135       #: Coulomb friction torque [N m] (dead zone Ra Tc / Ka)
    amp_gain: float = -5.0   #: power amplifier gain (an inverter, seed 001 obs. 2.1)
    amp_sat: float = 15.0    #: amplifier output saturation [V]
    amp_offset: float = 0.0  #: amplifier output offset [V] (the offset knob)
    current_gain: float = CURRENT_SENSOR_GAIN  #: A per volt of the current sensor
    # measurement imperfections (volts at the pins unless stated)
    tach_noise: float = 0.002      #: white noise on the tachometer [V rms]
    tach_ripple: float = 0.001     #: commutator ripple amplitude, fraction of vt
    commutator_segments: int = 12  #: ripple cycles per revolution
    current_noise: float = 0.001   #: white noise on the current-sensor output [V rms]
    va_noise: float = 0.004        #: white noise on the armature-voltage channel [V rms]
    rpm_resolution: float = 1.0    #: optical tachometer display resolution [rpm]

    def __post_init__(self):
        for name in ("Ra", "La", "J", "Kg", "Ka", "Kt", "current_gain", "amp_sat"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise MotorBenchError(_(
                        "MotorParams.{name} must be a finite positive number, got {v!r}").format(
                        name=name, v=v))
        for name in ("f", "Tc", "tach_noise", "tach_ripple", "current_noise", "va_noise",
                     "rpm_resolution"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise MotorBenchError(_(
                        "MotorParams.{name} must be finite and >= 0, got {v!r}").format(
                        name=name, v=v))
        if not (math.isfinite(self.amp_gain) and self.amp_gain != 0):
            raise MotorBenchError(_(
                    "MotorParams.amp_gain must be finite and non-zero, got {amp_gain!r}").format(
                    amp_gain=self.amp_gain))

    def replace(self, **changes) -> "MotorParams":
        """A copy with some fields changed (``params.replace(Tc=0.0)``)."""
        bad = set(changes) - {f.name for f in dataclasses.fields(self)}
        if bad:
            raise MotorBenchError(_(
                    "unknown MotorParams field(s): {sorted_bad}").format(sorted_bad=sorted(bad)))
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)

    def noise_free(self) -> "MotorParams":
        """The same motor with every measurement imperfection switched off."""
        return self.replace(tach_noise=0.0, tach_ripple=0.0, current_noise=0.0, va_noise=0.0,
                            rpm_resolution=0.0)

    # -- derived quantities ---------------------------------------------------------------
    def dead_zone(self) -> float:
        """Half-width of the dead zone in armature volts: the shaft starts (and keeps turning
        in steady state) when ``Ka va / Ra > Tc``, i.e. ``|va| > Ra Tc / Ka``."""
        return self.Ra * self.Tc / self.Ka

    def dc_gain(self) -> float:
        """K-bar = K Kt with K = Ka / (Ra f + Ka Kg) (eq 4.30): slope of vt against va in the
        linear region [V/V]."""
        return self.Kt * self.Ka / (self.Ra * self.f + self.Ka * self.Kg)

    def steady_vt(self, va) -> np.ndarray:
        """Steady tachometer voltage for constant armature voltage(s) ``va`` (no load):
        zero inside the dead zone, ``K-bar (va - sign(va) dead_zone)`` outside."""
        va = np.asarray(va, dtype=float)
        dz = self.dead_zone()
        return self.dc_gain() * np.sign(va) * np.maximum(np.abs(va) - dz, 0.0)

    def steady_current(self, va) -> np.ndarray:
        """Steady armature current [A] for constant armature voltage(s) ``va`` (no load)."""
        va = np.asarray(va, dtype=float)
        w = self.steady_vt(va) / self.Kt
        return (va - self.Kg * w) / self.Ra

    def va_to_u(self, va) -> np.ndarray:
        """Board output that makes the amplifier deliver armature voltage ``va``."""
        return (np.asarray(va, dtype=float) - self.amp_offset) / self.amp_gain

    def amplifier(self, u: float) -> float:
        """Armature voltage for board output ``u``: gain, offset, +/-amp_sat saturation."""
        va = self.amp_gain * u + self.amp_offset
        return min(max(va, -self.amp_sat), self.amp_sat)

    def matrices(self):
        """A, B of model (4.18) with states (ia, vt) and inputs (va, td):
        ``d/dt [ia, vt] = A [ia, vt] + B [va, td]`` (td: load torque, N m)."""
        A = np.array([[-self.Ra / self.La, -self.Kg / (self.Kt * self.La)],
                      [self.Ka * self.Kt / self.J, -self.f / self.J]])
        B = np.array([[1.0 / self.La, 0.0], [0.0, -self.Kt / self.J]])
        return A, B

    def linear_model(self, torque_input: bool = True, amplifier: bool = False,
                     name: str = "motor"):
        """The state-space model (4.18) as a named python-control ``ss``.

        States ``ia`` [A] and ``vt`` [V]; outputs the same two; inputs ``va`` [V] and, with
        ``torque_input``, the load torque ``td`` [N m]. With ``amplifier=True`` the first
        input is the board output ``u`` (the amplifier gain -5 included, saturation not).
        The Coulomb friction is not in it (it is a constant torque in the linear region: add
        it as ``td``).
        """
        A, B = self.matrices()
        if amplifier:
            B = B.copy()
            B[:, 0] *= self.amp_gain
        if not torque_input:
            B = B[:, :1]
        inputs = (["u"] if amplifier else ["va"]) + (["td"] if torque_input else [])
        return control.ss(A, B, np.eye(2), np.zeros((2, B.shape[1])), name=name,
                          states=["ia", "vt"], inputs=inputs, outputs=["ia", "vt"])


    def speed_model(self, amplifier: bool = True, name: str = "G_motor"):
        """SISO part of (4.18) a speed loop sees: board output ``u`` (``amplifier=True``,
        gain -5 included) or armature voltage ``va`` to tachometer voltage ``vt``."""
        full = self.linear_model(torque_input=False, amplifier=amplifier)
        return control.ss(full.A, full.B, full.C[1:, :], full.D[1:, :], name=name,
                          states=["ia", "vt"], inputs=full.input_labels, outputs=["vt"])


class MotorPlant(Plant):
    """The DC motor bench as a ``labkit.virtual.base.Plant`` (board: ``PCI1711``).

    ``step(u, dt)`` applies board output ``u`` [V] for ``dt`` seconds (internally in steps of
    at most ``max_dt``) and returns the tachometer voltage at the ADC pin (analogue: the
    device quantises through ``board``). ``outputs()`` after a step: ``vt``, ``vi``
    (current-sensor voltage), ``va`` (armature voltage channel), ``rpm`` (optical
    tachometer), plus the true ``ia`` [A] and ``w`` [rad/s] for reference.

    Load torque: ``load_torque`` (constant, N m) and ``load_step = (t_step, torque)`` added
    from ``t >= t_step`` on (chapter 5's load-torque step).
    """

    name = "motor"
    board = PCI1711
    safe_u = 0.0

    def __init__(self, params: MotorParams | None = None, seed: int = 0, noise: bool = True,
                 load_torque: float = 0.0, load_step: tuple[float, float] | None = None,
                 max_dt: float = 1e-3):
        if params is None:
            params = MotorParams()
        if not isinstance(params, MotorParams):
            raise MotorBenchError(_(
                    "params must be a MotorParams, got {type_params___name}").format(
                    type_params___name=type(params).__name__))
        if not (max_dt > 0 and math.isfinite(max_dt)):
            raise MotorBenchError(_(
                    "max_dt must be a positive time in seconds, got {max_dt!r}").format(
                    max_dt=max_dt))
        if load_step is not None and len(load_step) != 2:
            raise MotorBenchError(_("load_step must be (t_step [s], torque [N m])"))
        self.params = params if noise else params.noise_free()
        self.seed = int(seed)
        self.noise = bool(noise)
        self.load_torque = float(load_torque)
        self.load_step = None if load_step is None else (float(load_step[0]),
                                                         float(load_step[1]))
        self.max_dt = float(max_dt)
        self._cache: dict[float, tuple] = {}
        self.reset()

    # -- state ----------------------------------------------------------------------------
    def reset(self) -> None:
        """Motor at rest, time 0, noise generator re-seeded."""
        self.t = 0.0
        self.ia = 0.0
        self.w = 0.0
        self.theta = 0.0
        self.va = self.params.amplifier(0.0)
        self.rng = np.random.default_rng(self.seed)
        self._meas = self._measure()

    def torque_load(self, t: float | None = None) -> float:
        t = self.t if t is None else t
        td = self.load_torque
        if self.load_step is not None and t >= self.load_step[0]:
            td += self.load_step[1]
        return td

    # -- integration ----------------------------------------------------------------------
    def _discrete(self, dt: float):
        """Exact ZOH transition of the moving motor for step dt (cached): x+ = F x + G [va, T]
        with x = (ia, w) and T the total opposing torque."""
        got = self._cache.get(dt)
        if got is None:
            p = self.params
            A = np.array([[-p.Ra / p.La, -p.Kg / p.La], [p.Ka / p.J, -p.f / p.J]])
            B = np.array([[1.0 / p.La, 0.0], [0.0, -1.0 / p.J]])
            F, G = zoh(A, B, dt)
            got = (tuple(F.ravel().tolist()), tuple(G.ravel().tolist()),
                   math.exp(-p.Ra / p.La * dt))
            if len(self._cache) > 16:
                self._cache.clear()
            self._cache[dt] = got
        return got

    def _advance(self, va: float, dt: float) -> None:
        p = self.params
        td = self.torque_load()
        (f00, f01, f10, f11), (g00, g01, g10, g11), ee = self._discrete(dt)
        if self.w == 0.0 and abs(p.Ka * self.ia - td) <= p.Tc:
            # stuck: the shaft stays at rest, the armature is an R-L circuit
            i_ss = va / p.Ra
            self.ia = i_ss + (self.ia - i_ss) * ee
            return
        s = math.copysign(1.0, self.w) if self.w != 0.0 else math.copysign(
            1.0, p.Ka * self.ia - td)
        T = s * p.Tc + td
        i0, w0 = self.ia, self.w
        i1 = f00 * i0 + f01 * w0 + g00 * va + g01 * T
        w1 = f10 * i0 + f11 * w0 + g10 * va + g11 * T
        if w1 * s < 0.0:
            w1 = 0.0   # the friction stops the shaft within this step (it sticks at rest)
        self.theta += 0.5 * (w0 + w1) * dt
        self.ia, self.w = i1, w1

    def step(self, u: float, dt: float) -> float:
        """Apply board output ``u`` [V] for ``dt`` [s]; return the tachometer voltage [V]."""
        if not (math.isfinite(u) and math.isfinite(dt) and dt > 0):
            raise MotorBenchError(_(
                    "step needs a finite u and dt > 0, got u={u!r}, dt={dt!r}").format(u=u, dt=dt))
        self.va = self.params.amplifier(float(u))
        n = max(1, math.ceil(dt / self.max_dt - 1e-9))
        h = dt / n
        for _unused in range(n):
            self._advance(self.va, h)
            self.t += h
        self._meas = self._measure()
        return self._meas["vt"]

    # -- measurements ---------------------------------------------------------------------
    def _measure(self) -> dict[str, float]:
        p = self.params
        vt_true = p.Kt * self.w
        if self.noise:
            z = self.rng.standard_normal(3)
            vt = (vt_true * (1.0 + p.tach_ripple * math.sin(p.commutator_segments * self.theta))
                  + p.tach_noise * z[0])
            vi = self.ia / p.current_gain + p.current_noise * z[1]
            va = self.va + p.va_noise * z[2]
        else:
            vt, vi, va = vt_true, self.ia / p.current_gain, self.va
        rpm = self.w / RAD_S_PER_RPM
        if p.rpm_resolution > 0:
            rpm = p.rpm_resolution * round(rpm / p.rpm_resolution)
        return {"vt": vt, "vi": vi, "va": va, "rpm": rpm, "ia": self.ia, "w": self.w}

    def output(self) -> float:
        """The tachometer voltage now (the ADC input of the speed loop)."""
        return self._meas["vt"]

    def outputs(self) -> dict[str, float]:
        """Channels after the last step (volts at the pins; ``rpm`` as displayed; ``ia`` [A]
        and ``w`` [rad/s] are the true states)."""
        return dict(self._meas)

    # -- experiments ------------------------------------------------------------------------
    def record(self, va, Ts: float = 1e-3, log_every: int = 1, quantize: bool = True,
               meta: dict | None = None):
        """Run an open-loop experiment: armature voltage ``va[k]`` (what the amplifier is asked
        to deliver; it saturates) held on [t_k, t_k + Ts). Returns a ``labkit.io.capture.Capture``
        with, per logged sample k, ``t_k`` and the channels read by the board at ``t_k``:
        ``vi``, ``vt``, ``rpm`` before ``va[k]`` acts, ``u`` and ``va`` the levels held on
        [t_k, t_k + Ts) (the amplifier is fast), as the regressions (4.40) need them.

        ``quantize`` passes ``va``, ``vi``, ``vt`` through the board's 12-bit ADC. The motor
        continues from its current state (call ``reset()`` for a fresh start). ``Ts``: the
        sample interval [s].
        """
        h = Ts
        va = np.asarray(va, dtype=float).ravel()
        if va.size == 0 or not np.all(np.isfinite(va)):
            raise MotorBenchError(_("record needs a non-empty, finite armature-voltage sequence"))
        if not (h > 0 and math.isfinite(h)):
            raise MotorBenchError(_(
                    "record needs a sample interval Ts > 0, got {h!r}").format(h=h))
        if int(log_every) < 1:
            raise MotorBenchError(_(
                    "log_every must be >= 1, got {log_every!r}").format(log_every=log_every))
        log_every = int(log_every)
        u = self.params.va_to_u(va)
        if quantize:
            u = np.array([self.board.quantize_u(x) for x in u])
        n = va.size
        rows = []
        t0 = self.t
        for k in range(n):
            if k % log_every == 0:
                m = self._meas
                # the board reads vi, vt at t_k and writes u[k]; the (fast) amplifier output
                # read at t_k is the level held on [t_k, t_k + Ts)
                va_read = self.params.amplifier(float(u[k]))
                if self.noise:
                    va_read += self.params.va_noise * self.rng.standard_normal()
                vals = [va_read, m["vi"], m["vt"]]
                if quantize:
                    vals = [self.board.quantize_adc(v) for v in vals]
                rows.append([t0 + k * h, u[k], *vals, m["rpm"]])
            self.step(float(u[k]), h)
        data = np.array(rows)
        data[:, 0] = np.round(data[:, 0], 9)
        if quantize:   # ADC readings: 4.9 mV steps; 0.1 uV keeps the files short
            data[:, 1:5] = np.round(data[:, 1:5], 7)
        info = {"bench": "motor", "seed": self.seed, "h": h, "log_every": log_every,
                "quantized": bool(quantize), "noise": self.noise,
                "board": dataclasses.asdict(self.board), "params": self.params.as_dict(),
                "channels": {"u": "board output to the amplifier", "va": "armature voltage",
                             "vi": "current-sensor voltage (ia = 2.8633 vi, obs. 4.5)",
                             "vt": "tachometer voltage", "rpm": "optical tachometer"}}
        info.update(meta or {})
        return Capture.from_arrays(
            data[:, 0], {"u": data[:, 1], "va": data[:, 2], "vi": data[:, 3],
                         "vt": data[:, 4], "rpm": data[:, 5]},
            units={"u": "V", "va": "V", "vi": "V", "vt": "V", "rpm": "rpm"}, meta=info)


# -- excitation signals --------------------------------------------------------------------
def prbs(n_bits: int = 9, length: int | None = None, seed: int = 1) -> np.ndarray:
    """A maximal-length pseudo-random binary sequence (+1/-1) from an ``n_bits`` Fibonacci
    LFSR (Astrom & Wittenmark, as cited in seed 001 section 4.5); ``length`` bits (default
    one period, 2**n_bits - 1). ``seed`` is the non-zero initial register."""
    taps = {5: (5, 3), 6: (6, 5), 7: (7, 6), 8: (8, 6, 5, 4), 9: (9, 5), 10: (10, 7),
            11: (11, 9)}
    if n_bits not in taps:
        raise MotorBenchError(_(
                "prbs: n_bits must be one of {sorted_taps}, got {n_bits!r}").format(
                sorted_taps=sorted(taps), n_bits=n_bits))
    period = (1 << n_bits) - 1
    length = period if length is None else int(length)
    state = int(seed) & period
    if state == 0:
        raise MotorBenchError(_("prbs: seed must give a non-zero register"))
    out = np.empty(length)
    for k in range(length):
        bit = 0
        for tp in taps[n_bits]:
            bit ^= (state >> (n_bits - tp)) & 1
        out[k] = 1.0 if state & 1 else -1.0
        state = (state >> 1) | (bit << (n_bits - 1))
    return out


def staircase(levels, hold: float, Ts: float) -> np.ndarray:
    """Armature-voltage sequence holding each of ``levels`` for ``hold`` seconds, one value
    per sample interval ``Ts``."""
    n = int(round(hold / Ts))
    if n < 1:
        raise MotorBenchError(_(
                "staircase: hold {hold!r} s is shorter than Ts = {Ts!r} s").format(
                hold=hold, Ts=Ts))
    return np.repeat(np.asarray(levels, dtype=float), n)


# -- shipped data --------------------------------------------------------------------------
#: The experiments written by ``generate_data`` (seed 001 section 4.6).
EXPERIMENTS = {   # written into the records in English; labkit.chapters.record_title translates
    "exp41_dc_levels.csv": N_("experiment 4.1: DC levels 0..10 V, steady tachometer voltage"),
    "exp42_operating_point.csv": N_("experiment 4.2: levels around the operating point, "
                                    "optical rpm"),
    "exp43_prbs.csv": N_("experiment 4.3: PRBS around the operating point, va, ia, vt at 1 kHz"),
}

#: Operating point and PRBS amplitude used for experiments 4.2 and 4.3 [V of armature voltage]
#: when they fit the motor's linear region (:func:`plan_experiments`).
OPERATING_POINT_VA = 4.5
PRBS_AMPLITUDE = 2.5
PRBS_BIT_S = 0.05
#: half-span of experiment 4.2's levels around the operating point [V]
LEVELS_42_SPAN = 1.0
#: the part of the linear region read off experiment 4.1 that experiments 4.2 and 4.3 keep
#: clear of at each end (the identified region is narrower than the one seen by inspection:
#: the polynomial of (4.19) rounds the corners of the dead zone and of the clipping)
REGION_MARGIN = 0.15


@dataclass(frozen=True)
class ExperimentPlan:
    """Where experiments 4.2 and 4.3 run, chosen from experiment 4.1 as a student does:
    the linear region seen by inspection (``lo``: the first level at which the shaft turns,
    ``hi``: the last level whose tachometer reading is not clipped by the board's input), the
    operating point ``va0`` and the PRBS amplitude inside it (obs. 4.2 ii), the half-span
    of 4.2's levels."""

    lo: float
    hi: float
    va0: float
    amplitude: float
    span42: float


def plan_experiments(levels, vt, margin: float = REGION_MARGIN, step: float = 0.25,
                     turning: float = 0.05) -> ExperimentPlan:
    """Experiments 4.2 and 4.3 planned from the steady readings ``vt`` of experiment 4.1 at
    armature ``levels`` (seed 001 section 4.4 step 1: an operating point inside the linear
    region; obs. 4.2 ii: the PRBS stays inside it). The linear region by inspection runs from
    the first level whose reading exceeds ``turning`` volts to the last one below the clipped
    top reading; with ``margin`` of its width kept clear at each end, the handout-like
    ``OPERATING_POINT_VA`` +/- ``PRBS_AMPLITUDE`` is kept when it fits, else the operating
    point is the middle (to ``step`` volts) and the amplitude the largest multiple of
    ``step`` that fits."""
    levels = np.asarray(levels, dtype=float)
    vt = np.asarray(vt, dtype=float)
    if levels.shape != vt.shape or levels.size < 3:
        raise MotorBenchError(_("plan_experiments needs the 4.1 levels and as many readings"))
    top = vt >= vt.max() - 1e-9 * (abs(vt.max()) + 1.0)
    unclipped = ~top if top.sum() >= 2 else np.ones(vt.size, bool)
    turns = np.flatnonzero((vt > turning) & unclipped)
    if turns.size < 2:
        raise MotorBenchError(_(
                "experiment 4.1: the motor does not turn below the board's input limit at any two "
                "levels; no linear region to plan in"))
    lo, hi = float(levels[turns[0]]), float(levels[turns[-1]])
    m = margin * (hi - lo)
    a, b = lo + m, hi - m
    va0, amp = OPERATING_POINT_VA, PRBS_AMPLITUDE
    if not (a <= va0 - amp and va0 + amp <= b):
        va0 = step * round((a + b) / (2 * step))
        amp = step * math.floor(min(va0 - a, b - va0) / step + 1e-9)
        if amp < step:
            raise MotorBenchError(_(
                    "experiment 4.1: the linear region {lo:.2f}..{hi:.2f} V is too narrow for a "
                    "PRBS").format(lo=lo, hi=hi))
    return ExperimentPlan(lo, hi, float(va0), float(amp), float(min(LEVELS_42_SPAN, amp)))


def generate_data(outdir, seed: int, params: MotorParams | None = None,
                  noise: bool = True) -> list[Path]:
    """Write ``outdir/motor/`` (labkit logs) for experiments 4.1-4.3; returns the paths.
    ``noise=False`` writes ideal records (no noise, no ADC/DAC quantisation) for tests."""
    outdir = Path(outdir) / "motor"
    outdir.mkdir(parents=True, exist_ok=True)
    if params is None:   # this seed's unit: the handout's motor within 5-15 % (spread.py)
        k = spread.factors(seed, ("Ra", "La", "J", "f", "K", "Tc"), "motor")
        nominal = MotorParams()
        params = dataclasses.replace(nominal, Ra=nominal.Ra * k["Ra"], La=nominal.La * k["La"],
                                     J=nominal.J * k["J"], f=nominal.f * k["f"],
                                     Kg=nominal.Kg * k["K"], Ka=nominal.Ka * k["K"],
                                     Tc=nominal.Tc * k["Tc"])
    written = []

    # 4.1: the student raises the armature voltage step by step (0.25 V) and reads the
    # steady tachometer voltage; logged at 20 Hz (only steady values matter).
    plant = MotorPlant(params, seed=seed, noise=noise)
    levels = np.round(np.arange(0.0, 10.0 + 1e-9, 0.25), 6)
    va = staircase(levels, 1.2, 1e-3)
    cap = plant.record(va, Ts=1e-3, log_every=50, quantize=noise,
                       meta={"experiment": "4.1", "levels": levels.tolist(), "hold_s": 1.2,
                             "description": EXPERIMENTS["exp41_dc_levels.csv"]})
    written.append(cap.save(outdir / "exp41_dc_levels.csv"))
    # the student reads the linear region off 4.1 and plans 4.2 and 4.3 inside it
    steady = cap["vt"].reshape(levels.size, -1)[:, -10:].mean(axis=1)   # the last 0.5 s
    plan = plan_experiments(levels, steady)

    # 4.2: levels around the operating point, with the optical tachometer reading.
    plant = MotorPlant(params, seed=seed + 1, noise=noise)
    levels = np.round(plan.va0 + np.arange(-plan.span42, plan.span42 + 1e-9, 0.25), 6)
    va = np.concatenate([np.full(1500, levels[0]), staircase(levels, 1.5, 1e-3)])
    cap = plant.record(va, Ts=1e-3, log_every=50, quantize=noise,
                       meta={"experiment": "4.2", "levels": levels.tolist(), "hold_s": 1.5,
                             "operating_point_va": plan.va0, "settle_s": 1.5,
                             "description": EXPERIMENTS["exp42_operating_point.csv"]})
    written.append(cap.save(outdir / "exp42_operating_point.csv"))

    # 4.3: 1 s at the operating point, then 4 s of PRBS (50 ms bits) around it.
    plant = MotorPlant(params, seed=seed + 2, noise=noise)
    va = prbs_record(plan.va0, plan.amplitude, seed=seed, duration=4.0, bit=PRBS_BIT_S)
    cap = plant.record(va, Ts=1e-3, log_every=1, quantize=noise,
                       meta={"experiment": "4.3", "operating_point_va": plan.va0,
                             "prbs_amplitude": plan.amplitude, "prbs_start_s": 1.0,
                             "bit_s": PRBS_BIT_S,
                             "description": EXPERIMENTS["exp43_prbs.csv"]})
    cap = Capture.from_arrays(cap.t, {k: cap[k] for k in ("u", "va", "vi", "vt")},
                              units=cap.units, meta=cap.meta)   # no optical reading here
    written.append(cap.save(outdir / "exp43_prbs.csv"))
    return written


def prbs_record(va0: float, amplitude: float, seed: int = 1, settle: float = 1.0,
                duration: float = 4.0, bit: float = PRBS_BIT_S, Ts: float = 1e-3) -> np.ndarray:
    """Armature-voltage sequence of experiment 4.3: ``settle`` s at ``va0``, then a PRBS of
    +/-``amplitude`` around it with ``bit``-second bits for ``duration`` s, one value per
    sample interval ``Ts``."""
    n_per_bit = int(round(bit / Ts))
    n_bits = int(math.ceil(duration / bit))
    bits = prbs(9, n_bits, seed=(seed % 511) + 1)
    return np.concatenate([np.full(int(round(settle / Ts)), va0),
                           va0 + amplitude * np.repeat(bits, n_per_bit)])


# -- chapter 2: the acquisition board and the amplifier (seed 001 section 2.3) ---------------
#: Seed 001 section 2.2.2: the board's analogue output carries a +5 V offset, which the
#: amplifier's offset adjustment cancels (experiment 2).
BOARD_OUTPUT_OFFSET = 5.0


@dataclass(frozen=True)
class DaqRecord:
    """One chapter-2 experiment: what the scope shows and what the board read.

    ``t_scope`` [s], ``ch1`` (the generator, or the board output), ``ch2`` (the amplifier's
    output; empty when not connected) on the scope's fine time base; ``t`` [s] and ``adc``
    [V] the board's samples every ``Ts`` seconds (empty when the board only writes)."""

    t_scope: np.ndarray
    ch1: np.ndarray
    ch2: np.ndarray
    t: np.ndarray
    adc: np.ndarray
    Ts: float


def _sine_args(freq, amplitude, Ts, duration, scope_dt):
    for name, v in (("freq", freq), ("amplitude", amplitude), ("Ts", Ts),
                    ("duration", duration), ("scope_dt", scope_dt)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise MotorBenchError(_(
                    "{name} must be a finite positive number, got {v!r}").format(name=name, v=v))
    if scope_dt > Ts:
        raise MotorBenchError(_(
                "scope_dt = {scope_dt!r} s must not exceed Ts = {Ts!r} s").format(
                scope_dt=scope_dt, Ts=Ts))
    t_scope = np.arange(int(round(duration / scope_dt)) + 1) * scope_dt
    return t_scope, amplitude * np.sin(2 * np.pi * freq * t_scope)


def _sample_and_hold(t_scope, Ts):
    """Index of the last board sample instant k Ts <= t for every scope instant t."""
    return np.floor(t_scope / Ts + 1e-9).astype(int)


def sine_acquisition(freq: float = 2.0, amplitude: float = 4.5, Ts: float = 1e-3,
                     duration: float = 2.0, seed: int = 0, noise_rms: float = 2e-3,
                     scope_dt: float = 1e-4, board: BoardSpec = PCI1711) -> DaqRecord:
    """Seed 001 experiment 1 (section 2.3.2): a function generator's sine (``freq`` Hz,
    ``amplitude`` V; the handout's 2 Hz, 4.5 V) on scope channel 1 and on a board input,
    sampled every ``Ts`` (the handout's 1 ms) by the 12-bit ADC of ``board`` with
    ``noise_rms`` of input noise (seeded)."""
    t_scope, v = _sine_args(freq, amplitude, Ts, duration, scope_dt)
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(duration / Ts)) + 1) * Ts
    analog = amplitude * np.sin(2 * np.pi * freq * t) + noise_rms * rng.standard_normal(t.size)
    return DaqRecord(t_scope, v, np.array([]), t, board.quantize_adc_array(analog), float(Ts))


def amplifier_output(u, knob: float, params: MotorParams | None = None,
                     board_offset: float = BOARD_OUTPUT_OFFSET) -> np.ndarray:
    """The power amplifier's output [V] for board output samples ``u`` [V] (12-bit DAC of
    ``PCI1711``, plus the board's ``board_offset``), with the offset adjustment ``knob`` [V,
    input-referred]: ``sat(amp_gain (DAC(u) + board_offset - knob) + amp_offset)``."""
    p = params or MotorParams()
    u = np.asarray(u, dtype=float)
    dac = np.array([PCI1711.quantize_u(x) for x in u.ravel()]).reshape(u.shape)
    return np.clip(p.amp_gain * (dac + board_offset - knob) + p.amp_offset,
                   -p.amp_sat, p.amp_sat)


def sine_output(amplitude: float = 4.5, freq: float = 1.0, knob: float = 0.0,
                Ts: float = 1e-3, duration: float = 2.0, params: MotorParams | None = None,
                scope_dt: float = 1e-4) -> DaqRecord:
    """Seed 001 experiment 2 (section 2.3.3): the program writes ``amplitude sin(2 pi freq t)``
    through the Gain block ``1/amp_gain`` (-1/5, fig 2.7) to the board output every ``Ts``;
    the scope shows the board output (ch1) and the amplifier output (ch2), with the
    amplifier's offset adjustment at ``knob`` [V]. ``amplitude = 0`` is the first step of
    the experiment (zero the offset)."""
    p = params or MotorParams()
    if not (isinstance(amplitude, (int, float)) and math.isfinite(amplitude) and amplitude >= 0):
        raise MotorBenchError(_(
                "amplitude must be finite and >= 0, got {amplitude!r}").format(amplitude=amplitude))
    t_scope, _unused = _sine_args(freq, 1.0, Ts, duration, scope_dt)
    t = np.arange(int(round(duration / Ts)) + 1) * Ts
    u = amplitude * np.sin(2 * np.pi * freq * t) / p.amp_gain          # the Gain block
    k = _sample_and_hold(t_scope, Ts)
    ch1 = np.array([PCI1711.quantize_u(x) for x in u])[k] + BOARD_OUTPUT_OFFSET
    ch2 = amplifier_output(u, knob, p)[k]
    return DaqRecord(t_scope, ch1, ch2, np.array([]), np.array([]), float(Ts))


def zero_offset(params: MotorParams | None = None, turn: float = 1e-3,
                max_steps: int = 60) -> tuple[float, list[tuple[float, float]]]:
    """Experiment 2 step 6: with the sine at zero amplitude, turn the offset adjustment
    (``turn`` volts per step) until the mean output is of the order of millivolts. The
    student reads the mean on the scope and moves the knob by the mean divided by the gain,
    then refines; returns the final knob and the ``(knob, mean output)`` history."""
    p = params or MotorParams()
    knob, history = 0.0, []
    for _unused in range(int(max_steps)):
        mean = float(np.mean(sine_output(0.0, knob=knob, params=p, duration=0.2).ch2))
        history.append((knob, mean))
        if abs(mean) < abs(p.amp_gain) * turn:
            break
        knob = turn * round((knob + mean / p.amp_gain) / turn)
    return knob, history


def sine_loopback(freq: float = 2.0, amplitude: float = 4.5, Ts: float = 1e-3,
                  knob: float = BOARD_OUTPUT_OFFSET, duration: float = 1.0, seed: int = 0,
                  noise_rms: float = 2e-3, params: MotorParams | None = None,
                  scope_dt: float = 1e-4) -> DaqRecord:
    """Seed 001 experiment 3 (section 2.3.4, fig 2.11): the generator's sine on a board
    input and on scope channel 1; the program writes every sample back through the Gain
    block (1/amp_gain) to the board output, whose amplified signal is scope channel 2
    (held between samples: a zero-order hold). ``knob`` is the offset adjustment of
    experiment 2 (default: the board's +5 V offset exactly cancelled)."""
    p = params or MotorParams()
    acq = sine_acquisition(freq, amplitude, Ts, duration, seed, noise_rms, scope_dt)
    u = acq.adc / p.amp_gain
    out = amplifier_output(u, knob, p)
    k = np.minimum(_sample_and_hold(acq.t_scope, Ts), out.size - 1)
    return DaqRecord(acq.t_scope, acq.ch1, out[k], acq.t, acq.adc, float(Ts))
