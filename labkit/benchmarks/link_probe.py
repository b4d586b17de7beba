"""Adversarial link probe (issue 21, "Done means" 3): short sessions over a noisy virtual link.

Each session runs against the virtual firmware (:class:`labkit.virtual.firmware.
VirtualFirmware`, its ground-truth ``trace`` on) through the link tests' fault wire
(:class:`labkit.virtual.firmware.NoisySerial`): connect, upload a controller of one type
(PID, SOS, RST, SS; or open loop), START, a reference step, run, STOP, close. The kinds of
fault, one per session, drawn from a seeded generator:

- ``ber_cmd``, ``ber_reply``, ``ber_frame``, ``ber_all``: independent bit flips of the host's
  commands, of the board's reply and ``#`` lines, of the frames, or of all three, at a bit
  error rate of 1e-4 or 3e-4;
- ``lost_leading``: the first 1..5 frames after START never arrive (and frames flipped at
  1e-4);
- ``flip_cmd_nl`` / ``flip_reply_nl``: one bit of the ``\\n`` of one host command / reply
  flipped (the line runs into the next one);
- ``flip_stop``: one bit of the run's STOP flipped;
- ``killed_run``: an earlier session started a loop and was killed (no STOP, its finaliser
  detached); the watchdog left the board in SAFE; the new session connects with or without
  ``clear_fault=True``;
- ``killed_upload``: an earlier session was killed in the middle of an upload (P lines
  without their COMMIT);
- ``fault_mid_run``: the board trips NAN or WATCHDOG at a random index of the run, its
  ``# FAULT`` line delivered, one bit of it flipped, or lost (the run must raise
  DeviceFaultError, its capture placed right).

Outcomes: **completed** (returned normally and right), **clear error** (a
:class:`labkit.LabkitError`: fine), **silent wrong** (returned normally, but the board ran
another mode / controller vector than uploaded, or the reference step never reached the
board, or the board is in SAFE or still running afterwards), **index errors** (samples of
a returned capture, or of the capture a DeviceFaultError carries, whose (r, y, u) are not
what the firmware sent at that index since START), **internal errors** (any other
exception) and **hangs** (more simulated time than the session can need).
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import time

import numpy as np

from labkit import LabkitError
from labkit import device as D
from labkit.controllers import RST, SOS, SS
from labkit.design.pid import pid_controller
from labkit.protocol import chunk_params, coef_crc, decode_frame, encode_frame, format_command
from labkit.virtual.firmware import NoisySerial, VirtualFirmware, flip_bits
from labkit.virtual.lti import default_plant

__all__ = ["probe", "run", "KINDS", "ProbeResult", "SEED", "SESSIONS"]

SEED = 21
#: sessions of the bench run (``python -m labkit bench --only link_probe``): 2 to 4 minutes
#: on one core (about 60 ms a session)
SESSIONS = 3000
KINDS = ("ber_cmd", "ber_reply", "ber_frame", "ber_all", "lost_leading", "flip_cmd_nl",
         "flip_reply_nl", "flip_stop", "killed_run", "killed_upload", "fault_mid_run")
TYPES = ("OPEN", "PID", "SOS", "RST", "SS")
BERS = (1e-4, 3e-4)
#: simulated seconds a session may take before it counts as a hang (a run of at most 1.2 s,
#: every wait bounded by the 2 s timeout and 3 resends: far less)
HANG_S = 120.0


class _Hang(Exception):
    """The session used more simulated time than it can need."""


class _Wire(NoisySerial):
    """NoisySerial with a bound on simulated time."""

    def read(self, size=1):
        if self.firmware.time > self.limit:
            raise _Hang(f"more than {HANG_S:g} s of simulated time")
        return super().read(size)


def _controller(ctype: str, rng: np.random.Generator, Ts: float):
    """A controller of ``ctype`` with seeded gains (each session's vector differs)."""
    g = float(rng.uniform(0.5, 1.5))
    if ctype == "PID":
        return pid_controller(0.3335 * g, 0.21, float(rng.choice([0.0, 0.02])), 10.0, Ts,
                              umin=0.0, umax=5.0, aw="clamp")
    if ctype == "SOS":                       # a PI as one section with its pole at z = 1
        kp, ki = 0.3335 * g, 0.3335 * g * Ts / 0.21
        return SOS(1.0, [[kp + ki, -kp, 0.0, -1.0, 0.0]], 0.0, 5.0, Ts=Ts)
    if ctype == "RST":
        r0, r1 = 0.3335 * g * (1 + Ts / 0.21), -0.3335 * g
        return RST([r0, r1], [1.0, -1.0], [r0 + r1], 0.0, 5.0, Ts=Ts)
    if ctype == "SS":                        # first-order model, observer, integrator
        a = float(np.exp(-Ts / 0.21))
        return SS([[a]], [1.2592 * (1 - a)], [1.0], [0.5 * g], 0.002 * g, [0.3], 0.0, 5.0,
                  Ts=Ts)
    raise ValueError(ctype)


def _once_at(n: int, change):
    """A hook that changes its n-th item (0-based), then passes everything."""
    count = [0]

    def hook(item):
        k = count[0]
        count[0] += 1
        return change(item) if k == n else item
    return hook


def _flip_nl(rng):
    bit = int(rng.integers(8))
    return lambda data: data[:-1] + bytes([data[-1] ^ (1 << bit)]) if data.endswith(b"\n") \
        else data


@dataclasses.dataclass
class ProbeResult:
    sessions: int = 0
    completed: int = 0
    clear_errors: int = 0
    silent_wrong: int = 0
    index_errors: int = 0                  # samples
    index_error_sessions: int = 0
    internal_errors: int = 0
    hangs: int = 0
    samples_checked: int = 0
    bits_flipped: int = 0
    late_steps: int = 0
    misnamed_faults: int = 0               # a fault mid-run raised as another labkit error
    errors_by_kind: collections.Counter = dataclasses.field(default_factory=collections.Counter)
    clear_by_class: collections.Counter = dataclasses.field(default_factory=collections.Counter)
    cases: list = dataclasses.field(default_factory=list)   # (what, seed, i, kind, type, why)

    def note(self, what, ident, why):
        if len([c for c in self.cases if c[0] == what]) < 8:
            self.cases.append((what, *ident, str(why)[:160]))


def _index_errors(cap, truth, Ts: float) -> tuple[int, int]:
    """(samples checked, samples not at their index) of ``cap`` against the run's trace."""
    if cap is None or cap.meta.get("empty"):
        return 0, 0
    by_k = {s[0]: s[1:] for s in truth["samples"]}
    k = np.rint(np.asarray(cap.t) / Ts).astype(int)
    bad = 0
    for i, kk in enumerate(k):
        want = by_k.get(int(kk))
        got = (float(cap["r"][i]), float(cap["y"][i]), float(cap["u"][i]))
        if want is None or any(abs(a - b) > 1e-9 for a, b in zip(got, want)):
            bad += 1
    return len(k), bad


def _kill_a_session(fw, rng, kind) -> None:
    """An earlier session on the same board, killed (SIGKILL: no STOP, no finaliser)."""
    d = D.Device(NoisySerial(fw), firmware=fw)
    d._finalizer.detach()
    if kind == "killed_upload":
        d.command("ABORT")
        big = rng.uniform(-1, 1, int(rng.integers(9, 40)))
        for line in chunk_params(big)[:int(rng.integers(1, 4))]:
            fw.receive(line)                  # P lines, and the link is cut: no COMMIT
        return
    ctype = str(rng.choice(TYPES))
    if ctype == "OPEN":
        d.set_output(float(rng.uniform(0.5, 3.0)))
    else:
        d.upload(_controller(ctype, rng, fw.Ts))
    d.set_reference(1.0)
    d.start()
    d.read(0.05)
    fw.advance(int(1.6 * fw.wd_ms * fw.rate / 1000.0))   # nobody feeds the watchdog


def session(seed: int, i: int, res: ProbeResult) -> None:
    """One session of the probe (session ``i`` of ``seed``), its outcome added to ``res``."""
    rng = np.random.default_rng([seed, i])
    kind = KINDS[int(rng.integers(len(KINDS)))]
    ctype = TYPES[int(rng.integers(len(TYPES)))]
    ber = float(rng.choice(BERS))
    ident = (seed, i, kind, ctype)
    res.sessions += 1
    fw = VirtualFirmware(default_plant())
    clear_fault = False
    if kind.startswith("killed"):
        _kill_a_session(fw, rng, kind)
        clear_fault = bool(rng.random() < 0.7)
    fw.trace = []
    flips = [0]

    def noisy():
        def hook(data):
            out = flip_bits(rng, data, ber)
            flips[0] += sum(bin(a ^ b).count("1") for a, b in zip(out, data)) if out != data \
                else 0
            return out
        return hook
    hooks = {}
    if kind in ("ber_cmd", "ber_all"):
        hooks["on_write"] = noisy()
    if kind in ("ber_reply", "ber_all"):
        hooks["on_line"] = noisy()
    if kind in ("ber_frame", "ber_all", "lost_leading"):
        if kind == "lost_leading":
            ber = 1e-4
        hooks["on_frame"] = noisy()
    drop = set(range(int(rng.integers(1, 6)))) if kind == "lost_leading" else set()
    if kind == "flip_cmd_nl":
        hooks["on_write"] = _once_at(int(rng.integers(2, 16)), _flip_nl(rng))
    if kind == "flip_reply_nl":
        hooks["on_line"] = _once_at(int(rng.integers(2, 16)), _flip_nl(rng))
    if kind == "flip_stop":
        stop, bit = format_command("STOP"), int(rng.integers(8 * len(format_command("STOP"))))
        armed = {"start": False, "done": False}

        def on_write(data):
            if data == format_command("START"):
                armed["start"] = True
            elif data == stop and armed["start"] and not armed["done"]:
                armed["done"] = True
                flips[0] += 1
                b = bytearray(data)
                b[bit // 8] ^= 1 << (bit % 8)
                return bytes(b)
            return data
        hooks["on_write"] = on_write
    duration = float(rng.choice([0.3, 0.5, 0.8, 1.2]))
    if kind == "fault_mid_run":
        k_trip = int(rng.integers(1, int(duration * fw.rate)))
        fault = str(rng.choice(["NAN", "WATCHDOG"]))
        spoil = int(rng.integers(3))                 # 0 intact, 1 one bit flipped, 2 lost

        def after_frame(seq):
            if seq == k_trip and fw.state == "RUN":
                fw._trip(fault)

        def on_line(line):
            if not line.startswith(b"# FAULT") or spoil == 0:
                return line
            if spoil == 2:
                return None
            flips[0] += 1
            bit = int(rng.integers(8 * (len(line) - 1)))
            b = bytearray(line)
            b[bit // 8] ^= 1 << (bit % 8)
            return bytes(b)
        hooks["after_frame"], hooks["on_line"] = after_frame, on_line
    wire = _Wire(fw, drop=drop, **hooks)
    wire.limit = fw.time + HANG_S
    r0, r1 = 0.0, float(rng.uniform(0.5, 1.5))
    t_step = float(rng.uniform(0.05, 0.15))
    u1 = float(rng.uniform(0.5, 3.0))
    c = None if ctype == "OPEN" else _controller(ctype, rng, fw.Ts)
    cap = None
    dev = None
    try:
        try:
            dev = D.Device(wire, firmware=fw, clear_fault=clear_fault)
            if c is None:
                dev.set_output(u1)
            else:
                dev.upload(c)
            cap = dev.step(r0, r1, t_step=t_step, duration=duration)
            after = (fw.state, fw.fault)
        finally:
            if dev is not None:
                dev.close()
    except LabkitError as exc:
        res.clear_errors += 1
        res.errors_by_kind[kind] += 1
        res.clear_by_class[type(exc).__name__] += 1
        if kind == "fault_mid_run" and not isinstance(exc, D.DeviceFaultError):
            res.misnamed_faults += 1
            res.note("misnamed", ident, f"{type(exc).__name__}: {exc}")
        fcap = getattr(exc, "capture", None)
        if fcap is not None and fw.trace:
            n, bad = _index_errors(fcap, fw.trace[-1], fw.Ts)
            res.samples_checked += n
            if bad:
                res.index_errors += bad
                res.index_error_sessions += 1
                res.note("index", ident, f"{bad} of {n} samples of a fault's capture")
        return
    except _Hang as exc:
        res.hangs += 1
        res.note("hang", ident, exc)
        return
    except Exception as exc:                  # not a labkit error: a bug
        res.internal_errors += 1
        res.note("internal", ident, f"{type(exc).__name__}: {exc}")
        return
    finally:
        res.bits_flipped += flips[0]
    # returned normally: the board must have run exactly what was uploaded, with the step
    why = []
    if not fw.trace:
        why.append("no START reached the board")
    else:
        if len(fw.trace) != 1:
            why.append(f"{len(fw.trace)} STARTs reached the board")
        truth = fw.trace[-1]
        if c is None:
            if truth["mode"] != "OPEN" or truth["u_open"] != float(np.float32(u1)):
                why.append(f"ran mode {truth['mode']} u={truth['u_open']}, not OPEN u={u1}")
        else:
            want = (c.TYPE, int(c.vector().size), coef_crc(c.vector()))
            if truth["mode"] != c.TYPE or truth["coef"] != want:
                why.append(f"ran {truth['mode']} {truth['coef']}, uploaded {want}")
        if truth["swaps"]:
            why.append(f"swaps {truth['swaps']}")
        rs = [s[1] for s in truth["samples"]]
        k_step = int(np.ceil((t_step - 1e-12) / fw.Ts - 1e-9))   # as Device.step schedules
        # r1 as the board holds it (float32) and as a frame carries it (millivolts)
        want_r1 = decode_frame(encode_frame(0, float(np.float32(r1)), 0.0, 0.0)).r
        if not rs or rs[-1] != want_r1:
            why.append("the reference step never reached the board")
        else:
            first = next(k for k, r in enumerate(rs) if r == want_r1)
            if any(r != 0.0 for r in rs[:min(first, k_step)]) or first < k_step:
                why.append(f"reference step at index {first}, asked for {k_step}")
            elif first > k_step:
                res.late_steps += 1
        n, bad = _index_errors(cap, truth, fw.Ts)
        res.samples_checked += n
        if bad:
            res.index_errors += bad
            res.index_error_sessions += 1
            res.note("index", ident, f"{bad} of {n} samples")
    if after[0] == "SAFE":
        why.append(f"board in SAFE ({after[1]}) after a normal return")
    elif after[0] == "RUN":
        why.append("board still running after a normal return")
    if why:
        res.silent_wrong += 1
        res.note("silent", ident, "; ".join(why))
    else:
        res.completed += 1


def probe(sessions: int = SESSIONS, seed: int = SEED) -> ProbeResult:
    """Run ``sessions`` seeded sessions (session i draws from ``default_rng([seed, i])``)."""
    res = ProbeResult()
    quiet = logging.getLogger("labkit.device")
    level = quiet.level
    quiet.setLevel(logging.ERROR)          # every resend is logged: thousands of them
    try:
        with np.errstate(all="ignore"):
            for i in range(sessions):
                session(seed, i, res)
    finally:
        quiet.setLevel(level)
    return res


def _cases(res, what) -> str:
    got = [c for c in res.cases if c[0] == what]
    return "; ".join(f"seed {s} session {i} ({k}, {t}): {w}" for _, s, i, k, t, w in got)


def run(sessions: int = SESSIONS, seed: int = SEED):
    t0 = time.perf_counter()
    res = probe(sessions, seed)
    wall = time.perf_counter() - t0
    how = (f"seed {seed}, {res.sessions} sessions of kinds {', '.join(KINDS)}; bit error rates "
           f"{', '.join(f'{b:g}' for b in BERS)}; {res.bits_flipped} bits flipped")
    yield {"name": "link_probe_sessions", "value": res.sessions, "unit": "sessions",
           "detail": f"{how}; {res.completed} completed and right, {res.late_steps} with the "
                     f"step late by a resend; {wall:.0f} s wall time"}
    yield {"name": "link_probe_clear_errors", "value": res.clear_errors, "unit": "sessions",
           "detail": "labkit errors (fine): " + ", ".join(
               f"{k} {v}" for k, v in res.clear_by_class.most_common()) + "; by kind: " +
           ", ".join(f"{k} {v}" for k, v in sorted(res.errors_by_kind.items())) +
           f"; faults tripped mid-run raised as another error than DeviceFaultError: "
           f"{res.misnamed_faults}" + (f" ({_cases(res, 'misnamed')})" if res.misnamed_faults
                                       else "")}
    yield {"name": "link_probe_silent_wrong", "value": res.silent_wrong, "unit": "sessions",
           "detail": _cases(res, "silent") or "returned normally: every one ran the uploaded "
           "mode and vector, got its step, ended IDLE"}
    yield {"name": "link_probe_index_errors", "value": res.index_errors, "unit": "samples",
           "detail": (_cases(res, "index") or f"0 of {res.samples_checked} samples off their "
                      "index (against the firmware's own trace)")}
    yield {"name": "link_probe_internal_errors", "value": res.internal_errors + res.hangs,
           "unit": "sessions",
           "detail": (_cases(res, "internal") + _cases(res, "hang")) or
           "no exception other than labkit errors, no hang"}
    yield {"name": "link_probe_wall_time", "value": round(wall, 1), "unit": "s",
           "detail": f"{res.sessions} sessions on one core"}
