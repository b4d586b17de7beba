"""A model of the Tektronix TDS1012C-EDU as the seed-000 author used it.

- record length 2500 points over 10 horizontal divisions: sample interval = s/div / 250;
- trigger point: the sample index of t = 0 (250 = one division of pre-trigger; negative
  values give a window that starts after the trigger, the "zoomed" captures);
- 8-bit vertical: 25 levels per division, codes -128 .. 127 around the screen centre
  (the vertical offset), so a trace off the screen clips;
- AVERAGE mode: N acquisitions (128 on the seed's bench), each with its own white noise
  (``noise_rms`` per acquisition, at the probe tip) and trigger jitter (uniform, +/- half a
  sample), quantised to 8 bits, then averaged; the stored average is again at 8-bit
  resolution (as in the real files: the saved values step by V/div / 25);
- files exactly as the scope writes them, through ``labkit.io.tektronix.write_tek_folder``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from labkit import LabkitError
from labkit.io.tektronix import write_tek_folder
from labkit.i18n import _


class ScopeError(LabkitError):
    """Bad scope settings."""


@dataclass
class Scope:
    """Settings of one acquisition (see the module docstring)."""

    horizontal_scale: float = 25e-3          # s/div
    vertical_scale: dict = field(default_factory=lambda: {"CH1": 0.1, "CH2": 0.1})
    trigger_point: int = 250
    record_length: int = 2500
    averages: int = 128
    noise_rms: float = 8e-3                  # V per acquisition
    jitter: float = 0.5                      # trigger jitter, in samples (+/-, uniform)
    oversample: int = 4                      # simulation points per sample (for jitter)

    def __post_init__(self):
        if not self.horizontal_scale > 0:
            raise ScopeError(_(
                    "horizontal_scale must be > 0 s/div, got {horizontal_scale}").format(
                    horizontal_scale=self.horizontal_scale))
        if self.averages < 1:
            raise ScopeError(_(
                    "averages must be >= 1, got {averages}").format(averages=self.averages))
        for ch, sc in self.vertical_scale.items():
            if not sc > 0:
                raise ScopeError(_(
                        "vertical scale of {ch} must be > 0 V/div, got {sc}").format(ch=ch, sc=sc))

    @property
    def dt(self) -> float:
        """Sample interval [s]: 10 divisions over ``record_length`` points."""
        return 10.0 * self.horizontal_scale / self.record_length

    @property
    def t0(self) -> float:
        """Time of the first sample."""
        return -self.trigger_point * self.dt

    def time(self) -> np.ndarray:
        """Sample times of the record (t = 0 at the trigger)."""
        return (np.arange(self.record_length) - self.trigger_point) * self.dt

    def time_fine(self) -> np.ndarray:
        """The simulation grid ``acquire`` expects: ``oversample`` points per sample, one
        extra sample of margin each side (for the trigger jitter). Contains t = 0."""
        k = self.oversample
        i = np.arange(-k, k * (self.record_length + 1) + 1)
        return (i / k - self.trigger_point) * self.dt

    def lsb(self, channel: str) -> float:
        return self.vertical_scale[channel] / 25.0

    def acquire(self, signals: dict, rng, centers: dict | None = None) -> dict:
        """Average ``averages`` noisy, jittered, 8-bit acquisitions of each signal (given on
        ``time_fine()``). ``centers``: the screen centre of each channel [V] (rounded to a
        whole LSB; it becomes the header's Vertical Offset). Returns {channel: values}."""
        tf = self.time_fine()
        t = self.time()
        centers = centers or {}
        self.offsets = {}
        out = {}
        jit = rng.uniform(-self.jitter, self.jitter, self.averages) * self.dt
        for ch, sig in signals.items():
            sig = np.asarray(sig, dtype=float)
            if sig.shape != tf.shape:
                raise ScopeError(_(
                        "signal {ch} has {sig_size} points, expected {tf_size} (Scope.time_fine())").format(
                        ch=ch, sig_size=sig.size, tf_size=tf.size))
            if ch not in self.vertical_scale:
                raise ScopeError(_("no vertical scale for channel {ch}").format(ch=ch))
            lsb = self.lsb(ch)
            center = round(centers.get(ch, 0.0) / lsb) * lsb
            acc = np.zeros(t.size)
            for j in jit:
                v = np.interp(t + j, tf, sig) + rng.normal(0.0, self.noise_rms, t.size)
                code = np.clip(np.round((v - center) / lsb), -128, 127)
                acc += code
            code = np.round(acc / self.averages)
            out[ch] = center + code * lsb
            self.offsets[ch] = -center
        return out

    def write(self, root, index: int, channels: dict, serial: str = "VIRTUAL") -> Path:
        """Write ``root/ALLnnnn`` exactly as the scope does (labkit.io.tektronix)."""
        offsets = getattr(self, "offsets", {})
        return write_tek_folder(root, index, self.t0, self.dt, channels,
                                {ch: self.vertical_scale[ch] for ch in channels},
                                self.horizontal_scale, averages=self.averages,
                                trigger_source="EXT", offsets=offsets, quantize=True,
                                serial=serial)
