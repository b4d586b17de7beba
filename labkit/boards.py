"""The boards the firmware runs on: their converters (ADC, PWM), limits and sample rate.

A :class:`BoardSpec` is what a firmware header also states. It owns the one quantiser of the
kit (``quantize_adc`` / ``quantize_u``): the virtual benches, the closed-loop simulation and
the virtual firmware all see the converters through it.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["BoardSpec", "ARDUINO_UNO", "F28335"]


@dataclass(frozen=True)
class BoardSpec:
    """Converters of the board that drives a plant (what the firmware header also states)."""

    name: str
    adc_bits: int
    adc_min: float          # volts at code 0
    adc_max: float          # volts at full scale
    pwm_bits: int
    u_min: float            # actuator volts at duty 0 (or the DAC's lowest output)
    u_max: float            # actuator volts at full duty
    rate_hz: float = 1000.0

    def quantize_adc(self, v: float) -> float:
        """Volts -> nearest ADC code (saturating) -> volts, as the firmware sees it."""
        n = (1 << self.adc_bits) - 1
        lsb = (self.adc_max - self.adc_min) / n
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


#: Arduino Uno: 10-bit ADC on the 5 V reference, 8-bit PWM of a 5 V pin.
ARDUINO_UNO = BoardSpec("arduino-uno", 10, 0.0, 5.0, 8, 0.0, 5.0)
#: F28335: 12-bit ADC, 0..3 V input range; ePWM1 with TBPRD = 15000 counts (about 14 bits,
#: the resolution firmware/f28335/board.h reports), 0..3.3 V.
F28335 = BoardSpec("f28335", 12, 0.0, 3.0, 14, 0.0, 3.3)
