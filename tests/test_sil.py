"""Software in the loop: the real ATmega328P ELF in simavr (firmware/sim/lk_sim, real time),
closed with the seed-001 plant 1.2592/(0.21 s + 1) (example 4.1), its UART on a
pseudo-terminal, driven by labkit.device over pyserial exactly as a board on USB.

- handshake, upload of the cancellation PI of seed 001 3.2.2 (Kp = 0.3335, Ti = tau = 0.21 s,
  errata: 0 % overshoot), reference step, stream; the streamed response matches labkit's
  closed-loop simulation (the same float32 controller on the ZOH plant with the board's
  10-bit ADC and 8-bit PWM) and python-control's linear closed loop within the quantisation;
- faults: silent host -> SAFE within the watchdog time; garbage bytes, truncated commands
  and lines without their checksum -> ERR and no actuation; unstable coefficients refused;
  MCU reset mid-stream -> DeviceResetError and the log holds every sample received before it;
- protocol 2 on the real firmware: the COMMIT echo (the AVR's CRC-16 of what it parsed)
  matches the host's; with bit flips / truncation / garbage on the host's lines and 1 %
  duplicated frames, garbage bursts and 300 consecutive dropped frames on the AVR's stream,
  every sample keeps its true index and the lost count is exact.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from needs import need_tools

from labkit.port import SerialPort, open_exclusive

FIRMWARE = Path(__file__).resolve().parent.parent / "firmware"
K, TAU, TS = 1.2592, 0.21, 1e-3
DT_PLANT = 50e-6                    # the harness steps the plant every 50 us of MCU time


def _need_tools():
    need_tools("make", "gcc", "avr-gcc", "avr-nm", "simavr")


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """The ELF and the harness, built into a folder of this module's own (B=): the suite runs
    in parallel, and ``make test`` builds into ``firmware/build`` meanwhile."""
    _need_tools()
    build = tmp_path_factory.mktemp("sil-build")
    proc = subprocess.run(["make", "-s", "-C", str(FIRMWARE), "arduino", "sim", f"B={build}"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return build / "sim" / "lk_sim", build / "avr" / "labkit_fw.elf"


def _plant_file(path: Path) -> Path:
    """The plant for the harness: exact ZOH of K/(tau s + 1) at DT_PLANT (python-control)."""
    import control as ct

    G = ct.ss(ct.tf([K], [TAU, 1.0], name="G"))
    Gd = ct.c2d(G, DT_PLANT, "zoh")
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (Gd.A, Gd.B, Gd.C, Gd.D))
    n = A.shape[0]
    def row(M):
        return " ".join(repr(float(v)) for v in M.ravel())

    text = f"dt {DT_PLANT!r} n {n}\nA {row(A)}\nB {row(B)}\nC {row(C)}\nD {row(D[:1, :1])}\n"
    path.write_text(text)
    return path


class Harness:
    """lk_sim in pty mode, started and stopped by its own process id."""

    def __init__(self, sim: Path, elf: Path, plant: Path):
        self.proc = subprocess.Popen([str(sim), str(elf), "pty", "--plant", str(plant)],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True)
        self.port = None
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                break
            if line.startswith("PTY "):
                self.port = line.split()[1]
                break
        if self.port is None:
            self.stop()
            raise RuntimeError("lk_sim did not print its pty: " + self.proc.stderr.read())
        time.sleep(0.05)                   # the firmware boots (banner) before the host opens

    def reset_mcu(self):
        self.proc.send_signal(signal.SIGUSR1)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


@pytest.fixture
def harness(built, tmp_path):
    sim, elf = built
    h = Harness(sim, elf, _plant_file(tmp_path / "plant.txt"))
    yield h
    h.stop()


def _pi():
    from labkit.design import pid_controller

    return pid_controller(0.3335, TAU, Ts=TS, umin=0.0, umax=5.0, aw="conditional")


def _connect(port, log):
    from labkit import device

    return device.connect(port=port, log=log, timeout=3.0, boot_wait=0.0)


def _quantised_loop(ctrl, r, n):
    """labkit's closed-loop simulation of the board: the float32 controller
    (labkit.controllers), y through the 10-bit ADC (0..5 V), u through the 8-bit PWM
    (0..5 V), plant by exact ZOH at Ts (python-control)."""
    import control as ct

    Gd = ct.c2d(ct.ss(ct.tf([K], [TAU, 1.0])), TS, "zoh")
    a, b, c = float(Gd.A[0, 0]), float(Gd.B[0, 0]), float(Gd.C[0, 0])
    ctrl.reset()
    x = 0.0
    ys, us = np.empty(n), np.empty(n)
    for k in range(n):
        y = c * x
        code = min(max(int(y / 5.0 * 1024.0), 0), 1023)
        yq = np.float32(code) * np.float32(5.0 / 1024.0)
        u = float(ctrl.step(r, yq))
        duty = min(max(int(u * 255.0 / 5.0 + 0.5), 0), 255)
        uq = duty * 5.0 / 255.0
        ys[k], us[k] = float(yq), uq
        x = a * x + b * uq
    return ys, us


def test_sil_step_matches_simulation(harness, tmp_path):
    import control as ct

    log = tmp_path / "sil.csv"
    with _connect(harness.port, log) as dev:
        info = dev.version()
        assert (info["target"], info["proto"], info["rate"]) == ("avr", "2", "1000")
        assert dev.board.adc_bits == 10 and dev.board.pwm_bits == 8
        assert dev.selftest().startswith("OK SELFTEST pass")   # the header's golden vector
        dev.upload(_pi())
        assert dev.status()["mode"] == "PID"
        cap = dev.run(2.0, ref=1.0)
    assert cap.meta["lost"] == 0 and cap.meta["corrupt"] == 0
    n = len(cap.t)
    assert n == 2000
    assert np.allclose(np.diff(cap.t), TS)
    y, u = cap["y"], cap["u"]
    assert np.all(cap["r"] == 1.0)
    # labkit's quantised closed loop of the same design
    ys, us = _quantised_loop(_pi(), 1.0, n)
    err_q = np.max(np.abs(y - ys))
    # python-control's linear closed loop: C(z) = kp + ki (z + 1)/(z - 1) (Tustin, eq. 3.19)
    pi = _pi()
    kp, ki = float(pi.kp), float(pi.ki)
    C = ct.tf([kp + ki, ki - kp], [1.0, -1.0], TS, name="C")
    Gd = ct.c2d(ct.tf([K], [TAU, 1.0]), TS, "zoh")
    T = ct.feedback(C * Gd, 1, name="T")
    _, yl = ct.step_response(T, T=np.arange(n) * TS)
    err_l = np.max(np.abs(y - yl))
    adc_lsb, pwm_lsb = 5.0 / 1024, 5.0 / 255
    # within the quantisation: a few ADC steps, plus the PWM step through the plant gain
    assert err_q < 3 * adc_lsb + K * pwm_lsb, err_q
    assert err_l < 3 * adc_lsb + K * pwm_lsb, err_l
    # the cancellation PI: first order with tau_cl = tau/(K Kp) = 0.5 s, no overshoot
    assert np.max(y) < 1.0 + 2 * adc_lsb
    i63 = int(np.argmax(y >= 1.0 - np.exp(-1.0)))
    assert abs(cap.t[i63] - TAU / (K * 0.3335)) < 0.02
    # the log holds every sample, as received
    from labkit.io import load

    logged = load(log)
    assert len(logged.t) >= n                     # + the frames that came with STOP's reply
    assert np.array_equal(logged["y"][:n], y)
    print(f"SIL vs quantised simulation: max |dy| = {err_q * 1e3:.1f} mV; "
          f"vs linear closed loop: {err_l * 1e3:.1f} mV")


def test_sil_watchdog_silent_host(harness, tmp_path):
    from labkit import device

    with _connect(harness.port, tmp_path / "wd.csv") as dev:
        dev.upload(_pi())
        dev.set_watchdog(200)
        dev.set_reference(1.0)
        dev.start()
        with pytest.raises(device.DeviceFaultError) as exc:
            dev.read(1.0, feed_watchdog=False)         # the host stays silent
        assert exc.value.fault == "WATCHDOG"
        cap = exc.value.capture
        # frames stop after WD = 200 ms of silence (200 periods after the last command)
        assert 190 <= len(cap.t) <= 205, len(cap.t)
        st = dev.status()
        assert (st["state"], st["fault"]) == ("SAFE", "WATCHDOG")
        assert "# FAULT WATCHDOG" in dev.messages
        with pytest.raises(device.DeviceFaultError, match="in SAFE; not starting"):
            dev.start()                                  # the host checks first
        with pytest.raises(device.DeviceError, match="CLEAR the fault first") as e2:
            dev.command("START")                         # and the AVR refuses too
        assert e2.value.code == "STATE"
        dev.clear()
        assert dev.status()["state"] == "IDLE"


def test_sil_garbage_and_truncated_commands(harness):
    import serial

    ser = serial.Serial(harness.port, 115200, timeout=0.5)
    try:
        ser.reset_input_buffer()

        from labkit import protocol as P

        def ask(raw: bytes, crc: bool = True) -> str:
            ser.write(raw + b"*%02X\n" % P.crc8(raw) if crc else raw + b"\n")
            return P.split_checksum(ser.readline().decode("ascii", "replace").rstrip("\n"))

        assert ask(b"\x01\x81garbage\xfe\xa5").startswith("ERR SYNTAX")
        assert ask(b"\x00\x81garbage\xfe\xa5").startswith("ERR CRC")   # a NUL ends the line
        assert ask(b"\x00\x81garbage\xfe\xa5", crc=False).startswith("ERR CRC")
        assert ask(b"START", crc=False).startswith("ERR CRC")     # no checksum: refused
        assert ask(b"P 0").startswith("ERR SYNTAX")           # truncated
        assert ask(b"REF").startswith("ERR SYNTAX")
        assert ask(b"STAR").startswith("ERR UNKNOWN")
        assert ask(b"U 1e9999").startswith("ERR RANGE")
        assert ask(b"U 0x1.fffffffp+0").startswith("ERR SYNTAX")  # not a float32
        assert ask(b"X" * 120).startswith("ERR TOOLONG")
        assert ask(b"VER?", crc=False).startswith("OK VER fw=2.0.0 proto=2")
        status = ask(b"STATUS?")
        assert "state=IDLE" in status and "fault=NONE" in status, status
        time.sleep(0.05)
        assert ser.in_waiting == 0                              # no frames: nothing runs
    finally:
        ser.close()


def test_sil_unstable_coefficients_refused(harness):
    from labkit import device

    with _connect(harness.port, False) as dev:
        # PID with the derivative filter pole ad = 1.5 (outside the unit circle)
        dev.command("P", "0", "0.3335", "0.0008", "1.5", "2.668", "0", "0", "5", "1")
        with pytest.raises(device.DeviceError) as exc:
            dev.command("COMMIT", "PID")
        assert exc.value.code == "BADCOEF"
        # SOS with a section pole at z = 1.5
        dev.command("P", "0", "1", "1", "1", "0", "0", "-2.5", "1.5", "0", "5")
        with pytest.raises(device.DeviceError) as exc:
            dev.command("COMMIT", "SOS")
        assert exc.value.code == "BADCOEF"
        assert dev.status()["state"] == "IDLE"


def test_sil_reset_mid_stream(harness, tmp_path):
    from labkit import device
    from labkit.io import load

    log = tmp_path / "reset.csv"
    dev = _connect(harness.port, log)
    try:
        dev.upload(_pi())
        dev.set_reference(1.0)
        dev.start()
        dev.read(0.3)
        received_before = dev.parser.frames
        harness.reset_mcu()
        with pytest.raises(device.DeviceResetError) as exc:
            dev.read(2.0)
        assert "reset" in str(exc.value)
        frames = dev.parser.frames
    finally:
        dev.close()
    logged = load(log)
    assert frames >= received_before >= 300
    assert len(logged.t) == frames                # every sample received before the reset
    assert np.all(np.diff(logged.t) > 0)


class FaultyPort:
    """The pyserial transport of labkit.device with faults on the wire (seeded): host ->
    AVR lines get a flipped bit, are truncated or get garbage in front (``p_cmd``); on the
    AVR's stream, frames are duplicated (``p_dup``), followed by garbage bursts
    (``p_garbage``) or dropped (``drop`` = first seq, count). ``delivered``: the seq of every
    frame passed on intact."""

    def __init__(self, inner, seed, p_cmd=0.0, p_dup=0.0, p_garbage=0.0, drop=None):
        self.inner = inner
        self.port = inner.port
        self.rng = np.random.default_rng(seed)
        self.p_cmd, self.p_dup, self.p_garbage, self.drop = p_cmd, p_dup, p_garbage, drop
        self.pending = bytearray()
        self.delivered = []
        self.faults = {"cmd": 0, "dup": 0, "garbage": 0, "dropped": 0}
        self.armed = False

    def write(self, data):
        if self.armed and len(data) > 2 and self.rng.random() < self.p_cmd:
            self.faults["cmd"] += 1
            b = bytearray(data)
            kind = self.rng.integers(3)
            if kind == 0:
                bit = int(self.rng.integers(8 * len(b)))
                b[bit // 8] ^= 1 << (bit % 8)
            elif kind == 1:
                b = b[:int(self.rng.integers(1, len(b)))]
            else:
                b = b"\x13\x7fzz" + bytes(b)
            data = bytes(b)
        return self.inner.write(data)

    def read(self, size=1):
        from labkit import protocol as P

        self.pending += self.inner.read(size)
        buf, out, i = self.pending, bytearray(), 0
        while i < len(buf):
            if buf[i] == P.SYNC:                     # the AVR's stream is clean: a frame
                if len(buf) - i < P.FRAME_LEN:
                    break
                frame = bytes(buf[i:i + P.FRAME_LEN])
                i += P.FRAME_LEN
                seq = P.decode_frame(frame).seq
                if self.armed and self.drop and \
                        self.drop[0] <= seq < self.drop[0] + self.drop[1]:
                    self.faults["dropped"] += 1
                    continue
                out += frame
                if self.armed:
                    self.delivered.append(seq)
                    if self.rng.random() < self.p_dup:
                        out += frame
                        self.faults["dup"] += 1
                    if self.rng.random() < self.p_garbage:
                        g = self.rng.integers(0, 256, int(self.rng.integers(1, 24)),
                                              dtype=np.uint8).tobytes()
                        out += bytes([P.SYNC]) + g if self.rng.random() < 0.5 else g
                        self.faults["garbage"] += 1
                continue
            j = buf.find(b"\n", i)
            if j < 0:
                break
            out += buf[i:j + 1]
            i = j + 1
        del buf[:i]
        return bytes(out)

    def __getattr__(self, name):
        return getattr(self.inner, name)


def test_sil_noisy_link_keeps_every_index_and_the_exact_controller(harness):
    """The real AVR firmware over the pty with faults injected on the host side."""
    from labkit import device
    from labkit import protocol as P

    link = FaultyPort(SerialPort(open_exclusive(harness.port)), seed=5,
                      p_cmd=0.15, p_dup=0.01, p_garbage=0.01, drop=(1000, 300))
    dev = device.Device(link, timeout=1.0, boot_wait=0.0)
    try:
        link.armed = True
        pi = _pi()
        dev.upload(pi)                               # resent as needed, echo verified
        st = dev.status()
        assert (st["coef"], int(st["crc"], 16)) == ("PID", P.coef_crc(pi.vector()))
        cap = dev.run(2.5, ref=1.0)
        link.armed = False
    finally:
        dev.close()
    assert link.faults["cmd"] >= 2 and len(dev.link_log) >= 2
    k = np.round(cap.t / TS).astype(int)
    first = min(link.delivered)
    assert set((k + first).tolist()) <= set(link.delivered)      # true indices
    assert np.all(np.diff(k) > 0)
    assert cap.meta["lost"] == (k[-1] - k[0] + 1) - len(k) >= 300
    assert cap.meta["duplicates"] >= 5 and link.faults["garbage"] >= 5
    # the samples are the closed loop's: the same response as the clean simulation
    ys, _ = _quantised_loop(_pi(), 1.0, int(k[-1]) + 1)
    assert np.max(np.abs(cap["y"] - ys[k])) < 3 * 5.0 / 1024 + K * 5.0 / 255
    print(f"SIL noisy link: {len(k)} samples, lost {cap.meta['lost']}, duplicates "
          f"{cap.meta['duplicates']}, resends {len(dev.link_log)}, faults {link.faults}")
