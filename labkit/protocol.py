"""The serial protocol of firmware/PROTOCOL.md (version 1), host side, without any I/O.

- :func:`format_command` builds a command line (checked against the 96-character limit).
- :func:`parse_reply` turns an ``OK ...`` line into a :class:`Reply` and raises
  :class:`DeviceError` (with the ``code``) for an ``ERR CODE text`` line.
- :func:`encode_frame` / :func:`decode_frame`: the 9-byte sample frame with its CRC-8.
- :class:`StreamParser`: feed it the received bytes; it splits ASCII lines from frames,
  counts corrupt and lost frames, unwraps the sequence counter and spots the boot banner.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

from labkit import PROTOCOL_VERSION, LabkitError

SYNC = 0xA5
FRAME_LEN = 9
MAX_LINE = 96                     # characters, including the terminating '\n'
BAUD = 115200
BANNER_RE = re.compile(r"^# labkit-fw (\S+) proto=(\d+) boot")
ERROR_CODES = ("UNKNOWN", "SYNTAX", "TOOLONG", "RANGE", "STATE", "BADCOEF")
MODES = ("OPEN", "PID", "SOS", "RST", "SS")


class ProtocolError(LabkitError):
    """A line or frame that does not follow firmware/PROTOCOL.md."""


class DeviceError(LabkitError):
    """The device answered ``ERR CODE text``: the command was not acted on."""

    def __init__(self, code: str, text: str = "", command: str | None = None):
        self.code = code
        self.text = text
        self.command = command
        where = f" to {command!r}" if command else ""
        super().__init__(f"device refused{where}: ERR {code} {text}".rstrip())


def _crc_table() -> list[int]:
    table = []
    for byte in range(256):
        c = byte
        for _ in range(8):
            c = ((c << 1) ^ 0x07) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        table.append(c)
    return table


_CRC_TABLE = _crc_table()


def crc8(data: bytes) -> int:
    """CRC-8, polynomial 0x07, init 0x00, no reflection, no final xor (PROTOCOL.md s. 2)."""
    c = 0
    for b in data:
        c = _CRC_TABLE[c ^ b]
    return c


def fmt_number(x) -> str:
    """A number as the protocol writes it: ``%.9g`` (round-trips a float32 exactly)."""
    x = float(x)
    if not math.isfinite(x):
        raise ProtocolError(f"cannot send a non-finite number ({x!r})")
    return f"{x:.9g}"


def format_command(word: str, *args) -> bytes:
    """``format_command("P", 0, 1.5, 2)`` -> ``b"P 0 1.5 2\\n"`` (checked <= 96 chars)."""
    parts = [str(word)]
    for a in args:
        parts.append(a if isinstance(a, str) else fmt_number(a))
    line = " ".join(parts) + "\n"
    if len(line) > MAX_LINE:
        raise ProtocolError(f"command {line.strip()[:40]!r}... is {len(line)} characters; "
                            f"the firmware accepts at most {MAX_LINE}")
    if not line[:-1].isprintable():
        raise ProtocolError(f"command {line!r} has non-printable characters")
    return line.encode("ascii")


#: Values per ``P`` line: the C firmware splits a line into at most 12 tokens (``P``, the
#: index and 10 values); the host sends at most 8.
MAX_P_VALUES = 8


def chunk_params(values, start: int = 0) -> list[bytes]:
    """``P i v...`` lines that upload ``values`` from index ``start``: each <= 96 chars and
    at most MAX_P_VALUES values."""
    lines = []
    i = start
    vals = [fmt_number(v) for v in values]
    while vals:
        head = f"P {i}"
        n = 0
        while (n < len(vals) and n < MAX_P_VALUES
               and len(head) + 1 + len(vals[n]) + 1 <= MAX_LINE):
            head += " " + vals[n]
            n += 1
        lines.append((head + "\n").encode("ascii"))
        vals = vals[n:]
        i += n
    return lines


def parse_kv(tokens) -> dict[str, str]:
    """``["fw=1.0.0", "proto=1"]`` -> ``{"fw": "1.0.0", "proto": "1"}`` (others ignored)."""
    out = {}
    for t in tokens:
        if "=" in t:
            k, v = t.split("=", 1)
            out[k] = v
    return out


@dataclass
class Reply:
    """An ``OK WORD ...`` reply: ``word``, the remaining ``tokens`` and their ``key=value``."""

    word: str
    tokens: list[str]
    fields: dict[str, str] = field(default_factory=dict)
    line: str = ""


def parse_reply(line: str, command: str | None = None) -> Reply:
    """Parse one reply line; ``ERR ...`` raises DeviceError, anything else ProtocolError."""
    toks = line.strip().split()
    if not toks:
        raise ProtocolError(f"empty reply line{_to(command)}")
    if toks[0] == "ERR":
        code = toks[1] if len(toks) > 1 else "?"
        raise DeviceError(code, " ".join(toks[2:]), command)
    if toks[0] != "OK" or len(toks) < 2:
        raise ProtocolError(f"unexpected reply {line.strip()!r}{_to(command)}")
    if command is not None:
        want = command.split()[0].rstrip("?")
        if toks[1] != want:
            raise ProtocolError(f"reply {line.strip()!r} does not answer {command!r}")
    return Reply(toks[1], toks[2:], parse_kv(toks[2:]), line.strip())


def _to(command):
    return f" to {command!r}" if command else ""


def is_reply(line: str) -> bool:
    return line.startswith("OK ") or line.startswith("ERR ") or line in ("OK", "ERR")


# ---------------------------------------------------------------------------- frames --

def _mv(v: float) -> int:
    if v != v:                                  # NaN: the guard never lets one out
        return 0
    m = int(round(float(v) * 1000.0)) if math.isfinite(v) else (32767 if v > 0 else -32768)
    return -32768 if m < -32768 else 32767 if m > 32767 else m


def encode_frame(seq: int, r: float, y: float, u: float) -> bytes:
    """The 9-byte frame: sync, seq, r, y, u (int16 LE millivolts, saturating), CRC-8."""
    body = bytearray([seq & 0xFF])
    for v in (r, y, u):
        body += _mv(v).to_bytes(2, "little", signed=True)
    return bytes([SYNC]) + bytes(body) + bytes([crc8(body)])


@dataclass
class Frame:
    seq: int            # raw uint8
    r: float            # volts
    y: float
    u: float
    k: int = 0          # unwrapped step index (set by StreamParser)


def decode_frame(buf: bytes) -> Frame:
    """Decode 9 bytes; raises ProtocolError for a bad sync byte or CRC."""
    if len(buf) != FRAME_LEN or buf[0] != SYNC:
        raise ProtocolError(f"not a frame: {bytes(buf)!r}")
    if crc8(buf[1:8]) != buf[8]:
        raise ProtocolError(f"frame CRC mismatch: {bytes(buf).hex()}")
    r = int.from_bytes(buf[2:4], "little", signed=True) / 1000.0
    y = int.from_bytes(buf[4:6], "little", signed=True) / 1000.0
    u = int.from_bytes(buf[6:8], "little", signed=True) / 1000.0
    return Frame(buf[1], r, y, u)


# --------------------------------------------------------------------------- parser --

_LINE_START = re.compile(r"(OK|ERR)( |$)|# ")


class StreamParser:
    """Incremental split of the received bytes into frames and ASCII lines.

    ``feed(data)`` returns a list of events, in arrival order: ``("frame", Frame)``,
    ``("line", str)`` (replies and ``#`` lines, without the line end), ``("banner", str)``
    (the boot banner ``# labkit-fw ... boot``) and ``("garbage", str)`` (a line that is
    neither). Counters: ``frames``, ``corrupt`` (CRC failures), ``lost`` (gaps in seq),
    ``garbage``. A corrupt frame resynchronises at the next 0xA5 after its first byte; the
    bytes in between are read as text, and a line they spoil is cut back to its first valid
    start (the first ``OK``/``ERR``/``#`` in it).
    """

    def __init__(self):
        self.frames = 0
        self.corrupt = 0
        self.lost = 0
        self.garbage = 0
        self._buf = bytearray()
        self._line = bytearray()
        self._last_seq: int | None = None
        self._k = 0

    def reset_stream(self) -> None:
        """Forget the sequence (call at START): the next frame's seq starts the count."""
        self._last_seq = None

    def feed(self, data: bytes) -> list[tuple[str, object]]:
        self._buf += data
        buf = self._buf
        events: list[tuple[str, object]] = []
        i = 0
        n = len(buf)
        while i < n:
            b = buf[i]
            if b == SYNC:
                if n - i < FRAME_LEN:
                    break                         # wait for the rest of the frame
                chunk = bytes(buf[i:i + FRAME_LEN])
                if crc8(chunk[1:8]) != chunk[8]:
                    self.corrupt += 1
                    i += 1                        # resync after the first byte
                    continue
                frame = decode_frame(chunk)
                self._number(frame)
                self.frames += 1
                events.append(("frame", frame))
                i += FRAME_LEN
                continue
            j = i
            while j < n and buf[j] != SYNC and buf[j] != 0x0A:
                j += 1
            self._line += buf[i:j]
            if j < n and buf[j] == 0x0A:
                events.append(self._finish_line())
                j += 1
            i = j
        del buf[:i]
        return events

    def _number(self, frame: Frame) -> None:
        if self._last_seq is None:
            self._k = frame.seq
        else:
            gap = (frame.seq - self._last_seq) & 0xFF
            if gap == 0:
                gap = 256                         # a whole wrap lost is the only reading
            self.lost += gap - 1
            self._k += gap
        self._last_seq = frame.seq
        frame.k = self._k

    def _finish_line(self) -> tuple[str, str]:
        raw = bytes(self._line)
        self._line.clear()
        text = raw.decode("ascii", errors="replace").rstrip("\r")
        if BANNER_RE.match(text):
            return ("banner", text)
        if is_reply(text) or text.startswith("#"):
            return ("line", text)
        m = _LINE_START.search(text)
        if m is not None:
            self.garbage += 1
            rest = text[m.start():]
            return ("banner", rest) if BANNER_RE.match(rest) else ("line", rest)
        if text:
            self.garbage += 1
        return ("garbage", text)


def check_version(fields: dict[str, str], where: str = "the device") -> None:
    """Raise ProtocolError unless a ``VER?`` reply states our protocol version."""
    proto = fields.get("proto")
    if proto != str(PROTOCOL_VERSION):
        fw = fields.get("fw", "?")
        raise ProtocolError(
            f"{where} speaks protocol {proto!r} (firmware {fw}); this labkit speaks protocol "
            f"{PROTOCOL_VERSION}: flash the firmware of this labkit (firmware/arduino or "
            "firmware/f28335) or install the labkit that matches the board")
