"""The visible half of an exercise check: help that does not give the answer away.

A graded cell of a notebook has two parts. The visible part, which the student sees and runs,
calls :func:`looks_like`: it checks what an answer *is* (a number, a truth value, an array of a
shape; finite; its sign; its unit, from its order of magnitude) and says what to look at. It
never sees the expected value: the order of magnitude it compares with is a decade the
instructor types (``scale=1e-3``), so nothing a student runs can print or bisect the answer.
The hidden part, between nbgrader's ``### BEGIN HIDDEN TESTS`` and ``### END HIDDEN TESTS``,
recomputes the answer from the student's own board and compares it inline (see
``docs/instructor.md``); nbgrader removes it from the student versions.

Every numeric type counts: Python numbers, numpy scalars and booleans, 0-d arrays.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
from labkit.i18n import N_, _

#: units whose decade slips have a name: (ratio to the unit asked, what the student may have used)
_SLIPS = {
    "s": ((1e3, "ms"), (1e6, "us"), (1e-3, "ks")),
    "V": ((1e3, "mV"), (1e-3, "kV")),
    "A": ((1e3, "mA"),),
    "rad/s": ((1 / (2 * math.pi), N_("Hz (rad/s = 2 pi Hz)")), (60 / (2 * math.pi), "rpm")),
    "%": ((1e-2, N_("a fraction (1 = 100 %)")),),
    "deg": ((math.pi / 180, N_("radians")),),
    "rad": ((180 / math.pi, N_("degrees")),),
    "H": ((1e3, "mH"),),
    "Ohm": ((1e-3, "kOhm"),),
}


def _kind_of(value):
    """"bool", "int", "number", "array" or None for what ``value`` is, numpy types included."""
    if isinstance(value, (bool, np.bool_)):
        return "bool"
    if isinstance(value, np.ndarray):
        if value.ndim == 0:
            return _kind_of(value[()])
        return "array"
    if isinstance(value, numbers.Integral):
        return "int"
    if isinstance(value, numbers.Real):
        return "number"
    return None


def looks_like(name: str, value, *, kind: str = "number", unit: str = "",
               scale: float | None = None, sign: int = 0, shape: tuple | None = None,
               hint: str = "") -> None:
    """Check that the answer ``name`` has the form asked for, without knowing its value.

    - ``kind``: ``"number"`` (any real: int, float, numpy scalar, 0-d array; not a bool),
      ``"int"`` (an integral number), ``"bool"`` (Python or numpy truth value) or
      ``"array"`` (a numeric array; ``shape`` when given);
    - ``sign``: +1 positive, -1 negative, 0 either;
    - ``scale``: a decade the answer is near (within a factor of 30 either way), typed by
      the instructor from the physics, never the answer; outside it, the message says how
      many decades off and, for ``unit``, which unit slip gives that factor ("about 1000x
      too large: did you use ms?").

    Raises ``AssertionError`` naming the answer and what to look at; else prints one line
    saying that the form is right and that the hidden test grades the value."""
    got = _kind_of(value)
    unit_txt = _(" in {unit}").format(unit=unit) if unit else ""
    if kind == "bool":
        if got != "bool":
            raise AssertionError(_(
                    "{name}: expected True or False (a comparison), got {kind_got}. "
                    "{hint}").format(name=name, kind_got=type(value).__name__, hint=hint).strip())
        print(_("{name}: a truth value, as asked; the hidden test grades it").format(name=name))
        return
    if kind == "array":
        arr = np.asarray(value) if got == "array" else None
        if arr is None or not np.issubdtype(arr.dtype, np.number):
            raise AssertionError(_(
                    "{name}: expected a numeric array, got {kind_got}. {hint}").format(
                    name=name, kind_got=type(value).__name__, hint=hint).strip())
        if shape is not None and tuple(arr.shape) != tuple(shape):
            raise AssertionError(_(
                    "{name}: expected shape {want_shape}, got {got_shape}. {hint}").format(
                    name=name, want_shape=tuple(shape), got_shape=tuple(arr.shape), hint=hint).strip())
        if not np.all(np.isfinite(arr)):
            raise AssertionError(_(
                    "{name}: holds nan or inf. {hint}").format(name=name, hint=hint).strip())
        print(_(
                "{name}: an array of shape {got_shape}, as asked; the hidden test grades "
                "its values").format(name=name, got_shape=tuple(arr.shape)))
        return
    if got not in ("int", "number") or (kind == "int" and got != "int" and
                                         not float(value).is_integer()):
        what = _("an integer") if kind == "int" else _("one number")
        raise AssertionError(_(
                "{name}: expected {what}{unit_txt}, got {kind_got} ({shown}). "
                "{hint}").format(
                name=name, what=what, unit_txt=unit_txt, kind_got=type(value).__name__, shown=str(value)[:40], hint=hint).strip())
    v = float(value)
    if not math.isfinite(v):
        raise AssertionError(_(
                "{name}: is {v}: not a finite number. {hint}").format(name=name, v=v, hint=hint).strip())
    if sign and v * sign <= 0:
        want = _("positive") if sign > 0 else _("negative")
        raise AssertionError(_(
                "{name}: should be {want}; check the sign convention. {hint}").format(
                name=name, want=want, hint=hint).strip())
    if scale is not None and v != 0:
        ratio = abs(v) / abs(scale)
        if not 1 / 30 <= ratio <= 30:
            decades = round(math.log10(ratio))
            size = (_("about {factor:g}x too large") if decades > 0
                    else _("about {factor:g}x too small")).format(factor=10 ** abs(decades))
            slips = [w for r, w in _SLIPS.get(unit, ()) if 1 / 3 <= ratio / r <= 3]
            cause = _(": did you use {slip}?").format(slip=_(slips[0])) if slips else ""
            raise AssertionError(_(
                    "{name}: {size} for an answer{unit_txt}{cause} {hint}").format(
                    name=name, size=size, unit_txt=unit_txt, cause=cause, hint=hint).strip())
    said = (_("{name}: a positive number{unit_txt} of a plausible size; the hidden test grades "
              "its value") if sign > 0 else
            _("{name}: a negative number{unit_txt} of a plausible size; the hidden test grades "
              "its value") if sign < 0 else
            _("{name}: a number{unit_txt} of a plausible size; the hidden test grades its value"))
    print(said.format(name=name, unit_txt=unit_txt))
