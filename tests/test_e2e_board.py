"""End to end on a board the notebooks never saw (issue 9, "done means"):

capture (a seed-000 circuit manufactured with another tolerance seed, through the virtual
scope) -> identify (labkit.identify, third order) -> board file (labkit.plant) -> chapter-4
lead-lag design (labkit.design.leadlag.leadlag_cancel) -> export (labkit.export header for the
Arduino) -> ``make -C firmware arduino PARAMS=FILE.h`` -> the ELF in simavr over a pty, closed
with the bench's true plant -> the measured step matches the design's prediction within the
quantisation bound (plus the identification error, computed, not assumed).
"""

from __future__ import annotations

import json
import subprocess
import time
from pathlib import Path

import control as ct
import numpy as np
import pytest
from needs import need_tools

from labkit import export, specs
from labkit.boards import ARDUINO_UNO
from labkit.controllers import SOS
from labkit.design.leadlag import leadlag_cancel, simulate_recursive
from labkit.identify import board_from_fit, identify_capture
from labkit.io import load
from labkit.io.paths import PROJECT_ROOT
from labkit.plant import load as load_board
from labkit.virtual import circuit

FIRMWARE = PROJECT_ROOT / "firmware"
SEED = 23            # a circuit the shipped data never used
TS = 1e-3            # the Arduino's 1 kHz
DT_PLANT = 50e-6     # the harness steps the plant every 50 us of MCU time
T_STEP, DURATION = 0.1, 0.2


def _need_firmware():
    need_tools("make", "gcc", "avr-gcc", "avr-nm", "simavr")


def _plant_file(sys, path: Path) -> Path:
    """The harness's plant: exact ZOH of the bench's true G(s) at DT_PLANT."""
    Gd = ct.c2d(ct.ss(sys), DT_PLANT, "zoh")
    A, B, C, D = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (Gd.A, Gd.B, Gd.C, Gd.D))

    def row(M):
        return " ".join(repr(float(v)) for v in M.ravel())

    path.write_text(f"dt {DT_PLANT!r} n {A.shape[0]}\nA {row(A)}\nB {row(B)}\nC {row(C)}\n"
                    f"D {row(D[:1, :1])}\n")
    return path


class _Sim:
    """lk_sim in pty mode (under ``timeout``), stopped by its own process id."""

    def __init__(self, sim: Path, elf: Path, plant: Path):
        self.proc = subprocess.Popen(["timeout", "120", str(sim), str(elf), "pty", "--plant",
                                      str(plant)], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        self.port = None
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline and self.port is None:
            line = self.proc.stdout.readline()
            if not line:
                break
            if line.startswith("PTY "):
                self.port = line.split()[1]
        if self.port is None:
            self.stop()
            raise RuntimeError("lk_sim did not print its pty: " + self.proc.stderr.read())
        time.sleep(0.05)

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def test_capture_to_firmware_on_a_new_board(tmp_path):
    _need_firmware()
    # 1. capture: another manufactured board through the virtual scope
    circuit.generate_data(tmp_path, SEED)
    truth = json.loads((tmp_path / "ch1" / "truth.json").read_text())["sections"]["plant"]
    G_true = ct.tf(truth["num"], truth["den"], name="G_bench")
    cap = load(tmp_path / "ch1" / "plant" / "ALL0000")
    # 2. identify -> 3. board file
    rep, ch, used = identify_capture(cap, "third")
    board_path = board_from_fit(rep, source=str(cap.source), notes="; ".join(used),
                                target="arduino").save(tmp_path / "board.json")
    board = load_board(board_path)
    G = board.tf("G")
    # 4. the chapter-4 design: seed 000's design point on this board's ZOH plant
    zeta = specs.zeta_from_overshoot(8.045)
    P = specs.z_poles(zeta, specs.wn_from_settling_time(24.7579e-3, zeta, band=0.05), TS)
    Gz = ct.c2d(G, TS, "zoh")
    d = leadlag_cancel(Gz, P)
    sos = SOS.from_tf(d.C, umin=ARDUINO_UNO.u_min, umax=ARDUINO_UNO.u_max)
    # 5. export, 6. build the ELF with that header
    header = export.write_header(sos, tmp_path / "e2e_params.h", target="arduino", plant=G)
    build = subprocess.run(["timeout", "600", "make", "-s", "-C", str(FIRMWARE), "arduino",
                            "sim", f"PARAMS={header}"], capture_output=True, text=True)
    assert build.returncode == 0, build.stderr[-3000:]
    elves = sorted(FIRMWARE.glob(f"build/**/{header.stem}/**/labkit_fw.elf")) or \
        sorted(FIRMWARE.glob("build/params/**/avr/labkit_fw.elf"))
    assert elves, "make arduino PARAMS=... built no ELF under firmware/build/params"
    elf = elves[0]
    sims = sorted(elf.parents[1].glob("sim/lk_sim")) or [FIRMWARE / "build" / "sim" / "lk_sim"]
    assert sims[0].exists(), "no simavr harness (make -C firmware sim)"
    # 7. run the ELF in simavr over the pty, closed with the bench's true plant
    from labkit import device

    sim = _Sim(sims[0], elf, _plant_file(G_true, tmp_path / "plant.txt"))
    try:
        with device.connect(port=sim.port, log=tmp_path / "e2e.csv", timeout=3.0,
                            boot_wait=0.0) as dev:
            assert dev.selftest().startswith("OK SELFTEST pass")   # the header's golden vector
            assert dev.status()["mode"] == "SOS"                     # the header's controller
            run = dev.step(1.0, 1.5, t_step=T_STEP, duration=DURATION)
    finally:
        sim.stop()
    assert run.meta["lost"] == 0 and run.meta["corrupt"] == 0
    # 8. the design's prediction: the same controller on the identified model, same converters
    r = run["r"]
    pred = simulate_recursive(Gz, d.C, r, board=ARDUINO_UNO)
    on_truth = simulate_recursive(ct.c2d(G_true, TS, "zoh"), d.C, r, board=ARDUINO_UNO)
    adc = ARDUINO_UNO.adc_step
    pwm = (ARDUINO_UNO.u_max - ARDUINO_UNO.u_min) / (2 ** ARDUINO_UNO.pwm_bits - 1)
    bound = 3 * adc + abs(board.dc_gain) * pwm            # a few ADC steps + one PWM step
    ident_err = float(np.max(np.abs(pred.y - on_truth.y)))
    err = float(np.max(np.abs(run["y"] - pred.y)))
    assert err <= bound + ident_err, (err, bound, ident_err)
    after = run.t >= T_STEP
    peak_meas = run["y"][after].max() - 1.0
    peak_pred = pred.y[after].max() - 1.0
    assert abs(peak_meas - peak_pred) <= bound + ident_err
    print(f"e2e: measured vs design max |dy| = {err * 1e3:.1f} mV (bound {bound * 1e3:.1f} mV + "
          f"identification {ident_err * 1e3:.1f} mV); overshoot measured "
          f"{100 * (peak_meas / 0.5 - 1):.2f} %, design {100 * (peak_pred / 0.5 - 1):.2f} %")
