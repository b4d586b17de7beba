"""Issue 21, the link: every reproduction of the probe as a test on the virtual firmware
(frames lost before the first one, lost or merged replies while the watchdog runs, damaged
fault lines, a board left in SAFE, stale shadows, a run-time update through an error CRC-8
misses, a port another program holds open)."""

from __future__ import annotations

import os
from pathlib import Path
import pty
import subprocess
import sys

import numpy as np
import pytest

from labkit import device as D
from labkit import protocol as P
from labkit.design import pid_controller
from labkit.port import DevicePortBusyError, open_exclusive, port_holders
from labkit.virtual.firmware import NoisySerial

KP, TI = 0.3335, 0.21


def _pi(kp=KP):
    return pid_controller(kp, TI, 0.02, 10.0, 1e-3, umin=0.0, umax=5.0)


#: the virtual port with scripted faults (on_write, on_line, drop, after_frame): the one
#: mechanism the link tests and the link probe (labkit.benchmarks.link_probe) inject by
Wire = NoisySerial


def _dev(wire, **kw):
    return D.Device(wire, firmware=wire.firmware, **kw)


def _fw():
    return D.VirtualFirmware(D._plant_for(None))


def _once(pred, change):
    """A hook that changes the first item matching pred, then passes everything."""
    state = {"done": False}

    def hook(item):
        if not state["done"] and pred(item):
            state["done"] = True
            return change(item)
        return item
    hook.state = state
    return hook


# ------------------------------------------------------------------ L1: exact indices --
def test_lost_leading_frames_keep_every_sample_at_its_true_index():
    clean = _dev(Wire(_fw()))
    clean.upload(_pi())
    ref = clean.step(0.0, 1.0, t_step=0.1, duration=0.5)
    wire = Wire(_fw(), drop={0, 1, 2})                 # the first three frames after START
    d = _dev(wire)
    d.upload(_pi())
    cap = d.step(0.0, 1.0, t_step=0.1, duration=0.5)
    assert cap.meta["lost"] == 3 and len(cap) == 497
    assert np.allclose(cap.t, ref.t[3:], rtol=0, atol=1e-12)      # t[0] = 3 Ts, not 0
    for ch in ("r", "y", "u"):
        assert np.array_equal(cap[ch], ref[ch][3:]), ch
    assert np.all(cap["r"][cap.t < 0.1 - 1e-9] == 0.0) and np.all(cap["r"][cap.t >= 0.1] == 1.0)


# --------------------------------------------- L2/L3/L5: waits shorter than the watchdog --
def _kill_first(prefix):
    return _once(lambda line: P.split_checksum_bytes(line.rstrip(b"\n")).startswith(prefix)
                 if line.rstrip(b"\n").count(b"*") == 1 else False, lambda line: None)


@pytest.mark.parametrize("prefix", [b"OK START", b"OK PING", b"OK REF"])
def test_a_lost_reply_while_running_is_settled_before_the_watchdog(prefix):
    hook = _kill_first(prefix)
    wire = Wire(_fw(), on_line=hook)
    d = _dev(wire)                                     # timeout 2 s > the 1 s watchdog
    d.upload(_pi())
    cap = d.step(0.0, 1.0, t_step=0.1, duration=1.5)
    assert hook.state["done"]
    # the step was sent (late by the resend when START's reply was lost: r records when)
    assert len(cap) == 1500 and np.all(cap["r"][:100] == 0.0) and np.all(cap["r"][300:] == 1.0)
    assert wire.firmware.state == "IDLE" and wire.firmware.fault == "NONE"
    assert d.reply_timeout() == 2.0                    # idle again: the full timeout


def _flip_newline(pred):
    """The first written line matching pred loses its '\\n' (one flipped bit): it sits
    unterminated in the board's buffer."""
    return _once(pred, lambda data: data[:-1] + bytes([data[-1] ^ 0x01]))


def test_a_flipped_stop_terminator_neither_faults_nor_fails_the_next_run():
    hook = _flip_newline(lambda data: data.startswith(b"STOP*"))
    wire = Wire(_fw(), on_write=hook)
    d = _dev(wire)
    hook.state["done"] = False                         # (the handshake's STOP passes)
    d.upload(_pi())
    cap = d.run(0.3, ref=1.0)
    assert hook.state["done"] and len(cap) == 300
    assert wire.firmware.state == "IDLE" and wire.firmware.fault == "NONE"
    assert len(d.run(0.2, ref=1.0)) == 200             # the next run starts
    assert any("no reply" in m for m in d.link_log)


# ----------------------------------------------------------- L4: no concatenation --
def test_a_long_p_line_with_a_flipped_terminator_is_ended_and_resent():
    pi = _pi()
    hook = _flip_newline(lambda data: data.startswith(b"P ") and len(data) > 48)
    wire = Wire(_fw(), on_write=hook)
    d = _dev(wire)
    d.upload(pi)                                       # no ERR TOOLONG, no abort
    assert hook.state["done"]
    assert wire.firmware._coef_crc == P.coef_crc(pi.vector())
    assert b"\n" in wire.writes                        # the lone newline that ended it
    i = wire.writes.index(b"\n")
    assert wire.writes[i + 1].startswith(b"P ")        # then the resend, on a fresh line


# ---------------------------------------- L6 and the end of a run: every fault reported --
def _trip_at(fw, seq_at, fault):
    def after(seq):
        if seq == seq_at and fw.state == "RUN":
            fw._trip(fault)
    return after


@pytest.mark.parametrize("spoil", ["word", "hash", "lost"])
def test_a_damaged_or_lost_fault_line_is_still_a_fault(spoil):
    fw = _fw()

    def on_line(line):
        if not line.startswith(b"# FAULT"):
            return line
        if spoil == "lost":
            return None
        b = bytearray(line)
        b[9 if spoil == "word" else 0] ^= 0x04         # "# FAULT JAN" / "' FAULT NAN"
        return bytes(b)
    wire = Wire(fw, on_line=on_line, after_frame=_trip_at(fw, 200, "NAN"))
    d = _dev(wire)
    d.upload(_pi())
    with pytest.raises(D.DeviceFaultError) as ei:
        d.run(1.0, ref=1.0)
    assert ei.value.fault == "NAN"
    assert len(ei.value.capture) >= 201 and ei.value.capture.t[200] == pytest.approx(0.2)


def test_a_run_that_ends_with_the_board_in_safe_raises():
    fw = _fw()
    wire = Wire(fw, on_line=lambda line: None if line.startswith(b"# FAULT") else line,
                after_frame=_trip_at(fw, 299, "WATCHDOG"))
    d = _dev(wire)
    d.upload(_pi())
    with pytest.raises(D.DeviceFaultError, match="in SAFE at the end of the run") as ei:
        d.run(0.3, ref=1.0)
    assert ei.value.fault == "WATCHDOG" and len(ei.value.capture) == 300


# ------------------------------------------- L7/L9: a board left in SAFE, the handshake --
def _safe_fw():
    fw = _fw()
    fw.receive(P.format_command("START"))
    fw.advance(1500)                                   # nobody feeds the watchdog
    assert fw.state == "SAFE" and fw.fault == "WATCHDOG"
    fw.out.clear()
    return fw


def test_the_handshake_reports_a_pending_fault_and_clears_it_only_when_asked():
    fw = _safe_fw()
    with pytest.raises(D.DeviceFaultError, match="pending from an earlier session.*"
                       r"clear_fault=True") as ei:
        _dev(Wire(fw))
    assert ei.value.fault == "WATCHDOG" and fw.state == "SAFE"
    d = _dev(Wire(fw), clear_fault=True)
    assert fw.state == "IDLE" and fw.fault == "NONE"
    assert any("cleared the pending fault WATCHDOG" in m for m in d.link_log)
    d.upload(_pi())
    assert len(d.run(0.2, ref=1.0)) == 200


def test_upload_to_a_board_in_safe_is_refused_and_start_checks_the_mode():
    fw = _fw()
    d = _dev(Wire(fw))
    d.upload(_pi())
    fw.state, fw.fault = "SAFE", "WATCHDOG"           # tripped after the upload
    with pytest.raises(D.DeviceFaultError, match="is in SAFE; PID not uploaded.*dev.clear"):
        d.upload(_pi())
    d.clear()
    d.upload(_pi())
    assert fw.mode == "PID" and fw.state == "IDLE"     # upload means: IDLE, PID selected
    fw.receive(P.format_command("MODE", "OPEN"))       # behind the host's back
    fw.out.clear()
    with pytest.raises(D.LinkError, match="mode OPEN, but this session selected PID"):
        d.start()
    assert fw.state == "IDLE"                          # nothing started
    d.set_output(1.0)                                  # open loop chosen by the host: runs
    assert len(d.run(0.1)) == 100


# ------------------------------------------------------- L8: a stale shadow from a cut --
def test_a_partial_upload_left_by_a_cut_link_does_not_spoil_the_next_one():
    fw = _fw()
    big = np.arange(16, dtype=float)
    for line in P.chunk_params(big):                   # 16 values, no COMMIT: the cut
        fw.receive(line)
    fw.out.clear()
    d = _dev(Wire(fw))
    pi = _pi()
    d.upload(pi)                                       # no "wrong size: 16 values"
    assert fw._coef_crc == P.coef_crc(pi.vector())


# ---------------------------------------- L13: a run-time update through a CRC-8 collision --
def _undetected_error(line: bytes) -> bytes:
    """The P line with its first value changed and a checksum that still holds: what a
    two-bit error CRC-8 misses (63 of them in a 68-character line) delivers."""
    toks = P.split_checksum(line.decode().rstrip("\n")).split()
    toks[2] = "0x1p+1" if toks[2] != "0x1p+1" else "0x1p+2"
    return (P.add_checksum(" ".join(toks)) + "\n").encode()


def test_a_run_time_update_runs_only_after_its_echo_is_verified():
    fw = _fw()
    swaps = []
    orig = fw._COMMANDS["SWAP"]
    fw._COMMANDS = dict(fw._COMMANDS, SWAP=lambda self, args: (swaps.append(args[0]),
                                                               orig(self, args))[1])
    first_p = {"armed": False}

    def on_write(data):
        if first_p["armed"] and data.startswith(b"P 0 "):
            first_p["armed"] = False
            return _undetected_error(data)
        return data
    wire = Wire(fw, on_write=on_write)
    d = _dev(wire)
    old, new = _pi(), _pi(kp=0.5)
    d.upload(old)
    d.set_reference(1.0)
    d.start()
    d.read(0.1)
    first_p["armed"] = True
    d.upload(new)                                      # while RUN
    assert not first_p["armed"]                        # the corrupted line was sent
    assert any("echo differs" in m for m in d.link_log)
    assert swaps == [f"{P.coef_crc(new.vector()):04X}"]   # only the verified vector ran
    assert np.array_equal(fw.active.vector(), new.vector())
    d.read(0.1)
    d.stop()


# --------------------------------------------------------------- L10: exclusivity --
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc and ptys: Linux")
def test_a_port_another_program_holds_with_a_plain_open_is_refused():
    master, slave = pty.openpty()
    path = os.ttyname(slave)
    try:
        holder = subprocess.Popen(["sleep", "30"], stdin=slave)    # like cat, screen
        try:
            _until_exec(holder.pid, b"sleep")       # Popen returns before the child's exec
            assert any(f"pid {holder.pid} (sleep 30)" == h for h in port_holders(path))
            with pytest.raises(DevicePortBusyError, match=rf"pid {holder.pid} \(sleep 30\)"):
                open_exclusive(path)
            assert not _readable(master)               # nothing was sent to the board
        finally:
            holder.kill()
            holder.wait()
        # we hold the master ourselves (the simulator's end): not a competing client
        os.close(slave)
        ser = open_exclusive(path)
        ser.close()
    finally:
        os.close(master)


def _until_exec(pid: int, program: bytes, tries: int = 500) -> None:
    """Wait (a condition, not a time) until process ``pid`` runs ``program``."""
    import time
    for _ in range(tries):
        try:
            if Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")[0].endswith(program):
                return
        except OSError:
            pass
        time.sleep(0.01)
    raise AssertionError(f"pid {pid} never ran {program!r}")


def _readable(fd) -> bool:
    import select
    return bool(select.select([fd], [], [], 0.05)[0])
