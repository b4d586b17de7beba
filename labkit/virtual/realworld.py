"""What real benches add to the handouts' plants: mains hum, slow drift, a heater whose losses
rise with temperature (chapter 7's effects ``periodic``, ``drift`` and ``gain_curve``).

- :func:`mains_hum`: the 50/60 Hz pickup of a scope probe's ground loop, with its 2nd and 3rd
  harmonics (a rectifier's or a transformer's distortion), added to a capture;
- :func:`ambient_drift`: the room warming up (or an amplifier's offset moving) over a record,
  a first-order approach to a new level, slow against the record;
- :class:`HeaterWithLosses`: a heater whose loss conductance to the room grows with its
  temperature (convection and radiation), ``C dT/dt = k_p u - G0 (1 + beta (T - Ta)) (T - Ta)``:
  its steady-state gain falls as the temperature rises, so large input swings see a smaller
  gain than small ones (integrated by RK4 on a grid finer than the record).

Each is seeded through the generator the caller passes; nothing is global.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from labkit.i18n import _

__all__ = ["mains_hum", "ambient_drift", "HeaterWithLosses"]


def mains_hum(t, frequency: float = 50.0, amplitude: float = 1e-3,
              harmonics=(1.0, 0.35, 0.15), rng=None) -> np.ndarray:
    """The hum on the sample times ``t`` [s]: ``amplitude`` at ``frequency`` [Hz] (50 or 60 in
    the mains, or whatever a record's sampling aliases it to) and the harmonics with the
    relative amplitudes ``harmonics``; random phases from ``rng`` (seeded), else zero."""
    t = np.asarray(t, float)
    out = np.zeros(t.size)
    for k, rel in enumerate(harmonics, start=1):
        phase = 0.0 if rng is None else float(rng.uniform(0.0, 2.0 * math.pi))
        out += amplitude * rel * np.sin(2.0 * math.pi * k * frequency * t + phase)
    return out


def ambient_drift(t, total: float, time_constant: float) -> np.ndarray:
    """A drift that starts at 0 at ``t[0]`` and approaches ``total`` with ``time_constant``
    [s] (longer than the record: it looks like a slow, slightly curved ramp)."""
    t = np.asarray(t, float)
    return total * (1.0 - np.exp(-(t - t[0]) / time_constant))


@dataclass
class HeaterWithLosses:
    """A heater block (``k_p`` degC/s per input unit into a heat capacity of 1), losing heat
    to an ambient ``ambient`` through a conductance ``g0 (1 + beta (T - ambient))`` [1/s].
    Small-signal: ``k_p/g0 / (s/g0 + 1)``; at a rise dT above ambient the steady-state gain is
    ``k_p / (g0 (1 + beta dT))``."""

    k_p: float = 0.0035
    g0: float = 1.0 / 170.0
    beta: float = 0.01
    ambient: float = 23.0

    @property
    def small_signal(self) -> tuple[list[float], list[float]]:
        """(num, den) in powers of s of the linearisation at ambient."""
        return [self.k_p / self.g0], [1.0 / self.g0, 1.0]

    def simulate(self, t, u, substeps: int = 8) -> np.ndarray:
        """Temperature at the sample times ``t`` with ``u[k]`` held over [t_k, t_k+1)
        (ZOH, as a PWM applies it), from rest at ambient."""
        t = np.asarray(t, float)
        u = np.asarray(u, float)
        x = 0.0

        def f(x, v):
            return self.k_p * v - self.g0 * (1.0 + self.beta * x) * x

        out = np.empty(t.size)
        for k in range(t.size):
            out[k] = x
            if k + 1 < t.size:
                h = (t[k + 1] - t[k]) / substeps
                for _unused in range(substeps):
                    a = f(x, u[k])
                    b = f(x + 0.5 * h * a, u[k])
                    c = f(x + 0.5 * h * b, u[k])
                    d = f(x + h * c, u[k])
                    x += h * (a + 2 * b + 2 * c + d) / 6.0
        return self.ambient + out
