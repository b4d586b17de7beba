"""The serial port of a real board: discovery by USB id, the exclusive open, and the
pyserial wrapper :class:`SerialPort` (the interface :class:`labkit.virtual.firmware.VirtualSerial`
also offers: ``read``, ``write``, ``in_waiting``, ``clock``...).
"""

from __future__ import annotations

import os
import re
import time

from labkit import LabkitError
from labkit.protocol import BAUD
from labkit.i18n import _

__all__ = ["KNOWN_USB_IDS", "find_port", "open_exclusive", "port_holders", "SerialPort",
           "DeviceNotFoundError", "DevicePortBusyError"]

#: USB VID:PID of the boards the kit uses.
KNOWN_USB_IDS = {
    (0x2341, 0x0043): "Arduino Uno",
    (0x2341, 0x0001): "Arduino Uno (early)",
    (0x1A86, 0x7523): "CH340 USB-serial (Uno clone)",
    (0x0403, 0x6001): "FTDI FT232 (F28335 controlCARD)",
}


class DeviceNotFoundError(LabkitError):
    """No board found on USB, or the port could not be opened."""


class DevicePortBusyError(DeviceNotFoundError):
    """The serial port is held by another program (labkit opens it exclusively)."""


class SerialPort:
    """pyserial port plus the wall clock (the interface VirtualSerial also offers)."""

    def __init__(self, ser):
        self._ser = ser
        self.port = ser.port

    def write(self, data):
        return self._ser.write(data)

    def flush(self):
        self._ser.flush()

    @property
    def in_waiting(self):
        return self._ser.in_waiting

    @property
    def timeout(self):
        return self._ser.timeout

    def read(self, size=1):
        return self._ser.read(size)

    def reset_input_buffer(self):
        self._ser.reset_input_buffer()

    @property
    def baudrate(self):
        return self._ser.baudrate

    @baudrate.setter
    def baudrate(self, value):
        self._ser.baudrate = value              # pyserial reconfigures the open port

    def clock(self):
        return time.monotonic()

    def close(self):
        try:                    # TIOCEXCL would outlive us on a pty the simulator holds open
            import fcntl
            import termios

            fcntl.ioctl(self._ser.fileno(), termios.TIOCNXCL)
        except (ImportError, AttributeError, OSError, ValueError):
            pass
        self._ser.close()


def _describe(p) -> str:
    ids = f"{p.vid:04X}:{p.pid:04X}" if p.vid is not None else "no USB id"
    desc = p.description if p.description and p.description != "n/a" else ""
    return f"{p.device} ({ids}{', ' + desc if desc else ''})"


def find_port() -> str:
    """The serial port of the one lab board on USB (by VID:PID); clear errors otherwise."""
    from serial.tools import list_ports

    ports = list(list_ports.comports())
    hits = [p for p in ports if (p.vid, p.pid) in KNOWN_USB_IDS]
    known = ", ".join(f"{v:04X}:{p:04X} {n}" for (v, p), n in KNOWN_USB_IDS.items())
    if not hits:
        seen = "; ".join(_describe(p) for p in ports) or "none"
        raise DeviceNotFoundError(
            _(
                    "no lab board found on USB (looked for {known}). Serial ports seen: {seen}. "
                    "Plug the board in (a data cable, not a charge-only one), or give the port, "
                    "e.g. connect(port='/dev/ttyACM0'); connect() without a port uses the virtual "
                    "bench.").format(known=known, seen=seen))
    if len(hits) > 1:
        raise DeviceNotFoundError(
            _("several lab boards found: ") + "; ".join(_describe(p) for p in hits)
            + _(". Choose one with connect(port=...)."))
    return hits[0].device


def _pty_index(path: str) -> int | None:
    """N for the slave side of a pseudo-terminal ``/dev/pts/N``, else None."""
    m = re.fullmatch(r"/dev/pts/(\d+)", path)
    return int(m.group(1)) if m else None


def _holds_pty_master(pid: int, fd: str, index: int) -> bool:
    """The fd is the master (``/dev/ptmx``) of pty ``index`` (Linux fdinfo ``tty-index``)."""
    try:
        with open(f"/proc/{pid}/fdinfo/{fd}") as fh:
            return f"tty-index:\t{index}\n" in fh.read()
    except OSError:
        return False


def port_holders(port: str) -> list[str]:
    """Other processes that have ``port`` open (Linux: /proc/*/fd), as
    ``"pid 123 (cmdline)"``: whatever opened it, with or without a lock (a terminal, screen,
    cat). For a pseudo-terminal the process holding its master side (the simulator that
    plays the board, e.g. lk_sim) is the board's end, not a competing client. Empty when
    unknown (another OS, no permission)."""
    try:
        target = os.path.realpath(port)
        st = os.stat(target)
    except OSError:
        return []
    pty = _pty_index(target)
    out = []
    me = os.getpid()
    try:
        pids = [int(d) for d in os.listdir("/proc") if d.isdigit()]
    except OSError:
        return []
    for pid in pids:
        if pid == me:
            continue
        fd_dir = f"/proc/{pid}/fd"
        try:
            fds = os.listdir(fd_dir)
        except OSError:
            continue
        holds = owner = False
        for fd in fds:
            try:
                fst = os.stat(os.path.join(fd_dir, fd))
            except OSError:
                continue
            if (fst.st_rdev, fst.st_ino, fst.st_dev) == (st.st_rdev, st.st_ino, st.st_dev):
                holds = True
            elif pty is not None and _holds_pty_master(pid, fd, pty):
                owner = True
        if holds and not owner:
            try:
                with open(f"/proc/{pid}/cmdline", "rb") as fh:
                    cmd = fh.read().replace(b"\0", b" ").decode(errors="replace").strip()
            except OSError:
                cmd = "?"
            out.append(f"pid {pid} ({cmd[:80]})")
    return out


def _busy(port: str, who: str) -> DevicePortBusyError:
    return DevicePortBusyError(
        _("serial port {port!r} is in use: {who}. labkit opens the port exclusively so that "
          "two programs never command one board; close the other program (another notebook, "
          "a serial monitor, screen, a terminal) or wait for its run to finish").format(
            port=port, who=who))


def open_exclusive(port: str):
    """Open ``port`` with pyserial, exclusively, and send nothing when another process has
    it open: any process holding it (``port_holders``: /proc/*/fd on Linux, with or
    without a lock) raises DevicePortBusyError naming its pid and command, before and again
    just after the open; pyserial's ``exclusive=True`` (an advisory ``flock``) and, on a
    POSIX tty, ``TIOCEXCL`` (the kernel refuses any later open but root's) keep others out
    while labkit holds it. Nothing is written to the port here."""
    import serial

    kw = {"baudrate": BAUD, "timeout": 0.05, "write_timeout": 2.0}
    is_url = "://" in str(port)
    if not is_url:
        holders = port_holders(port)
        if holders:
            raise _busy(port, _("held by ") + "; ".join(holders))
    try:
        ser = serial.serial_for_url(port, exclusive=True, **kw) if not is_url else \
            serial.serial_for_url(port, **kw)
    except (serial.SerialException, ValueError, OSError) as exc:
        text = str(exc)
        if "exclusively lock" in text or "Resource temporarily unavailable" in text or \
                getattr(exc, "errno", None) in (11, 16):
            holders = port_holders(port)
            raise _busy(port, (_("held by ") + "; ".join(holders)) if holders else
                        _("held by another program (its process could not be identified)")) \
                from None
        raise DeviceNotFoundError(_(
                "cannot open serial port {port!r}: {exc}").format(port=port, exc=exc)) from None
    if not is_url:
        _set_tiocexcl(ser)
        holders = port_holders(port)              # one that opened it meanwhile
        if holders:
            ser.close()
            raise _busy(port, _("held by ") + "; ".join(holders))
    return ser


def _set_tiocexcl(ser) -> None:
    """TIOCEXCL on a POSIX tty (no-op elsewhere): further opens fail with EBUSY."""
    try:
        import fcntl
        import termios

        fcntl.ioctl(ser.fileno(), termios.TIOCEXCL)
    except (ImportError, AttributeError, OSError, ValueError):
        pass
