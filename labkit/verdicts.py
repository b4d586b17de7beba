"""Residuals that should be zero, printed as verdicts.

Two computations of the same thing (a hand formula and python-control, a simulation and a
closed form) differ by round-off: ``3e-14`` on one machine, ``8e-14`` on another, and the
digit changes with the library versions and the CPU. What a reader needs, and what a
notebook may print, is whether they agree to the accuracy that matters::

    >>> below(2.2e-16, 1e-12)
    '< 1e-12'
    >>> agrees(3.1e-14, 1e-9)
    'agrees to better than 1e-9'
    >>> agrees(0.02, 1e-9)
    'differs by 2.0e-02 (more than 1e-9)'

A residual above the tolerance prints its value: that is a real difference, and it should
make the notebook's check (and nbval) fail loudly.
"""

from __future__ import annotations

import math

import numpy as np
from labkit.i18n import _

__all__ = ["largest", "below", "agrees", "fmt_tol"]


def largest(value) -> float:
    """The largest absolute value of a number or an array (NaN if any entry is not finite)."""
    if isinstance(value, (list, tuple)):       # several residuals of different shapes
        parts = [largest(v) for v in value]
        return max(parts, default=0.0) if all(map(math.isfinite, parts)) else math.nan
    a = np.abs(np.asarray(value))
    if a.size == 0:
        return 0.0
    if not np.all(np.isfinite(a)):
        return math.nan
    return float(np.max(a))


def fmt_tol(tol: float) -> str:
    """``1e-09`` as ``1e-9``; other values with two significant digits (``2.5e-3``)."""
    if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
        raise ValueError(_(
                "tol = {tol!r}: a tolerance is a positive finite number").format(tol=tol))
    mant, exp = f"{tol:.1e}".split("e")
    mant = mant.rstrip("0").rstrip(".")
    return f"{mant}e{int(exp)}"


def below(value, tol: float) -> str:
    """``'< tol'`` when every ``|value|`` is at most ``tol``, else the largest value and the
    tolerance it exceeds (``'3.2e-05 (more than 1e-9)'``)."""
    v = largest(value)
    if v <= tol:
        return f"< {fmt_tol(tol)}"
    return _("{v:.1e} (more than {fmt_tol_tol})").format(v=v, fmt_tol_tol=fmt_tol(tol))


def agrees(value, tol: float) -> str:
    """``'agrees to better than tol'`` when the residual ``value`` is at most ``tol``, else
    ``'differs by X (more than tol)'``."""
    v = largest(value)
    if v <= tol:
        return _("agrees to better than {fmt_tol_tol}").format(fmt_tol_tol=fmt_tol(tol))
    return _(
            "differs by {v:.1e} (more than {fmt_tol_tol})").format(v=v, fmt_tol_tol=fmt_tol(tol))
