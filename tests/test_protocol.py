"""labkit.protocol: commands, replies, frames with CRC-8, the streaming parser."""

import numpy as np
import pytest

from labkit import protocol as P
from labkit.protocol import DeviceError, ProtocolError, StreamParser


def test_crc8_check_value():
    # CRC-8 poly 0x07 init 0 (CRC-8/SMBUS): check value of "123456789" is 0xF4
    assert P.crc8(b"123456789") == 0xF4
    assert P.crc8(b"") == 0


def test_frame_round_trip_and_saturation():
    f = P.encode_frame(258, 1.2346, -0.5, 40.0)
    assert len(f) == P.FRAME_LEN and f[0] == 0xA5 and f[1] == 2   # seq wraps mod 256
    assert f[2:4] == (1235).to_bytes(2, "little", signed=True)    # millivolts, rounded
    assert f[8] == P.crc8(f[1:8])
    d = P.decode_frame(f)
    assert (d.seq, d.y, d.u) == (2, -0.5, 32.767)          # u saturates at int16 max
    assert P.decode_frame(P.encode_frame(0, -40.0, 0.001, 0)).r == -32.768
    bad = bytearray(f)
    bad[4] ^= 0x10
    with pytest.raises(ProtocolError, match="CRC"):
        P.decode_frame(bytes(bad))


def test_format_command_and_limits():
    assert P.format_command("REF", 1.5) == b"REF 1.5\n"
    assert P.format_command("P", 0, 0.1) == b"P 0 0.1\n"
    assert P.format_command("P", 3, np.float32(0.1)) == b"P 3 0.100000001\n"
    assert P.format_command("COMMIT", "PID") == b"COMMIT PID\n"
    with pytest.raises(ProtocolError, match="at most 96"):
        P.format_command("P", 0, *([1.23456789e-5] * 10))
    with pytest.raises(ProtocolError, match="non-finite"):
        P.format_command("REF", float("nan"))


def test_chunk_params_fit_and_reassemble():
    vals = np.float32(np.random.default_rng(0).normal(0, 1e3, 61))
    lines = P.chunk_params(vals)
    assert len(lines) > 1 and all(len(l) <= P.MAX_LINE for l in lines)
    assert all(len(l.split()) <= 2 + P.MAX_P_VALUES for l in lines)
    zeros = P.chunk_params(np.zeros(20, np.float32))      # short numbers: the token cap
    assert [len(l.split()) - 2 for l in zeros] == [8, 8, 4]
    got = {}
    for l in lines:
        toks = l.decode().split()
        i = int(toks[1])
        for j, t in enumerate(toks[2:]):
            got[i + j] = np.float32(float(t))
    assert [got[i] for i in range(61)] == list(vals)        # %.9g round-trips float32


def test_parse_reply_ok_err_mismatch():
    r = P.parse_reply("OK VER fw=1.0.0 proto=1 target=avr rate=1000", "VER?")
    assert r.word == "VER" and r.fields["proto"] == "1" and r.fields["rate"] == "1000"
    with pytest.raises(DeviceError) as ei:
        P.parse_reply("ERR BADCOEF SOS section 0: unstable", "COMMIT SOS")
    assert ei.value.code == "BADCOEF" and "unstable" in str(ei.value)
    with pytest.raises(ProtocolError, match="does not answer"):
        P.parse_reply("OK PING", "STATUS?")
    with pytest.raises(ProtocolError, match="unexpected"):
        P.parse_reply("hello", "PING")


def test_check_version():
    P.check_version({"proto": "1", "fw": "1.0.0"})
    with pytest.raises(ProtocolError, match="protocol '2'"):
        P.check_version({"proto": "2", "fw": "2.0.0"})


def _stream(n, start=0):
    return b"".join(P.encode_frame(start + k, 0.001 * k, 1.0, 2.0) for k in range(n))


def test_parser_splits_lines_and_frames_byte_by_byte():
    data = b"OK START\n" + _stream(3) + b"OK PING\n" + _stream(2, 3) + b"# FAULT WATCHDOG\n"
    p = StreamParser()
    events = []
    for b in data:                                   # worst case: one byte at a time
        events += p.feed(bytes([b]))
    kinds = [e[0] for e in events]
    assert kinds == ["line", "frame", "frame", "frame", "line", "frame", "frame", "line"]
    assert [e[1] for e in events if e[0] == "line"] == ["OK START", "OK PING",
                                                        "# FAULT WATCHDOG"]
    assert [e[1].k for e in events if e[0] == "frame"] == [0, 1, 2, 3, 4]
    assert (p.frames, p.corrupt, p.lost) == (5, 0, 0)


def test_parser_corrupt_frame_resyncs_and_lost_counted():
    frames = [P.encode_frame(k, 0.1, 0.2, 0.3) for k in range(6)]
    bad = bytearray(frames[2])
    bad[5] ^= 0xFF                                   # corrupted in transit
    data = frames[0] + frames[1] + bytes(bad) + frames[3] + b"OK PING\n" + frames[5]
    p = StreamParser()
    ev = p.feed(data)
    ks = [e[1].k for e in ev if e[0] == "frame"]
    assert ks == [0, 1, 3, 5]
    assert p.corrupt == 1 and p.lost == 2            # frame 2 (corrupt) and frame 4 (gone)
    assert ("line", "OK PING") in ev


def test_parser_corrupt_bytes_before_a_reply_are_cut_back():
    bad = bytearray(P.encode_frame(1, 0.1, 0.2, 0.3))
    bad[8] ^= 1                                      # CRC fails: 8 payload bytes read as text
    p = StreamParser()
    ev = p.feed(bytes(bad).replace(b"\n", b"x") + b"OK REF\n")
    assert ("line", "OK REF") in ev and p.corrupt == 1


def test_parser_unwraps_seq_over_256():
    p = StreamParser()
    ks = [e[1].k for e in p.feed(_stream(600, 250)) if e[0] == "frame"]
    assert ks == list(range(250, 850)) and p.lost == 0


def test_parser_banner_and_garbage():
    p = StreamParser()
    ev = p.feed(b"# labkit-fw 1.0.0 proto=1 boot\n\x01\x02zz\nOK PING\n")
    assert ev[0] == ("banner", "# labkit-fw 1.0.0 proto=1 boot")
    assert ev[1][0] == "garbage" and p.garbage == 1
    assert ev[2] == ("line", "OK PING")
