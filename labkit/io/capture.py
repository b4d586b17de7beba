"""Captures: a time vector and named channels with units and metadata, and their files.

One object for every record the kit handles: oscilloscope captures (Tektronix CSV, see
``labkit.io.tektronix``), plain CSV tables with a header row (``t,u,y``, TCLab's
``Time,T1,T2,Q1,Q2``), and the logs labkit itself writes (virtual benches, the serial device).

>>> from labkit.io import load
>>> cap = load("data/ch1/bloco2/ALL0000")          # doctest: +SKIP
>>> cap.names, cap.units["CH2"], cap.meta["CH2"]["sample_interval"]   # doctest: +SKIP

The labkit log format (what ``Capture.save`` and ``LogWriter`` write) is a CSV file whose
first lines are comments::

    # labkit-log v1
    # meta: {"bench": "thermal", ...}          (JSON, one line)
    # units: {"t": "s", "u": "V", "y": "degC"}  (JSON, one line)
    t,u,y
    0.0,0.0,25.9
    ...

Floats are written with Python's shortest round-trip representation, so ``load(save(c))``
gives back exactly the same numbers. Rows are appended one per sample by ``LogWriter`` and
flushed as they are written, so a log survives the kernel dying mid-experiment.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from labkit import LabkitError

LOG_MAGIC = "# labkit-log v1"


class CaptureError(LabkitError):
    """A capture was used wrongly (unknown channel, empty slice, bad arrays)."""


class CaptureFormatError(LabkitError):
    """A file could not be read as a capture. Names the file, the line and what is wrong."""

    def __init__(self, path, message: str, line: int | None = None):
        self.path = str(path)
        self.line = line
        self.reason = message
        where = f"{self.path}, line {line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


@dataclass
class Capture:
    """A record: time ``t`` [s] and channels of the same length.

    ``units`` maps channel names (and ``"t"``) to unit strings; ``meta`` holds anything
    JSON-serialisable about the record (instrument header fields, settings, bench seed...).
    """

    t: np.ndarray
    channels: dict[str, np.ndarray]
    units: dict[str, str] = field(default_factory=dict)
    meta: dict = field(default_factory=dict)
    source: str | None = None

    def __post_init__(self):
        self.t = np.asarray(self.t, dtype=float)
        if self.t.ndim != 1 or self.t.size == 0:
            raise CaptureError("capture time vector t must be a non-empty 1-D array")
        if not np.all(np.isfinite(self.t)):
            raise CaptureError("capture time vector t contains NaN or Inf")
        if self.t.size > 1 and not np.all(np.diff(self.t) > 0):
            k = int(np.argmax(np.diff(self.t) <= 0))
            raise CaptureError(f"capture time is not strictly increasing at sample {k + 1}")
        chans = {}
        for name, values in self.channels.items():
            v = np.asarray(values, dtype=float)
            if v.shape != self.t.shape:
                raise CaptureError(
                    f"channel {name!r} has {v.size} samples but t has {self.t.size}")
            chans[str(name)] = v
        self.channels = chans
        self.units = {"t": "s", **{str(k): str(v) for k, v in self.units.items()}}

    # -- construction ---------------------------------------------------------------
    @classmethod
    def from_arrays(cls, t, channels: Mapping[str, Iterable[float]], units=None, meta=None,
                    source=None) -> "Capture":
        return cls(np.asarray(t, dtype=float), dict(channels), dict(units or {}),
                   dict(meta or {}), source)

    # -- access -----------------------------------------------------------------------
    @property
    def names(self) -> list[str]:
        return list(self.channels)

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "t":
            return self.t
        try:
            return self.channels[name]
        except KeyError:
            raise CaptureError(
                f"no channel {name!r} in this capture"
                f"{' (' + self.source + ')' if self.source else ''}; "
                f"channels: {', '.join(self.names) or 'none'}") from None

    def __contains__(self, name: str) -> bool:
        return name in self.channels

    def __len__(self) -> int:
        return self.t.size

    @property
    def dt(self) -> float:
        """Median sample interval [s]."""
        return float(np.median(np.diff(self.t))) if self.t.size > 1 else float("nan")

    def __repr__(self) -> str:
        chans = ", ".join(f"{n} [{self.units.get(n, '')}]" for n in self.names)
        return (f"Capture({len(self)} samples, t = {self.t[0]:.6g} .. {self.t[-1]:.6g} s, "
                f"channels: {chans})")

    # -- helpers ----------------------------------------------------------------------
    def slice(self, t_start: float | None = None, t_end: float | None = None) -> "Capture":
        """The samples with t_start <= t <= t_end (either bound may be None)."""
        mask = np.ones(self.t.size, dtype=bool)
        if t_start is not None:
            mask &= self.t >= t_start
        if t_end is not None:
            mask &= self.t <= t_end
        if not mask.any():
            raise CaptureError(
                f"no samples between t = {t_start} and {t_end} s "
                f"(record spans {self.t[0]:.6g} .. {self.t[-1]:.6g} s)")
        return Capture(self.t[mask], {k: v[mask] for k, v in self.channels.items()},
                       dict(self.units), dict(self.meta), self.source)

    def shift_time(self, t0: float) -> "Capture":
        """A copy with time measured from t0 (t - t0)."""
        return Capture(self.t - t0, dict(self.channels), dict(self.units), dict(self.meta),
                       self.source)

    def baseline(self, channel: str, t_end: float = 0.0, t_start: float | None = None) -> float:
        """Mean of ``channel`` over the pre-step segment t < t_end (default: the pre-trigger
        part, t < 0)."""
        v = self[channel]
        mask = self.t < t_end
        if t_start is not None:
            mask &= self.t >= t_start
        if not mask.any():
            raise CaptureError(
                f"no samples of {channel!r} before t = {t_end} s to take a baseline from "
                f"(record starts at {self.t[0]:.6g} s)")
        return float(np.mean(v[mask]))

    def step_time(self, channel: str, level: float | None = None) -> float:
        """Time of the first crossing of ``level`` (default: halfway between the first and
        the last 5 % of the record), interpolated between samples; for a trigger channel this
        is the step edge."""
        v = self[channel]
        n = max(1, v.size // 20)
        lo, hi = float(np.mean(v[:n])), float(np.mean(v[-n:]))
        if level is None:
            if abs(hi - lo) <= 0:
                raise CaptureError(f"channel {channel!r} has no step (first and last levels equal)")
            level = 0.5 * (lo + hi)
        rising = hi >= lo
        above = v >= level if rising else v <= level
        idx = np.flatnonzero(above)
        if idx.size == 0:
            raise CaptureError(f"channel {channel!r} never crosses {level:.6g}")
        k = int(idx[0])
        if k == 0:
            return float(self.t[0])
        v0, v1 = v[k - 1], v[k]
        frac = 0.0 if v1 == v0 else (level - v0) / (v1 - v0)
        return float(self.t[k - 1] + frac * (self.t[k] - self.t[k - 1]))

    # -- files --------------------------------------------------------------------------
    def save(self, path) -> Path:
        """Write the capture as a labkit log (lossless); returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with LogWriter(path, self.names, units=self.units, meta=self.meta) as w:
            data = np.column_stack([self.t] + [self.channels[n] for n in self.names])
            w.append_rows(data)
        return path


def _json_default(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"meta value of type {type(obj).__name__} is not JSON-serialisable")


def _fmt(x: float) -> str:
    return repr(float(x))


class LogWriter:
    """Append samples to a labkit log as they arrive, flushed after every write.

    >>> with LogWriter("run.csv", ["r", "y", "u"], units={"y": "V"}) as log:   # doctest: +SKIP
    ...     log.append(0.001, 1.0, 0.2, 0.5)
    """

    def __init__(self, path, names: Iterable[str], units=None, meta=None):
        self.path = Path(path)
        self.names = [str(n) for n in names]
        bad = [n for n in self.names if not n or "," in n or n == "t"]
        if bad:
            raise CaptureError(f"bad channel names for a log: {bad}")
        units = {"t": "s", **(units or {})}
        try:                            # before the file is created: nothing half-written
            meta_line = json.dumps(meta or {}, default=_json_default, sort_keys=True)
            units_line = json.dumps({k: units[k] for k in ["t", *self.names] if k in units})
        except (TypeError, ValueError) as exc:
            raise CaptureError(f"cannot write the log {self.path}: {exc}") from None
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self.path, "w", newline="\n", encoding="utf-8")
        self._f.write(LOG_MAGIC + "\n")
        self._f.write("# meta: " + meta_line + "\n")
        self._f.write("# units: " + units_line + "\n")
        self._f.write(",".join(["t", *self.names]) + "\n")
        self._f.flush()
        self.rows = 0

    def append(self, t: float, *values: float) -> None:
        if len(values) != len(self.names):
            raise CaptureError(f"log row needs {len(self.names)} values, got {len(values)}")
        self._f.write(",".join(map(_fmt, (t, *values))) + "\n")
        self._f.flush()
        self.rows += 1

    def append_rows(self, rows) -> None:
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != len(self.names) + 1:
            raise CaptureError(f"log rows need {len(self.names) + 1} columns (t first)")
        self._f.write("".join(",".join(map(repr, r)) + "\n" for r in rows.tolist()))
        self._f.flush()
        self.rows += rows.shape[0]

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            try:
                os.fsync(self._f.fileno())
            except OSError:
                pass
            self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


# ------------------------------------------------------------------------- reading ----

_TIME_NAMES = {"t", "time", "time_s", "times", "tempo", "seconds", "sec", "s"}
_UNIT_RE = re.compile(r"^\s*(.*?)\s*[\[(]\s*([^\])]*)\s*[\])]\s*$")
#: Units of the columns of the TCLab kit's CSV files.
_KNOWN_UNITS = {"T1": "degC", "T2": "degC", "Q1": "%", "Q2": "%"}


def _split_name(header: str) -> tuple[str, str | None]:
    m = _UNIT_RE.match(header)
    if m:
        return m.group(1), m.group(2) or None
    return header.strip(), None


def parse_number(path, line: int, col: str, text: str) -> float:
    try:
        if "_" in text:                 # float() accepts "1_000"; a CSV number never has it
            raise ValueError(text)
        x = float(text)
    except ValueError:
        shown = text.strip() or "(empty)"
        raise CaptureFormatError(path, f"column {col!r}: {shown!r} is not a number", line) from None
    if not math.isfinite(x):
        raise CaptureFormatError(path, f"column {col!r}: {text.strip()} (NaN/Inf) is not allowed",
                                 line)
    return x


def check_time(path, t: np.ndarray, row_lines) -> None:
    """Raise CaptureFormatError naming the file line where time stops increasing;
    ``row_lines[k]`` is the 1-based file line of sample k."""
    if t.size < 2:
        return
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        what = "duplicated" if d[k - 1] == 0 else "decreasing"
        raise CaptureFormatError(
            path, f"time is {what} ({t[k - 1]:.9g} s then {t[k]:.9g} s)", row_lines[k])


def _read_table(path: Path, lines: list[str], first: int, meta: dict, units: dict) -> Capture:
    """Parse a CSV table whose header row is ``lines[first]`` (0-based index)."""
    header_line = lines[first]
    header = next(csv.reader([header_line]))
    names_units = [_split_name(h) for h in header]
    names = [n for n, _ in names_units]
    if not names or not names[0]:
        raise CaptureFormatError(path, "empty header row", first + 1)
    if names[0].lower() not in _TIME_NAMES:
        if ";" in header_line and "," not in header_line:
            raise CaptureFormatError(
                path, "unknown format: the header is separated by ';' (a spreadsheet saved "
                "with a decimal comma?); labkit reads comma-separated files with a decimal "
                "point: save the table as CSV with ',' between columns", first + 1)
        raise CaptureFormatError(
            path, f"unknown format: the first column is {header[0].strip()!r}, expected a time "
            "column named t or time (or a Tektronix CSV, an ALLnnnn folder, a labkit log)",
            first + 1)
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise CaptureFormatError(path, f"duplicated column names {dup}", first + 1)
    if any(not n for n in names):
        raise CaptureFormatError(path, "a column has an empty name", first + 1)
    if len(names) < 2:
        raise CaptureFormatError(path, f"the header has only the time column "
                                 f"{header[0].strip()!r}: no data channel", first + 1)
    for n, u in names_units:
        if u:
            units.setdefault(n, u)
        elif n in _KNOWN_UNITS:
            units.setdefault(n, _KNOWN_UNITS[n])
    ncol = len(names)
    rows, data_lines = [], []
    for i in range(first + 1, len(lines)):
        text = lines[i]
        if not text.strip():
            continue
        if text.lstrip().startswith("#"):
            continue
        fields = text.split(",")
        if len(fields) != ncol:
            if len(fields) < ncol:
                raise CaptureFormatError(
                    path, f"truncated row: {len(fields)} fields, the header has {ncol}", i + 1)
            raise CaptureFormatError(
                path, f"row has {len(fields)} fields, the header has {ncol}", i + 1)
        rows.append([parse_number(path, i + 1, names[j], fields[j]) for j in range(ncol)])
        data_lines.append(i + 1)
    if not rows:
        raise CaptureFormatError(path, "no data rows after the header", first + 1)
    data = np.array(rows)
    t = data[:, 0]
    check_time(path, t, data_lines)
    units.setdefault("t", "s")
    return Capture(t, {names[j]: data[:, j] for j in range(1, ncol)}, units, meta, str(path))


def read_lines(path: Path) -> list[str]:
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise CaptureFormatError(path, "no such file") from None
    except IsADirectoryError:
        raise CaptureFormatError(path, "is a folder, not a file") from None
    if not raw.strip():
        raise CaptureFormatError(path, "empty file")
    if b"\x00" in raw:
        raise CaptureFormatError(path, "unknown format: binary data (NUL bytes), not a CSV file")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return io.StringIO(text).read().splitlines()


def load_log(path) -> Capture:
    """Read a labkit log (written by Capture.save or LogWriter)."""
    path = Path(path)
    lines = read_lines(path)
    if lines[0].strip() != LOG_MAGIC:
        if lines[0].startswith("# labkit-log"):
            raise CaptureFormatError(path, f"unsupported log version {lines[0].strip()!r} "
                                     f"(this labkit reads {LOG_MAGIC!r})", 1)
        raise CaptureFormatError(path, "not a labkit log (first line must be "
                                 f"{LOG_MAGIC!r})", 1)
    meta, units = {}, {}
    i = 1
    while i < len(lines) and lines[i].startswith("#"):
        key, _, value = lines[i][1:].strip().partition(":")
        if key in ("meta", "units"):
            try:
                obj = json.loads(value)
            except json.JSONDecodeError as exc:
                raise CaptureFormatError(path, f"bad JSON in the {key} line: {exc.msg}",
                                         i + 1) from None
            if not isinstance(obj, dict):
                raise CaptureFormatError(path, f"the {key} line must hold a JSON object", i + 1)
            (meta if key == "meta" else units).update(obj)
        i += 1
    if i >= len(lines):
        raise CaptureFormatError(path, "no header row after the comment lines", i)
    return _read_table(path, lines, i, meta, units)


def load_csv(path) -> Capture:
    """Read a plain CSV table with a header row whose first column is time
    (``t,u,y``; ``Time,T1,T2,Q1,Q2``; ``t [s],y [V]``)."""
    path = Path(path)
    lines = read_lines(path)
    first = 0
    while first < len(lines) and (not lines[first].strip() or lines[first].startswith("#")):
        first += 1
    if first >= len(lines):
        raise CaptureFormatError(path, "no header row")
    return _read_table(path, lines, first, {}, {})
