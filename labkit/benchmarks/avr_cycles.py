"""Float32 against Q15 on the ATmega328P: the cycles of one controller step, measured in simavr,
and shipped as ``data/bench/avr_cycles.json`` for machines without simavr (chapter 6, seed 002
section IX and issue 13's "teaching it").

:func:`measure` adds the chapter-6 RST (seed 002 eq 49: auxiliary poles {0.5, 0.5},
``H_R = 1 + z^-1``, on the Sallen-Key filter sampled at 50 us) to the golden cases of
:func:`labkit.fixedpoint.golden_cases`, writes them as a golden header and runs
:func:`labkit.fixedpoint.avr_bench` on it: every case is stepped on the AVR in float32
(lk_ctrl.c) and in Q15 (lk_q15.c), both checked bit for bit against their Python references.
:func:`generate_data` is the ``bench`` generator of ``python -m labkit data regenerate``; the
file records a digest of the firmware sources it was measured on, so a stale file is told
from a fresh one (:func:`firmware_digest`).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
import tempfile
from pathlib import Path

import control
import numpy as np

from labkit import LabkitError
from labkit.boards import ARDUINO_UNO, BoardSpec
from labkit.controllers import run as run_float
from labkit.design.rst import RSTDesign, poly_from_poles, rst_place
from labkit.fixedpoint import (FIRMWARE, FixedController, avr_bench, golden_cases,
                               golden_header_text, to_fixed, to_q15)
from labkit.handouts import SEED002_SALLEN_KEY
from labkit.io.paths import PROJECT_ROOT, data_dir
from labkit.toolchain import SIMAVR, missing
from labkit.ui.sliders.ch6 import desired_pair

__all__ = ["CASE", "CLOCK_HZ", "SOURCES", "BenchFileError", "chapter6_design",
           "chapter6_case", "firmware_digest", "simavr_available", "measure", "generate_data",
           "bench_file", "load", "max_rate"]

#: The name of the chapter-6 case in the bench (float ``rst_ch6``, fixed point ``rst_ch6_q15``).
CASE = "rst_ch6"
#: The ATmega328P's clock on the Uno.
CLOCK_HZ = 16e6
#: Firmware sources the cycles depend on (their digest is stored with the measurement).
SOURCES = ("core/lk_ctrl.c", "core/lk_ctrl.h", "core/lk_q15.c", "core/lk_q15.h",
           "core/lk_link.c", "core/lk_link.h", "sim/q15_bench.c", "sim/q15_bench_avr.c")


class BenchFileError(LabkitError, ValueError):
    """The shipped benchmark file is missing or not what :func:`generate_data` writes."""


def chapter6_design(plant_tf=None, Ts: float = 50e-6) -> RSTDesign:
    """Seed 002's final RST (eq 49, figs 21-23): the ZOH of ``plant_tf`` (default: the
    Sallen-Key of eqs 1-5) at ``Ts``, the dominant pair of eqs 13-15, auxiliary poles
    {0.5, 0.5}, ``H_S = 1 - z^-1``, ``H_R = 1 + z^-1``, ``T = R(1)``."""
    G = SEED002_SALLEN_KEY.tf("G") if plant_tf is None else plant_tf
    Gd = control.c2d(G, Ts, "zoh")
    A = np.asarray(Gd.den[0][0], float)
    B = np.concatenate([np.zeros(len(A) - len(Gd.num[0][0])), Gd.num[0][0]])
    return rst_place(A, B, poly_from_poles(list(desired_pair(Ts)) + [0.5, 0.5]), Hr=(1, 1),
                     Ts=Ts)


def chapter6_case(design: RSTDesign, board: BoardSpec = ARDUINO_UNO, n: int = 64,
                  seed: int = 13, name: str = CASE):
    """A golden case of ``design`` on ``board`` in the form of
    :func:`labkit.fixedpoint.golden_cases`: a reference step 1 V -> 2.5 V in the middle, y a
    noisy first-order response read by the board's ADC."""
    ctrl = design.to_controller(umin=board.u_min, umax=board.u_max)
    fixed = to_fixed(ctrl, board)
    rng = np.random.default_rng(seed)
    Y = fixed.y_scale
    r = np.where(np.arange(n) < n // 2, 1.0, 2.5)
    y = np.clip(1.8 * (1 - np.exp(-np.arange(n) / 9.0)) + rng.normal(0, 0.05, n),
                board.adc_min, board.adc_max)
    full = (1 << board.adc_bits)
    codes = np.clip(np.round(y / Y * full), 0, full - 1).astype(int)
    yq = [int(c) << (15 - board.adc_bits) for c in codes]
    rq = [to_q15(v, Y) for v in r]
    uq = FixedController("RST", fixed.words).run(rq, yq)
    scale = np.float32(Y / 32768.0)
    uf = run_float(ctrl, np.float32(rq) * scale, np.float32(yq) * scale)
    return (name, fixed, np.asarray(ctrl.vector(), np.float32), rq, yq, uq, uf)


def firmware_digest() -> str:
    """SHA-256 (first 16 hex digits) of the firmware sources in :data:`SOURCES`."""
    h = hashlib.sha256()
    for rel in SOURCES:
        h.update(rel.encode())
        h.update((FIRMWARE / rel).read_bytes())
    return h.hexdigest()[:16]


def simavr_available() -> bool:
    """True when the AVR tool chain and simavr's library are there (see firmware/README.md)."""
    return not missing(SIMAVR)


def measure(design: RSTDesign | None = None, timeout: float = 120.0) -> dict:
    """Run the bench in simavr with the chapter-6 case (``design``, default
    :func:`chapter6_design`): ``{"cycles": {...}, "mean": {...}, "golden_ok": {...},
    "firmware": digest}`` (longest and mean cycles of one step, per case; ``_q15``: fixed
    point)."""
    design = chapter6_design() if design is None else design
    cases = golden_cases() + [chapter6_case(design)]
    with tempfile.TemporaryDirectory() as tmp:
        header = Path(tmp) / "q15_golden.h"
        header.write_text(golden_header_text(cases))
        res = avr_bench(golden=header, timeout=timeout)
    bad = [k for k, ok in res["golden_ok"].items() if not ok]
    if bad:
        raise LabkitError(f"the AVR is not bit-exact with its Python references on {bad}")
    return {"cycles": res["cycles"], "mean": res["mean"], "golden_ok": res["golden_ok"],
            "firmware": firmware_digest()}


def bench_file(root: Path | None = None) -> Path:
    return (data_dir() if root is None else Path(root)) / "bench" / "avr_cycles.json"


def generate_data(outdir, seed: int) -> list:
    """``python -m labkit data regenerate --only bench``: measure in simavr and write
    ``outdir/bench/avr_cycles.json`` (``seed`` is not used: simavr counts cycles exactly).
    Without simavr the project's shipped file is copied there unchanged (when ``outdir`` is
    another folder; the cycles do not depend on the seed), with a warning on stderr."""
    if not simavr_available():
        shipped, path = PROJECT_ROOT / "data" / "bench" / "avr_cycles.json", bench_file(outdir)
        print("bench: simavr or the AVR tool chain is missing: avr_cycles.json not measured "
              "again (the shipped measurement is kept)", file=sys.stderr)
        if not shipped.is_file() or shipped.resolve() == path.resolve():
            return []
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(shipped, path)
        return [path]
    res = measure()
    out = {"what": "cycles of one controller step on the ATmega328P at 16 MHz, simavr; "
                   "'<case>' float32 (lk_ctrl.c), '<case>_q15' Q15 (lk_q15.c); 'rst_ch6' is "
                   "seed 002's RST of eq 49 (aux {0.5, 0.5}, H_R = 1 + z^-1, Ts = 50 us)",
           "written_by": "labkit.benchmarks.avr_cycles.generate_data "
                         "(python -m labkit data regenerate --only bench)",
           "firmware": res["firmware"], "clock_hz": CLOCK_HZ,
           "cycles": res["cycles"], "mean": res["mean"]}
    path = bench_file(outdir)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=1, sort_keys=True) + "\n", encoding="utf-8")
    return [path]


def load(path=None) -> dict:
    """The shipped measurement (``data/bench/avr_cycles.json``); ``"stale"`` is True when the
    firmware sources changed since it was written."""
    path = bench_file() if path is None else Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise BenchFileError(f"{path} does not exist; write it with 'python -m labkit data "
                             "regenerate --only bench' (needs simavr)") from None
    except json.JSONDecodeError as exc:
        raise BenchFileError(f"{path}: not JSON ({exc})") from None
    if not isinstance(data.get("cycles"), dict) or f"{CASE}_q15" not in data["cycles"]:
        raise BenchFileError(f"{path}: no 'cycles' with the case {CASE!r}")
    data["stale"] = data.get("firmware") != firmware_digest()
    return data


def max_rate(cycles: float, clock_hz: float = CLOCK_HZ, spare: float = 0.25) -> float:
    """The highest sampling rate [Hz] at which a step of ``cycles`` leaves ``spare`` of the
    period free: ``(1 - spare) clock / cycles``."""
    if not (cycles > 0 and 0 <= spare < 1):
        raise LabkitError(f"max_rate: cycles = {cycles!r} must be > 0 and spare = {spare!r} "
                          "in [0, 1)")
    return (1.0 - spare) * clock_hz / float(cycles)
