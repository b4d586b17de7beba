"""Controller coefficients for the firmware: C headers and DESIGN.json (firmware/EXPORT.md).

>>> from labkit.design import pid_controller
>>> from labkit import export
>>> pi = pid_controller(Kp=0.3335, Ti=0.21, Ts=1e-3, umin=0.0, umax=5.0)
>>> text = export.header(pi, target="arduino", plant=([1.2592], [0.21, 1.0]), Ts=1e-3)
>>> export.save_design(pi, "pi.json", plant=([1.2592], [0.21, 1.0]), Ts=1e-3)  # doctest: +SKIP

The header holds the float32 parameter vector (``LK_PARAMS``, each value printed with
``%.9g`` and an ``f`` suffix), the controller type and period, a comment block with the plant,
Ts, the poles and the design (no timestamps: the same design gives the same bytes), and a
golden input/output vector (``LK_GOLDEN_R``/``_Y``/``_U``) that the firmware ``SELFTEST``
replays. Export refuses a design that is unstable, or that rounding to float32 makes
unstable, with a message naming the pole.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from labkit import PROTOCOL_VERSION, LabkitError
from labkit import controllers as ctl
from labkit.boards import ARDUINO_UNO, F28335, BoardSpec
from labkit.loop import DiscretePlant, simulate

FORMAT = "labkit-design"
FORMAT_VERSION = 1
GOLDEN_N = 32
GOLDEN_SEED = 2019

#: Targets: board converters (golden-vector range) and the comment line.
TARGETS = {
    "arduino": (ARDUINO_UNO, "LK_TARGET_ARDUINO",
                "arduino (ATmega328P @ 16 MHz; ADC 10 bit 0..5 V; PWM 8 bit 0..5 V)"),
    "f28335": (F28335, "LK_TARGET_F28335",
               "f28335 (TMS320F28335 @ 150 MHz; ADC 12 bit 0..3 V on ADCINA2; ePWM1)"),
}


class ExportError(LabkitError):
    """A design that cannot be exported (unstable, breaks in float32, too big, bad file)."""


# ---------------------------------------------------------------------------- numbers --
def c_float(x) -> str:
    """A float32 as a C literal: ``%.9g`` plus ``f`` (``.0`` added to integers: ``8.0f``)."""
    v = float(np.float32(x))
    if not math.isfinite(v):
        raise ExportError(f"cannot export the non-finite value {v!r}")
    s = f"{v:.9g}"
    if not any(ch in s for ch in ".e"):
        s += ".0"
    return s + "f"


def _g(x, digits: int = 6) -> str:
    if isinstance(x, complex) or np.iscomplexobj(x):
        z = complex(x)
        if abs(z.imag) < 1e-12 * max(1.0, abs(z)):
            return _g(z.real, digits)
        return f"{z.real:.{digits}g}{z.imag:+.{digits}g}j"
    return f"{float(x):.{digits}g}"


def _poly_text(c, var: str) -> str:
    c = [float(x) for x in c]
    n = len(c) - 1
    terms = []
    for i, a in enumerate(c):
        p = n - i
        if a == 0.0:
            continue
        mag = abs(a)
        coef = "" if (mag == 1.0 and p > 0) else _g(mag)
        mono = "" if p == 0 else (var if p == 1 else f"{var}^{p}")
        body = f"{coef} {mono}".strip() if coef and mono else (coef or mono)
        terms.append(("-" if a < 0 else "+", body))
    if not terms:
        return "0"
    out = ("-" if terms[0][0] == "-" else "") + terms[0][1]
    for sign, body in terms[1:]:
        out += f" {sign} {body}"
    return out


# ---------------------------------------------------------------------------- plants --
def plant_dict(plant) -> dict | None:
    """Normalise a plant (python-control LTI, ``(num, den)`` in s, a dict, or None) to the
    DESIGN.json form ``{"num", "den", "dt", "name"}`` (+ ``A, B, C, D`` for state space)."""
    if plant is None:
        return None
    if isinstance(plant, dict):
        if "num" not in plant or "den" not in plant:
            raise ExportError("plant dict needs 'num' and 'den'")
        return {"name": str(plant.get("name", "G")),
                "num": [float(x) for x in plant["num"]],
                "den": [float(x) for x in plant["den"]], "dt": float(plant.get("dt", 0) or 0),
                **{k: plant[k] for k in ("A", "B", "C", "D") if k in plant}}
    if hasattr(plant, "ninputs"):
        import control as ct

        if plant.ninputs != 1 or plant.noutputs != 1:
            raise ExportError("the plant must be SISO")
        tf = ct.tf(plant)
        pname = str(getattr(plant, "name", "") or "G")
        out = {"name": "G" if pname.startswith("sys[") else pname,
               "num": [float(x) for x in np.atleast_1d(tf.num[0][0])],
               "den": [float(x) for x in np.atleast_1d(tf.den[0][0])],
               "dt": float(plant.dt or 0) if plant.dt is not True else 0.0}
        if hasattr(plant, "A"):
            for k in ("A", "B", "C", "D"):
                out[k] = np.asarray(getattr(plant, k), dtype=float).tolist()
        return out
    try:
        num, den = plant
        return {"name": "G", "num": [float(x) for x in np.atleast_1d(num)],
                "den": [float(x) for x in np.atleast_1d(den)], "dt": 0.0}
    except (TypeError, ValueError):
        raise ExportError(f"cannot use {plant!r} as a plant: give a python-control system, "
                          "(num, den) or a dict") from None


def plant_text(p: dict) -> str:
    var = "z" if p.get("dt") else "s"
    return (f"{p.get('name', 'G')}({var}) = ({_poly_text(p['num'], var)}) / "
            f"({_poly_text(p['den'], var)})" + (f", dt = {_g(p['dt'])} s" if p.get("dt") else ""))


def _plant_z(p: dict, Ts: float):
    """Numerator and denominator of the plant in z (ZOH at Ts for a continuous plant)."""
    num = np.trim_zeros(np.asarray(p["num"], float), "f")
    den = np.trim_zeros(np.asarray(p["den"], float), "f")
    if p.get("dt"):
        if not np.isclose(p["dt"], Ts):
            raise ExportError(f"the plant is discrete with dt = {p['dt']} but Ts = {Ts}")
        return num, den
    from scipy import signal

    bz, az, _ = signal.cont2discrete((num, den), Ts, method="zoh")
    return np.trim_zeros(np.atleast_1d(np.squeeze(bz)), "f"), az


# ------------------------------------------------------------------------ controller --
def _frac_add(n1, d1, n2, d2):
    return np.polyadd(np.polymul(n1, d2), np.polymul(n2, d1)), np.polymul(d1, d2)


def feedback_tf(ctype: str, vector) -> tuple[np.ndarray, np.ndarray]:
    """(num, den) in z of the linear part of the measurement path, ``u = ... - C_y(z) y``."""
    p = ctl.split_vector(ctype, vector)
    if ctype == "PID":
        n, d = np.array([p["kp"]]), np.array([1.0])
        if p["ki"] != 0:
            n, d = _frac_add(n, d, p["ki"] * np.array([1.0, 1.0]), np.array([1.0, -1.0]))
        if p["bd"] != 0:
            n, d = _frac_add(n, d, p["bd"] * np.array([1.0, -1.0]), np.array([1.0, -p["ad"]]))
        return n, d
    if ctype == "SOS":
        n, d = np.array([p["g"]]), np.array([1.0])
        for b0, b1, b2, a1, a2 in p["sections"]:
            n, d = np.polymul(n, [b0, b1, b2]), np.polymul(d, [1.0, a1, a2])
        return n, d
    if ctype == "RST":
        m = max(p["R"].size, p["S"].size)
        return (np.concatenate([p["R"], np.zeros(m - p["R"].size)]),
                np.concatenate([p["S"], np.zeros(m - p["S"].size)]))
    Ad, Bd, Cd, K, ki, L = (p[k] for k in ("Ad", "Bd", "Cd", "K", "ki", "L"))
    n = Ad.shape[0]
    Ac = np.zeros((n + 1, n + 1))
    Ac[:n, :n] = Ad - np.outer(L, Cd) - np.outer(Bd, K)
    Ac[:n, n] = Bd * ki
    Ac[n, n] = 1.0
    By = np.concatenate([L, [-1.0]])
    Cc = np.concatenate([-K, [ki]])
    from scipy import signal

    num, den = signal.ss2tf(Ac, By[:, None], Cc[None, :], np.zeros((1, 1)))
    return -np.atleast_1d(np.squeeze(num)), den


def closed_loop_poles(ctype: str, vector, plant: dict, Ts: float) -> np.ndarray:
    """Poles of the loop (clamps ignored): roots of A(z) D_y(z) + B(z) N_y(z)."""
    B, A = _plant_z(plant, Ts)
    ny, dy = feedback_tf(ctype, vector)
    char = np.polyadd(np.polymul(A, dy), np.polymul(B, ny))
    char = np.trim_zeros(char, "f")
    return np.roots(char) if char.size > 1 else np.zeros(0, complex)


def check_export(controller: ctl.Controller, plant=None, Ts: float | None = None) -> dict:
    """All export checks; returns ``{"poles": ..., "loop_poles": ...}``.

    The float32 vector must pass the firmware's COMMIT check; SS also needs its nominal
    closed loop stable. With a plant, the closed loop must be stable in double precision
    (the design) and still with the float32 coefficients (else: rounding breaks it).
    """
    vec = controller.vector()
    try:
        ctl.from_vector(controller.TYPE, vec)
        if isinstance(controller, ctl.SS):
            controller.check_loop()
    except ctl.CoefficientError as exc:
        raise ExportError(f"cannot export this {controller.TYPE} controller: {exc}") from None
    out = {"poles": controller.poles(), "loop_poles": None}
    p = plant_dict(plant)
    if p is not None:
        if not Ts or Ts <= 0:
            raise ExportError("a plant needs the sampling period Ts > 0")
        v64 = controller.vector64 if controller.vector64 is not None else vec
        lp64 = closed_loop_poles(controller.TYPE, v64, p, Ts)
        lp32 = closed_loop_poles(controller.TYPE, vec.astype(np.float64), p, Ts)
        r64 = float(np.max(np.abs(lp64))) if lp64.size else 0.0
        r32 = float(np.max(np.abs(lp32))) if lp32.size else 0.0
        if r64 >= 1.0:
            raise ExportError(f"the closed loop with {p.get('name', 'the plant')} is unstable: "
                              f"pole radius {r64:.9g} >= 1 (in double precision)")
        if r32 >= 1.0:
            raise ExportError(
                f"rounding the coefficients to float32 breaks stability of the closed loop: "
                f"largest pole radius {r64:.9g} in double precision, {r32:.9g} in float32")
        out["loop_poles"] = lp32
    return out


def _golden_model(controller: ctl.Controller, plant, Ts: float | None):
    """(A, B, C, D) of the discrete model that closes the golden loop, or None."""
    p = plant_dict(plant)
    if p is not None and Ts:
        from labkit.virtual.lti import tf_to_ss

        B, A = _plant_z(p, Ts)
        Am, Bm, Cm, Dm, _ = tf_to_ss((B, A))
        return Am, Bm, Cm, Dm
    if isinstance(controller, ctl.SS):                    # the observer's own model
        return (controller.Ad.astype(float), controller.Bd.astype(float),
                controller.Cd.astype(float), 0.0)
    return None


def golden_vectors(controller: ctl.Controller, board: BoardSpec = ARDUINO_UNO,
                   n: int = GOLDEN_N, seed: int = GOLDEN_SEED, plant=None,
                   Ts: float | None = None):
    """Seeded (r, y) in the board's ADC range and the u of the float32 reference, from reset.

    r: four levels (uniform in 20..80 % of the ADC range) held n/4 samples each. y: with a
    plant (ZOH at the controller's Ts, or ``Ts``), or for SS the observer's model (Ad, Bd,
    Cd), the output of that model in closed loop with the controller (from rest), run by the
    kit's one sampled loop (:func:`labkit.loop.simulate`: noise added, the reading clipped to
    the ADC range, not quantised); otherwise a first-order follower of r (0.3 per sample).
    Noise of 0.5 % of the range is added and y is clipped to the range. All three are
    float32; u is what ``labkit.controllers.run`` gives for (r, y).
    """
    rng = np.random.default_rng(seed)
    lo, hi = float(board.adc_min), float(board.adc_max)
    span = hi - lo
    levels = lo + span * rng.uniform(0.2, 0.8, 4)
    r32 = np.repeat(levels, -(-n // 4))[:n].astype(np.float32)
    noise = 0.005 * span * rng.standard_normal(n)
    if Ts is None:
        Ts = controller.Ts
    model = _golden_model(controller, plant, Ts)
    if model is None:
        y32 = np.empty(n, dtype=np.float32)
        prev = lo + 0.1 * span
        for k in range(n):
            prev = prev + 0.3 * (float(r32[k]) - prev)
            y32[k] = min(max(prev + noise[k], lo), hi)
    else:
        run = simulate(controller.copy(), DiscretePlant(*model), r32, Ts=Ts or 1.0,
                       y_limits=(lo, hi), noise=noise)
        y32 = run.ym.astype(np.float32)
    u = ctl.run(controller.copy(), r32, y32)
    return r32, y32, u


def _array(name: str, size: str, values) -> str:
    items = [c_float(v) for v in values]
    lines = []
    for i in range(0, len(items), 6):
        lines.append("    " + ", ".join(items[i:i + 6]) + ",")
    if lines:
        lines[-1] = lines[-1].rstrip(",")
    return (f"static const float {name}[{size}] LK_PROGMEM = {{\n" + "\n".join(lines)
            + "\n};\n")


def _design_lines(design: dict) -> list[str]:
    out = []
    for k in sorted(design):
        v = design[k]
        if v is None:
            continue
        if isinstance(v, (list, tuple, np.ndarray)):
            flat = np.asarray(v, dtype=float).ravel()
            text = "[" + ", ".join(_g(x) for x in flat) + "]"
        elif isinstance(v, float):
            text = _g(v)
        else:
            text = str(v)
        out.append(f"{k} = {text}")
    return out


def _check_period(controller: ctl.Controller, Ts: float) -> None:
    """Refuse a Ts other than the sampling period the coefficients were computed for (the
    design's ``h`` or ``Ts``): discrete coefficients run at another rate are another
    controller."""
    for key in ("h", "Ts"):
        designed = controller.design.get(key) if isinstance(controller.design, dict) else None
        if isinstance(designed, (int, float)) and designed > 0 and not math.isclose(
                float(designed), float(Ts), rel_tol=1e-9):
            raise ExportError(
                f"the {controller.TYPE} coefficients were computed for a sampling period "
                f"{key} = {designed:g} s but Ts = {Ts:g} s was asked for: redesign at the new "
                "period (discrete coefficients do not carry over)")


def header(controller: ctl.Controller, target: str = "arduino", plant=None,
           Ts: float | None = None, notes: str = "", name: str = "labkit_params.h",
           golden_n: int = GOLDEN_N, seed: int = GOLDEN_SEED) -> str:
    """The C header text for ``target`` ("arduino" or "f28335"); see firmware/EXPORT.md."""
    if target not in TARGETS:
        raise ExportError(f"unknown target {target!r}; choose one of {', '.join(TARGETS)}")
    board, target_macro, target_text = TARGETS[target]
    if Ts is None:
        Ts = controller.Ts or 1.0 / board.rate_hz
    Ts = float(Ts)
    if not Ts > 0:
        raise ExportError(f"Ts = {Ts!r} must be > 0")
    _check_period(controller, Ts)
    checks = check_export(controller, plant, Ts)
    vec = controller.vector()
    r, y, u = golden_vectors(controller, board, golden_n, seed, plant=plant, Ts=Ts)
    ctype = controller.TYPE
    c = ["/* " + f"{name} -- generated by labkit (python -m labkit export); do not edit.",
         f"target:     {target_text}"]
    p = plant_dict(plant)
    c.append("plant:      " + (plant_text(p) if p else "(not given)"))
    c.append(f"Ts:         {_g(Ts, 9)} s ({1.0 / Ts:g} Hz)")
    c.append(f"controller: {ctype}, {vec.size} parameters (firmware/PROTOCOL.md section 3)")
    for line in _design_lines(controller.design):
        c.append("    " + line)
    poles = checks["poles"]
    c.append("controller poles: " + (", ".join(_g(z) for z in _sorted(poles)) or "none"))
    if checks["loop_poles"] is not None:
        lp = _sorted(checks["loop_poles"])
        c.append("closed-loop poles (float32 coefficients, clamps ignored):")
        for i in range(0, len(lp), 4):
            c.append("    " + ", ".join(f"{_g(z)} (|z| {abs(z):.6f})" for z in lp[i:i + 4]))
    if notes:
        for line in str(notes).splitlines():
            c.append("notes: " + line)
    c.append(f"golden vector: {golden_n} samples, seed {seed}, replayed from reset by SELFTEST")
    comment = "\n * ".join(c) + "\n */\n"
    out = [comment,
           "#ifndef LABKIT_PARAMS_H\n#define LABKIT_PARAMS_H\n\n",
           f"#define LK_PROTOCOL_VERSION {PROTOCOL_VERSION}\n",
           f"#define {target_macro} 1\n",
           f"#define LK_CTRL_TYPE {ctl.TYPE_CODES[ctype]}  /* 0 OPEN, 1 PID, 2 SOS, 3 RST, 4 SS */\n",
           f"#define LK_CTRL_NAME \"{ctype}\"\n",
           f"#define LK_TS {c_float(Ts)}\n",
           f"#define LK_RATE_HZ {int(round(1.0 / Ts))}\n",
           f"#define LK_PARAMS_N {vec.size}\n",
           f"#define LK_GOLDEN_N {golden_n}\n\n",
           "#ifndef LK_PROGMEM\n#define LK_PROGMEM\n#endif\n\n",
           _array("LK_PARAMS", "LK_PARAMS_N", vec),
           _array("LK_GOLDEN_R", "LK_GOLDEN_N", r),
           _array("LK_GOLDEN_Y", "LK_GOLDEN_N", y),
           _array("LK_GOLDEN_U", "LK_GOLDEN_N", u),
           "\n#endif /* LABKIT_PARAMS_H */\n"]
    return "".join(out)


def _sorted(z) -> list[complex]:
    z = np.asarray(z, dtype=complex)
    z = np.where(np.abs(z.imag) < 1e-12, z.real + 0j, z)
    return sorted((complex(x) for x in z), key=lambda w: (-abs(w), w.real, w.imag))


def write_header(controller: ctl.Controller, path, target: str = "arduino", **kw) -> Path:
    """Write :func:`header` to ``path`` (LF line ends); returns the path."""
    path = Path(path)
    if path.is_dir():
        raise ExportError(f"output {path} is a folder: give the header file name, e.g. "
                          f"{path / 'labkit_params.h'}")
    text = header(controller, target=target, name=path.name, **kw)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", encoding="ascii", newline="\n") as f:
            f.write(text)
    except OSError as exc:
        raise ExportError(f"cannot write the header {path}: {exc.strerror or exc}") from None
    return path


# ------------------------------------------------------------------------ DESIGN.json --
def _json_default(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, complex):
        return [x.real, x.imag]
    raise TypeError(f"design value of type {type(x).__name__} is not JSON-serialisable")


def _jsonable(x):
    try:
        return json.loads(json.dumps(x, default=_json_default))
    except (TypeError, ValueError) as exc:
        raise ExportError(f"the design information cannot be saved as JSON: {exc}") from None


def design_dict(controller: ctl.Controller, plant=None, Ts: float | None = None,
                notes: str = "") -> dict:
    """The DESIGN.json content of a controller (see firmware/EXPORT.md section 3)."""
    if Ts is None:
        Ts = controller.Ts
    if Ts is None or not float(Ts) > 0:
        raise ExportError("save_design needs the sampling period Ts > 0")
    _check_period(controller, float(Ts))
    return {"format": FORMAT, "version": FORMAT_VERSION, "type": controller.TYPE,
            "vector": [float(v) for v in controller.vector()], "Ts": float(Ts),
            "vector64": None if controller.vector64 is None
            else [float(v) for v in controller.vector64],
            "plant": plant_dict(plant), "design": _jsonable(controller.design),
            "notes": str(notes)}


def save_design(controller: ctl.Controller, path, plant=None, Ts: float | None = None,
                notes: str = "") -> Path:
    """Write DESIGN.json for ``controller`` (checked like an export); returns the path."""
    d = design_dict(controller, plant, Ts, notes)
    check_export(controller, plant, d["Ts"])
    path = Path(path)
    if path.is_dir():
        raise ExportError(f"design path {path} is a folder: give the file name, e.g. "
                          f"{path / 'DESIGN.json'}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", encoding="utf-8", newline="\n") as f:
            json.dump(d, f, indent=2, sort_keys=True)
            f.write("\n")
    except OSError as exc:
        raise ExportError(f"cannot write the design file {path}: {exc.strerror or exc}") from None
    return path


def load_design(path) -> tuple[ctl.Controller, dict]:
    """Read DESIGN.json: (controller rebuilt from its vector, the whole dict)."""
    path = Path(path)
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ExportError(f"{path}: no such design file") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ExportError(f"{path}: not a JSON design file ({exc})") from None
    if not isinstance(d, dict) or d.get("format") != FORMAT:
        raise ExportError(f"{path}: not a labkit design (\"format\": \"{FORMAT}\" missing)")
    if d.get("version") != FORMAT_VERSION:
        raise ExportError(f"{path}: design format version {d.get('version')!r}; this labkit "
                          f"reads version {FORMAT_VERSION}")
    for key in ("type", "vector", "Ts"):
        if key not in d:
            raise ExportError(f"{path}: missing key {key!r}")
    try:
        c = ctl.from_vector(d["type"], d["vector"])
    except ctl.CoefficientError as exc:
        raise ExportError(f"{path}: {exc}") from None
    c.design = dict(d.get("design") or {})
    v64 = d.get("vector64")
    if v64 is not None and len(v64) == len(d["vector"]):
        c.vector64 = np.asarray(v64, dtype=np.float64)
    return c, d


def export_design_file(design_path, target: str, out_path) -> Path:
    """``python -m labkit export``: DESIGN.json -> header."""
    c, d = load_design(design_path)
    return write_header(c, out_path, target=target, plant=d.get("plant"), Ts=d["Ts"],
                        notes=d.get("notes", ""))
