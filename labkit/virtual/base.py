"""The interface every virtual bench plant implements.

A plant is what sits between the board's actuator output and its ADC input. The firmware
(real or the virtual device in labkit.device) works in volts at the pins: it writes an
actuator voltage ``u`` and reads an ADC voltage ``y``. The plant converts ``u`` into its
physical input (amplifier, PWM average...), integrates its dynamics over ``dt`` and returns
the voltage its sensor puts on the ADC pin. ADC/PWM quantisation belongs to the board model
(``BoardSpec``), not to the plant, so the same plant serves the Arduino and the F28335.
"""

from __future__ import annotations

from dataclasses import dataclass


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


class Plant:
    """Base class of the virtual bench plants.

    Subclasses set ``name``, ``board`` (a BoardSpec, the converters of the bench's board),
    ``safe_u`` (the actuator value that is safe, usually 0) and implement ``reset`` and
    ``step``. ``outputs()`` may return extra measured channels (e.g. armature current).
    """

    name: str = "plant"
    board: BoardSpec = ARDUINO_UNO
    safe_u: float = 0.0

    def reset(self) -> None:
        raise NotImplementedError

    def step(self, u: float, dt: float) -> float:
        """Apply actuator voltage ``u`` for ``dt`` seconds; return the ADC-pin voltage."""
        raise NotImplementedError

    def outputs(self) -> dict[str, float]:
        """Extra named measurements after the last step (volts at their pins)."""
        return {}

