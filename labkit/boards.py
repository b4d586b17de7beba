"""The boards the firmware runs on: their converters (ADC, PWM), limits and sample rate.

A :class:`BoardSpec` is what a firmware header also states. It owns the one quantiser of the
kit (``quantize_adc`` / ``quantize_u``): the virtual benches, the closed-loop simulation and
the virtual firmware all see the converters through it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from labkit import LabkitError
from labkit.i18n import _

__all__ = ["BoardError", "BoardSpec", "ARDUINO_UNO", "F28335"]


class BoardError(LabkitError, ValueError):
    """A board specification that no converter has (bits, ranges, rate)."""


@dataclass(frozen=True)
class BoardSpec:
    """Converters of the board that drives a plant (what the firmware header also states)."""

    name: str
    adc_bits: int
    adc_min: float          # volts at code 0
    adc_max: float          # the reference: volts of code 2**adc_bits (never reached)
    pwm_bits: int
    u_min: float            # actuator volts at duty 0 (or the DAC's lowest output)
    u_max: float            # actuator volts at full duty
    rate_hz: float = 1000.0

    def __post_init__(self):
        for name in ("adc_bits", "pwm_bits"):
            bits = getattr(self, name)
            if not (isinstance(bits, int) and 1 <= bits <= 32):
                raise BoardError(_(
                        "BoardSpec {name!r}: {name_} must be an integer in 1..32, got {bits!r}").format(
                        name=self.name, name_=name, bits=bits))
        if not self.adc_max > self.adc_min:
            raise BoardError(_(
                    "BoardSpec {name!r}: ADC range needs adc_max > adc_min, got [{adc_min}, "
                    "{adc_max}]").format(
                    name=self.name, adc_min=self.adc_min, adc_max=self.adc_max))
        if not self.u_max > self.u_min:
            raise BoardError(_(
                    "BoardSpec {name!r}: actuator range needs u_max > u_min, got [{u_min}, "
                    "{u_max}]").format(name=self.name, u_min=self.u_min, u_max=self.u_max))
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise BoardError(_(
                    "BoardSpec {name!r}: rate_hz must be positive, got {rate_hz!r}").format(
                    name=self.name, rate_hz=self.rate_hz))

    @property
    def Ts(self) -> float:
        """The board's control period [s] (1 / rate_hz)."""
        return 1.0 / self.rate_hz

    @property
    def adc_step(self) -> float:
        """Volts per ADC code (one LSB): the range over 2**bits, as the converters (ATmega328P
        datasheet 24.7: ADC = Vin * 1024 / Vref) and the firmware (``LK_ADC_LSB`` = Vref / 1024,
        F28335 Vref / 4096) convert; the highest code, 2**bits - 1, reads one LSB below
        ``adc_max``."""
        return (self.adc_max - self.adc_min) / (1 << self.adc_bits)

    @property
    def pwm_step(self) -> float:
        """Actuator volts per PWM/DAC code (one LSB)."""
        return (self.u_max - self.u_min) / ((1 << self.pwm_bits) - 1)

    def quantize_adc(self, v: float) -> float:
        """Volts -> nearest ADC code (saturating at 2**bits - 1) -> code * LSB, the volts the
        firmware computes from that code (:attr:`adc_step`)."""
        n = (1 << self.adc_bits) - 1
        lsb = self.adc_step
        code = round((v - self.adc_min) / lsb)
        code = 0 if code < 0 else n if code > n else code
        return self.adc_min + code * lsb

    def quantize_u(self, u: float) -> float:
        """Actuator volts -> PWM/DAC code (saturating) -> volts actually applied."""
        n = (1 << self.pwm_bits) - 1
        lsb = (self.u_max - self.u_min) / n
        code = round((u - self.u_min) / lsb)
        code = 0 if code < 0 else n if code > n else code
        return self.u_min + code * lsb

    def quantize_adc_array(self, v) -> np.ndarray:
        """:meth:`quantize_adc` of every element of an array (same codes, vectorised)."""
        n = (1 << self.adc_bits) - 1
        code = np.clip(np.round((np.asarray(v, dtype=float) - self.adc_min) / self.adc_step),
                       0, n)
        return self.adc_min + code * self.adc_step


#: Arduino Uno: 10-bit ADC on the 5 V reference, 8-bit PWM of a 5 V pin.
ARDUINO_UNO = BoardSpec("arduino-uno", 10, 0.0, 5.0, 8, 0.0, 5.0)
#: F28335: 12-bit ADC, 0..3 V input range; ePWM1 with TBPRD = 15000 counts (about 14 bits,
#: the resolution firmware/f28335/board.h reports), 0..3.3 V.
F28335 = BoardSpec("f28335", 12, 0.0, 3.0, 14, 0.0, 3.3)
