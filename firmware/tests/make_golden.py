"""Write the golden-vector headers the firmware host tests replay (firmware/tests/golden/).

One controller per type (and per PID anti-windup form), designed from the seeds:
- pid_cond, pid_back: seed 001 3.2.2, cancellation PI Kp = 0.3335, Ti = tau = 0.21 s plus a
  filtered derivative (Td = 20 ms, N = 10), h = 1 ms, conditional integration / back-calculation;
- pid_inv: the same PI with negative gains on an inverting plant, clamped to -1..0 V, so the
  conditional integration meets ki < 0;
- sos_leadlag: seed 000 eq. 18 with the errata signs and K = 4.148568,
  C(z) = K (z - a)(z - a*) / ((z - 1)(z - b)), a = 0.942996 + 0.088960j, b = 0.6411941;
- rst_sk: seed 002 eq. 26 with auxiliary poles {0, 0} (errata): R = [61.996, -122.714, 60.747],
  S = [1, -0.5006, -0.4994], T = R(1);
- ss_motor: seed 001 ch. 5 on the ZOH model of 1.2592/((0.21 s + 1)(0.02 s + 1)), Ts = 1 ms,
  state feedback + integrator by pole placement, observer poles 0.9.

Each design is saved as DESIGN.json (labkit.export.save_design) and exported as the documented
command ``python -m labkit export DESIGN.json --target arduino -o NAME.h`` does (the first one
through the command itself, the others in-process through the same function, to save time),
so the test replays exactly what a student's export would contain.

Usage: python firmware/tests/make_golden.py OUTDIR [--defaults]
  --defaults  also write the default headers the targets ship: pid_cond with the seed-001
              plant, as firmware/arduino/labkit_fw/labkit_params.h and
              firmware/f28335/labkit_params.h
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from labkit.handouts import SEED000_EQ13, SEED001_MOTOR_FIRST_ORDER, SEED002_SALLEN_KEY


FW = Path(__file__).resolve().parent.parent

#: plants (continuous num, den) and sampling periods of the designs
PLANT_MOTOR = (list(SEED001_MOTOR_FIRST_ORDER.num), list(SEED001_MOTOR_FIRST_ORDER.den))
PLANT_SEED000 = (list(SEED000_EQ13.num), list(SEED000_EQ13.den))            # seed 000 eq. 15
PLANT_SEED002 = (list(SEED002_SALLEN_KEY.num), list(SEED002_SALLEN_KEY.den))  # eq. 2, 5
PLANT_SS = ([1.2592], list(np.polymul([0.21, 1.0], [0.02, 1.0])))
PLANT_INVERTING = ([-1.2592], [0.21, 1.0])   # the motor seen through the gain -5 amplifier
SETUP = {"pid_cond": (PLANT_MOTOR, 1e-3), "pid_back": (PLANT_MOTOR, 1e-3),
         "pid_inv": (PLANT_INVERTING, 1e-3),
         "sos_leadlag": (PLANT_SEED000, 1e-3), "rst_sk": (PLANT_SEED002, 50e-6),
         "ss_motor": (PLANT_SS, 1e-3)}
#: the target each golden header is exported for: the Uno runs 1..4000 Hz, so the 20 kHz RST
#: of seed 002 is an F28335 header (also the 20 kHz header of the rate tests)
TARGET = {"rst_sk": "f28335"}


def export(ctrl, name: str, out: Path, target: str = "arduino", cli: bool = False) -> None:
    """save_design, then what ``python -m labkit export DESIGN.json --target T -o OUT``
    runs (labkit.export.export_design_file; with ``cli`` through the command itself)."""
    from labkit import export as lx

    plant, _ = SETUP[name]  # the period is the controller's Ts
    js = out.with_suffix(".json")
    lx.save_design(ctrl, js, plant=plant, notes=f"firmware golden vector: {name}")
    if cli:
        subprocess.run([sys.executable, "-m", "labkit", "export", str(js), "--target", target,
                        "-o", str(out)], check=True, stdout=subprocess.DEVNULL)
    else:
        lx.export_design_file(js, target, out)
    js.unlink()


def designs():
    import control as ct

    from labkit import controllers as lc
    from labkit.design import pid_controller

    out = {}
    out["pid_cond"] = pid_controller(Kp=0.3335, Ti=0.21, Td=0.02, N=10, Ts=1e-3, umin=0.0,
                                     umax=5.0, aw="conditional")
    # negative gains (inverting actuator): the anti-windup rule must use the sign of ki
    out["pid_inv"] = pid_controller(Kp=-0.3335, Ti=0.21, Td=0.0, N=10, Ts=1e-3, umin=-1.0,
                                    umax=0.0, aw="conditional")
    out["pid_back"] = pid_controller(Kp=0.3335, Ti=0.21, Td=0.02, N=10, Ts=1e-3, umin=0.0,
                                     umax=5.0, aw="back-calculation", Tt=0.05)
    a = 0.942996 + 0.088960j
    b = 0.6411941
    K = 4.148568
    num = K * np.real(np.poly([a, np.conj(a)]))
    den = np.real(np.poly([1.0, b]))
    out["sos_leadlag"] = lc.SOS.from_tf(num, den, umin=0.0, umax=3.0, Ts=1e-3)
    R = np.array([61.996, -122.714, 60.747])
    S = np.array([1.0, -0.5006, -0.4994])
    out["rst_sk"] = lc.RST.from_polys(R, S, [R.sum()], umin=-5.0, umax=5.0, Ts=50e-6)
    G = ct.tf([1.2592], np.polymul([0.21, 1], [0.02, 1]), name="G")
    Gd = ct.c2d(ct.ss(G), 1e-3, "zoh")
    Ad, Bd, Cd = np.asarray(Gd.A), np.asarray(Gd.B), np.asarray(Gd.C)
    n = Ad.shape[0]
    # augmented with the integrator z(k+1) = z(k) + r - Cd x (seed 001 eq. 5.34, errata)
    Aa = np.block([[Ad, np.zeros((n, 1))], [-Cd, np.ones((1, 1))]])
    Ba = np.vstack([Bd, np.zeros((1, 1))])
    Ka = ct.place(Aa, Ba, [0.97, 0.975, 0.98])
    Kx, ki = Ka[0, :n], -Ka[0, n]
    L = ct.place(Ad.T, Cd.T, [0.9, 0.9 - 1e-3]).T
    out["ss_motor"] = lc.SS.from_design(Ad, Bd.ravel(), Cd.ravel(), Kx, ki, L.ravel(),
                                        umin=0.0, umax=5.0, Ts=1e-3)
    return out


def export_q15(ctrl, out: Path) -> None:
    """``python -m labkit export DESIGN.json --target arduino --fixed-point -o OUT``."""
    from labkit import export as lx

    js = out.with_suffix(".json")
    lx.save_design(ctrl, js, plant=PLANT_MOTOR, notes="firmware Q15 header")
    subprocess.run([sys.executable, "-m", "labkit", "export", str(js), "--target", "arduino",
                    "--fixed-point", "-o", str(out)], check=True, stdout=subprocess.DEVNULL)
    js.unlink()


def pid_2khz():
    """The PI + D of pid_cond designed for 2 kHz (h = 0.5 ms): the header of the 2 kHz,
    500000 baud build the simavr stream test runs (make -C firmware fast)."""
    from labkit.design import pid_controller

    return pid_controller(Kp=0.3335, Ti=0.21, Td=0.02, N=10, Ts=5e-4, umin=0.0, umax=5.0,
                          aw="conditional")


def main(argv: list[str]) -> int:
    args = [a for a in argv[1:] if not a.startswith("--")]
    if len(args) != 1:
        print(__doc__)
        return 2
    outdir = Path(args[0])
    outdir.mkdir(parents=True, exist_ok=True)
    ds = designs()
    for i, (name, ctrl) in enumerate(ds.items()):
        export(ctrl, name, outdir / f"{name}.h", TARGET.get(name, "arduino"), cli=(i == 0))  # the CLI once, then in-process
        print(f"wrote {outdir / (name + '.h')}")
    if "--defaults" in argv:
        export(ds["pid_cond"], "pid_cond", FW / "arduino" / "labkit_fw" / "labkit_params.h")
        export(ds["pid_cond"], "pid_cond", FW / "f28335" / "labkit_params.h", "f28335")
        export(pid_2khz(), "pid_cond", FW / "sim" / "pid_2khz.h")
        export_q15(pid_2khz(), FW / "sim" / "pid_q15_2khz.h")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
