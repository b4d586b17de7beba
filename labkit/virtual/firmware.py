"""The virtual firmware twin: the firmware of firmware/PROTOCOL.md in Python.

:class:`VirtualFirmware` is the command handler, the watchdog on simulated time, the frames
and the controllers of :mod:`labkit.controllers`, driving a :class:`labkit.virtual.base.Plant`
through its board's converters (:mod:`labkit.loop`); :class:`VirtualSerial` is the
pyserial-like port ``labkit.device.Device`` talks to it through. Simulated time advances as
the host reads, faster than real time.
"""

from __future__ import annotations

import math
import re

import numpy as np

from labkit.i18n import _, speaking
from labkit import PROTOCOL_VERSION
from labkit import controllers as ctl
from labkit.boards import BoardSpec
from labkit.design.pid import pid_controller
from labkit.export import golden_vectors
from labkit.loop import actuate, measure
from labkit.protocol import (
    BAUD,
    FRAME_LEN,
    MAX_LINE,
    MODES,
    SEQ_MOD,
    ChecksumError,
    add_checksum,
    SYNC,
    coef_crc,
    decode_frame,
    encode_frame,
    split_checksum_bytes,
)
from labkit.virtual.base import Plant

__all__ = ["VirtualFirmware", "VirtualSerial", "NoisySerial", "flip_bits", "FW_VERSION",
           "MAX_TOKENS"]

FW_VERSION = "2.0.0"
#: Tokens per command line the C firmware splits (firmware/core/lk_dev.c): P, index, 10 values.
MAX_TOKENS = 12

_NUM_RE = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")
_HEX_RE = re.compile(r"^[+-]?0[xX](?=[0-9a-fA-F.]*[0-9a-fA-F])([0-9a-fA-F]*)\.?([0-9a-fA-F]*)"
                     r"[pP][+-]?\d{1,3}$")
_INT_RE = re.compile(r"^[+-]?\d+$")
_NONFINITE = {"nan", "+nan", "-nan", "inf", "+inf", "-inf", "infinity", "+infinity",
              "-infinity"}


class _Err(Exception):
    def __init__(self, code, text):
        self.code, self.text = code, text


def _num(tok: str) -> float:
    """A value token as the C firmware parses it: a hexadecimal float (exact, at most 7 hex
    digits, a float32 exactly), an integer, or a decimal number rounded to float32."""
    if tok.lower() in _NONFINITE:
        raise _Err("RANGE", f"non-finite number {tok}")
    m = _HEX_RE.match(tok)
    if m is not None:
        if len(m.group(1)) + len(m.group(2)) > 7:
            raise _Err("SYNTAX", f"not a number: {tok}")
        try:
            v = float.fromhex(tok)
        except OverflowError:
            raise _Err("SYNTAX", f"not a float32: {tok}") from None
        with np.errstate(over="ignore"):
            exact = math.isfinite(v) and float(np.float32(v)) == v
        if not exact:
            raise _Err("SYNTAX", f"not a float32: {tok}")
        return v
    if not _NUM_RE.match(tok):
        raise _Err("SYNTAX", f"not a number: {tok}")
    with np.errstate(over="ignore"):
        v = float(np.float32(float(tok)))
    if not math.isfinite(v):
        raise _Err("RANGE", f"number out of range: {tok}")
    return v


def _int(tok: str) -> int:
    v = _num(tok)
    if v != int(v):
        raise _Err("SYNTAX", f"not an integer: {tok}")
    return int(v)


class VirtualFirmware:
    """The firmware of firmware/PROTOCOL.md in Python, running a Plant on simulated time.

    ``receive(bytes)`` is what the UART delivers; replies, frames and ``#`` lines accumulate
    in ``out``. ``advance(n)`` runs n control periods (frames only while RUN). At boot the
    firmware holds the controller of its "compiled header" (``header``: a controller;
    default the seed-001 cancellation PI, Kp = 0.3335, Ti = 0.21 s) and prints the banner.
    """

    def __init__(self, plant: Plant, header: ctl.Controller | None = None,
                 target: str = "virtual"):
        self.plant = plant
        self.board: BoardSpec = plant.board
        self.rate = float(self.board.rate_hz)
        self.Ts = 1.0 / self.rate
        self.target = target
        if header is None:
            header = pid_controller(Kp=0.3335, Ti=0.21, Ts=self.Ts, umin=self.board.u_min,
                                    umax=self.board.u_max, aw="clamp")
        self.header = header
        self.out = bytearray()
        self.time = 0.0
        #: ground truth for link tests: a list to record every run in (None: off). Each
        #: START appends ``{"mode", "coef": (type, n, crc) or None, "u_open", "samples"}``;
        #: ``samples`` holds ``(k, r, y, u)`` of every frame sent (k: index since START; the
        #: values as the frame carries them), ``swaps`` the ``(k, crc)`` of each SWAP.
        self.trace: list | None = None
        self.boot()

    # -- power-on -----------------------------------------------------------------------
    def boot(self) -> None:
        """Power-on reset: state IDLE, header controller, banner on the UART."""
        self._inbuf = bytearray()
        self._toolong = False
        self.state = "IDLE"
        self.fault = "NONE"
        self.wd_ms = 1000
        self.shadow = [0.0] * ctl.LK_SHADOW_SIZE
        self._shadow_end = 0
        self._shadow_set: set[int] = set()
        self._staged = None       # (controller, crc, n) committed while RUN, awaiting SWAP
        #: The committed coefficient set (one slot, as in the C firmware): header at boot.
        self.coef: ctl.Controller | None = self.header.copy()
        self.mode = self.header.TYPE
        self.ref = 0.0
        self.u_open = 0.0
        self.seq = 0
        self.steps = 0                 # control periods since power-on
        self._last_cmd = 0
        self.u = self.plant.safe_u     # actuator value applied (after the board clamp)
        self.plant.reset()
        self.y_pin = self.plant.step(self.plant.safe_u, self.Ts)
        self.active: ctl.Controller | None = None
        self._coef_crc = coef_crc(self.header.vector())
        self._coef_n = int(self.header.vector().size)
        self._reply(f"# labkit-fw {FW_VERSION} proto={PROTOCOL_VERSION} boot")

    # -- UART in ------------------------------------------------------------------------
    def receive(self, data: bytes) -> None:
        for b in bytes(data):
            if b == 0x0A:
                line, toolong = bytes(self._inbuf), self._toolong
                self._inbuf.clear()
                self._toolong = False
                if toolong:
                    self._reply("ERR TOOLONG line longer than 96 characters")
                else:
                    self._line(line)
            elif not self._toolong:
                self._inbuf.append(b)
                if len(self._inbuf) > MAX_LINE - 1:
                    self._toolong = True
                    self._inbuf.clear()

    def _reply(self, text: str) -> None:
        self.out += add_checksum(text).encode("ascii") + b"\n"

    def _line(self, raw: bytes) -> None:
        if raw.endswith(b"\r"):
            raw = raw[:-1]
        try:                         # protocol 2: the checksum first, then anything else
            if b"\0" in raw:          # the C firmware's line ends at a NUL: never valid
                raise ChecksumError(_("NUL byte"))
            raw = split_checksum_bytes(raw)
        except ChecksumError:
            if raw != b"VER?":       # a bare VER? is answered (read-only identification)
                self._reply("ERR CRC bad or missing checksum (TEXT*HH, HH = CRC-8 of TEXT)")
                return
        if any(b < 0x20 or b > 0x7E for b in raw):
            self._reply("ERR SYNTAX non-printable byte")
            return
        toks = raw.decode("ascii").split()
        if not toks:
            self._reply("ERR SYNTAX empty line")
            return
        if len(toks) > MAX_TOKENS:
            self._reply("ERR SYNTAX too many arguments")
            return
        word, args = toks[0], toks[1:]
        handler = self._COMMANDS.get(word)
        if handler is None:
            self._reply(f"ERR UNKNOWN {word[:24]}")
            return
        try:
            reply = handler(self, args)
        except _Err as e:
            self._reply(f"ERR {e.code} {e.text}"[:MAX_LINE - 1])
            return
        self._last_cmd = self.steps                      # a valid command feeds the watchdog
        self._reply(reply)

    @staticmethod
    def _nargs(args, n, usage):
        if len(args) != n:
            raise _Err("SYNTAX", f"usage: {usage}")

    def _c_ver(self, args):
        self._nargs(args, 0, "VER?")
        b = self.board
        return (f"OK VER fw={FW_VERSION} proto={PROTOCOL_VERSION} target={self.target} "
                f"rate={self.rate:g} adc={b.adc_bits},{b.adc_min:g},{b.adc_max:g} "
                f"pwm={b.pwm_bits},{b.u_min:g},{b.u_max:g} baud={getattr(self, 'baud', BAUD)}")

    def _c_status(self, args):
        self._nargs(args, 0, "STATUS?")
        coef = (f"{self.coef.TYPE} n={self._coef_n} crc={self._coef_crc:04X}"
                if self.coef is not None else "NONE")
        return (f"OK STATUS state={self.state} mode={self.mode} fault={self.fault} "
                f"wd={self.wd_ms} seq={self.seq % SEQ_MOD} ovr=0 coef={coef}")

    def _c_ping(self, args):
        self._nargs(args, 0, "PING")
        return "OK PING"

    def _c_mode(self, args):
        self._nargs(args, 1, "MODE OPEN|PID|SOS|RST|SS")
        if args[0] not in MODES:
            raise _Err("SYNTAX", "usage: MODE OPEN|PID|SOS|RST|SS")
        if self.state != "IDLE":
            raise _Err("STATE", f"MODE only in IDLE (state {self.state})")
        self.mode = args[0]
        return f"OK MODE {self.mode}"

    def _c_p(self, args):
        if len(args) < 2:
            raise _Err("SYNTAX", "usage: P i v1 v2 ...")
        i = _int(args[0])
        vals = [_num(a) for a in args[1:]]
        if i < 0 or i + len(vals) > len(self.shadow):
            raise _Err("RANGE", f"index {i}+{len(vals)} beyond the {len(self.shadow)} slots")
        self.shadow[i:i + len(vals)] = vals
        self._shadow_end = max(self._shadow_end, i + len(vals))
        self._shadow_set.update(range(i, i + len(vals)))
        return f"OK P {i} {len(vals)}"

    def _c_commit(self, args):
        self._nargs(args, 1, "COMMIT PID|SOS|RST|SS")
        ctype = args[0]
        if ctype not in ctl.CLASSES:
            raise _Err("SYNTAX", "usage: COMMIT PID|SOS|RST|SS")
        if self.state == "RUN" and ctype != self.mode:
            raise _Err("STATE", "COMMIT of another type while RUN")
        written, self._shadow_end = self._shadow_end, 0
        complete = self._shadow_set >= set(range(written))
        self._shadow_set = set()
        if not complete:          # a slot below the extent was not written: stale values
            raise _Err("BADCOEF", "values missing")
        try:
            with speaking("en"):      # the reply is protocol text: English, as the C firmware's
                need = ctl.vector_size(ctype, self.shadow[:max(written, 3)])
                if written != need:
                    raise ctl.CoefficientError(
                        f"wrong size: {written} values, {ctype} needs {need}")
                c = ctl.from_vector(ctype, self.shadow[:need])
        except ctl.CoefficientError as exc:
            raise _Err("BADCOEF", str(exc)[:70]) from None
        crc = coef_crc(self.shadow[:need])
        if self.state == "RUN":
            # a run-time update is staged: SWAP crc (after the host checked the echo) uses it
            self._staged = (c, crc, need)
        else:
            self.coef, self._coef_crc, self._coef_n = c, crc, need
            self._staged = None
        return f"OK COMMIT {ctype} n={need} crc={crc:04X}"

    def _c_swap(self, args):
        self._nargs(args, 1, "SWAP XXXX (the COMMIT echo's crc)")
        if not re.fullmatch(r"[0-9A-F]{4}", args[0]):
            raise _Err("SYNTAX", "usage: SWAP XXXX (the COMMIT echo's crc)")
        crc = int(args[0], 16)
        if self._staged is not None and self._staged[1] == crc:
            c, self._coef_crc, self._coef_n = self._staged
            self.coef, self._staged = c, None
            self.active = c.copy()                       # swapped in between two samples
            if self.trace and self.state == "RUN":
                self.trace[-1]["swaps"].append((self.seq, crc))
        elif not (self.coef is not None and self._coef_crc == crc):
            raise _Err("STATE", "no staged update with that crc: COMMIT while RUN first")
        return f"OK SWAP {crc:04X}"

    def _c_abort(self, args):
        self._nargs(args, 0, "ABORT")
        self._shadow_end = 0                      # a partial upload is forgotten
        self._shadow_set = set()
        return "OK ABORT"

    def _c_ref(self, args):
        self._nargs(args, 1, "REF v")
        self.ref = _num(args[0])
        return "OK REF"

    def _c_u(self, args):
        self._nargs(args, 1, "U v")
        v = _num(args[0])
        self.u_open = min(max(v, self.board.u_min), self.board.u_max)
        return "OK U"

    def _c_wd(self, args):
        self._nargs(args, 1, "WD ms")
        ms = _int(args[0])
        if not 50 <= ms <= 60000:
            raise _Err("RANGE", f"watchdog {ms} ms not in 50..60000")
        self.wd_ms = ms
        return f"OK WD {ms}"

    def _c_start(self, args):
        self._nargs(args, 0, "START")
        if self.state == "SAFE":
            raise _Err("STATE", "in SAFE: CLEAR the fault first")
        if self.state == "RUN":
            raise _Err("STATE", "already running")
        if self.mode != "OPEN":
            if self.coef is None or self.coef.TYPE != self.mode:
                raise _Err("STATE", f"no {self.mode} coefficients: P + COMMIT first")
            self.active = self.coef.copy()
        self.state = "RUN"
        self.seq = 0
        self._staged = None
        if self.trace is not None:
            coef = (None if self.mode == "OPEN" else
                    (self.active.TYPE, self._coef_n, self._coef_crc))
            self.trace.append({"mode": self.mode, "coef": coef, "u_open": self.u_open,
                               "samples": [], "swaps": []})
        return "OK START"

    def _c_stop(self, args):
        self._nargs(args, 0, "STOP")
        if self.state == "RUN":
            self.state = "IDLE"
        self._staged = None                       # an update never swapped in is dropped
        self.u = self.plant.safe_u
        self.u_open = 0.0
        return "OK STOP"

    def _c_clear(self, args):
        self._nargs(args, 0, "CLEAR")
        if self.state == "SAFE":
            self.state = "IDLE"
        self.fault = "NONE"
        return "OK CLEAR"

    def _c_selftest(self, args):
        self._nargs(args, 0, "SELFTEST")
        self._staged = None                       # (the C firmware stages it in that slot)
        r, y, u = golden_vectors(self.header, self.board)
        got = ctl.run(self.header.copy(), r, y)
        bad = np.flatnonzero(got != u)
        if bad.size:
            raise _Err("SELFTEST", f"fail k={int(bad[0])}")
        return f"OK SELFTEST pass n={u.size}"

    _COMMANDS = {"VER?": _c_ver, "STATUS?": _c_status, "PING": _c_ping, "MODE": _c_mode,
                 "P": _c_p, "COMMIT": _c_commit, "REF": _c_ref, "U": _c_u, "WD": _c_wd,
                 "START": _c_start, "STOP": _c_stop, "CLEAR": _c_clear,
                 "SELFTEST": _c_selftest, "SWAP": _c_swap, "ABORT": _c_abort}

    # -- control periods ----------------------------------------------------------------
    def _trip(self, fault: str) -> None:
        self.state = "SAFE"
        self.fault = fault
        self.u = self.plant.safe_u
        self._reply(f"# FAULT {fault}")

    def advance(self, n: int = 1) -> None:
        """Run ``n`` control periods (ISR ticks)."""
        with np.errstate(all="ignore"):           # overflow to Inf is the guard's business
            self._advance(int(n))

    def _advance(self, n: int) -> None:
        board, plant, Ts = self.board, self.plant, self.Ts
        wd_steps = self.wd_ms * self.rate / 1000.0
        for _ in range(n):
            if self.state == "RUN" and self.steps - self._last_cmd >= wd_steps:
                self._trip("WATCHDOG")
            if self.state == "RUN":
                y = float(measure(self.y_pin, board))          # labkit.loop: the ADC
                if self.mode == "OPEN":
                    u = self.u_open
                else:
                    c = self.active
                    u = float(c.step(self.ref, y))
                    if c.fault:
                        self._trip("NAN")
                        u = plant.safe_u
                u = min(max(u, board.u_min), board.u_max)
                if self.state == "RUN":
                    frame = encode_frame(self.seq % SEQ_MOD, self.ref, y, u)
                    self.out += frame
                    if self.trace:
                        f = decode_frame(frame)
                        self.trace[-1]["samples"].append((self.seq, f.r, f.y, f.u))
                    self.seq += 1
                self.u = u
            else:
                self.u = plant.safe_u
            _, self.y_pin = actuate(plant, self.u, Ts, board)  # PWM, plant over Ts
            self.steps += 1
            self.time += Ts


class VirtualSerial:
    """A pyserial-like port wired to a VirtualFirmware (what ``Device`` reads and writes).

    ``read(size)`` returns what the firmware has sent; when that is empty it runs the
    firmware: while RUN, just enough control periods for ``size`` bytes; otherwise ``timeout``
    seconds of simulated time (a read that times out, as on a real port).
    """

    def __init__(self, firmware: VirtualFirmware, timeout: float = 0.05):
        self.firmware = firmware
        self.timeout = timeout
        self.port = "virtual"
        self.is_open = True

    def write(self, data: bytes) -> int:
        if not self.is_open:
            raise OSError(_("virtual port is closed"))
        self.firmware.receive(data)
        return len(data)

    def flush(self) -> None:
        pass

    @property
    def in_waiting(self) -> int:
        return len(self.firmware.out)

    def read(self, size: int = 1) -> bytes:
        fw = self.firmware
        if len(fw.out) < size:
            if fw.state == "RUN":
                fw.advance(max(1, -(-(size - len(fw.out)) // FRAME_LEN)))
            elif not fw.out:
                fw.advance(max(1, round(self.timeout * fw.rate)))
        data = bytes(fw.out[:size])
        del fw.out[:size]
        return data

    def reset_input_buffer(self) -> None:
        self.firmware.out.clear()

    def clock(self) -> float:
        return self.firmware.time

    def close(self) -> None:
        self.is_open = False


def flip_bits(rng: np.random.Generator, data: bytes, ber: float) -> bytes:
    """``data`` with each bit flipped independently with probability ``ber`` (a bit error
    rate), drawn from ``rng``."""
    nbits = 8 * len(data)
    if not nbits or ber <= 0:
        return data
    hits = np.flatnonzero(rng.random(nbits) < ber)
    if not hits.size:
        return data
    b = bytearray(data)
    for bit in hits:
        b[bit // 8] ^= 1 << (bit % 8)
    return bytes(b)


class NoisySerial(VirtualSerial):
    """The virtual port with faults on the wire, for link tests and the link probe.

    ``on_write(data)`` may change what the host sends; ``on_line(line)`` what a reply or
    ``#`` line (its ``\n`` included) becomes, None: lost; ``on_frame(frame)`` what a frame
    becomes (bytes, possibly more or fewer than 10; None: lost); ``drop`` is a set of frame
    seqs never delivered; ``after_frame(seq)`` runs after each frame the firmware sent (so
    a test can trip a fault at a known index). The firmware's own stream is clean, so it is
    split into frames and lines exactly before the faults are applied. ``writes`` holds
    everything the host wrote, as written.
    """

    def __init__(self, firmware: VirtualFirmware, on_write=None, on_line=None, drop=(),
                 after_frame=None, on_frame=None, timeout: float = 0.05):
        super().__init__(firmware, timeout=timeout)
        self.on_write, self.on_line, self.on_frame = on_write, on_line, on_frame
        self.drop = set(drop)
        self.after_frame = after_frame
        self.pending = bytearray()
        self.writes: list[bytes] = []

    def write(self, data: bytes) -> int:
        self.writes.append(bytes(data))
        if self.on_write is not None:
            data = self.on_write(bytes(data))
        return super().write(data)

    def read(self, size: int = 1) -> bytes:
        self.pending += super().read(size)
        out, buf, i = bytearray(), self.pending, 0
        while i < len(buf):
            if buf[i] == SYNC:
                if len(buf) - i < FRAME_LEN:
                    break
                frame = bytes(buf[i:i + FRAME_LEN])
                i += FRAME_LEN
                seq = decode_frame(frame).seq
                if seq not in self.drop:
                    if self.on_frame is not None:
                        frame = self.on_frame(frame)
                    if frame:
                        out += frame
                if self.after_frame is not None:
                    self.after_frame(seq)
                continue
            j = buf.find(b"\n", i)
            if j < 0:
                break
            line = bytes(buf[i:j + 1])
            i = j + 1
            if self.on_line is not None:
                line = self.on_line(line)
            if line:
                out += line
        del buf[:i]
        return bytes(out)
