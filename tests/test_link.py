"""Protocol 2 under faults, against the virtual firmware (labkit.device.VirtualFirmware) and
the host (labkit.device.Device), bounded in time:

- every single-bit flip of every command line (P, COMMIT, REF, U, WD; checksum and '\\n'
  included) is refused or commits exactly what was sent (exhaustive);
- bit flips, truncation and garbage host -> device: the run completes with exactly the
  controller sent (bounded, logged resends);
- device -> host: 1 % duplicated frames, 1 % garbage bursts, 300 consecutive dropped frames,
  corrupted replies: every received sample keeps its true index, the lost count is exact,
  a corrupted STATUS reply is retried;
- a controller designed for another period is refused before anything is sent.
"""

import numpy as np
import pytest

from labkit import LabkitError
from labkit import device as D
from labkit import protocol as P
from labkit.design import pid_controller

KP, TI = 0.3335, 0.21          # seed 001 3.2.2 cancellation PI (errata)


def _pi(Ts=1e-3):
    return pid_controller(KP, TI, 0.02, 10.0, Ts, umin=0.0, umax=5.0)


def _fw():
    fw = D.VirtualFirmware(D._plant_for(None))
    fw.out.clear()
    return fw


def _replies(fw) -> list[bytes]:
    out = bytes(fw.out).split(b"\n")
    fw.out.clear()
    return [l for l in out if l]


# ------------------------------------------------------------- exhaustive bit flips --
def _flips(line: bytes):
    for bit in range(8 * len(line)):
        b = bytearray(line)
        b[bit // 8] ^= 1 << (bit % 8)
        yield bytes(b)


def test_every_single_bit_flip_of_every_command_line_is_refused_or_exact():
    pi = _pi()
    vec = pi.vector()
    want_crc = P.coef_crc(vec)
    p_lines = P.chunk_params(vec)
    commit = P.format_command("COMMIT", "PID")
    header_crc = P.coef_crc(_fw().header.vector())
    assert header_crc != want_crc                      # a commit would be visible
    tally = {"refused": 0, "exact": 0, "wrong": 0}
    # P: each line flipped, the other lines and COMMIT intact; COMMIT: P intact, flipped
    for target in range(len(p_lines) + 1):
        good = p_lines[target] if target < len(p_lines) else commit
        for bad in _flips(good):
            fw = _fw()
            for i, line in enumerate(p_lines):
                fw.receive(bad if i == target else line)
            fw.receive(bad if target == len(p_lines) else commit)
            fw.receive(b"\n")                          # the next line boundary
            if fw._coef_crc == header_crc:
                tally["refused"] += 1
            elif fw._coef_crc == want_crc and fw.coef.TYPE == "PID" and \
                    np.array_equal(fw.coef.vector(), vec):
                tally["exact"] += 1
            else:
                tally["wrong"] += 1
    # REF, U, WD: the value held afterwards is the one sent or the one before
    for word, value, attr, before, held in (("REF", 1.5, "ref", 0.0, 1.5),
                                            ("U", 2.25, "u_open", 0.0, 2.25),
                                            ("WD", "500", "wd_ms", 1000, 500)):
        for bad in _flips(P.format_command(word, value)):
            fw = _fw()
            fw.receive(bad + b"\n")
            got = getattr(fw, attr)
            key = "exact" if got == held else "refused" if got == before else "wrong"
            tally[key] += 1
    n = sum(tally.values())
    print(f"{n} single-bit flips: {tally}")
    bits = 8 * (sum(map(len, p_lines)) + len(commit) + sum(
        len(P.format_command(w, v)) for w, v in (("REF", 1.5), ("U", 2.25), ("WD", "500"))))
    assert tally["wrong"] == 0 and n == bits
    # the intact lines do act (the test can see a change)
    fw = _fw()
    for line in p_lines:
        fw.receive(line)
    fw.receive(commit)
    assert fw._coef_crc == want_crc
    assert _replies(fw)[-1].startswith(b"OK COMMIT PID n=8 crc=%04X" % want_crc)


def test_a_line_without_checksum_is_refused_except_bare_ver():
    fw = _fw()
    fw.receive(b"REF 2\nSTART\nVER?\n")
    r = _replies(fw)
    assert [P.split_checksum(x.decode()).split()[:2] for x in r] == [
        ["ERR", "CRC"], ["ERR", "CRC"], ["OK", "VER"]]
    assert fw.ref == 0.0 and fw.state == "IDLE"


# -------------------------------------------------------------------- faulty links --
class FaultyLink(D.VirtualSerial):
    """The virtual port with faults on the wire.

    host -> device (``write``): with probability ``p_cmd`` a line gets one flipped bit,
    is truncated (its end lost, the next line merges with it) or gets garbage in front.
    device -> host (``read``): frames duplicated (``p_dup``), followed by garbage bursts
    (``p_garbage``), ``drop`` = (first seq, count) consecutive frames removed; replies
    with one corrupted byte (``p_reply``, or the first reply that starts with
    ``spoil_first``). ``delivered`` holds the seq of every frame passed on intact.
    """

    def __init__(self, fw, seed=0, p_cmd=0.0, p_dup=0.0, p_garbage=0.0, drop=None,
                 p_reply=0.0, spoil_first=None):
        super().__init__(fw)
        self.rng = np.random.default_rng(seed)
        self.p_cmd, self.p_dup, self.p_garbage, self.p_reply = p_cmd, p_dup, p_garbage, p_reply
        self.drop = drop
        self.spoil_first = spoil_first
        self.truncate = False
        self.pending = bytearray()
        self.delivered: list[int] = []
        self.faults = {"cmd": 0, "dup": 0, "garbage": 0, "dropped": 0, "reply": 0}
        self.armed = True

    def write(self, data):
        if self.armed and self.rng.random() < self.p_cmd and len(data) > 2:
            self.faults["cmd"] += 1
            kind = self.rng.integers(3)
            b = bytearray(data)
            if kind == 0:
                bit = int(self.rng.integers(8 * len(b)))
                b[bit // 8] ^= 1 << (bit % 8)
            elif kind == 1:
                b = b[:int(self.rng.integers(1, len(b)))]
            else:
                b = self.rng.integers(0, 256, 5, dtype=np.uint8).tobytes() + bytes(b)
            data = bytes(b)
        return super().write(data)

    def read(self, size=1):
        self.pending += super().read(size)
        out = bytearray()
        buf = self.pending
        i = 0
        while i < len(buf):
            if buf[i] == P.SYNC:                        # the virtual stream is clean: a frame
                if len(buf) - i < P.FRAME_LEN:
                    break
                frame = bytes(buf[i:i + P.FRAME_LEN])
                i += P.FRAME_LEN
                seq = P.decode_frame(frame).seq
                if self.drop and self.drop[0] <= seq < self.drop[0] + self.drop[1]:
                    self.faults["dropped"] += 1
                    continue
                out += frame
                self.delivered.append(seq)
                if self.rng.random() < self.p_dup:
                    out += frame
                    self.faults["dup"] += 1
                if self.rng.random() < self.p_garbage:
                    n = int(self.rng.integers(1, 24))
                    g = self.rng.integers(0, 256, n, dtype=np.uint8).tobytes()
                    out += (bytes([P.SYNC]) + g) if self.rng.random() < 0.5 else g
                    self.faults["garbage"] += 1
                continue
            j = buf.find(b"\n", i)
            if j < 0:
                break
            line = bytearray(buf[i:j + 1])
            i = j + 1
            spoil = self.armed and (self.rng.random() < self.p_reply or (
                self.spoil_first is not None and line.startswith(self.spoil_first)))
            if spoil and len(line) > 3:
                if self.spoil_first is not None and line.startswith(self.spoil_first):
                    self.spoil_first = None
                if self.truncate:                    # the end of the line lost, '\n' too
                    line = line[:int(self.rng.integers(1, len(line) - 1))]
                else:
                    k = int(self.rng.integers(len(line) - 1))
                    line[k] ^= 0x10
                self.faults["reply"] += 1
            out += line
        del buf[:i]
        return bytes(out)


def _device(link):
    return D.Device(link, firmware=link.firmware, timeout=0.5)


def test_one_corrupted_byte_in_a_status_reply_is_retried():
    fw = D.VirtualFirmware(D._plant_for(None))
    link = FaultyLink(fw, spoil_first=b"OK STATUS")
    d = _device(link)
    st = d.status()                                  # no ValueError: resent, logged
    assert st["state"] == "IDLE" and link.faults["reply"] == 1
    assert len(d.link_log) == 1 and "STATUS?" in d.link_log[0] and "resent" in d.link_log[0]
    d.close()


def test_a_truncated_reply_is_retried():
    """A reply whose end (and '\n') was lost merges with the next line: timed out, resent."""
    fw = D.VirtualFirmware(D._plant_for(None))
    link = FaultyLink(fw, seed=3, spoil_first=b"OK STATUS")
    link.truncate = True
    d = _device(link)
    st = d.status()
    assert st["state"] == "IDLE" and st["coef"] == "PID" and link.faults["reply"] == 1
    assert 1 <= len(d.link_log) <= D.RETRIES
    assert d.status()["state"] == "IDLE" and d.ping() is None     # and the link is in step
    d.close()


def test_a_reset_is_seen_even_when_its_banner_is_spoilt():
    fw = D.VirtualFirmware(D._plant_for(None))
    link = FaultyLink(fw)
    d = _device(link)
    d.set_output(1.0)
    d.start()
    d.read(0.05)
    link.spoil_first = b"# labkit-fw"             # one corrupted byte in the boot banner
    fw.boot()
    with pytest.raises(D.DeviceResetError, match="reset mid-session"):
        d.read(0.1)
    assert link.faults["reply"] == 1
    d.close()


def test_a_link_that_corrupts_every_reply_ends_in_a_clear_error():
    fw = D.VirtualFirmware(D._plant_for(None))
    link = FaultyLink(fw)
    d = _device(link)
    link.p_reply = 1.0
    with pytest.raises(D.LinkError, match=r"'STATUS\?'.*4 times.*too noisy"):
        d.status()
    assert len(d.link_log) == D.RETRIES                 # bounded: 3 resends, each logged
    link.p_reply = 0.0
    d.close()


def test_corrupted_commit_reply_is_verified_not_resent_blindly():
    fw = D.VirtualFirmware(D._plant_for(None))
    link = FaultyLink(fw, spoil_first=b"OK COMMIT")
    d = _device(link)
    pi = _pi()
    d.upload(pi)                                     # the echo was spoilt: STATUS? decides
    assert fw._coef_crc == P.coef_crc(pi.vector()) and fw.coef.TYPE == "PID"
    assert link.faults["reply"] == 1 and d.link_log == []   # committed: nothing resent
    d.close()


def test_commit_echo_that_differs_is_caught():
    """A board that commits something else than what was sent (a value mis-parsed): the
    host sees it in the echo, uploads again, and refuses to go on when it persists."""

    class OffByOneUlp(D.VirtualFirmware):
        def _c_p(self, args):
            rep = super()._c_p(args)
            i = int(args[0])
            self.shadow[i] = float(np.nextafter(np.float32(self.shadow[i]), np.float32(9)))
            return rep
        _COMMANDS = {**D.VirtualFirmware._COMMANDS, "P": _c_p}

    fw = OffByOneUlp(D._plant_for(None))
    d = D.Device(D.VirtualSerial(fw), firmware=fw)
    with pytest.raises(D.LinkError, match="board holds PID n=8 crc=.*sent PID n=8"):
        d.upload(_pi())
    assert len(d.link_log) == D.RETRIES
    d.close()


def test_host_to_device_bit_flips_truncation_garbage_run_completes_exactly():
    fw = D.VirtualFirmware(D._plant_for(None))
    link = FaultyLink(fw, seed=7, p_cmd=0.25)
    d = _device(link)
    pi = _pi()
    d.upload(pi)
    cap = d.step(0.0, 1.0, t_step=0.1, duration=1.0)
    assert link.faults["cmd"] >= 3 and len(d.link_log) >= 3
    link.armed = False
    assert fw._coef_crc == P.coef_crc(pi.vector())   # exactly the controller sent
    assert np.array_equal(fw.coef.vector(), pi.vector())
    assert len(cap) == 1000 and cap.meta["lost"] == 0
    assert np.all(cap["r"][:100] == 0.0) and np.all(cap["r"][100:] == 1.0)
    assert fw.state == "IDLE"                        # STOP arrived
    d.close()


@pytest.mark.parametrize("seed", [11, 12])
def test_noisy_stream_every_sample_keeps_its_true_index_and_lost_is_exact(seed):
    """10 s at 1 kHz from the virtual firmware: 1 % duplicated frames, 1 % garbage bursts,
    300 consecutive frames dropped (seq 4000..4299) and 0.2 % corrupted replies."""
    fw = D.VirtualFirmware(D._plant_for(None))
    link = FaultyLink(fw, seed=seed, p_dup=0.01, p_garbage=0.01, drop=(4000, 300),
                      p_reply=0.002)
    d = _device(link)
    d.set_output(1.0)
    cap = d.run(10.0, ref=0.0)
    link.armed = False
    k = np.round(cap.t / d.Ts).astype(int)
    delivered = sorted(set(link.delivered))
    first = delivered[0]
    # every sample's index is the seq (period since START) of the frame it came from
    got = set((k + first).tolist())
    assert got <= set(delivered)
    assert np.all(np.diff(k) > 0)                     # no sample twice, none out of order
    span = [s for s in delivered if s <= k[-1] + first]
    assert len(got) >= len(span) - 3                 # a noise frame may eat a real one
    assert cap.meta["lost"] == (k[-1] - k[0] + 1) - len(k) >= 300
    assert cap.meta["duplicates"] >= 50 and link.faults["garbage"] >= 50
    assert not np.any(np.isin(np.arange(4000, 4300) - first, k))
    print(f"seed {seed}: {len(k)} samples, lost {cap.meta['lost']}, duplicates "
          f"{cap.meta['duplicates']}, rejected {cap.meta['rejected']}, corrupt "
          f"{cap.meta['corrupt']}, resends {cap.meta['resends']}, faults {link.faults}")
    d.close()


# ------------------------------------------------------------------ period check --
def test_upload_refuses_a_controller_of_another_period():
    with D.connect() as dev:                        # the virtual board, 1 kHz
        c = _pi(Ts=2e-3)
        c.Ts = 0.002                                # what every controller will carry
        sent = len(dev.firmware.out)
        with pytest.raises(LabkitError, match=r"Ts = 0\.002 s \(500 Hz\).*Ts = 0\.001 s "
                                              r"\(1000 Hz\)"):
            dev.upload(c)
        with pytest.raises(D.DevicePeriodError):
            dev.upload(c)
        assert dev.firmware._shadow_end == 0 and len(dev.firmware.out) == sent   # nothing sent
        ok = _pi()
        ok.Ts = 0.001
        dev.upload(ok)                               # the board's own period: accepted
        assert dev.firmware.coef.TYPE == "PID"


@pytest.mark.parametrize("tok,want", [
    ("0x1.8p+0", 1.5), ("-0x1.a04f44p-11", float(np.float32(-0.000794047606))),
    ("0x1p-149", 2.0 ** -149), ("5", 5.0), ("-0x0p+0", -0.0), ("0x.8p+0", 0.5),
    ("0x1ffffffp+0", "SYNTAX"), ("0x1.fffffffp+0", "SYNTAX"), ("0x1p+128", "SYNTAX"),
    ("0x1.8p-149", "SYNTAX"), ("0x1.8p", "SYNTAX"), ("0x1.8", "SYNTAX"), ("nan", "RANGE")])
def test_virtual_firmware_parses_numbers_as_the_c_firmware(tok, want):
    """The same tokens as firmware/tests/test_core.c: hex floats exact or refused."""
    fw = _fw()
    fw.receive(P.add_checksum(f"REF {tok}").encode() + b"\n")
    reply = P.split_checksum(_replies(fw)[-1].decode())
    if isinstance(want, str):
        assert reply.split()[:2] == ["ERR", want]
        assert fw.ref == 0.0
    else:
        assert reply == "OK REF" and fw.ref == want
        assert np.signbit(fw.ref) == np.signbit(want)


def test_start_verifies_the_committed_controller_first():
    """Before START the host compares STATUS?'s coef CRC with what it uploaded: a board
    holding anything else (here changed behind the host's back) is not started."""
    fw = D.VirtualFirmware(D._plant_for(None))
    d = D.Device(D.VirtualSerial(fw), firmware=fw)
    d.upload(_pi())
    other = pid_controller(2 * KP, TI, 0.0, 10.0, 1e-3, umin=0.0, umax=5.0).vector()
    for line in P.chunk_params(other):
        fw.receive(line)
    fw.receive(P.format_command("COMMIT", "PID"))
    fw.out.clear()
    with pytest.raises(D.LinkError, match="not starting.*holds PID n=8 crc=.*but PID n=8"):
        d.start()
    assert fw.state == "IDLE"
    d.upload(_pi())                                  # uploaded again: verified, starts
    d.start()
    assert fw.state == "RUN"
    d.close()
