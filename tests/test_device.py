"""labkit.device: the virtual device behind the real protocol, pyserial on a pty, discovery."""

import os
import select
import threading
import time
import tty
from types import SimpleNamespace

import numpy as np
import pytest

from labkit import device as D
from labkit import protocol as P
from labkit.io import load
from labkit.controllers import PID, SOS
from labkit.device import (DeviceError, DeviceFaultError, DeviceNotFoundError,
                           DeviceResetError, DeviceTimeoutError)
from labkit.boards import ARDUINO_UNO
from labkit.design import pid_controller

KP, TI = 0.3335, 0.21          # seed 001 3.2.2 cancellation PI (errata)


def _pi(h=1e-3):
    return pid_controller(KP, TI, 0.0, 10.0, h, umin=0.0, umax=5.0)


@pytest.fixture
def dev():
    d = D.connect()
    yield d
    d.close()


def test_handshake_and_status(dev):
    info = dev.version()
    assert info["proto"] == "2" and info["fw"] == D.FW_VERSION
    assert dev.rate == 1000.0 and dev.Ts == 1e-3
    assert dev.board.adc_bits == 10 and dev.board.adc_max == 5.0 and dev.board.pwm_bits == 8
    st = dev.status()
    assert st["state"] == "IDLE" and st["fault"] == "NONE" and st["wd"] == "1000"
    # the committed controller (the header's at boot): type, length, CRC-16 of its vector
    hv = dev.firmware.header.vector()
    assert (st["coef"], int(st["n"]), int(st["crc"], 16)) == ("PID", hv.size, P.coef_crc(hv))
    assert dev.selftest() == "OK SELFTEST pass n=32"


def test_step_response_matches_closed_loop_simulation(dev):
    import control as ct

    pi = _pi()
    dev.upload(pi)
    assert dev.status()["mode"] == "PID"
    cap = dev.step(0.0, 2.0, t_step=0.1, duration=1.5)
    assert len(cap) == 1500 and cap.meta["lost"] == 0 and cap.meta["corrupt"] == 0
    assert np.all(cap["r"][:100] == 0.0) and np.all(cap["r"][100:] == 2.0)
    G = ct.c2d(ct.tf([1.2592], [0.21, 1.0], name="G"), 1e-3, "zoh")
    C = ct.tf([KP + float(pi.ki), float(pi.ki) - KP], [1.0, -1.0], 1e-3, name="C")
    T = ct.feedback(C * G, 1, name="T")
    sim = ct.forced_response(T, T=cap.t, U=cap["r"]).outputs
    b = ARDUINO_UNO
    adc_lsb = (b.adc_max - b.adc_min) / 1023
    pwm_lsb = (b.u_max - b.u_min) / 255
    # within the quantisation: half an ADC step plus half a PWM step through the DC gain
    assert np.max(np.abs(cap["y"] - sim)) < 0.5 * adc_lsb + 0.5 * pwm_lsb * 1.2592 + 1e-3
    assert np.all(cap["u"] >= 0.0) and np.max(cap["u"]) < 5.0


def test_open_loop_output_and_ref_function(dev):
    dev.set_output(2.0)
    assert dev.status()["mode"] == "OPEN"
    cap = dev.run(1.0)
    assert np.all(cap["u"] == 2.0)
    assert abs(cap["y"][-1] - 2.0 * 1.2592 * (1 - np.exp(-1.0 / 0.21))) < 0.01
    dev.upload(_pi())
    cap = dev.run(0.3, ref=lambda t: 1.0 + (t >= 0.1) + (t >= 0.2))
    assert cap["r"][50] == 1.0 and cap["r"][150] == 2.0 and cap["r"][250] == 3.0
    cap = dev.run(0.05, ref=np.linspace(0, 1, 50))
    assert np.allclose(cap["r"], np.round(np.linspace(0, 1, 50), 3), atol=1e-9)


def test_watchdog_silent_host_goes_safe(dev):
    dev.set_watchdog(100)
    dev.upload(_pi())
    dev.set_reference(2.0)
    dev.start()
    with pytest.raises(DeviceFaultError) as ei:
        dev.read(1.0, feed_watchdog=False)                  # the host stays silent
    assert ei.value.fault == "WATCHDOG"
    cap = ei.value.capture
    assert 95 <= len(cap) <= 100 and cap.t[-1] < 0.1        # safe within WD = 100 ms
    assert dev.firmware.u == 0.0 and dev.firmware.state == "SAFE"
    st = dev.status()
    assert st["state"] == "SAFE" and st["fault"] == "WATCHDOG"
    with pytest.raises(DeviceFaultError, match="in SAFE; not starting") as e2:
        dev.start()                                          # the host checks first
    assert e2.value.fault == "WATCHDOG" and "dev.clear()" in str(e2.value)
    with pytest.raises(DeviceError, match="in SAFE: CLEAR the fault first") as e3:
        dev.command("START")                                 # and the board refuses too
    assert e3.value.code == "STATE"
    dev.clear()
    assert dev.status()["state"] == "IDLE"
    cap = dev.run(0.5)                                       # the host pings: no fault
    assert len(cap) == 500


def _crc(raw: bytes) -> bytes:
    """``b"TEXT\n"`` -> ``b"TEXT*HH\n"`` (any bytes: the checksum is over what is sent)."""
    text = raw[:-1] if raw.endswith(b"\n") else raw
    return text + b"*%02X\n" % P.crc8(text)


def _err(dev, raw: bytes, crc: bool = True) -> str:
    dev._send(_crc(raw) if crc else raw)
    while not dev._replies:
        dev._pump()
    ok, line = dev._replies.popleft()
    assert ok and line.startswith("ERR "), line
    return line.split()[1]


def test_garbage_and_truncated_commands_get_err_and_no_actuation(dev):
    dev.set_output(0.0)
    dev.start()
    codes = [_err(dev, b"\x01\x02\xa5zz\n"), _err(dev, b"U\n"), _err(dev, b"U 4.5 7\n"),
             _err(dev, b"U abc\n"), _err(dev, b"U nan\n"), _err(dev, b"STA\n"),
             _err(dev, b"U" + b" 4" * 60 + b"\n"), _err(dev, b"WD 10\n"),
             _err(dev, b"MODE PID\n"), _err(dev, b"P 0" + b" 1" * 11 + b"\n"),
             _err(dev, b"U 4.5\n", crc=False), _err(dev, b"\x01\x02zz\n", crc=False),
             _err(dev, b"U 4.5*00\n", crc=False), _err(dev, b"U 0x1.8p+0x\n"),
             _err(dev, b"U 0x1.fffffffp+0\n"), _err(dev, b"U 1\x00\n")]
    assert codes == ["SYNTAX", "SYNTAX", "SYNTAX", "SYNTAX", "RANGE", "UNKNOWN", "TOOLONG",
                     "RANGE", "STATE", "SYNTAX", "CRC", "CRC", "CRC", "SYNTAX", "SYNTAX", "CRC"]
    cap = dev.read(0.2)
    assert np.all(cap["u"] == 0.0) and dev.firmware.u_open == 0.0
    assert dev.status()["wd"] == "1000"
    dev.stop()


def test_unstable_coefficients_refused(dev):
    good = _pi()
    dev.upload(good)
    vec = SOS(1.0, [[1, 0, 0, -0.5, 0.0]], 0.0, 5.0).vector()
    vec[6] = 1.01                                            # a2 = 1.01: poles outside
    for line in P.chunk_params(vec):
        dev.command(*P.split_checksum(line.decode().rstrip("\n")).split())
    with pytest.raises(DeviceError) as ei:
        dev.command("COMMIT", "SOS")
    assert ei.value.code == "BADCOEF" and "unstable" in ei.value.text
    assert dev.firmware.coef.TYPE == "PID"                  # the old set stays in use
    dev.command("P", 0, *good.vector()[:4])                 # too few values
    with pytest.raises(DeviceError, match="wrong size"):
        dev.command("COMMIT", "PID")
    dev.command("P", 4, *good.vector()[4:])                 # slots 0..3 not written again
    with pytest.raises(DeviceError, match="values missing"):
        dev.command("COMMIT", "PID")
    assert np.array_equal(dev.firmware.coef.vector(), good.vector())
    dev.set_mode("SOS")
    with pytest.raises(DeviceError, match="no SOS coefficients"):
        dev.start()


def test_log_holds_every_frame_and_stop_at_close(tmp_path):
    log = tmp_path / "run.csv"
    d = D.connect(log=log)
    d.upload(_pi())
    c1 = d.step(0.0, 1.0, 0.05, 0.3)
    c2 = d.run(0.2, ref=1.5)
    d.start()                                                # left running ...
    d.read(0.05)
    fw = d.firmware
    d.close()                                                # ... close commands STOP
    assert fw.state == "IDLE" and fw.u == 0.0
    got = load(log)
    assert len(got) == d.parser.frames >= 550
    assert np.array_equal(got["y"][:300], c1["y"]) and np.array_equal(got["y"][300:500], c2["y"])
    assert np.all(np.diff(got.t) > 0) and got["run"][-1] == 3


def test_context_manager_stops_on_error():
    with pytest.raises(ZeroDivisionError):
        with D.connect() as d:
            d.set_output(3.0)
            d.start()
            d.read(0.05)
            fw = d.firmware
            1 / 0
    assert fw.state == "IDLE" and fw.u == 0.0


def test_reset_mid_stream_raises_and_log_keeps_samples(tmp_path):
    d = D.connect(log=tmp_path / "reset.csv")
    d.upload(_pi())
    d.set_reference(1.0)
    d.start()
    d.read(0.1)
    d.firmware.boot()                                        # power glitch: banner
    with pytest.raises(DeviceResetError, match="100 samples"):
        d.read(0.1)
    assert len(load(tmp_path / "reset.csv")) == 100
    d.close()


class _Corrupting(D.VirtualSerial):
    """Flip one byte of frame 10 and drop frame 20 on the way to the host."""

    def __init__(self, fw):
        super().__init__(fw)
        self.sent = 0

    def read(self, size=1):
        data = bytearray(super().read(size))
        out = bytearray()
        i = 0
        while i < len(data):
            if data[i] == P.SYNC and len(data) - i >= P.FRAME_LEN:
                frame = data[i:i + P.FRAME_LEN]
                self.sent += 1
                if self.sent == 10:
                    frame[3] ^= 0x40
                if self.sent != 20:
                    out += frame
                i += P.FRAME_LEN
            else:
                out.append(data[i])
                i += 1
        return bytes(out)


def test_corrupt_and_lost_frames_counted():
    fw = D.VirtualFirmware(D._plant_for(None))
    d = D.Device(_Corrupting(fw), firmware=fw)
    d.set_output(1.0)
    cap = d.run(0.1)
    assert cap.meta["corrupt"] == 1 and cap.meta["lost"] == 2
    assert len(cap) == 98 and cap.t[-1] == pytest.approx(0.099)
    d.close()


def test_version_mismatch_fails_early():
    class Fw3(D.VirtualFirmware):
        def _c_ver(self, args):
            return super()._c_ver(args).replace("proto=2", "proto=3")
        _COMMANDS = {**D.VirtualFirmware._COMMANDS, "VER?": _c_ver}

    fw = Fw3(D._plant_for(None))
    with pytest.raises(P.ProtocolError, match="speaks protocol '3'"):
        D.Device(D.VirtualSerial(fw), firmware=fw)


class _Proto1Firmware(D.VirtualFirmware):
    """A board still running protocol-1 firmware: no checksums, ERR UNKNOWN to "VER?*HH"."""

    def _reply(self, text):
        self.out += text.replace("proto=2", "proto=1").encode() + b"\n"

    def _line(self, raw):
        if raw == b"VER?":
            self._reply(self._c_ver([]))
        else:
            self._reply("ERR UNKNOWN unknown command")


def test_a_protocol_1_board_is_named_not_a_bad_link():
    fw = _Proto1Firmware(D._plant_for(None))
    with pytest.raises(P.ProtocolError, match="speaks protocol '1'.*flash the firmware"):
        D.Device(D.VirtualSerial(fw), firmware=fw)


def test_discovery_lists_ports(monkeypatch):
    from serial.tools import list_ports

    def port(dev, vid=None, pid=None, desc="n/a"):
        return SimpleNamespace(device=dev, vid=vid, pid=pid, description=desc)

    monkeypatch.setattr(list_ports, "comports",
                        lambda: [port("/dev/ttyS0"), port("/dev/ttyUSB3", 0x10C4, 0xEA60, "CP2102")])
    with pytest.raises(DeviceNotFoundError) as ei:
        D.find_port()
    msg = str(ei.value)
    assert "/dev/ttyS0 (no USB id)" in msg and "/dev/ttyUSB3 (10C4:EA60, CP2102)" in msg
    assert "2341:0043" in msg and "1A86:7523" in msg and "0403:6001" in msg
    monkeypatch.setattr(list_ports, "comports",
                        lambda: [port("/dev/ttyS0"), port("/dev/ttyACM0", 0x2341, 0x0043)])
    assert D.find_port() == "/dev/ttyACM0"
    monkeypatch.setattr(list_ports, "comports",
                        lambda: [port("/dev/ttyACM0", 0x2341, 0x0043),
                                 port("/dev/ttyUSB0", 0x1A86, 0x7523)])
    with pytest.raises(DeviceNotFoundError, match="several"):
        D.connect(port="auto")


def test_open_error_names_the_port():
    with pytest.raises(DeviceNotFoundError, match="/dev/nonexistent-labkit"):
        D.connect(port="/dev/nonexistent-labkit")


class PtyBench(threading.Thread):
    """The virtual firmware served in real time on the master side of a pseudo-terminal."""

    def __init__(self, answer=True):
        super().__init__(daemon=True)
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.path = os.ttyname(slave)
        self._slave = slave
        self.fw = D.VirtualFirmware(D._plant_for(None))
        self.answer = answer
        self.halt = False
        self.received = bytearray()               # every byte the host sent

    def run(self):
        fw, t0, done = self.fw, time.monotonic(), 0
        while not self.halt:
            r, _, _ = select.select([self.master], [], [], 0.0005)
            if r:
                try:
                    data = os.read(self.master, 4096)
                except OSError:
                    return
                self.received += data
                if self.answer:
                    fw.receive(data)
            due = int((time.monotonic() - t0) * fw.rate)
            if due > done:
                fw.advance(due - done)
                done = due
            if self.answer and fw.out:
                os.write(self.master, bytes(fw.out))
                fw.out.clear()

    def close(self):
        self.halt = True
        self.join(2)
        os.close(self.master)
        os.close(self._slave)


def test_pyserial_over_a_pty_streams_without_loss(tmp_path):
    bench = PtyBench()
    bench.start()
    try:
        with D.connect(port=bench.path, timeout=1.0,
                       log=tmp_path / "pty.csv") as d:
            assert d.info["proto"] == "2" and d.port == bench.path
            d.upload(_pi())
            cap = d.step(0.0, 1.0, t_step=0.05, duration=0.3)
        assert len(cap) == 300 and cap.meta["lost"] == 0 and cap.meta["corrupt"] == 0
        assert cap["r"][0] == 0.0 and cap["r"][-1] == 1.0 and cap["y"][-1] > 0.3
        assert bench.fw.state == "IDLE"                      # STOP at close
        assert len(load(tmp_path / "pty.csv")) >= 300        # every frame logged
    finally:
        bench.close()


def test_second_client_on_the_port_fails_clearly_and_sends_nothing():
    """Two processes on one port: the second gets DevicePortBusyError naming the port and
    the holder, and never writes to the board; the first's run completes."""
    import subprocess
    import sys

    bench = PtyBench()
    bench.start()
    try:
        code = ("import labkit.device as D\n"
                "from labkit.design import pid_controller\n"
                f"d = D.connect(port={bench.path!r}, boot_wait=0.0, log=False)\n"
                "d.upload(pid_controller(0.3335, 0.21, 0.0, 10.0, 1e-3, umin=0.0, umax=5.0))\n"
                "print('connected', flush=True)\n"
                "cap = d.run(2.0, ref=1.0)\n"
                "d.close()\n"
                "print('done', len(cap), cap.meta['lost'], flush=True)\n")
        first = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True)
        try:
            assert first.stdout.readline().strip() == "connected", first.stderr.read()
            before = bytes(bench.received)
            with pytest.raises(D.DevicePortBusyError) as ei:
                D.connect(port=bench.path, boot_wait=0.0, timeout=0.5, log=False)
            msg = str(ei.value)
            assert bench.path in msg and f"pid {first.pid}" in msg and "in use" in msg
            out, err = first.communicate(timeout=60)
        finally:
            if first.poll() is None:
                first.kill()
                first.wait()
        assert first.returncode == 0, err
        assert out.split() == ["done", "2000", "0"]        # the first run completed
        # the second client wrote nothing: one handshake (one VER?) in all the traffic
        text = bytes(bench.received).decode("ascii", "replace")
        assert text.count("VER?") == 1 and before in bytes(bench.received)
        assert bench.fw.state == "IDLE"
    finally:
        bench.close()


def test_serial_timeout_is_clear():
    bench = PtyBench(answer=False)
    bench.start()
    try:
        with pytest.raises(DeviceTimeoutError, match="no reply to 'VER\\?' within 0.3 s"):
            D.connect(port=bench.path, boot_wait=0.0, timeout=0.3, log=False)
    finally:
        bench.close()


def test_bench_names_and_errors():
    with pytest.raises(D.LabkitError, match="choose 'thermal'"):
        D.connect(bench="pendulum")
    with pytest.raises(D.LabkitError, match="only apply to the virtual"):
        D.connect(port="/dev/ttyACM0", bench="motor")


@pytest.mark.parametrize("kwargs,msg", [
    ({"duration": -1.0}, "duration must be at least one control period"),
    ({"duration": 0.0}, "duration must be at least one control period"),
    ({"duration": float("nan")}, "duration must be at least one control period"),
    ({"duration": "long"}, "duration must be a number"),
    ({"duration": 0.01, "ref": "abc"}, "ref must be a number"),
    ({"duration": 0.01, "ref": lambda t: "x"}, "ref: the function must return a number"),
])
def test_run_bad_arguments_are_clear_errors(dev, kwargs, msg):
    with pytest.raises(D.LabkitError, match=msg):
        dev.run(**kwargs)
    assert dev.status()["state"] == "IDLE"         # nothing was started
    cap = dev.step(0.0, 1.0, t_step=0.005, duration=0.01)   # the device is still usable
    assert len(cap) == 10


def test_log_that_cannot_be_created_is_a_clear_error(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(D.LabkitError, match="cannot create the log file .*log=False"):
        D.connect(log=tmp_path / "file" / "run.csv")     # a path under a file


def test_default_log_path_names_the_port():
    p = D.default_log_path("/dev/ttyACM0")
    assert p.parent.name == "logs" and p.name.startswith("ttyACM0-") and p.suffix == ".csv"
    assert not p.exists()


def _doctor(capsys, answer: bool, timeout: str):
    from labkit import cli

    bench = PtyBench(answer=answer)
    bench.start()
    try:
        rc = cli.main(["doctor", "--port", bench.path, "--timeout", timeout])
    finally:
        bench.close()
    return rc, capsys.readouterr().out, bench.path


def test_doctor_ok_and_port_handshake(capsys):
    rc, out, path = _doctor(capsys, True, "1")
    assert f"virtual device: handshake fw={D.FW_VERSION} proto=2" in out
    assert f"board on {path}: fw={D.FW_VERSION} proto=2" in out
    assert rc == 0 and "the installation is fine" in out


def test_doctor_says_what_to_fix(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("LABKIT_DATA", str(tmp_path / "nodata"))
    rc, out, path = _doctor(capsys, False, "0.3")
    assert rc == 1
    assert "shipped data missing" in out and "python -m labkit data regenerate" in out
    assert f"handshake with {path} failed" in out and "flash the labkit firmware" in out


@pytest.mark.parametrize("bench,rate,adc_max", [("thermal", 1.0, 1.1), ("motor", 1000.0, 10.0),
                                                ("circuit", 1000.0, 3.0)])
def test_other_benches_behind_the_same_protocol(bench, rate, adc_max):
    with D.connect(bench=bench) as d:
        assert d.rate == rate and d.board.adc_max == adc_max
        d.set_output(1.0)
        cap = d.run(20 / rate)
        assert len(cap) == 20 and np.all(cap["u"] == 1.0)
        assert d.firmware.plant.name != "motor-first-order"


def test_garbage_collected_device_stops_the_actuator():
    import gc

    d = D.connect()
    d.set_output(3.0)
    d.start()
    d.read(0.02)
    fw = d.firmware
    del d
    gc.collect()
    assert fw.state == "IDLE" and fw.u == 0.0


def test_interpreter_exit_stops_the_actuator():
    import subprocess
    import sys

    bench = PtyBench()
    bench.start()
    try:
        code = ("import labkit.device as D\n"
                f"d = D.connect(port={bench.path!r}, boot_wait=0.0, log=False)\n"
                "d.set_output(3.0)\nd.start()\nd.read(0.05)\n"
                "print('running', flush=True)\n")          # exits without close()
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                             timeout=60)
        assert out.returncode == 0 and "running" in out.stdout, out.stderr
        deadline = time.monotonic() + 2.0
        while bench.fw.state == "RUN" and time.monotonic() < deadline:
            time.sleep(0.01)
        assert bench.fw.state == "IDLE" and bench.fw.u == 0.0
    finally:
        bench.close()


def test_nan_guard_trips_fault_nan(dev):
    dev.upload(PID(3e38, 0.0, 0.0, 0.0, 0.0, 0.0, 5.0, 0))  # kp*e overflows to +Inf
    with pytest.raises(DeviceFaultError) as ei:
        dev.run(0.1, ref=2.0)
    assert ei.value.fault == "NAN"
    assert ei.value.capture.meta["empty"]                   # tripped before the first frame
    assert dev.status()["fault"] == "NAN" and dev.firmware.u == 0.0


def test_line_length_limit_is_96_with_the_newline(dev):
    line = "PING" + " " * 88                     # 92 characters + "*HH" + '\n' = 96
    dev._send(_crc(line.encode()))
    while not dev._replies:
        dev._pump()
    assert dev._replies.popleft() == (True, "OK PING")
    assert _err(dev, (line + " ").encode() + b"\n") == "TOOLONG"   # 97
    assert dev.status()["state"] == "IDLE"


def test_connect_to_a_device_left_streaming():
    fw = D.VirtualFirmware(D._plant_for(None))
    fw.receive(_crc(b"MODE OPEN") + _crc(b"U 1") + _crc(b"START"))  # a former session: running
    fw.advance(50)                                           # replies + frames still queued
    d = D.Device(D.VirtualSerial(fw), firmware=fw)
    assert fw.state == "IDLE" and d.status()["state"] == "IDLE"   # the handshake stopped it
    d.close()


def test_slow_loop_gets_a_watchdog_of_four_periods():
    with D.connect(bench="thermal") as d:                    # 1 Hz loop, WD 1000 ms default
        d.set_output(2.0)
        cap = d.run(10.0)
        assert len(cap) == 10 and d.status()["wd"] == "4000"
