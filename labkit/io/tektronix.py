"""Tektronix TDS1000/TDS2000-series CSV files (as the TDS1012C-EDU writes them to a USB stick).

A saved capture is a folder ``ALLnnnn`` holding ``FnnnnCH1.CSV``, ``FnnnnCH2.CSV``, optionally
``FnnnnRFA.CSV`` (a stored reference waveform) and ``FnnnnTEK.SET`` (the scope's settings).
Each CSV has one row per sample (2500): columns 1-2 carry the header in the first 18 rows
(Record Length, Sample Interval, Trigger Point, Source, Vertical Units, Vertical Scale,
Vertical Offset, Horizontal Units, Horizontal Scale, Pt Fmt, Yzero, Probe Atten, Model Number,
Serial Number, Firmware Version; rows 4-6 are empty), columns 4-5 carry time [s] and value.
Time is ``(i - trigger_point) * sample_interval``: t = 0 at the trigger.

The ``.SET`` file is one line of SCPI settings (``:ACQUIRE:MODE AVERAGE;NUMAVG 128;...``);
``parse_settings`` expands it into full header paths (``ACQUIRE:NUMAVG``).

``write_tek_folder`` writes the same layout, so the virtual benches' captures and real ones go
through one reader.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from labkit.io.capture import (Capture, CaptureFormatError, check_path, check_time, parse_number,
                               read_bytes, read_lines, time_scale)
from labkit.i18n import _

#: Header rows in file order (row index -> (key, meta name, type)); rows 3-5 are blank.
HEADER = [
    ("Record Length", "record_length", float),
    ("Sample Interval", "sample_interval", float),
    ("Trigger Point", "trigger_point", float),
    (None, None, None),
    (None, None, None),
    (None, None, None),
    ("Source", "source", str),
    ("Vertical Units", "vertical_units", str),
    ("Vertical Scale", "vertical_scale", float),
    ("Vertical Offset", "vertical_offset", float),
    ("Horizontal Units", "horizontal_units", str),
    ("Horizontal Scale", "horizontal_scale", float),
    ("Pt Fmt", "pt_fmt", str),
    ("Yzero", "yzero", float),
    ("Probe Atten", "probe_atten", float),
    ("Model Number", "model", str),
    ("Serial Number", "serial", str),
    ("Firmware Version", "firmware", str),
]
_KEYS = {k: (name, typ) for k, name, typ in HEADER if k}

_FILE_RE = re.compile(r"^F(\d{4})(CH[1-4]|RF[A-D]|TEK)\.(CSV|SET)$", re.IGNORECASE)


def _channel_name(source: str, stem_kind: str) -> str:
    """CH1/CH2 from the Source field; stored references (RFA, Source REF1) become REFA..."""
    if stem_kind.upper().startswith("RF"):
        return "REF" + stem_kind[-1].upper()
    return source.strip().upper() or stem_kind.upper()


def load_csv(path, channel_name: str | None = None) -> Capture:
    """Read one ``FnnnnCHx.CSV`` file into a one-channel Capture (name from Source)."""
    path = Path(path)
    lines = read_lines(path)
    header: dict = {}
    t, v = [], []
    for i, text in enumerate(lines):
        if not text.strip():
            raise CaptureFormatError(path, _("empty line inside the record"), i + 1)
        fields = text.split(",")
        if len(fields) < 5:
            raise CaptureFormatError(
                path, _(
                        "truncated row: {len_fields} fields, a Tektronix row has 5 (header key, "
                        "header value, blank, time, value)").format(len_fields=len(fields)), i + 1)
        if len(fields) > 6 or (len(fields) == 6 and fields[5].strip()):
            raise CaptureFormatError(path, _(
                    "row has {len_fields} fields, expected 5").format(len_fields=len(fields)), i + 1)
        key = fields[0].strip()
        if key:
            if key not in _KEYS:
                raise CaptureFormatError(path, _("unknown header field {key!r}").format(key=key), i + 1)
            name, typ = _KEYS[key]
            value = fields[1].strip()
            header[name] = parse_number(path, i + 1, key, value) if typ is float else value
        t.append(parse_number(path, i + 1, "time", fields[3]))
        v.append(parse_number(path, i + 1, "value", fields[4]))
    missing = [k for k, name, _unused in HEADER if k and name not in header]
    if missing:
        raise CaptureFormatError(path, _(
                "not a complete Tektronix header: missing {missing}").format(missing=missing))
    n = int(header["record_length"])
    if not 0 < n <= 10**7 or n != header["record_length"]:
        raise CaptureFormatError(path, _(
                "Record Length {header_record_length!r} is not a sample count").format(
                header_record_length=header['record_length']), 1)
    if len(t) != n:
        raise CaptureFormatError(
            path, _(
                    "header says Record Length {n} but the file has {len_t} samples (truncated or "
                    "padded file)").format(n=n, len_t=len(t)), len(lines))
    # The time column is in the horizontal units: seconds on a time record; an FFT record
    # (Horizontal Units Hz) has a frequency axis and is refused.
    scale = time_scale(path, str(header["horizontal_units"]), _(
            "the horizontal axis (Horizontal Units)"), 11)
    if not header["sample_interval"] > 0:
        raise CaptureFormatError(path, _(
                "Sample Interval {header_sample_interval!r} must be > 0").format(
                header_sample_interval=header['sample_interval']), 2)
    t = np.array(t) * scale
    if scale != 1.0:
        header["time_unit"] = {"file": header["horizontal_units"], "seconds_per_unit": scale}
        header["sample_interval"] *= scale
        header["horizontal_scale"] *= scale
    check_time(path, t, range(1, len(t) + 1))
    if t.size > 1:
        step = float(np.median(np.diff(t)))
        if not np.isclose(step, header["sample_interval"], rtol=1e-3, atol=0):
            raise CaptureFormatError(
                path, _(
                        "the time column advances by {step:.6g} s per sample but the header says "
                        "Sample Interval {header_sample_interval:.6g} s (Horizontal Units "
                        "{header_horizontal_units}): the file was edited or is not one record").format(
                        step=step, header_sample_interval=header['sample_interval'], header_horizontal_units=header['horizontal_units']), 2)
    m = _FILE_RE.match(path.name)
    kind = m.group(2) if m else header["source"]
    name = channel_name or _channel_name(str(header["source"]), kind)
    header["file"] = path.name
    return Capture(t, {name: np.array(v)}, {name: str(header["vertical_units"])},
                   {name: header}, str(path))


def parse_settings(text: str) -> dict[str, str]:
    """Expand a TEK.SET line into {full header path: value}.

    SCPI rules: a command starting with ``:`` is absolute; otherwise it is relative to the
    path of the previous command without its last node.
    """
    out: dict[str, str] = {}
    base: list[str] = []
    for cmd in text.strip().split(";"):
        cmd = cmd.strip()
        if not cmd:
            continue
        head, _unused, value = cmd.partition(" ")
        if head.startswith(":"):
            nodes = head[1:].split(":")
        else:
            nodes = base + head.split(":")
        base = nodes[:-1]
        out[":".join(nodes).upper()] = value.strip().strip('"')
    return out


def load_settings(path) -> dict:
    """Read FnnnnTEK.SET: the full settings plus the acquisition fields as plain keys."""
    path = Path(path)
    text = read_bytes(path).decode("latin-1")
    if not text.strip().startswith(":"):
        raise CaptureFormatError(path, _("not a Tektronix settings file (must start with ':')"), 1)
    s = parse_settings(text)

    def num(key):
        try:
            x = float(s[key])
        except (KeyError, ValueError):
            return None
        return x if math.isfinite(x) and abs(x) <= 1e12 else None

    return {
        "acquisition_mode": s.get("ACQUIRE:MODE"),
        "averages": None if num("ACQUIRE:NUMAVG") is None else int(num("ACQUIRE:NUMAVG")),
        "trigger_source": s.get("TRIGGER:MAIN:EDGE:SOURCE"),
        "trigger_level": num("TRIGGER:MAIN:LEVEL"),
        "trigger_slope": s.get("TRIGGER:MAIN:EDGE:SLOPE"),
        "horizontal_scale": num("HORIZONTAL:MAIN:SCALE"),
        "settings": s,
    }


def is_scope_capture(cap: Capture) -> bool:
    """Whether ``cap`` came from a Tektronix file or folder (its settings, or a channel
    with the scope's per-file header)."""
    meta = cap.meta if isinstance(cap.meta, dict) else {}
    return isinstance(meta.get("settings"), dict) or any(
        isinstance(meta.get(n), dict) and "record_length" in meta[n] for n in cap.names)


def trigger_source(cap: Capture) -> str | None:
    """The channel the scope's settings name as trigger source (``CH2``), or None (EXT, no
    settings file)."""
    settings = cap.meta.get("settings") if isinstance(cap.meta, dict) else None
    src = settings.get("trigger_source") if isinstance(settings, dict) else None
    return str(src).strip().upper() if src else None


def trigger_reason(cap: Capture, name: str) -> str | None:
    """Why channel ``name`` of a scope capture is the trigger, not a plant response (None
    when it is not): the settings name it as trigger source, or it is a logic edge (at most
    three distinct levels on a 1 %-of-range grid), which is how the edge shows when the
    scope triggers on EXT or its settings file is missing. Tables and logs have no trigger
    channel (a coarse ADC may give an output few levels)."""
    if not is_scope_capture(cap):
        return None
    if trigger_source(cap) == name:
        return _("it is the scope's trigger source ({name})").format(name=name)
    v = np.asarray(cap[name], dtype=float)
    rng = float(np.ptp(v)) if v.size else 0.0
    if rng > 0 and np.unique(np.round((v - v.min()) / rng * 100)).size <= 3:
        return (_(
                "it is a logic edge ({v_min:.3g} -> {v_max:.3g} {cap_units_get_name}, at most "
                "three levels), the trigger, not a plant response").format(
                v_min=v.min(), v_max=v.max(), cap_units_get_name=cap.units.get(name, '')))
    return None


def load_folder(path) -> Capture:
    """Read an ``ALLnnnn`` folder into one Capture with CH1, CH2 (and REFA...) channels.

    Metadata: ``meta[channel]`` holds each file's header; ``meta["settings"]`` the .SET file
    (acquisition mode, averages, trigger source, and every setting under "settings").
    """
    path = Path(path)
    check_path(path, folder_ok=True)
    try:
        entries = sorted(path.iterdir())
    except OSError as exc:
        raise CaptureFormatError(path, _(
                "cannot list the folder: {exc_strerror_or_exc}").format(
                exc_strerror_or_exc=exc.strerror or exc)) from None
    if len(entries) > 1000:
        raise CaptureFormatError(path, _(
                "{len_entries} entries: not an ALLnnnn capture folder").format(
                len_entries=len(entries)))
    files = [p for p in entries if _FILE_RE.match(p.name)]
    csvs = [p for p in files if p.suffix.upper() == ".CSV"]
    if not csvs:
        subs = sorted(p.name for p in entries
                      if p.is_dir() and re.match(r"^ALL\d{4}$", p.name, re.IGNORECASE))
        hint = (_(
                "; it holds the capture folders {join_subs_6}{if_len_subs_6_else}: give one of "
                "them").format(
                join_subs_6=', '.join(subs[:6]), if_len_subs_6_else=', ...' if len(subs) > 6 else '') if subs else "")
        raise CaptureFormatError(path, _(
                "unknown format: a folder without Tektronix FnnnnCHx.CSV files") + hint)
    caps = [load_csv(p) for p in csvs]
    ref = caps[0]
    channels, units, meta = {}, {}, {}
    for p, c in zip(csvs, caps):
        if len(c) != len(ref):
            raise CaptureFormatError(
                p, _(
                        "{len_c} samples, but {csvs_0_name} in the same folder has {len_ref}: "
                        "channels of one capture must have the same length").format(
                        len_c=len(c), csvs_0_name=csvs[0].name, len_ref=len(ref)))
        if not np.allclose(c.t, ref.t, rtol=0, atol=1e-9 * max(1.0, abs(ref.t).max())):
            raise CaptureFormatError(
                p, _(
                        "time base differs from {csvs_0_name} (sample interval {c_dt:.6g} s vs "
                        "{ref_dt:.6g} s)").format(
                        csvs_0_name=csvs[0].name, c_dt=c.dt, ref_dt=ref.dt))
        for name in c.names:
            if name in channels:
                raise CaptureFormatError(p, _(
                        "channel {name} appears twice in the folder").format(name=name))
            channels[name] = c[name]
            units[name] = c.units[name]
            meta[name] = c.meta[name]
    sets = [p for p in files if p.suffix.upper() == ".SET"]
    if sets:
        meta["settings"] = load_settings(sets[0])
    meta["folder"] = path.name
    return Capture(ref.t, channels, units, meta, str(path))


# ------------------------------------------------------------------------- writing ----

def _fmt_time(t: float, header_row: bool) -> str:
    # The scope pads header rows with spaces and data rows with zeros (as seen in real files).
    if header_row:
        return f"{t:17.12f}"
    s = f"{abs(t):015.12f}" if abs(t) < 10 else f"{abs(t):.12f}"
    return ("-" if t < 0 or (t == 0 and np.signbit(t)) else "") + s


def quantize_8bit(v: np.ndarray, vertical_scale: float) -> np.ndarray:
    """Round to the scope's vertical resolution: 25 levels per division (8-bit ADC over
    10.24 divisions); averaged waveforms are stored at the same resolution."""
    lsb = vertical_scale / 25.0
    return np.round(np.asarray(v, dtype=float) / lsb) * lsb


def write_tek_csv(path, t0: float, dt: float, values, source: str, vertical_scale: float,
                  vertical_offset: float, horizontal_scale: float, probe_atten: float = 10.0,
                  units: str = "V", model: str = "TDS1012C-EDU", serial: str = "VIRTUAL",
                  firmware: str = "FV:v25.07") -> Path:
    """Write one channel as FnnnnCHx.CSV. Time of sample i is t0 + i*dt; the trigger point
    is -t0/dt. ``values`` are written as given (quantise them first: ``quantize_8bit``)."""
    path = Path(path)
    values = np.asarray(values, dtype=float)
    n = values.size
    trig = -t0 / dt
    hv = {
        "record_length": f"{n:e}", "sample_interval": f"{dt:e}", "trigger_point": f"{trig:.12e}",
        "source": source, "vertical_units": units, "vertical_scale": f"{vertical_scale:e}",
        "vertical_offset": f"{vertical_offset:e}", "horizontal_units": "s",
        "horizontal_scale": f"{horizontal_scale:e}", "pt_fmt": "Y", "yzero": f"{0.0:e}",
        "probe_atten": f"{probe_atten:e}", "model": model, "serial": serial,
        "firmware": firmware,
    }
    rows = []
    for i in range(n):
        key, name, _unused = HEADER[i] if i < len(HEADER) else (None, None, None)
        left = f"{key},{hv[name]}," if key else ",,"
        t = (i - trig) * dt
        rows.append(f"{left},{_fmt_time(t, i < len(HEADER))},{values[i]:10.5f},\n")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(rows), encoding="ascii", newline="")
    return path


def settings_line(averages: int = 128, trigger_source: str = "EXT", ch_scales=(0.1, 0.1),
                  ch_positions=(0.0, 0.0), horizontal_scale: float = 5e-3,
                  trigger_level: float = 0.27) -> str:
    """A TEK.SET line in the scope's own syntax (the fields labkit reads, and the usual rest)."""
    mode = "AVERAGE" if averages > 1 else "SAMPLE"
    parts = [":DISPLAY:FORMAT YT", "STYLE VECTORS", "PERSISTENCE 0",
             f":ACQUIRE:MODE {mode}", f"NUMAVG {max(averages, 4)}", "STATE 1",
             "STOPAFTER RUNSTOP"]
    for k, (sc, pos) in enumerate(zip(ch_scales, ch_positions), start=1):
        parts += [f":CH{k}:PROBE 1.0E1", "CURRENTPROBE 1.0E1", f"SCALE {sc:.1E}",
                  f"POSITION {pos:.2E}", "COUPLING DC", "BANDWIDTH ON", "INVERT OFF",
                  'YUNIT "V"']
    parts += [":HORIZONTAL:VIEW MAIN", f"MAIN:SCALE {horizontal_scale:.1E}",
              f":HORIZONTAL:SCALE {horizontal_scale:.1E}", ":TRIGGER:MAIN:MODE NORMAL",
              "TYPE EDGE", "HOLDOFF:VALUE 5.0E-7", f":TRIGGER:MAIN:EDGE:SOURCE {trigger_source}",
              "COUPLING DC", "SLOPE RISE", f":TRIGGER:MAIN:LEVEL {trigger_level:.5E}"]
    return ";".join(parts) + "\n"


def write_tek_folder(root, index: int, t0: float, dt: float, channels: dict, scales: dict,
                     horizontal_scale: float, averages: int = 128, trigger_source: str = "EXT",
                     offsets: dict | None = None, quantize: bool = True,
                     serial: str = "VIRTUAL") -> Path:
    """Write ``root/ALLnnnn/`` with FnnnnCHk.CSV per channel (``channels`` maps "CH1"/"CH2"/
    "REFA" to arrays of equal length) and FnnnnTEK.SET, as the scope does.

    ``scales`` maps each channel to its V/div; values are quantised to 8 bits at that scale
    unless ``quantize`` is False. Returns the folder path.
    """
    folder = Path(root) / f"ALL{index:04d}"
    offsets = offsets or {}
    lengths = {k: np.asarray(v).size for k, v in channels.items()}
    if len(set(lengths.values())) != 1:
        raise ValueError(_(
                "channels of one capture need equal lengths, got {lengths}").format(
                lengths=lengths))
    for name, values in channels.items():
        stem = "RF" + name[-1] if name.startswith("REF") else name
        source = "REF" + str(ord(name[-1]) - ord("A") + 1) if name.startswith("REF") else name
        v = quantize_8bit(values, scales[name]) if quantize else np.asarray(values, float)
        write_tek_csv(folder / f"F{index:04d}{stem}.CSV", t0, dt, v, source, scales[name],
                      offsets.get(name, 0.0), horizontal_scale, serial=serial)
    chs = [scales.get("CH1", 0.1), scales.get("CH2", 0.1)]
    (folder / f"F{index:04d}TEK.SET").write_text(
        settings_line(averages, trigger_source, chs, horizontal_scale=horizontal_scale),
        encoding="ascii", newline="")
    return folder
