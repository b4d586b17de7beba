"""The board file: an identified plant with its operating point and provenance.

Chapter 1 (or ``python -m labkit identify ... --save BOARD.json``) writes it; chapters 2-6
read it (their ``parameters`` cell names one), so the plant a student identified is the one
every later design uses. It is a small JSON file, continuous time, seconds::

    {"num": [...], "den": [...], "delay": 0.0, "u0": 1.0, "y0": 1.0,
     "source": "data/ch1/plant/ALL0000", "model": "third", "fit_percent": 97.1,
     "residual_rms": 0.0021, "name": "G", "target": "f28335", "notes": "..."}

``num``/``den`` are the coefficients of ``G(s)`` in descending powers of s (``delay``
seconds of dead time beside it); ``u0``/``y0`` the operating point the step was taken from
(the model maps ``u - u0`` to ``y - y0``). ``target`` is the board the plant is wired to
(``labkit.boards``), when known.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from pathlib import Path

import control as ct
import numpy as np

from labkit import LabkitError
from labkit.io.jsonfile import JsonFileError, read_json
from labkit.io.output import output_problem, write_atomic
from labkit.io.paths import PROJECT_ROOT
from labkit.i18n import _

__all__ = ["PlantFileError", "IdentifiedPlant", "load", "resolve", "KEYS"]

#: keys every board file has (the contract of ``python -m labkit identify --save``)
KEYS = ("num", "den", "delay", "u0", "y0", "source", "units")


class PlantFileError(LabkitError, ValueError):
    """A board file that cannot be read or a plant that cannot be stored."""


def _coeffs(where: str, key: str, value) -> tuple[float, ...]:
    if isinstance(value, np.ndarray) and value.ndim == 1:
        value = value.tolist()
    if not isinstance(value, (list, tuple)) or not value:
        raise PlantFileError(_(
                "{where}: '{key}' must be a non-empty list of numbers").format(
                where=where, key=key))
    out = []
    for v in value:
        if isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating)) \
                or not math.isfinite(v):
            raise PlantFileError(_(
                    "{where}: '{key}' holds {v!r}, not a finite number").format(
                    where=where, key=key, v=v))
        out.append(float(v))
    return tuple(out)


def _finite(where: str, key: str, value, default=None, minimum=None):
    if value is None:
        if default is None:
            raise PlantFileError(_("{where}: '{key}' is missing").format(where=where, key=key))
        return default
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise PlantFileError(_(
                "{where}: '{key}' is {value!r}, not a finite number").format(
                where=where, key=key, value=value))
    if minimum is not None and value < minimum:
        raise PlantFileError(_(
                "{where}: '{key}' is {value}, it must be >= {minimum}").format(
                where=where, key=key, value=value, minimum=minimum))
    return float(value)


@dataclass(frozen=True)
class IdentifiedPlant:
    """A continuous-time plant ``num/den`` (descending powers of s) with ``delay`` seconds of
    dead time, around the operating point (``u0``, ``y0``), and where it came from."""

    num: tuple[float, ...]
    den: tuple[float, ...]
    delay: float = 0.0
    u0: float = 0.0
    y0: float = 0.0
    source: str = ""
    model: str = ""
    fit_percent: float | None = None
    residual_rms: float | None = None
    name: str = "G"
    target: str | None = None
    notes: str = ""
    #: units of time (always seconds: the coefficients are in s), input and output
    units: dict = field(default_factory=lambda: {"t": "s"}, compare=False)
    extra: dict = field(default_factory=dict, compare=False)

    def __post_init__(self):
        where = f"plant {self.name!r}"
        if not isinstance(self.units, dict) or not all(
                isinstance(k, str) and isinstance(v, str) for k, v in self.units.items()):
            raise PlantFileError(_(
                    "{where}: 'units' must map names to unit strings, got {units!r}").format(
                    where=where, units=self.units))
        if self.units.get("t", "s") != "s":
            raise PlantFileError(_(
                    "{where}: units t = {units_t!r}: a board file's coefficients are in seconds "
                    "(t: \"s\")").format(where=where, units_t=self.units['t']))
        object.__setattr__(self, "units", {"t": "s", **self.units})
        object.__setattr__(self, "num", _coeffs(where, "num", self.num))
        object.__setattr__(self, "den", _coeffs(where, "den", self.den))
        if self.den[0] == 0.0:
            raise PlantFileError(_(
                    "{where}: the leading coefficient of 'den' is 0").format(where=where))
        num = np.trim_zeros(np.asarray(self.num), "f")
        if num.size == 0:
            raise PlantFileError(_("{where}: 'num' is all zeros (no plant)").format(where=where))
        if len(num) > len(self.den):
            raise PlantFileError(_(
                    "{where}: improper ({len_num_1} zeros, {len_self_den_1} poles)").format(
                    where=where, len_num_1=len(num) - 1, len_self_den_1=len(self.den) - 1))
        object.__setattr__(self, "delay", _finite(where, "delay", self.delay, 0.0, 0.0))
        object.__setattr__(self, "u0", _finite(where, "u0", self.u0, 0.0))
        object.__setattr__(self, "y0", _finite(where, "y0", self.y0, 0.0))
        for key in ("fit_percent", "residual_rms"):
            v = getattr(self, key)
            if v is not None:
                object.__setattr__(self, key, _finite(where, key, v, minimum=(
                    0.0 if key == "residual_rms" else None)))
        for key in ("source", "model", "name", "notes"):
            if not isinstance(getattr(self, key), str):
                raise PlantFileError(_(
                        "{where}: '{key}' must be a string, got {getattr_self_key!r}").format(
                        where=where, key=key, getattr_self_key=getattr(self, key)))
        if self.target is not None and not isinstance(self.target, str):
            raise PlantFileError(_(
                    "{where}: 'target' must be a string or null, got {target!r}").format(
                    where=where, target=self.target))
        if not isinstance(self.extra, dict):
            raise PlantFileError(_("{where}: 'extra' must be a dict").format(where=where))

    # -- the model ---------------------------------------------------------------------------
    def tf(self, name: str | None = None) -> ct.TransferFunction:
        """``G(s)`` as a python-control transfer function (named; the delay is not in it)."""
        return ct.tf(list(self.num), list(self.den), name=name or self.name)

    @property
    def dc_gain(self) -> float:
        return float(np.polyval(self.num, 0.0) / np.polyval(self.den, 0.0))

    @property
    def order(self) -> int:
        return len(self.den) - 1

    def summary(self) -> str:
        """One paragraph: G(s), dead time, operating point, provenance, fit."""
        num = " ".join(f"{c:.6g}" for c in self.num)
        den = " ".join(f"{c:.6g}" for c in self.den)
        lines = [f"{self.name}(s) = [{num}] / [{den}]"
                 + (f" e^(-{self.delay:.4g} s)" if self.delay else "")
                 + _(
                         "   (DC gain {dc_gain:.6g}, order {order})").format(
                         dc_gain=self.dc_gain, order=self.order),
                 _("operating point u0 = {u0:.6g}, y0 = {y0:.6g}").format(u0=self.u0, y0=self.y0),
                 _("source: {source_or}").format(source_or=self.source or '?') + (_(", model {model}").format(model=self.model) if self.model else "")
                 + (_(", fit {fit_percent:.2f} %").format(fit_percent=self.fit_percent) if self.fit_percent is not None else "")
                 + (_(", residual rms {residual_rms:.3g}").format(residual_rms=self.residual_rms)
                    if self.residual_rms is not None else "")]
        return "\n".join(lines)

    @classmethod
    def from_tf(cls, sys, **kwargs) -> "IdentifiedPlant":
        """From a continuous python-control SISO system (``kwargs``: the other fields)."""
        if not ct.isctime(sys, strict=True):
            raise PlantFileError(_("a board file holds a continuous-time plant (dt = 0)"))
        g = ct.tf(sys)
        num, den = cls.without_roundoff(np.atleast_1d(np.squeeze(g.num[0][0])),
                                        np.atleast_1d(np.squeeze(g.den[0][0])))
        kwargs.setdefault("name", sys.name if not sys.name.startswith("sys[") else "G")
        return cls(tuple(num), tuple(den), **kwargs)

    #: a coefficient whose term is below this share of the largest term, at the plant's own
    #: frequency scale, is rounding noise of the conversion that formed the polynomial
    ROUNDOFF_REL = 1e-10

    @classmethod
    def without_roundoff(cls, num, den) -> tuple[np.ndarray, np.ndarray]:
        """``num``, ``den`` with the rounding noise of a state-space -> polynomial conversion
        removed: ``ss2tf`` of a strictly proper system leaves a leading numerator coefficient
        like ``1.1e-13`` beside ``-15763.8`` (machine- and version-dependent, and it changes
        the polynomial's length). Each coefficient is weighed as its term at the plant's
        frequency scale ``w0 = |den[-1] / den[0]| ** (1 / n)`` (powers of s span many decades
        otherwise); terms below ``ROUNDOFF_REL`` of the polynomial's largest become exact
        zeros, and leading zeros are dropped."""
        num = np.asarray(num, dtype=float)
        den = np.asarray(den, dtype=float)
        nz = np.flatnonzero(den)
        n = len(den) - 1
        w0 = 1.0
        if n > 0 and nz.size and den[0] != 0.0:
            last = nz[-1]                      # integrators: the lowest nonzero power
            if last > 0:
                w0 = abs(den[last] / den[0]) ** (1.0 / last)

        def clean(p):
            powers = np.arange(len(p) - 1, -1, -1, dtype=float)
            with np.errstate(over="ignore"):
                terms = np.abs(p) * w0 ** powers
            if not np.all(np.isfinite(terms)) or terms.max() == 0.0:
                return p
            p = np.where(terms < cls.ROUNDOFF_REL * terms.max(), 0.0, p)
            p = np.trim_zeros(p, "f")
            return p if p.size else np.zeros(1)

        return clean(num), clean(den)

    def source_path(self) -> Path:
        """Where the plant came from (``source``) as a path (see :func:`resolve`); an error
        naming it when it does not exist."""
        if not self.source:
            raise PlantFileError(_("plant {name!r}: no 'source' recorded").format(name=self.name))
        p = resolve(self.source)
        if not p.exists():
            raise PlantFileError(_(
                    "plant {name!r}: source {source} does not exist").format(
                    name=self.name, source=self.source))
        return p

    # -- the file ----------------------------------------------------------------------------
    def to_dict(self) -> dict:
        d = asdict(self)
        extra = d.pop("extra")
        d["num"], d["den"] = list(self.num), list(self.den)
        d.update(extra)
        return d

    def save(self, path) -> Path:
        """Write the board file (atomically: a failed write leaves an old file intact; a
        folder, a device node or a FIFO is refused, never replaced)."""
        path = Path(path)
        problem = output_problem(path)
        if problem:
            raise PlantFileError(_(
                    "{path}: cannot write the board file there: {problem}").format(
                    path=path, problem=problem))
        try:
            text = json.dumps(self.to_dict(), indent=1, allow_nan=False) + "\n"
        except (TypeError, ValueError) as exc:
            raise PlantFileError(_(
                    "{path}: cannot store the plant as JSON ({exc})").format(path=path, exc=exc)) from None
        try:
            write_atomic(path, text.encode("utf-8"))
        except OSError as exc:
            raise PlantFileError(_(
                    "{path}: cannot write the board file ({exc_strerror})").format(
                    path=path, exc_strerror=exc.strerror)) from None
        return path

    @classmethod
    def from_dict(cls, d: dict, where: str | None = None) -> "IdentifiedPlant":
        where = where or _("board file")
        if not isinstance(d, dict):
            raise PlantFileError(_(
                    "{where}: expected a JSON object, got {type_d___name}").format(
                    where=where, type_d___name=type(d).__name__))
        for key in ("num", "den"):
            if key not in d:
                raise PlantFileError(_(
                        "{where}: '{key}' is missing").format(where=where, key=key))
        for key in ("u0", "y0"):
            if key not in d:
                raise PlantFileError(
                    _(
                            "{where}: '{key}' is missing: a board file states its operating point "
                            "(u0, y0: the input and output levels the model maps u - u0 to y - y0 "
                            "around); write it with labkit.plant or python -m labkit identify "
                            "--save").format(where=where, key=key))
        known = {f for f in cls.__dataclass_fields__ if f != "extra"}
        kw = {k: v for k, v in d.items() if k in known}
        extra = {k: v for k, v in d.items() if k not in known}
        try:
            return cls(**kw, extra=extra)
        except PlantFileError as exc:
            raise PlantFileError(f"{where}: {str(exc).split(': ', 1)[-1]}") from None


def resolve(path) -> Path:
    """A path as board files use them: absolute, or relative to the current folder when it
    exists there, else relative to the repository root."""
    p = Path(path)
    if not p.is_absolute() and not p.exists() and (PROJECT_ROOT / p).exists():
        p = PROJECT_ROOT / p
    return p


def load(path) -> IdentifiedPlant:
    """Read a board file (strictly: ``labkit.io.read_json``). Relative paths are taken from
    the current folder, then from the repository root (so a notebook's
    ``board = "data/boards/..."`` works from notebooks/). A path that is not a regular
    file (a folder, a FIFO, a device, a link loop) is refused saying what it is."""
    try:
        d = read_json(resolve(path), _("board file"), max_abs=math.inf)
    except JsonFileError as exc:
        reason = exc.reason
        if exc.kind == "missing":
            reason = _("no such board file")
        elif exc.kind == "syntax":
            reason = _("not a JSON board file ({reason})").format(reason=reason)
        raise PlantFileError(f"{path}: {reason}") from None
    return IdentifiedPlant.from_dict(d, where=str(path))
