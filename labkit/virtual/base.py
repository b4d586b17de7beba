"""The interface every virtual bench plant implements.

A plant is what sits between the board's actuator output and its ADC input. The firmware
(real or the virtual device in labkit.device) works in volts at the pins: it writes an
actuator voltage ``u`` and reads an ADC voltage ``y``. The plant converts ``u`` into its
physical input (amplifier, PWM average...), integrates its dynamics over ``dt`` and returns
the voltage its sensor puts on the ADC pin. ADC/PWM quantisation belongs to the board model
(``BoardSpec``), not to the plant, so the same plant serves the Arduino and the F28335.
"""

from __future__ import annotations

from labkit.boards import ARDUINO_UNO, BoardSpec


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

    def output(self) -> float:
        """The ADC-pin voltage now (before the next step)."""
        raise NotImplementedError

    def outputs(self) -> dict[str, float]:
        """Extra named measurements after the last step (volts at their pins)."""
        return {}

