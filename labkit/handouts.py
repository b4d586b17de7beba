"""The plants the four handouts (seeds) identified or assumed, as named constants.

Type a handout's plant nowhere else: notebooks, sliders, stories and tests take it from here
(or from a board file, :mod:`labkit.plant`). Values are the corrected ones of the project's
errata where a handout is wrong; each constant cites the handout's equation.
"""

from __future__ import annotations

from labkit.plant import IdentifiedPlant

__all__ = [
    "SEED000_BLOCK1", "SEED000_BLOCK2", "SEED000_EQ12", "SEED000_EQ13",
    "SEED001_MOTOR_FIRST_ORDER", "SEED002_SALLEN_KEY", "SEED002_EQ10_A", "SEED002_EQ10_B",
    "SEED002_EQ10_TS", "SEED003_THERMAL", "ALL",
]

#: Seed 000 eqs 6-7, block 1 (RC): 613.9/(s + 613.9) (the seed prints "613.9 [s]" for tau
#: = 1.629 ms and 631.9 in the numerator: digits swapped).
SEED000_BLOCK1 = IdentifiedPlant((613.9,), (1.0, 613.9), u0=1.0, y0=1.0, name="G1",
                                 source="seed 000 eqs 6-7 (corrected)", model="first",
                                 target="f28335")
#: Seed 000 eq 11, block 2 (Sallen-Key), corrected: 11792/(s^2 + 108.5 s + 11792) (the seed's
#: 376800/(s^2 + 613.5 s + 376800) used 2*pi*wn with block 1's number).
SEED000_BLOCK2 = IdentifiedPlant((11792.0,), (1.0, 108.5, 11792.0), u0=1.0, y0=1.0,
                                 name="G2", source="seed 000 eq 11 (corrected)",
                                 model="second", target="f28335")
#: Seed 000 eq 12, the second-order equivalent of the whole plant.
SEED000_EQ12 = IdentifiedPlant((10680.0,), (1.0, 103.3, 10680.0), u0=1.0, y0=1.0, name="G",
                               source="seed 000 eq 12", model="second", target="f28335")
#: Seed 000 eq 13 (= eq 15), the product of the blocks (eq 6 x corrected eq 11).
SEED000_EQ13 = IdentifiedPlant((7239000.0,), (1.0, 722.4, 78410.0, 7239000.0), u0=1.0,
                               y0=1.0, name="G", source="seed 000 eq 13 = eq 15",
                               model="third", target="f28335")
#: Seed 001 section 3.2.2, the motor's first-order model 1.2592/(0.21 s + 1) (tachometer
#: volts per amplifier-input volt).
SEED001_MOTOR_FIRST_ORDER = IdentifiedPlant((1.2592,), (0.21, 1.0), name="G",
                                            source="seed 001 section 3.2.2", model="first",
                                            target="arduino-uno")
#: Seed 002 eqs 2 and 5, the Sallen-Key filter: K_G wn^2/(s^2 + 2 zeta wn s + wn^2) with
#: K_G = 2.45, wn = 1632.99 rad/s, zeta = 0.13268.
_WN, _ZETA, _KG = 1632.99, 0.13268, 2.45
SEED002_SALLEN_KEY = IdentifiedPlant((_KG * _WN**2,), (1.0, 2 * _ZETA * _WN, _WN**2),
                                     name="G", source="seed 002 eqs 2, 5", model="second",
                                     target="f28335")
#: Seed 002 eq 10, the discrete model the paper identified from a record (iv221, Ts = 50 us),
#: in powers of z^-1: A = 1 - 1.972 z^-1 + 0.9783 z^-2, B = 0.03943 z^-1 - 0.02246 z^-2 (used
#: for eq 27; chapter 6 identifies its own from a record instead).
SEED002_EQ10_A = (1.0, -1.972, 0.9783)
SEED002_EQ10_B = (0.0, 0.03943, -0.02246)
SEED002_EQ10_TS = 50e-6
#: Seed 003 section 2, the thermal plant 6/(189 s + 1) e^{-5 s} (degC per volt; the data
#: give k = 6.068).
SEED003_THERMAL = IdentifiedPlant((6.0,), (189.0, 1.0), delay=5.0, name="G",
                                  source="seed 003 section 2", model="fopdt",
                                  target="arduino-uno")

ALL = {
    "seed000_block1": SEED000_BLOCK1, "seed000_block2": SEED000_BLOCK2,
    "seed000_eq12": SEED000_EQ12, "seed000_eq13": SEED000_EQ13,
    "seed001_motor_first_order": SEED001_MOTOR_FIRST_ORDER,
    "seed002_sallen_key": SEED002_SALLEN_KEY, "seed003_thermal": SEED003_THERMAL,
}
