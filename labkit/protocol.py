"""The serial protocol of firmware/PROTOCOL.md (version 2), host side, without any I/O.

- :func:`format_command` builds a command line with its ``*HH`` checksum (checked against the
  96-character limit); :func:`add_checksum` / :func:`split_checksum` are the line check.
- :func:`parse_reply` turns an ``OK ...`` line into a :class:`Reply` and raises
  :class:`DeviceError` (with the ``code``) for an ``ERR CODE text`` line.
- :func:`encode_frame` / :func:`decode_frame`: the 10-byte sample frame (16-bit seq, CRC-8).
- :func:`coef_crc`: the CRC-16 of a coefficient vector the board echoes after ``COMMIT``.
- :class:`StreamParser`: feed it the received bytes; it splits ASCII lines from frames,
  checks every line's checksum, numbers the frames (16-bit seq, unwrapped), drops
  duplicates and phantom frames, counts corrupt and lost frames and spots the boot banner.
"""

from __future__ import annotations

import math
import re
import struct
from dataclasses import dataclass, field

from labkit import PROTOCOL_VERSION, LabkitError
from labkit.i18n import _

SYNC = 0xA5
FRAME_LEN = 10
SEQ_MOD = 1 << 16                 # the frame's sequence number is 16 bits
MAX_LINE = 96                     # characters, including the checksum and the '\n'
BAUD = 115200
#: the rates the Uno firmware is built for (board.h LK_BAUD; 250000 and 500000 exact at 16 MHz,
#: needed by a 2 kHz stream): the host finds the board's at connect (VER? states it, baud=)
BAUDS = (115200, 500000, 250000)
BANNER_RE = re.compile(r"^# labkit-fw (\S+) proto=(\d+) boot")
ERROR_CODES = ("UNKNOWN", "SYNTAX", "TOOLONG", "RANGE", "STATE", "BADCOEF", "CRC")
MODES = ("OPEN", "PID", "SOS", "RST", "SS")
_HEX = "0123456789ABCDEF"


class ProtocolError(LabkitError):
    """A line or frame that does not follow firmware/PROTOCOL.md."""


class ChecksumError(ProtocolError):
    """A received line whose ``*HH`` checksum is missing or wrong (corrupted in transit)."""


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
        for _unused in range(8):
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


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: polynomial 0x1021, init 0xFFFF, no reflection (check 0x29B1)."""
    c = 0xFFFF
    for b in data:
        c ^= b << 8
        for _unused in range(8):
            c = ((c << 1) ^ 0x1021) & 0xFFFF if c & 0x8000 else (c << 1) & 0xFFFF
    return c


def coef_crc(values) -> int:
    """CRC-16 of a coefficient vector as the board holds it: each value as float32, its
    IEEE-754 bits sent least significant byte first (what ``OK COMMIT ... crc=`` echoes)."""
    vals = [to_float32(v) for v in values]
    return crc16(struct.pack(f"<{len(vals)}f", *vals))


def add_checksum(text: str) -> str:
    """``"PING"`` -> ``"PING*XX"``: the line's CRC-8 in two upper-case hex digits."""
    c = crc8(text.encode("ascii"))
    return f"{text}*{_HEX[c >> 4]}{_HEX[c & 15]}"


def split_checksum_bytes(raw: bytes) -> bytes:
    """The text of a ``TEXT*HH`` line as bytes (what the firmware checks: the CRC-8 of every
    byte before the last ``*``); ChecksumError if HH is missing or wrong."""
    star = raw.rfind(b"*")
    if star < 0 or len(raw) != star + 3:
        raise ChecksumError(_("line {raw_60!r} has no *HH checksum").format(raw_60=raw[:60]))
    hh = raw[star + 1:].decode("latin-1")
    if any(ch not in _HEX for ch in hh):
        raise ChecksumError(_(
                "line {raw_60!r}: checksum {hh!r} is not two upper-case hex digits").format(
                raw_60=raw[:60], hh=hh))
    if crc8(raw[:star]) != int(hh, 16):
        raise ChecksumError(_(
                "line {raw_60!r}: checksum mismatch (corrupted in transit)").format(
                raw_60=raw[:60]))
    return raw[:star]


def split_checksum(line: str) -> str:
    """The text of a received ``TEXT*HH`` line; ChecksumError if HH is missing or wrong."""
    try:
        raw = line.encode("ascii")
    except UnicodeEncodeError:
        raise ChecksumError(_("line {line_60!r} has non-ASCII bytes").format(line_60=line[:60])) from None
    return split_checksum_bytes(raw).decode("ascii")


def to_float32(x) -> float:
    """``x`` rounded to the float32 the firmware holds (ProtocolError when out of range)."""
    x = float(x)
    if not math.isfinite(x):
        raise ProtocolError(_("cannot send a non-finite number ({x!r})").format(x=x))
    try:
        f = struct.unpack("<f", struct.pack("<f", x))[0]
    except OverflowError:
        raise ProtocolError(_(
                "cannot send {x!r}: beyond the float32 range of the firmware").format(x=x)) \
            from None
    return f


def fmt_number(x) -> str:
    """A number as the protocol writes it (PROTOCOL.md section 1): the float32 the firmware
    will hold, exactly: an integer of at most 7 digits in decimal (``5``, ``-12``), anything
    else as a hexadecimal float (``0x1.5581p-2``, C99 ``%a``), which every firmware parses
    without rounding (avr-libc's decimal strtod can miss by one ulp)."""
    f = to_float32(x)
    if f.is_integer() and abs(f) < 1e7 and not (f == 0 and math.copysign(1.0, f) < 0):
        return str(int(f))
    h = f.hex()                                   # '-0x1.3333340000000p-2'
    mant, exp = h.split("p")
    if "." in mant:
        mant = mant.rstrip("0").rstrip(".")
    return f"{mant}p{exp}"


def format_command(word: str, *args) -> bytes:
    """``format_command("P", 0, 1.5, 2)`` -> ``b"P 0 1.5 2*HH\\n"`` (checked <= 96 chars)."""
    parts = [str(word)]
    for a in args:
        parts.append(a if isinstance(a, str) else fmt_number(a))
    text = " ".join(parts)
    if not text.isprintable() or not text.isascii() or "*" in text:
        raise ProtocolError(_(
                "command {text!r} has non-printable, non-ASCII or '*' characters").format(
                text=text))
    line = add_checksum(text) + "\n"
    if len(line) > MAX_LINE:
        raise ProtocolError(_(
                "command {text_40!r}... is {len_line} characters with its checksum; the firmware "
                "accepts at most {MAX_LINE}").format(
                text_40=text[:40], len_line=len(line), MAX_LINE=MAX_LINE))
    return line.encode("ascii")


#: Values per ``P`` line: the C firmware splits a line into at most 12 tokens (``P``, the
#: index and 10 values); the host sends at most 8.
MAX_P_VALUES = 8
_CHECKSUM_LEN = 3                 # "*HH"


def chunk_params(values, start: int = 0) -> list[bytes]:
    """``P i v...*HH`` lines that upload ``values`` from index ``start``: each <= 96 chars
    with its checksum and at most MAX_P_VALUES values."""
    lines = []
    i = start
    vals = [fmt_number(v) for v in values]
    while vals:
        head = f"P {i}"
        n = 0
        while (n < len(vals) and n < MAX_P_VALUES
               and len(head) + 1 + len(vals[n]) + _CHECKSUM_LEN + 1 <= MAX_LINE):
            head += " " + vals[n]
            n += 1
        lines.append((add_checksum(head) + "\n").encode("ascii"))
        vals = vals[n:]
        i += n
    return lines


def parse_kv(tokens) -> dict[str, str]:
    """``["fw=2.0.0", "proto=2"]`` -> ``{"fw": "2.0.0", "proto": "2"}`` (others ignored)."""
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
    """Parse one reply line (its checksum already removed by the parser); ``ERR ...`` raises
    DeviceError, anything else ProtocolError."""
    toks = line.strip().split()
    if not toks:
        raise ProtocolError(_("empty reply line{to_command}").format(to_command=_to(command)))
    if toks[0] == "ERR":
        code = toks[1] if len(toks) > 1 else "?"
        raise DeviceError(code, " ".join(toks[2:]), command)
    if toks[0] != "OK" or len(toks) < 2:
        raise ProtocolError(_(
                "unexpected reply {line_strip!r}{to_command}").format(
                line_strip=line.strip(), to_command=_to(command)))
    if command is not None:
        want = command.split()[0].rstrip("?")
        if toks[1] != want:
            raise ProtocolError(_(
                    "reply {line_strip!r} does not answer {command!r}").format(
                    line_strip=line.strip(), command=command))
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
    """The 10-byte frame: sync, seq (uint16 LE), r, y, u (int16 LE millivolts,
    saturating), CRC-8 over bytes 1-8."""
    body = bytearray((seq % SEQ_MOD).to_bytes(2, "little"))
    for v in (r, y, u):
        body += _mv(v).to_bytes(2, "little", signed=True)
    return bytes([SYNC]) + bytes(body) + bytes([crc8(body)])


@dataclass
class Frame:
    seq: int            # raw uint16
    r: float            # volts
    y: float
    u: float
    k: int = 0          # unwrapped step index (set by StreamParser)


def decode_frame(buf: bytes) -> Frame:
    """Decode 10 bytes; raises ProtocolError for a bad sync byte or CRC."""
    if len(buf) != FRAME_LEN or buf[0] != SYNC:
        raise ProtocolError(_("not a frame: {bytes_buf!r}").format(bytes_buf=bytes(buf)))
    if crc8(buf[1:9]) != buf[9]:
        raise ProtocolError(_(
                "frame CRC mismatch: {bytes_buf_hex}").format(bytes_buf_hex=bytes(buf).hex()))
    seq = int.from_bytes(buf[1:3], "little")
    r = int.from_bytes(buf[3:5], "little", signed=True) / 1000.0
    y = int.from_bytes(buf[5:7], "little", signed=True) / 1000.0
    u = int.from_bytes(buf[7:9], "little", signed=True) / 1000.0
    return Frame(seq, r, y, u)


# --------------------------------------------------------------------------- parser --

_LINE_START = re.compile(r"(OK|ERR)( |\*)|# ")
_HALF = SEQ_MOD // 2


class StreamParser:
    """Incremental split of the received bytes into frames and ASCII lines.

    ``feed(data)`` returns a list of events, in arrival order: ``("frame", Frame)``,
    ``("line", str)`` (replies and ``#`` lines whose checksum holds, without it),
    ``("badline", str)`` (a reply or ``#`` line whose checksum fails: corrupted in
    transit), ``("banner", str)`` (the boot banner ``# labkit-fw ... boot``) and
    ``("garbage", str)`` (a line that is neither).

    Numbering (PROTOCOL.md section 2): a frame whose seq is the next one is accepted at
    once; one that repeats the last accepted seq (or an older one: a forward distance of
    2^15 or more) is a duplicate and dropped; one that skips ahead is held until the next
    frame confirms it (the next frame lies beyond it): a noise frame that passes the CRC
    with a random seq is then dropped (``rejected``) instead of shifting every later
    index. So every accepted frame keeps its true index ``k`` and ``lost`` counts exactly
    the frames never received between the first and the last accepted one.

    Counters: ``frames`` (accepted), ``corrupt`` (CRC failures), ``lost``, ``duplicates``,
    ``rejected`` (held frames that the stream contradicted), ``garbage``, ``badlines``.
    """

    def __init__(self):
        self.frames = 0
        self.corrupt = 0
        self.lost = 0
        self.duplicates = 0
        self.rejected = 0
        self.garbage = 0
        self.badlines = 0
        self._buf = bytearray()
        self._line = bytearray()
        self._last: int | None = None     # raw seq of the last accepted frame
        self._k = 0                       # its unwrapped index
        self._held: Frame | None = None   # a frame after a gap, waiting for confirmation

    def reset_stream(self, first_seq: int | None = 0) -> None:
        """Forget the sequence (call at START, which restarts seq at 0): with
        ``first_seq`` the stream is expected to start there (a first frame that is not it
        needs confirmation like any gap); None: the first frames set the count."""
        self._held = None
        if first_seq is None:
            self._last = None
        else:
            self._last = (first_seq - 1) % SEQ_MOD
            self._k = first_seq - 1

    def flush(self) -> list[tuple[str, object]]:
        """At the end of a stream: accept a frame still held for confirmation."""
        if self._held is None:
            return []
        f, self._held = self._held, None
        self._accept(f)
        return [("frame", f)]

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
                if crc8(chunk[1:9]) != chunk[9]:
                    self.corrupt += 1
                    i += 1                        # resync after the first byte
                    continue
                self._number(decode_frame(chunk), events)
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

    # -- numbering ----------------------------------------------------------------------
    def _accept(self, f: Frame) -> None:
        if self._last is None:
            self._k = f.seq
        else:
            gap = (f.seq - self._last) % SEQ_MOD
            self.lost += gap - 1
            self._k += gap
        self._last = f.seq
        f.k = self._k
        self.frames += 1

    def _number(self, f: Frame, events) -> None:
        held = self._held
        if held is not None:
            d = (f.seq - held.seq) % SEQ_MOD
            if d == 0:                            # a copy of the held frame
                self.duplicates += 1
                return
            behind_last = self._last is not None and (f.seq - self._last) % SEQ_MOD >= _HALF
            if behind_last or (self._last is not None and (f.seq - self._last) % SEQ_MOD == 0):
                self.duplicates += 1              # older than what is accepted: a duplicate
                return
            self._held = None
            if d < _HALF:                         # beyond the held one: it was real
                self._accept(held)
                events.append(("frame", held))
            else:                                 # between the last and the held: noise
                self.rejected += 1
        if self._last is None:
            self._held = f                        # the first frame needs its confirmation
            return
        d = (f.seq - self._last) % SEQ_MOD
        if d == 0 or d >= _HALF:
            self.duplicates += 1
        elif d == 1:
            self._accept(f)
            events.append(("frame", f))
        else:
            self._held = f                        # a gap: real loss, or a noise frame

    # -- lines --------------------------------------------------------------------------
    def _classify(self, text: str) -> tuple[str, str]:
        try:
            body = split_checksum(text)
        except ChecksumError:
            self.badlines += 1
            if sum(w in text for w in ("labkit-fw", "proto=", "boot")) >= 2:
                return ("banner", text)           # a reset, even with a spoilt banner
            return ("badline", text)
        if BANNER_RE.match(body):
            return ("banner", body)
        return ("line", body)

    def _finish_line(self) -> tuple[str, str]:
        raw = bytes(self._line)
        self._line.clear()
        text = raw.decode("ascii", errors="replace").rstrip("\r")
        if is_reply(text.split("*")[0] if "*" in text else text) or text.startswith("#"):
            return self._classify(text)
        m = _LINE_START.search(text)
        if m is not None:
            self.garbage += 1
            return self._classify(text[m.start():])
        if text:
            self.garbage += 1
        return ("garbage", text)


def check_version(fields: dict[str, str], where: str | None = None) -> None:
    """Raise ProtocolError unless a ``VER?`` reply states our protocol version."""
    where = where or _("the device")
    proto = fields.get("proto")
    if proto != str(PROTOCOL_VERSION):
        fw = fields.get("fw", "?")
        raise ProtocolError(
            _(
                    "{where} speaks protocol {proto!r} (firmware {fw}); this labkit speaks "
                    "protocol {PROTOCOL_VERSION}: flash the firmware of this labkit "
                    "(firmware/arduino or firmware/f28335) or install the labkit that matches the "
                    "board").format(
                    where=where, proto=proto, fw=fw, PROTOCOL_VERSION=PROTOCOL_VERSION))
