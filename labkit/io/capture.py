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
import errno
import json
import math
import os
import re
import stat
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Mapping

import numpy as np

from labkit import LabkitError
from labkit.i18n import _

LOG_MAGIC = "# labkit-log v1"


class CaptureError(LabkitError, ValueError):
    """A capture was used wrongly (unknown channel, empty slice, bad arrays)."""


class CaptureWarning(UserWarning):
    """Something in a file was left out on purpose (a torn last row); ``meta`` records it."""


class CaptureFormatError(LabkitError, ValueError):
    """A file could not be read as a capture. Names the file, the line and what is wrong."""

    def __init__(self, path, message: str, line: int | None = None, missing: bool = False):
        self.path = str(path)
        self.line = line
        self.reason = message
        #: the file is not there (the message says so in the user's language)
        self.missing = missing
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
            raise CaptureError(_("capture time vector t must be a non-empty 1-D array"))
        if not np.all(np.isfinite(self.t)):
            raise CaptureError(_("capture time vector t contains NaN or Inf"))
        if self.t.size > 1 and not np.all(np.diff(self.t) > 0):
            k = int(np.argmax(np.diff(self.t) <= 0))
            raise CaptureError(_(
                    "capture time is not strictly increasing at sample {k_1}").format(k_1=k + 1))
        chans = {}
        for name, values in self.channels.items():
            v = np.asarray(values, dtype=float)
            if v.shape != self.t.shape:
                raise CaptureError(
                    _(
                            "channel {name!r} has {v_size} samples but t has {t_size}").format(
                            name=name, v_size=v.size, t_size=self.t.size))
            chans[str(name)] = v
        self.channels = chans
        units = {str(k): str(v) for k, v in self.units.items()}
        if units.get("t", "s") != "s":
            raise CaptureError(_(
                    "capture time is in seconds; units['t'] = {units_t!r} (convert t to seconds "
                    "first)").format(units_t=units['t']))
        self.units = {"t": "s", **{k: v for k, v in units.items() if k != "t"}}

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
                _(
                        "no channel {name!r} in this capture{source_if_self_source_else}; "
                        "channels: {join_self_names_or_none}").format(
                        name=name, source_if_self_source_else=' (' + self.source + ')' if self.source else '', join_self_names_or_none=', '.join(self.names) or 'none')) from None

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
        return (_(
                "Capture({len_self} samples, t = {t_0:.6g} .. {t_1:.6g} s, channels: {chans})").format(
                len_self=len(self), t_0=self.t[0], t_1=self.t[-1], chans=chans))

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
                _(
                        "no samples between t = {t_start} and {t_end} s (record spans {t_0:.6g} "
                        ".. {t_1:.6g} s)").format(
                        t_start=t_start, t_end=t_end, t_0=self.t[0], t_1=self.t[-1]))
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
                _(
                        "no samples of {channel!r} before t = {t_end} s to take a baseline from "
                        "(record starts at {t_0:.6g} s)").format(
                        channel=channel, t_end=t_end, t_0=self.t[0]))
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
                raise CaptureError(_(
                        "channel {channel!r} has no step (first and last levels equal)").format(
                        channel=channel))
            level = 0.5 * (lo + hi)
        rising = hi >= lo
        above = v >= level if rising else v <= level
        idx = np.flatnonzero(above)
        if idx.size == 0:
            raise CaptureError(_(
                    "channel {channel!r} never crosses {level:.6g}").format(
                    channel=channel, level=level))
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
    raise TypeError(_(
            "meta value of type {type_obj___name} is not JSON-serialisable").format(
            type_obj___name=type(obj).__name__))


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
            raise CaptureError(_("bad channel names for a log: {bad}").format(bad=bad))
        units = {"t": "s", **(units or {})}
        try:                            # before the file is created: nothing half-written
            meta_line = json.dumps(meta or {}, default=_json_default, sort_keys=True)
            units_line = json.dumps({k: units[k] for k in ["t", *self.names] if k in units})
        except (TypeError, ValueError) as exc:
            raise CaptureError(_(
                    "cannot write the log {path}: {exc}").format(path=self.path, exc=exc)) from None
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
            raise CaptureError(_(
                    "log row needs {len_self_names} values, got {len_values}").format(
                    len_self_names=len(self.names), len_values=len(values)))
        self._f.write(",".join(map(_fmt, (t, *values))) + "\n")
        self._f.flush()
        self.rows += 1

    def append_rows(self, rows) -> None:
        rows = np.asarray(rows, dtype=float)
        if rows.ndim != 2 or rows.shape[1] != len(self.names) + 1:
            raise CaptureError(_(
                    "log rows need {len_self_names_1} columns (t first)").format(
                    len_self_names_1=len(self.names) + 1))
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

#: Largest file the readers accept [bytes]: a capture of 1,000,000 rows of three columns
#: written with full precision takes about 35-60 MB. Larger files are refused (decimate or
#: split them first) rather than read for minutes.
MAX_FILE_BYTES = 64 * 1024 * 1024
#: Most data rows a table may have.
MAX_ROWS = 1_000_000
#: Largest magnitude accepted for any number in a capture: nothing a lab instrument records
#: comes near it, and squares and sums of such values stay finite in double precision.
MAX_ABS = 1e12

#: Names of a recorded plant input column, in order of preference (u; TCLab's heater Q1;
#: the motor's armature voltage va).
INPUT_NAMES = ("u", "Q1", "va")
_TIME_NAMES = {"t", "time", "times", "tempo", "seconds", "sec", "s"}
#: Time columns named with their unit (``time_s``, ``t_ms``).
_TIME_SUFFIX_RE = re.compile(r"^(t|time|tempo)_(s|ms|us)$", re.IGNORECASE)
#: Time units the readers convert to seconds. Anything else in a time column is refused.
TIME_UNITS = {"s": 1.0, "sec": 1.0, "second": 1.0, "seconds": 1.0, "ms": 1e-3,
              "msec": 1e-3, "us": 1e-6, "\u00b5s": 1e-6, "\u03bcs": 1e-6, "usec": 1e-6,
              "ns": 1e-9, "min": 60.0}
_UNIT_RE = re.compile(r"^\s*(.*?)\s*[\[(]\s*([^\])]*)\s*[\])]\s*$")
#: Units of the columns of the TCLab kit's CSV files.
_KNOWN_UNITS = {"T1": "degC", "T2": "degC", "Q1": "%", "Q2": "%"}


def time_scale(path, unit: str, what: str, line: int | None = None) -> float:
    """Seconds per ``unit`` (``s``, ``ms``, ``us``...); a CaptureFormatError naming the file
    and ``what`` carries the unit otherwise (a frequency axis, an unknown unit)."""
    u = unit.strip()
    if u in TIME_UNITS or u.lower() in TIME_UNITS:
        return TIME_UNITS.get(u, TIME_UNITS.get(u.lower()))
    if u.lower() in ("hz", "khz", "mhz"):
        raise CaptureFormatError(
            path, _(
                    "{what} is in {u}: a frequency axis (an FFT), not a time record").format(
                    what=what, u=u), line)
    raise CaptureFormatError(
        path, _(
                "{what} has the unit {u!r}, which is not a time unit labkit knows (s, ms, us)").format(
                what=what, u=u),
        line)


def _split_name(header: str) -> tuple[str, str | None]:
    m = _UNIT_RE.match(header)
    if m:
        return m.group(1), m.group(2) or None
    return header.strip(), None


def parse_number(path, line: int, col: str, text: str) -> float:
    """One field as a finite float of magnitude <= MAX_ABS, or a CaptureFormatError naming
    the file, the line and the column."""
    try:
        if "_" in text:                 # float() accepts "1_000"; a CSV number never has it
            raise ValueError(text)
        x = float(text)
    except ValueError:
        shown = text.strip() or "(empty)"
        if len(shown) > 40:
            shown = shown[:40] + "..."
        raise CaptureFormatError(path, _(
                "column {col!r}: {shown!r} is not a number").format(col=col, shown=shown), line) from None
    if not math.isfinite(x):
        raise CaptureFormatError(path, _(
                "column {col!r}: {text_strip} (NaN/Inf) is not allowed").format(
                col=col, text_strip=text.strip()),
                                 line)
    if abs(x) > MAX_ABS:
        raise CaptureFormatError(
            path, _(
                    "column {col!r}: {text_strip} is out of range (|x| > {MAX_ABS:g}): not a "
                    "measurement").format(col=col, text_strip=text.strip(), MAX_ABS=MAX_ABS), line)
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
            path, _(
                    "time is {what} ({t_k_1:.9g} s then {t_k:.9g} s)").format(
                    what=what, t_k_1=t[k - 1], t_k=t[k]), row_lines[k])


def _time_column(path, name: str, unit: str | None, line: int) -> float | None:
    """Seconds per unit of the first column, or None when it is not a time column."""
    low = name.lower()
    m = _TIME_SUFFIX_RE.match(name)
    if m:
        if unit:
            scale = time_scale(path, unit, _("the time column {name!r}").format(name=name), line)
            if scale != TIME_UNITS[m.group(2).lower()]:
                raise CaptureFormatError(
                    path, _(
                            "the time column {name!r} says {m_group_2} in its name and {unit} in "
                            "brackets").format(name=name, m_group_2=m.group(2), unit=unit), line)
        return TIME_UNITS[m.group(2).lower()]
    if low not in _TIME_NAMES:
        return None
    return time_scale(path, unit, _("the time column {name!r}").format(name=name), line) if unit else 1.0


def _parse_rows(path, texts: list[str], lines_no: list[int], names: list[str], keep):
    """The table as a float array (numpy's C parser: as strict as ``float()`` without
    underscores); the error of the first bad field otherwise, with its file line."""
    try:
        data = np.loadtxt(texts, delimiter=",", dtype=float, usecols=keep, comments=None,
                          ndmin=2, encoding=None)
        ok = data.shape == (len(texts), len(keep))
    except ValueError:
        ok = False
    if ok:
        bad = ~np.isfinite(data) | (np.abs(data) > MAX_ABS)
        if not bad.any():
            return data
        i, j = (int(k[0]) for k in np.nonzero(bad))
        parse_number(path, lines_no[i], names[j], texts[i].split(",")[keep[j]])   # raises
    for text, ln in zip(texts, lines_no):                             # locate the bad field
        row = text.split(",")
        for j, col in zip(keep, names):
            parse_number(path, ln, col, row[j])
    raise CaptureFormatError(path, _("a row could not be read as numbers"))


def _torn(path, meta: dict, line: int, text: str, reason: str) -> None:
    shown = text if len(text) <= 60 else text[:60] + "..."
    meta["torn_last_row"] = {"line": line, "text": shown, "reason": reason}
    warnings.warn(_(
            "{path}, line {line}: torn last row dropped ({reason}): {shown!r}").format(
            path=path, line=line, reason=reason, shown=shown),
                  CaptureWarning, stacklevel=4)


def _cut_last_field(field: str, rows: list[str]) -> str | None:
    """Why the last field of an unterminated last row looks cut by an interrupted writer
    (``1.99999998`` written as ``1``): it is shorter than that column's field in every
    other row. None when it is not."""
    width = len(field.strip())
    shortest = min(len(r[r.rfind(",") + 1:].strip()) for r in rows)
    if width < shortest:
        return (_(
                "its last field {field_strip!r} has {width} characters, that column has at least "
                "{shortest} in every other row: cut short").format(
                field_strip=field.strip(), width=width, shortest=shortest))
    return None


def _read_table(path: Path, lines: list[str], first: int, meta: dict, units: dict,
                complete: bool, is_log: bool = False, columns=None) -> Capture:
    """Parse a CSV table whose header row is ``lines[first]`` (0-based index).

    ``complete``: the file ends with a line break. A last row that is not (the writer was
    interrupted) is dropped with a CaptureWarning when it is malformed, or always in a
    labkit log (LogWriter ends every row); ``meta["torn_last_row"]`` records it.
    ``columns``: read only these channels (the others must still have the right number of
    fields but need not be numbers).
    """
    header_line = lines[first]
    header = next(csv.reader([header_line]))
    names_units = [_split_name(h) for h in header]
    names = [n for n, _unused in names_units]
    if not names or not names[0]:
        raise CaptureFormatError(path, _("empty header row"), first + 1)
    t_scale = _time_column(path, names[0], names_units[0][1], first + 1)
    if t_scale is None:
        if ";" in header_line and "," not in header_line:
            raise CaptureFormatError(
                path, _(
                        "unknown format: the header is separated by ';' (a spreadsheet saved with "
                        "a decimal comma?); labkit reads comma-separated files with a decimal "
                        "point: save the table as CSV with ',' between columns"), first + 1)
        raise CaptureFormatError(
            path, _(
                    "unknown format: the first column is {header_0_strip_40!r}, expected a time "
                    "column named t or time (or a Tektronix CSV, an ALLnnnn folder, a labkit log)").format(
                    header_0_strip_40=header[0].strip()[:40]), first + 1)
    if len(set(names)) != len(names):
        dup = sorted({n for n in names if names.count(n) > 1})
        raise CaptureFormatError(path, _("duplicated column names {dup}").format(dup=dup), first + 1)
    if any(not n for n in names):
        raise CaptureFormatError(path, _("a column has an empty name"), first + 1)
    if len(names) < 2:
        raise CaptureFormatError(path, _(
                "the header has only the time column {header_0_strip!r}: no data channel").format(
                header_0_strip=header[0].strip()), first + 1)
    if "t" in units and not names_units[0][1]:          # a log's units line
        t_scale = time_scale(path, str(units["t"]), _("the time column (units line)"))
    for n, u in names_units[1:]:
        if u:
            units.setdefault(n, u)
        elif n in _KNOWN_UNITS:
            units.setdefault(n, _KNOWN_UNITS[n])
    ncol = len(names)
    keep = list(range(ncol))
    if columns is not None:
        missing = [c for c in columns if c not in names[1:]]
        if missing:
            raise CaptureFormatError(path, _(
                    "no column {missing_0!r} (columns: {join_names})").format(
                    missing_0=missing[0], join_names=', '.join(names)), first + 1)
        keep = [0] + [names.index(c) for c in dict.fromkeys(columns)]
    texts, data_lines = [], []
    body = [(i, lines[i]) for i in range(first + 1, len(lines))
            if lines[i].strip() and not lines[i].lstrip().startswith("#")]
    if len(body) > MAX_ROWS:
        raise CaptureFormatError(path, _(
                "{len_body} data rows: more than the {MAX_ROWS} labkit reads (decimate or split "
                "the record)").format(len_body=len(body), MAX_ROWS=MAX_ROWS))
    for n_row, (i, text) in enumerate(body):
        nf = text.count(",") + 1
        if n_row == len(body) - 1 and not complete and texts:
            reason = None
            row = text.split(",")
            if nf < ncol:
                reason = _("{nf} fields, the header has {ncol}").format(nf=nf, ncol=ncol)
            elif nf == ncol:
                try:
                    for j in keep:
                        parse_number(path, i + 1, names[j], row[j])
                except CaptureFormatError as exc:
                    reason = exc.reason
                if reason is None and is_log:
                    reason = _("no line break at the end of the log")
                if reason is None:
                    reason = _cut_last_field(row[-1], texts)
            if reason is not None:
                _torn(path, meta, i + 1, text, reason)
                break
        if nf != ncol:
            if nf < ncol:
                raise CaptureFormatError(
                    path, _(
                            "truncated row: {nf} fields, the header has {ncol}").format(
                            nf=nf, ncol=ncol), i + 1)
            raise CaptureFormatError(path, _(
                    "row has {nf} fields, the header has {ncol}").format(nf=nf, ncol=ncol), i + 1)
        texts.append(text)
        data_lines.append(i + 1)
    del body
    if not texts:
        raise CaptureFormatError(path, _("no data rows after the header"), first + 1)
    kept = [names[j] for j in keep]
    data = _parse_rows(path, texts, data_lines, kept, keep)
    t = data[:, 0] * t_scale
    check_time(path, t, data_lines)
    if t_scale != 1.0:
        meta["time_unit"] = {"file": units.get("t") or names_units[0][1] or names[0],
                             "seconds_per_unit": t_scale}
    units["t"] = "s"
    units = {k: v for k, v in units.items() if k == "t" or k in kept}
    return Capture(t, {kept[j]: data[:, j] for j in range(1, len(kept))}, units, meta,
                   str(path))


def file_kind(mode: int) -> str:
    """What a file that is not a regular one is (from its ``st_mode``), for messages."""
    return (_("a FIFO (named pipe)") if stat.S_ISFIFO(mode) else
            _("a character device") if stat.S_ISCHR(mode) else
            _("a block device") if stat.S_ISBLK(mode) else
            "a socket" if stat.S_ISSOCK(mode) else
            "a folder" if stat.S_ISDIR(mode) else _("not a regular file"))


def _link_trouble(path: Path) -> str:
    """What makes ``os.stat`` give ELOOP on ``path``: a loop of symbolic links, or a chain
    longer than the system follows (40 links on Linux)."""
    seen, p = set(), Path(os.path.abspath(path))
    while p.is_symlink() and len(seen) < 1000:
        if p in seen:
            return _("a symbolic link loop (the link leads back to itself): not a file")
        seen.add(p)
        p = Path(os.path.normpath(p.parent / os.readlink(p)))
    if p.is_symlink():
        return _("a symbolic link loop (the link leads back to itself): not a file")
    return (_(
            "a chain of {len_seen} symbolic links: more than the system follows; link to the file "
            "itself ({p})").format(len_seen=len(seen), p=p))


def check_path(path, folder_ok: bool = False) -> os.stat_result:
    """``os.stat`` of a file the readers may open, or a CaptureFormatError saying why not:
    missing, a symbolic link loop or a dangling link, a FIFO, a device or a socket (which
    would block or never end), a folder (unless ``folder_ok``), larger than MAX_FILE_BYTES."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        if os.path.islink(path):
            raise CaptureFormatError(
                path, _(
                        "a dangling symbolic link (to {os_readlink_path!r})").format(
                        os_readlink_path=os.readlink(path))) from None
        raise CaptureFormatError(path, _("no such file or folder"), missing=True) from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise CaptureFormatError(path, _link_trouble(path)) from None
        raise CaptureFormatError(path, _(
                "cannot read: {exc_strerror_or_exc}").format(
                exc_strerror_or_exc=exc.strerror or exc)) from None
    except ValueError as exc:                       # NUL byte in the path
        raise CaptureFormatError(path, _("not a valid path ({exc})").format(exc=exc)) from None
    mode = st.st_mode
    if stat.S_ISDIR(mode):
        if not folder_ok:
            raise CaptureFormatError(path, _("is a folder, not a file"))
        return st
    if not stat.S_ISREG(mode):
        raise CaptureFormatError(path, _(
                "is {file_kind_mode}, not a file: labkit reads regular files only (copy the data "
                "to a file first)").format(file_kind_mode=file_kind(mode)))
    if st.st_size > MAX_FILE_BYTES:
        raise CaptureFormatError(
            path, _(
                    "{st_st_size_2_20:.0f} MiB: larger than the {MAX_FILE_BYTES_2_20} MiB labkit "
                    "reads (decimate or split the record)").format(
                    st_st_size_2_20=st.st_size / 2**20, MAX_FILE_BYTES_2_20=MAX_FILE_BYTES // 2**20))
    return st


def read_bytes(path, limit: int | None = None) -> bytes:
    """The bytes of a regular file (checked with :func:`check_path`, opened without
    blocking, at most MAX_FILE_BYTES); only the first ``limit`` bytes when given."""
    path = Path(path)
    check_path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:
        raise CaptureFormatError(path, _(
                "cannot read: {exc_strerror_or_exc}").format(
                exc_strerror_or_exc=exc.strerror or exc)) from None
    with os.fdopen(fd, "rb") as f:
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):     # swapped since the check
            raise CaptureFormatError(path, _("is not a regular file"))
        raw = f.read(MAX_FILE_BYTES + 1 if limit is None else limit)
    if limit is None and len(raw) > MAX_FILE_BYTES:
        raise CaptureFormatError(path, _(
                "larger than the {MAX_FILE_BYTES_2_20} MiB labkit reads").format(
                MAX_FILE_BYTES_2_20=MAX_FILE_BYTES // 2**20))
    return raw


def _text(path, raw: bytes) -> str:
    if not raw.strip():
        raise CaptureFormatError(path, _("empty file"))
    if b"\x00" in raw:
        raise CaptureFormatError(path, _(
                "unknown format: binary data (NUL bytes), not a CSV file"))
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def read_lines(path: Path) -> list[str]:
    """The lines of a text file (see :func:`read_bytes`), without line ends."""
    return _text(path, read_bytes(path)).splitlines()


def _read_text_lines(path: Path) -> tuple[list[str], bool]:
    """(lines, whether the file ends with a line break)."""
    text = _text(path, read_bytes(path))
    return text.splitlines(), text.endswith(("\n", "\r"))


def load_log(path, columns=None) -> Capture:
    """Read a labkit log (written by Capture.save or LogWriter). A torn last row (the
    writer was killed mid-row) is dropped with a CaptureWarning."""
    path = Path(path)
    lines, complete = _read_text_lines(path)
    if lines[0].strip() != LOG_MAGIC:
        if lines[0].startswith("# labkit-log"):
            raise CaptureFormatError(path, _(
                    "unsupported log version {lines_0_strip_40!r} (this labkit reads "
                    "{LOG_MAGIC!r})").format(
                    lines_0_strip_40=lines[0].strip()[:40], LOG_MAGIC=LOG_MAGIC), 1)
        raise CaptureFormatError(path, _(
                "not a labkit log (first line must be {LOG_MAGIC!r})").format(LOG_MAGIC=LOG_MAGIC), 1)
    meta, units = {}, {}
    i = 1
    while i < len(lines) and lines[i].startswith("#"):
        key, _unused, value = lines[i][1:].strip().partition(":")
        if key in ("meta", "units"):
            try:
                obj = json.loads(value, parse_constant=_no_constant)
            except (json.JSONDecodeError, RecursionError, ValueError) as exc:
                msg = exc.msg if isinstance(exc, json.JSONDecodeError) else str(exc) or _("too deep")
                raise CaptureFormatError(path, _(
                        "bad JSON in the {key} line: {msg}").format(key=key, msg=msg),
                                         i + 1) from None
            if not isinstance(obj, dict):
                raise CaptureFormatError(path, _(
                        "the {key} line must hold a JSON object").format(key=key), i + 1)
            if key == "units" and not all(isinstance(v, str) for v in obj.values()):
                raise CaptureFormatError(path, _("the units line must map names to strings"),
                                         i + 1)
            (meta if key == "meta" else units).update(obj)
        i += 1
    if i >= len(lines):
        raise CaptureFormatError(path, _("no header row after the comment lines"), i)
    return _read_table(path, lines, i, meta, units, complete, is_log=True, columns=columns)


def _no_constant(name):
    raise ValueError(_("{name} is not allowed").format(name=name))


def load_csv(path, columns=None) -> Capture:
    """Read a plain CSV table with a header row whose first column is time
    (``t,u,y``; ``Time,T1,T2,Q1,Q2``; ``t [s],y [V]``; ``t [ms]`` and ``t [us]`` are
    converted to seconds)."""
    path = Path(path)
    lines, complete = _read_text_lines(path)
    first = 0
    while first < len(lines) and (not lines[first].strip() or lines[first].startswith("#")):
        first += 1
    if first >= len(lines):
        raise CaptureFormatError(path, _("no header row"))
    return _read_table(path, lines, first, {}, {}, complete, columns=columns)
