"""labkit.protocol (protocol 2): line checksums, exact number format, 16-bit frames, the
streaming parser (duplicates, noise frames, long losses, garbage)."""

import struct

import numpy as np
import pytest

from labkit import PROTOCOL_VERSION
from labkit import protocol as P
from labkit.protocol import ChecksumError, DeviceError, ProtocolError, StreamParser


def test_protocol_version_is_2():
    assert PROTOCOL_VERSION == 2


def test_crc_check_values():
    # CRC-8 poly 0x07 init 0 (CRC-8/SMBUS): check value of "123456789" is 0xF4
    assert P.crc8(b"123456789") == 0xF4
    assert P.crc8(b"") == 0
    # CRC-16/CCITT-FALSE: check value 0x29B1
    assert P.crc16(b"123456789") == 0x29B1
    # the coefficient CRC is over the float32 bits, least significant byte first
    assert P.coef_crc([1.0, -2.5]) == P.crc16(bytes.fromhex("0000803f000020c0"))
    assert P.coef_crc(np.float32([0.1])) == P.coef_crc([0.1])       # rounded to float32


def test_frame_round_trip_16_bit_seq_and_saturation():
    f = P.encode_frame(0x1234, 1.2346, -0.5, 40.0)
    assert len(f) == P.FRAME_LEN == 10 and f[0] == 0xA5
    assert f[1:3] == bytes([0x34, 0x12])                         # seq, uint16 LE
    assert f[3:5] == (1235).to_bytes(2, "little", signed=True)    # millivolts, rounded
    assert f[9] == P.crc8(f[1:9])
    d = P.decode_frame(f)
    assert (d.seq, d.y, d.u) == (0x1234, -0.5, 32.767)     # u saturates at int16 max
    assert P.encode_frame(65536 + 7, 0, 0, 0)[1:3] == bytes([7, 0])   # wraps mod 2^16
    assert P.decode_frame(P.encode_frame(0, -40.0, 0.001, 0)).r == -32.768
    bad = bytearray(f)
    bad[4] ^= 0x10
    with pytest.raises(ProtocolError, match="CRC"):
        P.decode_frame(bytes(bad))


def test_line_checksum_round_trip_and_refusals():
    line = P.add_checksum("OK PING")
    assert line == f"OK PING*{P.crc8(b'OK PING'):02X}"
    assert P.split_checksum(line) == "OK PING"
    for bad in ("OK PING", "OK PING*", line[:-1], line.lower(), line + " ",
                line[:-2] + ("00" if line[-2:] != "00" else "01"), "OK PINF" + line[7:]):
        with pytest.raises(ChecksumError):
            P.split_checksum(bad)


def test_every_single_bit_flip_of_a_line_fails_its_checksum():
    line = P.add_checksum("OK COMMIT PID n=8 crc=1A2B")
    raw = line.encode()
    for bit in range(8 * len(raw)):
        b = bytearray(raw)
        b[bit // 8] ^= 1 << (bit % 8)
        with pytest.raises(ChecksumError):
            P.split_checksum(b.decode("latin-1"))


def test_numbers_are_sent_as_the_exact_float32():
    for x in (1.5, 0.3335, 0.000794047606, -2e-3, 3e38, 1e-30, -0.0, 12345678.0, 2.0 ** -126):
        tok = P.fmt_number(x)
        want = struct.unpack("<f", struct.pack("<f", x))[0]
        got = float.fromhex(tok) if "x" in tok else float(int(tok))
        assert struct.pack("<f", got) == struct.pack("<f", want), (x, tok)
    assert P.fmt_number(5) == "5" and P.fmt_number(-12.0) == "-12"    # integers: decimal
    assert P.fmt_number(1.5) == "0x1.8p+0"
    assert P.fmt_number(-0.0) == "-0x0p+0"                            # the sign is kept
    with pytest.raises(ProtocolError, match="non-finite"):
        P.fmt_number(float("nan"))
    with pytest.raises(ProtocolError, match="float32 range"):
        P.fmt_number(1e39)


def test_format_command_and_limits():
    assert P.format_command("REF", 1.5) == P.add_checksum("REF 0x1.8p+0").encode() + b"\n"
    assert P.format_command("COMMIT", "PID") == P.add_checksum("COMMIT PID").encode() + b"\n"
    assert P.format_command("P", 3, np.float32(0.1)).startswith(b"P 3 0x1.99999ap-4*")
    with pytest.raises(ProtocolError, match="at most 96"):
        P.format_command("P", 0, *([1.23456789e-5] * 10))
    with pytest.raises(ProtocolError, match="non-finite"):
        P.format_command("REF", float("nan"))
    with pytest.raises(ProtocolError, match="'\\*'"):
        P.format_command("REF", "1*2")


def test_chunk_params_fit_and_reassemble():
    vals = np.float32(np.random.default_rng(0).normal(0, 1e3, 61))
    lines = P.chunk_params(vals)
    assert len(lines) > 1 and all(len(l) <= P.MAX_LINE for l in lines)
    assert all(len(l.split()) <= 2 + P.MAX_P_VALUES for l in lines)
    zeros = P.chunk_params(np.zeros(20, np.float32))      # short numbers: the token cap
    assert [len(l.split()) - 2 for l in zeros] == [8, 8, 4]
    got = {}
    for l in lines:
        toks = P.split_checksum(l.decode().rstrip("\n")).split()
        i = int(toks[1])
        for j, t in enumerate(toks[2:]):
            got[i + j] = np.float32(float.fromhex(t) if "x" in t else float(t))
    assert [got[i] for i in range(61)] == list(vals)        # exact float32


def test_parse_reply_ok_err_mismatch():
    r = P.parse_reply("OK VER fw=2.0.0 proto=2 target=avr rate=1000", "VER?")
    assert r.word == "VER" and r.fields["proto"] == "2" and r.fields["rate"] == "1000"
    with pytest.raises(DeviceError) as ei:
        P.parse_reply("ERR BADCOEF SOS section 0: unstable", "COMMIT SOS")
    assert ei.value.code == "BADCOEF" and "unstable" in str(ei.value)
    with pytest.raises(ProtocolError, match="does not answer"):
        P.parse_reply("OK PING", "STATUS?")
    with pytest.raises(ProtocolError, match="unexpected"):
        P.parse_reply("hello", "PING")


def test_check_version():
    P.check_version({"proto": "2", "fw": "2.0.0"})
    with pytest.raises(ProtocolError, match="protocol '1'"):
        P.check_version({"proto": "1", "fw": "1.0.0"})


# --------------------------------------------------------------------------- parser --
def L(text: str) -> bytes:
    """A device line with its checksum."""
    return P.add_checksum(text).encode() + b"\n"


def _stream(n, start=0):
    return b"".join(P.encode_frame(start + k, 0.001 * k, 1.0, 2.0) for k in range(n))


def _frames(events):
    return [e[1] for e in events if e[0] == "frame"]


def test_parser_splits_lines_and_frames_byte_by_byte():
    data = (L("OK START") + _stream(3) + L("OK PING") + _stream(2, 3)
            + L("# FAULT WATCHDOG") + _stream(1, 5))
    p = StreamParser()
    p.reset_stream()
    events = []
    for b in data:                                   # worst case: one byte at a time
        events += p.feed(bytes([b]))
    kinds = [e[0] for e in events]
    assert kinds == ["line", "frame", "frame", "frame", "line", "frame", "frame", "line",
                     "frame"]
    assert [e[1] for e in events if e[0] == "line"] == ["OK START", "OK PING",
                                                        "# FAULT WATCHDOG"]
    assert [f.k for f in _frames(events)] == [0, 1, 2, 3, 4, 5]
    assert (p.frames, p.corrupt, p.lost, p.duplicates, p.rejected) == (6, 0, 0, 0, 0)


def test_parser_line_with_a_bad_checksum_is_a_badline():
    good = L("OK STATUS state=IDLE mode=PID")
    bad = bytearray(good)
    bad[12] ^= 0x04                                  # one flipped bit in transit
    p = StreamParser()
    ev = p.feed(bytes(bad) + good + b"OK PING\n")    # the last one has no checksum
    assert ev[0][0] == "badline" and ev[1] == ("line", "OK STATUS state=IDLE mode=PID")
    assert ev[2] == ("badline", "OK PING") and p.badlines == 2


def test_parser_corrupt_frame_resyncs_and_lost_counted():
    frames = [P.encode_frame(k, 0.1, 0.2, 0.3) for k in range(7)]
    bad = bytearray(frames[2])
    bad[5] ^= 0xFF                                   # corrupted in transit
    data = frames[0] + frames[1] + bytes(bad) + frames[3] + L("OK PING") + frames[5] + frames[6]
    p = StreamParser()
    p.reset_stream()
    ev = p.feed(data)
    assert [f.k for f in _frames(ev)] == [0, 1, 3, 5, 6]
    assert p.corrupt == 1 and p.lost == 2            # frame 2 (corrupt) and frame 4 (gone)
    assert ("line", "OK PING") in ev


def test_parser_corrupt_bytes_before_a_reply_are_cut_back():
    bad = bytearray(P.encode_frame(1, 0.1, 0.2, 0.3))
    bad[9] ^= 1                                      # CRC fails: 9 payload bytes read as text
    p = StreamParser()
    ev = p.feed(bytes(bad).replace(b"\n", b"x") + L("OK REF"))
    assert ("line", "OK REF") in ev and p.corrupt == 1


def test_parser_unwraps_seq_over_65536():
    p = StreamParser()
    p.reset_stream(None)
    ks = [f.k for f in _frames(p.feed(_stream(600, 65300)))]
    ks += [f.k for f in p.flush()]
    assert ks == list(range(65300, 65900)) and p.lost == 0


def test_parser_duplicates_dropped_and_counted():
    fr = [P.encode_frame(k, 0.001 * k, 0, 0) for k in range(10)]
    data = fr[0] + fr[1] + fr[1] + fr[2] + fr[3] + fr[3] + fr[3] + fr[4] + fr[2] + fr[5]
    p = StreamParser()
    p.reset_stream()
    got = _frames(p.feed(data))
    assert [f.k for f in got] == [0, 1, 2, 3, 4, 5]
    assert [round(f.r * 1000) for f in got] == [0, 1, 2, 3, 4, 5]
    assert p.duplicates == 4 and p.lost == 0


def test_parser_noise_frame_passing_the_crc_does_not_shift_the_count():
    """A frame made of noise whose CRC holds by chance (1 in 256), with a seq far ahead or
    behind: dropped, and every later frame keeps its index."""
    fr = [P.encode_frame(k, 0.001 * k, 0, 0) for k in range(10)]
    ahead = P.encode_frame(40000 + 123, 9.9, 9.9, 9.9)
    near = P.encode_frame(200, 9.9, 9.9, 9.9)
    first = P.encode_frame(31337, 9.9, 9.9, 9.9)
    p = StreamParser()
    p.reset_stream()
    data = first + fr[0] + fr[1] + near + fr[2] + fr[3] + ahead + fr[4] + fr[5]
    got = _frames(p.feed(data))
    assert [f.k for f in got] == [0, 1, 2, 3, 4, 5]
    assert all(f.r != 9.9 for f in got)
    assert p.lost == 0 and p.rejected + p.duplicates == 3


def test_parser_300_consecutive_lost_frames_are_counted_exactly():
    p = StreamParser()
    p.reset_stream()
    data = _stream(100) + _stream(1000, 400)          # frames 100..399 never arrive
    got = _frames(p.feed(data)) + _frames(p.flush())
    assert [f.k for f in got] == list(range(100)) + list(range(400, 1400))
    assert p.lost == 300


def _true_k(f):
    """Index written into the frame by _noisy_stream: r [mV] = k mod 30000, y = k div 30000."""
    return round(f.r * 1000) + 30000 * round(f.y * 1000)


def _noisy_stream(n, seed, dup=0.01, garbage=0.01, drop=(5000, 300), flips=0.0):
    """Frames 0..n-1 with their index in r and y; 1 % duplicated, 1 % followed by a garbage
    burst (random bytes, sync bytes and newlines included), ``drop`` = (first, count)
    consecutive frames removed, a fraction ``flips`` with one bit flipped. Returns the
    bytes and the set of indices whose frame went out intact."""
    rng = np.random.default_rng(seed)
    out = bytearray()
    intact = set()
    for k in range(n):
        if drop[0] <= k < drop[0] + drop[1]:
            continue
        f = bytearray(P.encode_frame(k, (k % 30000) / 1000.0, (k // 30000) / 1000.0, 0.5))
        if rng.random() < flips:
            bit = int(rng.integers(8, 80))
            f[bit // 8] ^= 1 << (bit % 8)
        else:
            intact.add(k)
        out += f
        if rng.random() < dup:
            out += f
        if rng.random() < garbage:
            burst = rng.integers(0, 256, int(rng.integers(1, 24)), dtype=np.uint8).tobytes()
            if rng.random() < 0.5:
                burst = bytes([0xA5]) + burst        # a sync byte to mislead the parser
            out += burst
    return bytes(out), intact


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_parser_noisy_stream_every_sample_keeps_its_true_index(seed):
    """The issue's scenario: 20,000 frames, 1 % duplicated, 1 % garbage bursts, 300
    consecutive frames lost (and 0.5 % with a flipped bit): every delivered sample has its
    true index, none twice, and the lost count is exactly the frames not delivered."""
    n = 20000
    data, intact = _noisy_stream(n, seed, flips=0.005)
    p = StreamParser()
    p.reset_stream()
    got = []
    rng = np.random.default_rng(seed + 100)
    i = 0
    while i < len(data):                             # arbitrary read sizes
        j = i + int(rng.integers(1, 200))
        got += _frames(p.feed(data[i:j]))
        i = j
    got += _frames(p.flush())
    ks = [f.k for f in got]
    assert all(f.k == _true_k(f) for f in got)       # no sample shifted
    assert ks == sorted(set(ks))                     # each once, in order
    assert p.lost == (ks[-1] - ks[0] + 1) - len(ks)  # lost: exactly the gaps
    assert set(ks) <= set(range(n)) and len(ks) >= len(intact) - 10
    assert p.duplicates >= 150 and p.lost >= 300
    print(f"seed {seed}: {len(ks)} samples, lost {p.lost}, duplicates {p.duplicates}, "
          f"rejected {p.rejected}, corrupt {p.corrupt}")


def test_parser_banner_and_garbage():
    p = StreamParser()
    ev = p.feed(L("# labkit-fw 2.0.0 proto=2 boot") + b"\x01\x02zz\n" + L("OK PING"))
    assert ev[0] == ("banner", "# labkit-fw 2.0.0 proto=2 boot")
    assert ev[1][0] == "garbage" and p.garbage == 1
    assert ev[2] == ("line", "OK PING")
    # a banner spoilt in transit is still a reset
    bad = bytearray(L("# labkit-fw 2.0.0 proto=2 boot"))
    bad[3] ^= 1
    assert p.feed(bytes(bad))[0][0] == "banner"
