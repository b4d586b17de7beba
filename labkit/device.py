"""Talk to the lab firmware, or to a virtual bench behind the same protocol.

>>> import labkit.device
>>> with labkit.device.connect() as dev:              # no port: the virtual device
...     dev.upload(pi)                                 # P chunks + COMMIT + MODE
...     cap = dev.step(0.0, 2.0, t_step=0.1, duration=1.0)   # doctest: +SKIP

``connect(port=None)`` returns a :class:`Device` wired to a :class:`VirtualFirmware`: a
pure-Python implementation of the firmware of firmware/PROTOCOL.md (command handler, watchdog
on simulated time, frames, the controllers of :mod:`labkit.controllers`) driving a
:class:`labkit.virtual.base.Plant` through its board's converters. Simulated time advances
as the host reads, faster than real time. ``connect(port="auto")`` finds a board on USB
(Arduino Uno 2341:0043 / 2341:0001, CH340 1A86:7523, FTDI 0403:6001 of the F28335
controlCARD); ``connect(port="/dev/ttyACM0")`` opens that port with pyserial at 115200 baud,
exclusively (a second client gets :class:`DevicePortBusyError` naming the holder and sends
nothing).

Either way the host checks the protocol version first (protocol 2: every line carries a
checksum), appends every received sample to its log file as it arrives (``log=``), and
commands ``STOP`` (actuator to the safe value) on close, on error and at interpreter exit.
A corrupted or lost reply is resent within a bounded, logged retry policy (``RETRIES``,
``Device.link_log``); an upload is verified against the board's echo (the CRC-16 of the
float32 vector it committed) and again before ``START``; a controller whose ``Ts`` is not
the board's period is refused before anything is sent (firmware/PROTOCOL.md section 4).
"""

from __future__ import annotations

import collections
import logging
import math
import re
import time
import weakref
from pathlib import Path

import numpy as np

from labkit import LabkitError
from labkit import controllers as ctl
from labkit.boards import BoardSpec
from labkit.io.capture import Capture
from labkit.io.paths import PROJECT_ROOT
from labkit.port import (
    KNOWN_USB_IDS,
    DeviceNotFoundError,
    DevicePortBusyError,
    SerialPort,
    find_port,
    open_exclusive,
    port_holders,
)
from labkit.protocol import (
    BAUDS,
    FRAME_LEN,
    DeviceError,
    ProtocolError,
    StreamParser,
    check_version,
    chunk_params,
    coef_crc,
    format_command,
    parse_kv,
    parse_reply,
    split_checksum,
)
from labkit.virtual.base import Plant
from labkit.virtual.firmware import FW_VERSION, MAX_TOKENS, VirtualFirmware, VirtualSerial
from labkit.virtual.lti import default_plant
from labkit.i18n import _

__all__ = ["connect", "Device", "VirtualFirmware", "VirtualSerial", "find_port", "DeviceError",
           "DeviceTimeoutError", "DeviceNotFoundError", "DeviceResetError", "DeviceFaultError",
           "DevicePortBusyError", "DevicePeriodError", "LinkError", "KNOWN_USB_IDS",
           "FW_VERSION", "MAX_TOKENS", "open_exclusive", "port_holders"]

#: Resends of a command whose reply was corrupted, lost, or ``ERR CRC`` (the board saw a
#: corrupted line and did not act on it): at most this many, each logged.
RETRIES = 3
#: Commands that may be sent twice with the effect of once (the others, COMMIT and START,
#: are verified with STATUS? before any resend).
IDEMPOTENT = {"VER?", "STATUS?", "PING", "MODE", "P", "REF", "U", "WD", "STOP", "CLEAR",
              "SELFTEST", "ABORT", "SWAP"}
log = logging.getLogger("labkit.device")


class DeviceTimeoutError(LabkitError):
    """The device did not answer, or stopped streaming, within the timeout."""


class LinkError(LabkitError):
    """The link kept corrupting a command or its reply beyond the retry limit, or the board
    holds other coefficients than the host sent (the COMMIT echo disagrees)."""


class DevicePeriodError(LabkitError, ValueError):
    """A controller designed for another sampling period than the board runs."""


class _ReplyLost(Exception):
    """Internal: the reply to a command was corrupted or did not come (outcome unknown);
    ``timed_out``: nothing came at all."""

    def __init__(self, message: str, timed_out: bool = False):
        super().__init__(message)
        self.timed_out = timed_out


class DeviceResetError(LabkitError):
    """The device printed its boot banner mid-session: it was reset (power, USB, crash)."""


class DeviceFaultError(LabkitError):
    """The device tripped a fault (``# FAULT WATCHDOG`` / ``# FAULT NAN``) while streaming.

    ``fault`` is the fault name; ``capture`` holds the samples received before it.
    """

    def __init__(self, fault: str, capture=None, detail: str = "",
                 hint: str = _("send CLEAR, i.e. dev.clear(), to continue")):
        self.fault = fault
        self.capture = capture
        super().__init__(_(
                "device fault {fault}{detail_if_detail_else}; the output went to its safe value "
                "({hint})").format(
                fault=fault, detail_if_detail_else=': ' + detail if detail else '', hint=hint))


def _plant_for(bench) -> Plant:
    if bench is None:

        return default_plant()
    if isinstance(bench, Plant):
        return bench
    table = {"thermal": ("labkit.virtual.thermal", "ThermalPlant"),
             "motor": ("labkit.virtual.motor", "MotorPlant"),
             "circuit": ("labkit.virtual.circuit", "CircuitPlant")}
    if bench not in table:
        raise LabkitError(_(
                "bench={bench!r}: choose 'thermal', 'motor', 'circuit', a Plant instance, or None "
                "for the default first-order motor model").format(bench=bench))
    import importlib

    modname, cls = table[bench]
    try:
        return getattr(importlib.import_module(modname), cls)()
    except (ImportError, AttributeError) as exc:
        raise LabkitError(_(
                "bench {bench!r} is not available: {exc}").format(bench=bench, exc=exc)) from None


# ========================================================================== device ==
_STOP_LINE = format_command("STOP")


def _emergency_stop(transport) -> None:
    """Finaliser (garbage collection or interpreter exit): actuator to safe, port closed."""
    try:
        transport.write(_STOP_LINE)
        transport.flush()
    except Exception:
        pass
    try:
        transport.close()
    except Exception:
        pass


class Device:
    """A connection to the firmware (real or virtual). Use :func:`connect` to make one.

    Attributes after the handshake: ``info`` (the ``VER?`` fields), ``rate`` [Hz], ``Ts`` [s],
    ``board`` (a BoardSpec from the reported converters), ``log_path``, ``parser`` (frame
    counters), ``firmware`` (the VirtualFirmware, or None on a real port).
    """

    def __init__(self, transport, *, log=None, timeout: float = 2.0, firmware=None,
                 boot_wait: float = 0.0, clear_fault: bool = False):
        self._t = transport
        self.port = getattr(transport, "port", "?")
        self.firmware = firmware
        self.timeout = float(timeout)
        self.parser = StreamParser()
        #: (checksum ok, text) of every reply line received and not yet consumed
        self._replies: collections.deque[tuple[bool, str]] = collections.deque()
        #: one line per resend, e.g. "P 0 ...: reply corrupted (attempt 2 of 4)"
        self.link_log: list[str] = []
        self._committed: tuple[str, int, int] | None = None
        #: the mode this session selected (upload, set_mode): START runs nothing else
        self._mode: str | None = None
        #: while the loop runs: the watchdog time [s] every reply wait must fit in
        self._running_wd: float | None = None
        self._next_k = 0                  # index since START of the next sample read()
        self.messages: list[str] = []
        self._session = False
        self._closed = False
        self._rec: list | None = None
        self._fault: str | None = None
        self._run_no = 0
        self._counts0 = (0, 0, 0, 0, 0, 0)
        self._log_t0 = 0.0
        self._log_t_next = 0.0
        self.log_path: Path | None = None
        self._log = None
        self.info: dict = {}
        self._finalizer = weakref.finalize(self, _emergency_stop, transport)
        try:
            self._handshake(boot_wait, clear_fault)
            if log is not None:
                from labkit.io.capture import LogWriter

                self.log_path = Path(log)
                try:
                    self._log = LogWriter(self.log_path, ["r", "y", "u", "seq", "run"],
                                          units={"r": "V", "y": "V", "u": "V"},
                                          meta={"port": self.port, "rate_hz": self.rate,
                                                "firmware": self.info})
                except OSError as exc:
                    raise LabkitError(
                        _(
                                "cannot create the log file {log_path}: {exc_strerror_or_exc}; "
                                "give another path (log='run.csv') or log=False").format(
                                log_path=self.log_path, exc_strerror_or_exc=exc.strerror or exc)) from None
        except BaseException:
            self._finalizer()
            raise

    # -- plumbing -------------------------------------------------------------------------
    def _handshake(self, boot_wait: float, clear_fault: bool = False) -> None:
        try:
            self._t.reset_input_buffer()          # whatever a former session left behind
        except OSError:
            pass
        clock = self._t.clock
        end = clock() + boot_wait
        next_ping = clock() + 0.1
        heard = False
        while clock() < end:
            # An Uno resets when the port opens and prints its banner after the bootloader
            # (~1.6 s); a board that does not reset (F28335, a simulator) answers a PING.
            self._pump()
            if any(m.startswith("# labkit-fw") for m in self.messages) or \
                    any(r[1].split()[:2] == ["OK", "PING"] for r in self._replies):
                heard = True
                break
            if clock() >= next_ping:
                self._send(format_command("PING"))
                next_ping = clock() + 0.25
        if not heard and boot_wait > 0 and hasattr(self._t, "baudrate"):
            self._probe_baud()
        self._replies.clear()
        try:
            rep = self.command("VER?", _skip_stale=True)
        except DeviceTimeoutError as exc:
            raise DeviceTimeoutError(
                _(
                        "{exc}. Is the labkit firmware flashed on {port} (see "
                        "firmware/arduino/README.md), and is nothing else (Arduino IDE serial "
                        "monitor) using the port?").format(exc=exc, port=self.port)) from None
        except LinkError:
            self._identify_old_firmware()
            raise
        check_version(rep.fields, where=_("the device on {port}").format(port=self.port))
        self.info = dict(rep.fields)
        try:
            self.rate = float(self.info["rate"])
            adc = [float(x) for x in self.info["adc"].split(",")]
            pwm = [float(x) for x in self.info["pwm"].split(",")]
            self.board = BoardSpec(self.info.get("target", "?"), int(adc[0]), adc[1], adc[2],
                                   int(pwm[0]), pwm[1], pwm[2], self.rate)
        except (KeyError, ValueError, IndexError) as exc:
            raise ProtocolError(_(
                    "malformed VER? reply {rep_line!r} from {port}: {exc}").format(
                    rep_line=rep.line, port=self.port, exc=exc)) from None
        self.Ts = 1.0 / self.rate
        baud = getattr(self._t, "baudrate", None)
        if baud is not None and self.info.get("baud") not in (None, str(baud)):
            # only a link that ignores the rate (a pty of the simavr harness, USB CDC) talks
            # at another one than the UART's: noted, not an error
            self.link_log.append(_(
                    "baud rate: the device states baud={info_baud}, the port is set to {baud} (a "
                    "link that ignores the rate)").format(info_baud=self.info['baud'], baud=baud))
        self.command("STOP", _skip_stale=True)    # a known state whatever ran before
        self._session = True
        st = self.status()                        # a fault left by an earlier session
        if st.get("state") == "SAFE":
            fault = st.get("fault", "?")
            if not clear_fault:
                raise DeviceFaultError(
                    fault, detail=_(
                            "the board on {port} is in SAFE, a fault pending from an earlier "
                            "session (its host stopped feeding the watchdog, or the loop went "
                            "non-finite)").format(port=self.port), hint=_("connect(..., clear_fault=True) clears it"))
            self.command("CLEAR")
            msg = _(
                    "handshake: cleared the pending fault {fault} (clear_fault=True)").format(
                    fault=fault)
            self.link_log.append(msg)
            log.warning("%s: %s", self.port, msg)

    def _probe_baud(self) -> None:
        """Silence at the configured rate: try the other rates the firmware is built for
        (``protocol.BAUDS``, board.h LK_BAUD), a PING at each; keep the first that answers
        (else leave the configured one: the VER? that follows then fails clearly)."""
        first = self._t.baudrate
        clock = self._t.clock
        for rate in [b for b in BAUDS if b != first] + [first]:
            self._t.baudrate = rate
            try:
                self._t.reset_input_buffer()
            except OSError:
                pass
            self._replies.clear()
            self._send(b"\n" + format_command("PING"))  # "\n": end any garbage line first
            deadline = clock() + 0.3
            while clock() < deadline:
                self._pump()
                if any(r[0] and r[1].split()[:2] == ["OK", "PING"] for r in self._replies):
                    self.link_log.append(_(
                            "baud rate: the device answers at {rate} baud (silent at {first})").format(
                            rate=rate, first=first))
                    return

    def _identify_old_firmware(self) -> None:
        """No VER? reply with a valid checksum: a bare ``VER?`` (answered by every firmware
        version) tells an older protocol from a bad link."""
        self._replies.clear()
        self._send(b"VER?\n")
        clock = self._t.clock
        deadline = clock() + self.timeout
        while clock() < deadline and not self._replies:
            self._pump()
        for _ok, text in self._replies:
            fields = parse_kv(text.split("*")[0].split())
            if text.startswith("OK VER") and fields.get("proto") not in (None, "2"):
                check_version(fields, where=_("the device on {port}").format(port=self.port))
    def _send(self, line: bytes) -> None:
        try:
            self._t.write(line)
        except OSError as exc:                    # serial.SerialException is an OSError
            raise DeviceNotFoundError(_(
                    "cannot write to {port}: {exc}").format(port=self.port, exc=exc)) from None

    def _pump(self, size: int | None = None) -> int:
        """Read once, dispatch the events; return the number of frames received."""
        want = size if size is not None else max(self._t.in_waiting, 1)
        try:
            data = self._t.read(want)
        except OSError as exc:
            raise DeviceNotFoundError(_(
                    "cannot read from {port}: {exc}").format(port=self.port, exc=exc)) from None
        if not data:
            return 0
        rows = []
        nframes = 0
        reset_line = None
        for kind, item in self.parser.feed(data):
            if kind == "frame":
                nframes += 1
                self._on_frame(item, rows)
            elif kind == "line":
                if item.startswith("#"):
                    self.messages.append(item)
                    if item.startswith("# FAULT"):
                        self._fault = item.split()[2] if len(item.split()) > 2 else "?"
                else:
                    self._replies.append((True, item))
            elif kind in ("badline", "garbage") and item:
                if item.startswith("#"):
                    self.messages.append(item)    # a spoilt unsolicited line: the banner
                    if self._session and self._running_wd is not None:
                        self._fault = self._fault or "?"   # is caught above; so a fault
                                                           # (its name: STATUS?)
                else:
                    self._replies.append((False, item))   # a reply corrupted in transit
            elif kind == "banner":
                self.messages.append(item)
                if self._session:
                    reset_line = item
                    break
        if rows and self._log is not None:
            self._log.append_rows(rows)
        if reset_line is not None:
            n = self._log.rows if self._log is not None else 0
            raise DeviceResetError(
                _(
                        "the device on {port} was reset mid-session ({reset_line!r}); its "
                        "controller and settings are back to the firmware defaults. ").format(
                        port=self.port, reset_line=reset_line)
                + (_(
                        "The log {log_path} holds the {n} samples received before the reset.").format(
                        log_path=self.log_path, n=n)
                   if self._log is not None else _("Reconnect to continue.")))
        return nframes

    def _on_frame(self, f, rows) -> None:
        if not self._session:                     # a stream left running by a former session
            return
        rel = f.k                                 # the frame's own index since START
        if self._rec is not None:
            self._rec.append((rel, f.r, f.y, f.u))
        t = self._log_t0 + rel * self.Ts
        self._log_t_next = t + self.Ts
        rows.append((t, f.r, f.y, f.u, f.seq, self._run_no))

    def command(self, word: str, *args, _skip_stale: bool = False,
                _timeout: float | None = None) -> "Reply":  # noqa: F821
        """Send one command line (with its checksum) and wait for its reply (frames arriving
        meanwhile are recorded and logged). ``ERR`` raises :class:`DeviceError` with its
        ``code``.

        Retry policy (PROTOCOL.md section 5): ``ERR CRC`` (the board saw a corrupted line
        and did nothing) is always resent; a corrupted or missing reply is resent when the
        command is idempotent (all but COMMIT and START, which callers verify with STATUS?);
        at most RETRIES resends, each logged (``link_log`` and the ``labkit.device``
        logger); then :class:`LinkError` (or DeviceTimeoutError when nothing came back)."""
        word = str(word)
        try:
            return self._command(word, args, _skip_stale, resend=word in IDEMPOTENT,
                                 timeout=_timeout)
        except _ReplyLost as exc:
            raise LinkError(_(
                    "the reply to {word!r} from {port} was corrupted in transit ({exc}); the "
                    "command may have been acted on").format(word=word, port=self.port, exc=exc)) from None

    def _command(self, word: str, args, skip_stale: bool = False, resend: bool = True,
                 timeout: float | None = None):
        line = format_command(word, *args)
        text = split_checksum(line.decode().rstrip("\n"))
        want = text.split()[0].rstrip("?")
        if timeout is None and self._running_wd is not None:
            timeout = self.reply_timeout()
        attempts = RETRIES + 1
        timeouts = 0
        for attempt in range(1, attempts + 1):
            self._drain_stale()
            self._send(line)
            try:
                rep = self._await_reply(text, want, skip_stale, timeout)
            except _ReplyLost as exc:
                why = str(exc)
                lost = exc.timed_out
                timeouts += lost
                if lost:
                    # the line may sit unterminated in the board's buffer (a flipped '\n'):
                    # end it, so that a resend is never appended to it
                    self._end_stuck_line(timeout)
                if not resend:
                    raise
            except DeviceError as exc:
                if exc.code not in ("CRC", "TOOLONG"):
                    raise
                # TOOLONG for a line within the limit: it ran into a damaged one
                why = (_(
                        "the board saw a corrupted line (ERR {exc_code}) and did not act on it").format(
                        exc_code=exc.code))
            else:
                return rep
            if attempt == attempts:
                if timeouts == attempts:
                    raise DeviceTimeoutError(_(
                            "no reply to {text!r} within {timeout:g} s from {port} ({attempts} "
                            "attempts)").format(
                            text=text, timeout=self.timeout, port=self.port, attempts=attempts))
                raise LinkError(_(
                        "{text!r} to {port}: {why}, {attempts} times; the link is too noisy "
                        "(check the cable, the baud rate, the ground)").format(
                        text=text, port=self.port, why=why, attempts=attempts))
            msg = _("{text}: {why}; resent (attempt {n} of {attempts})").format(
                text=text[:40], why=why, n=attempt + 1, attempts=attempts)
            self.link_log.append(msg)
            log.warning("%s: %s", self.port, msg)
        raise AssertionError(_("unreachable"))

    def reply_timeout(self) -> float:
        """How long a reply is awaited [s]: ``timeout``, and while the loop runs an eighth of
        the watchdog time, so that every resend fits before the watchdog expires."""
        if self._running_wd is None:
            return self.timeout
        return min(self.timeout, max(0.05, self._running_wd / 8.0))

    def _end_stuck_line(self, timeout: float | None) -> None:
        """Send a lone ``\\n`` (the board answers ``ERR CRC`` to what it ends) and consume
        that answer, so the next line starts afresh."""
        self._send(b"\n")
        clock = self._t.clock
        deadline = clock() + (self.timeout if timeout is None else timeout)
        while clock() < deadline:
            if self._replies:
                ok, reply = self._replies[0]
                if not ok or reply.split()[:2] == ["ERR", "CRC"]:
                    self._replies.popleft()
                    return
                self._replies.popleft()           # a late reply to the stuck line itself
                continue
            self._pump()

    def _drain_stale(self) -> None:
        """Before a (re)send: read what already arrived and forget unanswered replies."""
        try:
            waiting = self._t.in_waiting
        except OSError:
            waiting = 0
        if waiting:
            self._pump(waiting)
        self._replies.clear()

    def _await_reply(self, text: str, want: str, skip_stale: bool,
                     timeout: float | None = None):
        clock = self._t.clock
        timeout = self.timeout if timeout is None else timeout
        deadline = clock() + timeout
        while True:
            while not self._replies:
                if clock() > deadline:
                    raise _ReplyLost(_("no reply within {timeout:g} s").format(timeout=timeout),
                                     timed_out=True)
                self._pump()
            ok, reply = self._replies.popleft()
            if not ok:
                raise _ReplyLost(_(
                        "reply {reply_40!r} fails its checksum").format(reply_40=reply[:40]))
            toks = reply.split()
            if skip_stale and toks[:2] != ["OK", want] and toks[:2] != ["ERR", "CRC"]:
                continue                          # the answer to an earlier line (handshake)
            if len(toks) >= 2 and toks[0] == "OK" and toks[1] != want:
                log.info(_("%s: skipped the late reply %r while waiting for %r"), self.port,
                         reply[:40], text[:40])
                continue                          # a late answer to an earlier command
            rep = parse_reply(reply, command=text)
            if want == "P" and rep.tokens[:2] != text.split()[1:2] + [str(len(text.split()) - 2)]:
                raise _ReplyLost(_(
                        "reply {reply!r} does not answer {text_30!r}").format(
                        reply=reply, text_30=text[:30]))
            return rep

    # -- simple commands ------------------------------------------------------------------
    def version(self) -> dict:
        """Fields of ``VER?``: fw, proto, target, rate, adc, pwm."""
        return dict(self.command("VER?").fields)

    def status(self) -> dict:
        """Fields of ``STATUS?``: state, mode, fault, wd, seq, ovr."""
        return dict(self.command("STATUS?").fields)

    def ping(self) -> None:
        self.command("PING")

    def set_mode(self, mode: str) -> None:
        self.command("MODE", mode)
        self._mode = str(mode)

    def set_watchdog(self, ms: int) -> None:
        self.command("WD", str(int(ms)))

    def set_reference(self, r: float) -> None:
        self.command("REF", r)

    def set_output(self, u: float) -> None:
        """Open loop: actuator value [V] (selects MODE OPEN when idle)."""
        if self.status()["mode"] != "OPEN":
            self.set_mode("OPEN")
        self._mode = "OPEN"
        self.command("U", u)

    def clear(self) -> None:
        self.command("CLEAR")

    def selftest(self) -> str:
        """Run ``SELFTEST`` (golden vector of the compiled header); returns the reply."""
        return self.command("SELFTEST").line     # ERR SELFTEST fail k=... raises DeviceError

    def upload(self, controller: ctl.Controller, select: bool = True) -> None:
        """Upload a controller: ``ABORT`` (a partial upload of an earlier session is
        forgotten), ``P`` chunks of its vector, ``COMMIT type`` and, with ``select``, ``MODE
        type``: afterwards the board is IDLE with this controller selected, or, while the loop
        runs the same type, the running controller is replaced between two samples (``SWAP``,
        sent only once the echo matched).

        Refused before anything is sent when the controller's ``Ts`` is not the board's
        period (:class:`DevicePeriodError`, naming both), and when the board is in SAFE
        (:class:`DeviceFaultError`: ``dev.clear()`` first). The board's echo (``OK COMMIT type
        n=.. crc=..``: the CRC-16 of the float32 vector it committed) must match what was
        sent, else the upload is repeated (bounded) and then :class:`LinkError`. Refused
        coefficients raise :class:`DeviceError` with code BADCOEF."""
        self.check_period(controller)
        vec = controller.vector()
        if vec.size > ctl.LK_SHADOW_SIZE:
            raise ctl.CoefficientError(_(
                    "{controller_TYPE} vector has {vec_size} values; the firmware buffer holds "
                    "{ctl_LK_SHADOW_SIZE}").format(
                    controller_TYPE=controller.TYPE, vec_size=vec.size, ctl_LK_SHADOW_SIZE=ctl.LK_SHADOW_SIZE))
        ctype = controller.TYPE
        st = self.status()
        if st.get("state") == "SAFE":
            raise DeviceFaultError(st.get("fault", "?"), detail=_(
                    "the board on {port} is in SAFE; {ctype} not uploaded").format(
                    port=self.port, ctype=ctype),
                                   hint=_("dev.clear() first, then upload again"))
        running = st.get("state") == "RUN"
        if running and st.get("mode") != ctype:
            raise LabkitError(_(
                    "the loop on {port} runs {st_get_mode}: a {ctype} cannot replace it while it "
                    "runs; dev.stop() first").format(
                    port=self.port, st_get_mode=st.get('mode'), ctype=ctype))
        want = (ctype, int(vec.size), coef_crc(vec))
        for attempt in range(1, RETRIES + 2):
            self.command("ABORT")
            for line in chunk_params(vec):
                toks = split_checksum(line.decode().rstrip("\n")).split()
                self.command(*toks)
            try:
                rep = self._command("COMMIT", (ctype,), resend=False)
                got = (rep.tokens[0] if rep.tokens else "?", _int_field(rep.fields, "n"),
                       _hex_field(rep.fields, "crc"))
            except _ReplyLost as exc:                  # committed or not? ask the board
                got = None if running else self._board_coef()
                why = _("COMMIT reply lost ({exc})").format(exc=exc)
            else:
                why = _("the board's echo differs from what was sent")
            if got == want:
                break
            msg = (_(
                    "upload of {ctype}: {why}: board holds {coef_text_got}, sent {coef_text_want}").format(
                    ctype=ctype, why=why, coef_text_got=_coef_text(got), coef_text_want=_coef_text(want)))
            if attempt == RETRIES + 1:
                raise LinkError(msg + _(
                        "; {attempt} attempts: the board's controller is not the one sent, do not "
                        "START it").format(attempt=attempt))
            self.link_log.append(msg + _(
                    "; uploading again (attempt {attempt_1})").format(attempt_1=attempt + 1))
            log.warning("%s: %s", self.port, self.link_log[-1])
        if running:                       # the staged update, verified: used from now on
            self.command("SWAP", f"{want[2]:04X}")
        self._committed = want
        if select and not running:
            self.set_mode(ctype)

    def check_period(self, controller) -> None:
        """DevicePeriodError unless ``controller.Ts`` (when it has one) is the board's
        sampling period ``1/rate``."""
        Ts = getattr(controller, "Ts", None)
        if Ts is None:
            return
        try:
            Ts = float(Ts)
        except (TypeError, ValueError):
            raise DevicePeriodError(_(
                    "controller Ts = {Ts!r} is not a number of seconds").format(Ts=Ts)) \
                from None
        if not (math.isfinite(Ts) and abs(Ts - self.Ts) <= 1e-6 * self.Ts):
            raise DevicePeriodError(
                _(
                        "controller designed for Ts = {Ts:g} s ({rate_text_Ts}), but the board on "
                        "{port} runs at Ts = {Ts_:g} s ({rate:g} Hz): redesign (or discretise) it "
                        "for Ts = {Ts_:g} s").format(
                        Ts=Ts, rate_text_Ts=_rate_text(Ts), port=self.port, Ts_=self.Ts, rate=self.rate))

    def _board_coef(self) -> tuple[str, int, int] | None:
        """(type, n, crc) of the board's committed controller, from STATUS?."""
        f = self.status()
        if f.get("coef", "NONE") == "NONE":
            return None
        return f["coef"], _int_field(f, "n"), _hex_field(f, "crc")

    # -- streaming ------------------------------------------------------------------------
    def start(self) -> None:
        """``START``: reset the controller state and stream frames.

        The board must be IDLE in the mode this session selected, holding the controller it
        uploaded (``STATUS?``: type, n and CRC-16), else :class:`LinkError` and nothing
        starts. For a slow loop (thermal bench, 1 Hz) the watchdog is first raised to 4
        control periods when it is shorter: the host feeds it between frames, so it must
        outlast one.
        """
        wd_min = int(math.ceil(4000.0 / self.rate))
        st = self.status()
        if st.get("state") == "SAFE":
            raise DeviceFaultError(st.get("fault", "?"), detail=_(
                    "the board on {port} is in SAFE; not starting").format(port=self.port))
        if self._mode is not None and st.get("mode") != self._mode:
            raise LinkError(_(
                    "not starting: the board on {port} is in mode {st_get_mode}, but this session "
                    "selected {_mode}").format(
                    port=self.port, st_get_mode=st.get('mode'), _mode=self._mode))
        mode = st.get("mode")
        if self._committed is not None and mode != "OPEN":
            got = (st.get("coef", "NONE"), _int_field(st, "n"), _hex_field(st, "crc"))
            if got != self._committed:          # the host verifies before START
                raise LinkError(_(
                        "not starting: the board on {port} holds {coef_text_got} (mode {mode}), "
                        "but {coef_text_self__committed} was uploaded").format(
                        port=self.port, coef_text_got=_coef_text(got), mode=mode, coef_text_self__committed=_coef_text(self._committed)))
        if int(st["wd"]) < wd_min:
            self.set_watchdog(min(wd_min, 60000))
            st["wd"] = str(min(wd_min, 60000))
        self._fault = None
        self._next_k = 0
        self._run_no += 1
        self._counts0 = (self.parser.lost, self.parser.corrupt, self.parser.garbage,
                         self.parser.duplicates, self.parser.rejected, len(self.link_log))
        self._log_t0 = self._log_t_next
        self.parser.reset_stream()
        self._rec = []                    # frames may arrive with the reply: record them
        self._running_wd = int(st["wd"]) / 1000.0   # the watchdog runs from START on
        try:
            self._start_once()
        except BaseException:
            self._rec = None
            raise

    def _start_once(self) -> None:
        """START, sent again only when STATUS? says the board did not start."""
        for attempt in range(1, RETRIES + 2):
            try:
                self._command("START", (), resend=False)
                return
            except _ReplyLost as exc:
                st = self.status()
                if st["state"] == "RUN":
                    return                        # it started; only the reply was spoilt
                if st["state"] == "SAFE":
                    raise DeviceFaultError(st.get("fault", "?"), detail=_(
                            "START reply lost ({exc}) and the board is in SAFE").format(exc=exc)) from None
                msg = _("START reply lost ({exc}) and the board is not running").format(exc=exc)
                if attempt == RETRIES + 1:
                    raise LinkError(msg + _("; {attempt} attempts").format(attempt=attempt)) from None
                self.link_log.append(msg + f"; resent (attempt {attempt + 1})")
                log.warning("%s: %s", self.port, self.link_log[-1])

    def stop(self) -> None:
        """``STOP``: actuator to the safe value, stream stops."""
        self.command("STOP")
        self._running_wd = None

    def _periods(self, duration) -> int:
        """Control periods in ``duration`` seconds; a clear error unless it is at least one."""
        try:
            d = float(duration)
        except (TypeError, ValueError):
            raise LabkitError(_(
                    "duration must be a number of seconds, got {duration!r}").format(
                    duration=duration)) from None
        n = int(round(d * self.rate)) if math.isfinite(d) else 0
        if n < 1:
            raise LabkitError(_(
                    "duration must be at least one control period ({Ts:g} s) and finite, got "
                    "{duration!r}").format(Ts=self.Ts, duration=duration))
        return n

    def _ref_schedule(self, ref, n: int):
        if ref is None:
            return None, []
        if callable(ref):
            tk = np.arange(n) * self.Ts
            try:
                vals = np.broadcast_to(np.asarray(ref(tk), dtype=float), (n,)).copy()
            except Exception:
                try:
                    vals = np.array([float(ref(t)) for t in tk])
                except (TypeError, ValueError) as exc:
                    raise LabkitError(_(
                            "ref: the function must return a number for each time t [s] ({exc})").format(
                            exc=exc)) from None
        else:
            try:
                arr = np.asarray(ref, dtype=float)
            except (TypeError, ValueError):
                raise LabkitError(_(
                        "ref must be a number, a function of t or an array of numbers, got "
                        "{ref!r:.60}").format(ref=ref)) from None
            if arr.ndim == 0:
                vals = np.full(n, float(arr))
            else:
                if arr.size < n:
                    raise LabkitError(_(
                            "ref array has {arr_size} samples; the run needs {n}").format(
                            arr_size=arr.size, n=n))
                vals = arr[:n].copy()
        if not np.all(np.isfinite(vals)):
            raise LabkitError(_("ref contains NaN or Inf"))
        change = [k for k in range(1, n) if abs(vals[k] - vals[k - 1]) > 1e-9]
        return float(vals[0]), [(k, float(vals[k])) for k in change]

    def read(self, duration: float, ref=None, feed_watchdog: bool = True, _changes=None):
        """Receive ``duration`` seconds of frames of the running loop as a Capture
        (t: time since START).

        ``ref``: changes of the reference during the read (a function of t, or an array with
        one value per control period; the value at t = 0 is not sent). With
        ``feed_watchdog`` a ``PING`` goes out every quarter of the watchdog time.
        """
        n = self._periods(duration)
        if _changes is None:
            _unused, _changes = self._ref_schedule(ref, n)
        changes = collections.deque(_changes)
        if self._running_wd is None:            # read() without start(): the board's
            self._running_wd = int(self.status()["wd"]) / 1000.0   # watchdog, once
        wd_s = self._running_wd
        ping_every = max(1, int(self.rate * wd_s / 4.0)) if feed_watchdog else None
        # while the loop runs, a lost line must be resent before the watchdog expires: the
        # keepalive goes out every quarter of the watchdog time (by frames received, or by the
        # clock when frames are lost), and every reply is awaited an eighth of it
        # (reply_timeout), so all RETRIES resends fit in the remaining three quarters
        reply_timeout = self.reply_timeout()
        if self._rec is None:
            self._rec = []
        rows = self._rec
        # samples are placed by their own index since START (lost leading frames included):
        # this read covers indices base .. base + n - 1
        base = self._next_k
        last_cmd_k = 0
        clock = self._t.clock
        last_data = last_cmd_t = clock()
        try:
            while True:
                got = max(0, rows[-1][0] - base + 1) if rows else 0
                if self._fault == "?":            # a damaged '#' line: a fault, or noise?
                    st = self.status()
                    self._fault = st.get("fault", "?") if st.get("state") == "SAFE" else None
                if got >= n or self._fault:
                    break
                if changes and got >= changes[0][0]:
                    self.command("REF", changes.popleft()[1], _timeout=reply_timeout)
                    last_cmd_k, last_cmd_t = got, clock()
                    continue
                if ping_every and (got - last_cmd_k >= ping_every
                                   or clock() - last_cmd_t >= wd_s / 4.0):
                    self.command("PING", _timeout=reply_timeout)
                    last_cmd_k, last_cmd_t = got, clock()
                    continue
                target = n
                if changes:
                    target = min(target, changes[0][0])
                if ping_every:
                    target = min(target, last_cmd_k + ping_every)
                want = max(self._t.in_waiting, FRAME_LEN * max(1, target - got))
                if self._pump(want):
                    last_data = clock()
                elif clock() - last_data > self.timeout:
                    st = self.status()            # a fault whose line was lost?
                    if st.get("state") == "SAFE":
                        self._fault = st.get("fault", "?")
                        break
                    raise DeviceTimeoutError(
                        _(
                                "no sample frames from {port} for {timeout:g} s ({len_self__rec} "
                                "received; the board is {st_get_state}): is the loop running "
                                "(START)?").format(
                                port=self.port, timeout=self.timeout, len_self__rec=len(self._rec), st_get_state=st.get('state')))
            rec = [row for row in rows if base <= row[0] < base + n] if rows else []
        finally:
            self._rec = None
        self._next_k = base + n
        cap = self._capture(rec)
        if self._fault:
            self._running_wd = None
            raise DeviceFaultError(self._fault, cap, _(
                    "after {len_rec} samples").format(len_rec=len(rec)))
        return cap

    def _capture(self, rec):

        lost0, corrupt0, garbage0, dup0, rej0, resend0 = self._counts0
        meta = {"port": self.port, "rate_hz": self.rate, "firmware": self.info,
                "lost": self.parser.lost - lost0, "corrupt": self.parser.corrupt - corrupt0,
                "garbage": self.parser.garbage - garbage0,
                "duplicates": self.parser.duplicates - dup0,
                "rejected": self.parser.rejected - rej0,
                "resends": len(self.link_log) - resend0, "run": self._run_no,
                "log": str(self.log_path) if self.log_path else None}
        if self.firmware is not None:
            meta["bench"] = getattr(self.firmware.plant, "name", "plant")
        if not rec:                               # a Capture needs one row: NaN, flagged
            rec = [(0, float("nan"), float("nan"), float("nan"))]
            meta["empty"] = True
        arr = np.array(rec, dtype=float)
        return Capture.from_arrays(arr[:, 0] * self.Ts, {"r": arr[:, 1], "y": arr[:, 2],
                                                         "u": arr[:, 3]},
                                   units={"r": "V", "y": "V", "u": "V"}, meta=meta)

    def run(self, duration: float, ref=None) -> "Capture":  # noqa: F821
        """Run the loop for ``duration`` s and return a Capture (t, r, y, u; meta has the
        lost/corrupt frame counters). ``ref``: a constant, a function of t, or an array
        with one value per control period (None: keep the current reference)."""
        n = self._periods(duration)
        r0, changes = self._ref_schedule(ref, n)
        try:
            if r0 is not None:
                self.set_reference(r0)
            self.start()
            cap = self.read(duration, feed_watchdog=True, _changes=changes)
            self.stop()
            st = self.status()          # a fault whose line was lost still ends the run
            if st.get("state") == "SAFE":
                raise DeviceFaultError(st.get("fault", "?"), cap,
                                       _(
                                               "the board was in SAFE at the end of the run "
                                               "({len_cap} samples received)").format(
                                               len_cap=len(cap)))
            return cap
        except BaseException:
            self._safe_stop()
            raise

    def step(self, r0: float, r1: float, t_step: float, duration: float) -> "Capture":  # noqa
        """A reference step from r0 to r1 at t_step, recorded for ``duration`` seconds."""
        return self.run(duration, ref=lambda t: np.where(np.asarray(t) >= t_step - 1e-12,
                                                         r1, r0))

    def _safe_stop(self) -> None:
        try:
            if not self._closed and self._session:
                self.command("STOP")
                self._running_wd = None
        except Exception:
            try:
                self._t.write(_STOP_LINE)
            except Exception:
                pass

    # -- closing --------------------------------------------------------------------------
    def close(self) -> None:
        """STOP (actuator to the safe value), close the log and the port."""
        if self._closed:
            return
        try:
            if self._session:
                self.command("STOP")
        except (LabkitError, OSError):
            try:                                  # at least try to send it
                self._t.write(_STOP_LINE)
            except Exception:
                pass
        finally:
            self._closed = True
            if self._log is not None:
                self._log.close()
            self._finalizer()

    def __enter__(self) -> "Device":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        kind = "virtual" if self.firmware is not None else "serial"
        return (_(
                "<labkit Device {kind} {port} fw={info_get_fw} rate={rate:g} Hz>").format(
                kind=kind, port=self.port, info_get_fw=self.info.get('fw'), rate=self.rate))


def _int_field(fields: dict, key: str) -> int | None:
    try:
        return int(fields[key])
    except (KeyError, ValueError):
        return None


def _hex_field(fields: dict, key: str) -> int | None:
    try:
        return int(fields[key], 16)
    except (KeyError, ValueError):
        return None


def _coef_text(c) -> str:
    if not c:
        return _("no controller")
    t, n, crc = c
    return f"{t} n={n} crc={crc:04X}" if isinstance(crc, int) else f"{t} n={n} crc=?"


def _rate_text(Ts: float) -> str:
    return f"{1.0 / Ts:g} Hz" if Ts > 0 else _("no rate")


def default_log_path(port: str) -> Path:
    """``<project>/logs/<port name>-<YYYYmmdd-HHMMSS>.csv`` (a new file per connection)."""

    name = re.sub(r"^/dev/", "", str(port).rstrip("/"))
    name = re.sub(r"[^A-Za-z0-9_.-]+", "-", name).strip("-") or "serial"
    stamp = time.strftime("%Y%m%d-%H%M%S")
    path = PROJECT_ROOT / "logs" / f"{name}-{stamp}.csv"
    n = 1
    while path.exists():
        n += 1
        path = PROJECT_ROOT / "logs" / f"{name}-{stamp}-{n}.csv"
    return path


def connect(port: str | None = None, bench=None, log=None, timeout: float = 2.0,
            header: ctl.Controller | None = None, boot_wait: float | None = None,
            clear_fault: bool = False) -> Device:
    """Open the lab board, or the virtual bench when ``port`` is None.

    - ``port``: None (virtual device), ``"auto"`` (find the board by USB VID:PID), or a port
      name / pyserial URL (``"/dev/ttyACM0"``, ``"COM3"``, a pty from the simavr harness).
    - ``bench`` (virtual only): None (the seed-001 first-order motor model on an Arduino-like
      board), ``"thermal"``, ``"motor"``, ``"circuit"`` or a ``Plant`` instance.
    - ``log``: path of the log file every received sample is appended to (labkit log
      format, flushed as it arrives; ``labkit.io.load`` reads it). None: on a serial
      port ``logs/<port>-<date>-<time>.csv`` in the project folder, no log when virtual;
      False: no log.
    - ``timeout`` [s]: for replies and for a stalled stream (simulated time when virtual).
    - ``header`` (virtual only): the controller "compiled" into the virtual firmware.
    - ``boot_wait`` [s]: at most this long after opening, wait for the boot banner (an Uno
      resets when the port opens) or for the answer to a ``PING`` (a board that does not
      reset); default 2 s on a serial port, 0 when virtual.
    - ``clear_fault``: a board found in SAFE (a fault left by an earlier session, e.g. its
      host was killed and the watchdog tripped) raises :class:`DeviceFaultError` naming the
      fault; with True it is cleared (``CLEAR``, noted in ``link_log``).
    """
    no_log = log is False
    if no_log:
        log = None
    if port is None:
        fw = VirtualFirmware(_plant_for(bench), header=header)
        return Device(VirtualSerial(fw), log=log, timeout=timeout, firmware=fw,
                      boot_wait=0.0, clear_fault=clear_fault)
    if bench is not None or header is not None:
        raise LabkitError(_("bench= and header= only apply to the virtual device (port=None)"))
    if port == "auto":
        port = find_port()
    if log is None and not no_log:
        log = default_log_path(port)
    ser = open_exclusive(port)
    return Device(SerialPort(ser), log=log, timeout=timeout, clear_fault=clear_fault,
                  boot_wait=2.0 if boot_wait is None else boot_wait)
