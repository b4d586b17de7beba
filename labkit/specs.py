"""Time-domain specifications <-> second-order parameters <-> z-plane poles.

The classical relations of an underdamped second-order system
``wn^2 / (s^2 + 2 zeta wn s + wn^2)`` used in seed 000 (eqs 8, 9, 10, 17) and in the design
chapters. Everything here is closed-form and numpy-free (``math`` only), so it is cheap to
import.

Errata applied (see ``shared/docs/errata.md``, seed 000):

- eq 9 gives wn = 108.58948 rad/s, which needs t_pk = 33.4 ms (not the 34.0 ms printed);
- eq 10-11 use ``2*pi*wn`` where wn is meant: the damped frequency is ``wn*sqrt(1-zeta^2)``;
- eq 17 must use the *damped* frequency in the angle: ``P = exp(-Ts zeta wn) exp(+/- j Ts wd)``;
- the settling time used for the design (ts5% = 24.76 ms -> wn = 209.41 rad/s at
  zeta = 0.6257) is the exact envelope formula ``ts = -ln(band*sqrt(1-zeta^2))/(zeta*wn)``,
  not the ``4/(zeta*wn)`` rule of thumb.
"""

from __future__ import annotations

import cmath
import math

from labkit import LabkitError
from labkit.i18n import _


class SpecError(LabkitError, ValueError):
    """A specification outside the range where the formula means something."""


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise SpecError(_(
                "{name} must be a positive finite number, got {value!r}").format(
                name=name, value=value))
    return value


def _zeta_underdamped(zeta: float) -> float:
    zeta = float(zeta)
    if not (0.0 < zeta < 1.0):
        raise SpecError(_(
                "zeta must be in (0, 1) (an underdamped pair), got {zeta!r}").format(zeta=zeta))
    return zeta


def zeta_from_overshoot(percent: float) -> float:
    """Damping ratio from the percent overshoot (seed 000 eq 8).

    ``zeta = -ln(Mp) / sqrt(pi^2 + ln(Mp)^2)`` with ``Mp = percent / 100``.
    16.3265 % gives 0.499706.
    """
    percent = float(percent)
    if not (0.0 < percent < 100.0):
        raise SpecError(_(
                "overshoot must be in (0, 100) percent, got {percent!r}").format(percent=percent))
    lm = math.log(percent / 100.0)
    return -lm / math.sqrt(math.pi ** 2 + lm ** 2)


def overshoot_from_zeta(zeta: float) -> float:
    """Percent overshoot of the step response: ``100 exp(-pi zeta / sqrt(1 - zeta^2))``."""
    zeta = _zeta_underdamped(zeta)
    return 100.0 * math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta ** 2))


def wn_from_peak_time(tp: float, zeta: float) -> float:
    """Natural frequency [rad/s] from the peak time [s] (seed 000 eq 9, corrected).

    ``wn = pi / (tp sqrt(1 - zeta^2))``: the peak is half a damped period after the step.
    The seed's wn = 108.58948 rad/s comes from tp = 33.4 ms (the report prints 34.0 ms).
    """
    tp = _positive("tp", tp)
    zeta = _zeta_underdamped(zeta)
    return math.pi / (tp * math.sqrt(1.0 - zeta ** 2))


def peak_time(zeta: float, wn: float) -> float:
    """Peak time [s] of the step response: ``pi / wd``."""
    return math.pi / damped_frequency(zeta, wn)


def damped_frequency(zeta: float, wn: float) -> float:
    """``wd = wn sqrt(1 - zeta^2)`` [rad/s] (seed 000 eq 10, without the spurious 2*pi)."""
    zeta = _zeta_underdamped(zeta)
    return _positive("wn", wn) * math.sqrt(1.0 - zeta ** 2)


def wn_from_settling_time(ts: float, zeta: float, band: float = 0.05) -> float:
    """Natural frequency [rad/s] from the settling time [s] into a +/- band (exact envelope).

    The step response error of an underdamped pair is bounded by the envelope
    ``exp(-zeta wn t) / sqrt(1 - zeta^2)``; it enters the band when
    ``ts = -ln(band * sqrt(1 - zeta^2)) / (zeta wn)``, hence
    ``wn = -ln(band * sqrt(1 - zeta^2)) / (zeta ts)``.

    This is the formula behind the seed-000 design point: ts5% = 24.7579 ms and
    zeta = 0.625736 give wn = 209.409 rad/s. (The envelope bounds the response; the true
    settling time of a given pair is at most this value and can be somewhat shorter.)
    See ``wn_from_settling_time_rule`` for the textbook ``4/(zeta wn)`` rule.
    """
    ts = _positive("ts", ts)
    zeta = _zeta_underdamped(zeta)
    band = float(band)
    if not (0.0 < band < 1.0):
        raise SpecError(_(
                "band must be in (0, 1) (0.05 for 5 %), got {band!r}").format(band=band))
    return -math.log(band * math.sqrt(1.0 - zeta ** 2)) / (zeta * ts)


def settling_time(zeta: float, wn: float, band: float = 0.05) -> float:
    """Envelope settling time [s]: ``-ln(band sqrt(1 - zeta^2)) / (zeta wn)`` (inverse of
    ``wn_from_settling_time``)."""
    zeta = _zeta_underdamped(zeta)
    return wn_from_settling_time(1.0, zeta, band) / _positive("wn", wn)


def wn_from_settling_time_rule(ts: float, zeta: float, k: float = 4.0) -> float:
    """The rule of thumb ``ts = k / (zeta wn)``, i.e. ``wn = k / (zeta ts)``.

    ``k = 4`` is the usual 2 % rule (``-ln 0.02 = 3.91``, the ``sqrt(1 - zeta^2)`` factor of
    the envelope ignored); ``k = 3`` is the 5 % rule (``-ln 0.05 = 3.00``). For zeta = 0.6257
    and the 5 % band the exact formula (``wn_from_settling_time``) asks for 8 % more wn
    than ``k = 3`` does, which is one reason the seed-000 first designs missed the ts spec.
    """
    ts = _positive("ts", ts)
    zeta = _positive("zeta", zeta)
    return _positive("k", k) / (zeta * ts)


def s_poles(zeta: float, wn: float) -> complex:
    """The s-plane pole with positive imaginary part: ``-zeta wn + j wd``."""
    wd = damped_frequency(zeta, wn)
    return complex(-zeta * wn, wd)


def z_poles(zeta: float, wn: float, Ts: float) -> complex:
    """The z-plane pole with positive imaginary part (seed 000 eq 17, corrected).

    ``P = exp(Ts (-zeta wn + j wd))``, ``wd = wn sqrt(1 - zeta^2)`` (the seed's eq 17 writes
    wn in the angle; its numbers were computed with wd). The other pole is the conjugate.
    zeta = 0.625736, wn = 209.409 rad/s, Ts = 1 ms give 0.8655106 + 0.1426490j.
    """
    Ts = _positive("Ts", Ts)
    return cmath.exp(Ts * s_poles(zeta, wn))


def tau_from_band_time(t_band: float, band: float = 0.05) -> float:
    """First-order time constant [s] from the time to enter a +/- band (seed 000 eq 6,
    corrected): ``tau = -t_band / ln(band)``. t95% = 4.88 ms gives tau = 1.629 ms
    (1/tau = 613.9 rad/s; the seed writes "613.9 [s]")."""
    t_band = _positive("t_band", t_band)
    band = float(band)
    if not (0.0 < band < 1.0):
        raise SpecError(_("band must be in (0, 1), got {band!r}").format(band=band))
    return -t_band / math.log(band)


def tau_from_rise_time(tr: float) -> float:
    """First-order time constant [s] from the 10-90 % rise time: ``tau = tr / ln 9``."""
    return _positive("tr", tr) / math.log(9.0)
