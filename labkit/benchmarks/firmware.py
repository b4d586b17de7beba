"""Firmware benchmarks, measured on the real ATmega328P ELF in simavr (firmware/sim/lk_sim).

``run()`` builds the Arduino ELF and the simavr harness (``make -C firmware arduino sim``),
runs the harness's test mode (a 1 kHz PI loop on the seed-001 plant streamed for 10 s of
simulated time, then each controller type for 0.2 s with the cycle marker on PB0) and yields:

- ``avr_cycles_pid``, ``avr_cycles_sos2``, ``avr_cycles_rst4``, ``avr_cycles_ss_observer``:
  CPU cycles of one control step (the longest seen; nested UART/timer interrupts excluded),
  against the budget of 16000 cycles per period at 1 kHz and 16 MHz (plus the worst cases at
  the compile-time maxima, ``avr_cycles_rst8_max`` and ``avr_cycles_ss4_max``);
- ``stream_loss_frames``: frames lost in the 10 s stream (sequence gaps + CRC failures);
- ``stream_link_utilisation``: bytes sent x 10 bits / (115200 baud x 10 s);
- ``avr_stack_margin``: RAM bytes the stack never reached (painted at boot);
- ``avr_overruns_ss4_max``: 1 kHz periods the n = 4 observer overran (0 expected);
- ``stream_loss_frames_2khz``: frames lost in a 10 s stream of the 2 kHz, 500000 baud build
  (``make -C firmware fast``, ``lk_sim ... stream``);
- ``avr_cycles_pid_q15``, ``avr_cycles_sos2_q15``, ``avr_cycles_rst8_q15_max``,
  ``avr_cycles_ss4_q15_max`` (and the other Q15 and float-controller-alone figures of
  :func:`labkit.fixedpoint.bench_metrics`): one Q15 step of lk_q15.c on the ATmega328P in
  simavr, its golden vectors bit-exact with labkit.fixedpoint.

What the marker covers (``avr_cycles_*``): ADC code to volts, ``lk_dev_step`` (watchdog,
seq, the controller, clamp), volts to PWM duty and the OCR2B write. The frame (integer
millivolts, CRC-8, TX queue) follows in the same ISR after the marker drops; the overrun
counts see the whole ISR.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

from labkit import LabkitError
from labkit.fixedpoint import bench_metrics
from labkit.toolchain import FIRMWARE as FIRMWARE_TOOLS, require

FIRMWARE = Path(__file__).resolve().parent.parent.parent / "firmware"
UNITS_DETAIL = {
    "avr_cycles_pid": "PID (seed 001 eq. 3.19), budget 16000 cycles at 1 kHz",
    "avr_cycles_sos2": "2 second-order sections (seed 000 lead-lag + low-pass)",
    "avr_cycles_rst4": "RST with deg R = deg S = deg T = 4",
    "avr_cycles_ss_observer": "state feedback + integrator + observer, n = 2",
    "avr_cycles_rst8_max": "RST at the firmware maximum, degrees 8/8/8 (worst case)",
    "avr_cycles_ss4_max": "SS observer at the firmware maximum, n = 4 (worst case)",
    "stream_loss_frames": "1 kHz loop streamed for 10 s of simulated time",
    "stream_link_utilisation": "share of the 115200 baud link used by frames and replies",
    "avr_stack_margin": "RAM never reached by the stack",
    "avr_overruns_ss4_max": "1 kHz periods overrun by the n = 4 observer in float (the ADC "
                            "conversion and UART interrupts nest in the step)",
}
STREAM_DETAIL = {
    "stream_loss_frames_2khz": "2 kHz loop at 500000 baud streamed for 10 s of simulated time",
    "stream_link_utilisation_2khz": "share of the 500000 baud link used at 2 kHz",
    "avr_marked_cycles_2khz": "marked step of the float PI in the 2 kHz build (budget 8000)",
    "stream_loss_frames_2khz_q15": "the Q15 PI (export --fixed-point) at 2 kHz, 500000 baud, "
                                   "streamed for 10 s",
    "stream_link_utilisation_2khz_q15": "share of the 500000 baud link used at 2 kHz (Q15)",
    "avr_marked_cycles_2khz_q15": "marked step of the Q15 PI in the firmware (ADC code to "
                                  "PWM write, integer only; budget 8000 at 2 kHz)",
}
#: the Q15 figures the bench must report (labkit.fixedpoint.bench_metrics)
Q15_REQUIRED = ("avr_cycles_pid_q15", "avr_cycles_sos2_q15", "avr_cycles_rst8_q15_max",
                "avr_cycles_ss4_q15_max")
OPTIONAL_DETAIL: dict[str, str] = {}


def measure(stream_seconds: float = 10.0) -> dict[str, tuple[float, str]]:
    """Build and run the harness; ``{name: (value, unit)}`` from its METRIC lines."""
    require(FIRMWARE_TOOLS, "the firmware benchmarks")
    build = subprocess.run(["make", "-s", "-C", str(FIRMWARE), "arduino", "sim"],
                           capture_output=True, text=True)
    if build.returncode != 0:
        raise LabkitError("make -C firmware arduino sim failed:\n" + build.stderr[-2000:])
    b = FIRMWARE / "build"
    stack_end = (b / "avr" / "stack_end.txt").read_text().strip()
    proc = subprocess.run([str(b / "sim" / "lk_sim"), str(b / "avr" / "labkit_fw.elf"), "test",
                           "--stack-end", stack_end, "--stream-seconds", str(stream_seconds)],
                          capture_output=True, text=True, timeout=300)
    out = {}
    for line in proc.stdout.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[0] == "METRIC":
            out[parts[1]] = (float(parts[2]), parts[3])
    missing = [k for k in UNITS_DETAIL if k not in out]
    if missing:
        raise LabkitError(f"lk_sim did not report {', '.join(missing)}:\n{proc.stdout[-2000:]}"
                          f"{proc.stderr[-1000:]}")
    out.update(measure_fast(stream_seconds))
    return out


def measure_fast(stream_seconds: float = 10.0) -> dict[str, tuple[float, str]]:
    """The 2 kHz, 500000 baud builds (``make -C firmware fast``: the float PI and the same PI
    as a Q15 header) streamed by ``lk_sim ... stream``; ``{name: (value, unit)}``."""
    build = subprocess.run(["make", "-s", "-C", str(FIRMWARE), "fast", "sim"],
                           capture_output=True, text=True)
    if build.returncode != 0:
        raise LabkitError("make -C firmware fast sim failed:\n" + build.stderr[-2000:])
    b = FIRMWARE / "build"
    out = {}
    for folder, tag in (("fast2k", []), ("q15-2k", ["--tag", "q15"])):
        proc = subprocess.run(["timeout", "300", str(b / "sim" / "lk_sim"),
                               str(b / folder / "avr" / "labkit_fw.elf"), "stream", "--rate",
                               "2000", "--baud", "500000", "--stream-seconds",
                               str(stream_seconds), *tag], capture_output=True, text=True)
        for line in proc.stdout.splitlines():
            parts = line.split()
            if len(parts) == 4 and parts[0] == "METRIC":
                out[parts[1]] = (float(parts[2]), parts[3])
    missing = [k for k in STREAM_DETAIL if k not in out]
    if missing:
        raise LabkitError(f"lk_sim stream did not report {', '.join(missing)}:\n"
                          f"{proc.stdout[-2000:]}{proc.stderr[-1000:]}")
    return out


def run():
    for name, (value, unit) in measure().items():
        yield {"name": name, "value": value, "unit": unit,
               "detail": UNITS_DETAIL.get(name) or STREAM_DETAIL.get(name)
               or OPTIONAL_DETAIL.get(name, "")}
    rows = bench_metrics()
    missing = [k for k in Q15_REQUIRED if k not in {r["name"] for r in rows}]
    if missing:
        raise LabkitError(f"the Q15 bench (labkit.fixedpoint.avr_bench) did not report "
                          f"{', '.join(missing)}")
    yield from rows
