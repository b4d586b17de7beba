"""What board each chapter's method is for, checked before the chapter designs on it.

Every chapter 02-06 starts from a board file named in its ``parameters`` cell. The method of
a chapter applies to a class of plants only: chapter 2's PI matching to a first-order plant,
chapter 4's lead-lag to a plant whose dominant poles are a complex pair (it cancels them),
chapter 6's RST to a second-order model. :func:`require` reads the board and, outside the
chapter's class, stops with an error that names the board file, what the chapter needs, what
the board has and what fits instead -- in the first cell after ``parameters``, not twenty
cells later as an angle condition or a failed assertion.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from labkit import LabkitError, export, handouts
from labkit.io.paths import PROJECT_ROOT
from labkit.plant import IdentifiedPlant, PlantFileError, load, resolve
from labkit.virtual.motor import MotorParams
from labkit.i18n import _

__all__ = ["BoardClassError", "BoardClass", "CLASSES", "require", "poles_text",
           "MOTOR_RECORDS", "MOTOR_CHANNELS", "WORK", "write_design", "record_title"]

#: the three records of seed 001's experiments 4.1-4.3 (chapter 3 identifies the motor on them)
MOTOR_RECORDS = ("exp41_dc_levels.csv", "exp42_operating_point.csv", "exp43_prbs.csv")


class BoardClassError(LabkitError, ValueError):
    """A board outside the class of plants a chapter's method is for."""


def poles_text(poles) -> str:
    """``'real poles -3.2 and -40'``, ``'poles -51.7 +/- 89.5j and -120'``: a board's poles
    as a student reads them (3 significant digits, conjugate pairs once)."""
    poles = sorted(np.asarray(poles, complex), key=lambda p: (abs(p), p.imag))
    parts, seen = [], []
    for p in poles:
        if any(abs(p - np.conj(q)) < 1e-9 * max(1.0, abs(p)) for q in seen):
            continue
        seen.append(p)
        if abs(p.imag) <= 1e-9 * max(1.0, abs(p)):
            parts.append(f"{p.real:.3g}")
        else:
            parts.append(f"{p.real:.3g} +/- {abs(p.imag):.3g}j")
    if not parts:
        return _("no poles")
    joined = parts[0] if len(parts) == 1 else _("{first} and {last}").format(
        first=", ".join(parts[:-1]), last=parts[-1])
    if any("j" in s for s in parts):
        return _("poles {joined}").format(joined=joined)
    return (_("a real pole {joined}") if len(poles) == 1 else _("real poles {joined}")).format(
        joined=joined)


def _poles(plant: IdentifiedPlant) -> np.ndarray:
    return np.roots(plant.den) if plant.order else np.zeros(0, complex)


def _unstable(plant: IdentifiedPlant) -> str | None:
    p = _poles(plant)
    bad = p[p.real >= 0]
    if bad.size:
        return _(
                "it is not stable ({poles_text_p}: {bad_size} in the right half-plane or on the "
                "imaginary axis)").format(poles_text_p=poles_text(p), bad_size=bad.size)
    return None


#: the range a chapter's method is tested for: 0.5x to 2x each of the handout's parameters
#: (damping 0.2-0.7, and down to half the handout's when it is lighter)
SPAN = (0.5, 2.0)
DAMPING = (0.2, 0.7)
#: marks a problem of range (the board is of the chapter's class, but far from the handout's)
RANGE = "\0range\0"


def _outside(name: str, value: float, nominal: float, unit: str = "",
             span=SPAN) -> str | None:
    lo, hi = span[0] * nominal, span[1] * nominal
    lo, hi = min(lo, hi), max(lo, hi)
    if lo <= value <= hi:
        return None
    return RANGE + (_(
            "{name} = {value:.3g}{unit} is outside {lo:.3g}-{hi:.3g}{unit} "
            "({span_0:g}x-{span_1:g}x the handout's {nominal:.3g}{unit})").format(
            name=name, value=value, unit=unit, lo=lo, hi=hi, span_0=span[0], span_1=span[1], nominal=nominal))


def _pair(poles) -> tuple[float, float]:
    """``(wn, zeta)`` of a complex pole pair."""
    p = complex(poles)
    wn = abs(p)
    return wn, -p.real / wn


def _first(*problems) -> str | None:
    return next((p for p in problems if p), None)


def _stable_all_pole(plant: IdentifiedPlant, order: int) -> str | None:
    """Why ``plant`` is not a stable plant of ``order`` poles and no zeros (None if it is)."""
    zeros = np.trim_zeros(np.asarray(plant.num), "f").size - 1
    if plant.order != order or zeros != 0:
        return _(
                "it is of order {plant_order} with {zeros} zero(s) ({poles_text__poles_plant})").format(
                plant_order=plant.order, zeros=zeros, poles_text__poles_plant=poles_text(_poles(plant)))
    return _unstable(plant)


def _first_order(plant: IdentifiedPlant) -> str | None:
    bad = _stable_all_pole(plant, 1)
    if bad:
        return bad
    h = handouts.SEED001_MOTOR_FIRST_ORDER
    tau, h_tau = plant.den[0] / plant.den[1], h.den[0] / h.den[1]
    return _first(_outside("K", plant.dc_gain, h.dc_gain),
                  _outside("tau", tau, h_tau, " s"))


def _dominant_complex_pair(plant: IdentifiedPlant) -> str | None:
    bad = _unstable(plant)
    if bad:
        return bad
    p = _poles(plant)
    if p.size < 2:
        return _("it has {poles_text_p}, no complex pair").format(poles_text_p=poles_text(p))
    slowest = p[np.argmin(np.abs(p.real))]
    if abs(slowest.imag) <= 1e-9 * max(1.0, abs(slowest)):
        return _("its dominant pole is real ({poles_text_p})").format(poles_text_p=poles_text(p))
    h = handouts.SEED000_EQ13
    hp = np.roots(h.den)
    h_wn, h_zeta = _pair(hp[np.argmax(np.abs(hp.imag))])
    wn, zeta = _pair(slowest)
    return _first(_outside(_("the dominant pair's wn"), wn, h_wn, " rad/s"),
                  _outside(_("its damping"), zeta, 1.0, "", span=DAMPING),
                  _outside(_("the DC gain"), plant.dc_gain, h.dc_gain))


def _second_order(plant: IdentifiedPlant) -> str | None:
    bad = _stable_all_pole(plant, 2)
    if bad:
        return bad
    p = _poles(plant)
    if abs(p[0].imag) <= 1e-9 * max(1.0, abs(p[0])):
        return _(
                "it is overdamped ({poles_text_p}): no resonance for eqs 1-5").format(
                poles_text_p=poles_text(p))
    h = handouts.SEED002_SALLEN_KEY
    h_wn, h_zeta = _pair(np.roots(h.den)[0])
    wn, zeta = _pair(p[0])
    return _first(_outside("wn", wn, h_wn, " rad/s"),
                  _outside("zeta", zeta, 1.0, "", span=(min(DAMPING[0], SPAN[0] * h_zeta),
                                                        DAMPING[1])),
                  _outside(_("the DC gain"), plant.dc_gain, h.dc_gain))


def _motor(plant: IdentifiedPlant) -> str | None:
    motor = plant.extra.get("motor")
    if not isinstance(motor, dict):
        return (_(
                "it holds no identified motor parameters (model {plant_model_or!r}, source "
                "{plant_source_or})").format(
                plant_model_or=plant.model or '?', plant_source_or=plant.source or '?'))
    nominal = MotorParams()
    for k in ("Ra", "La", "J", "f", "Kg", "Kt"):
        v = motor.get(k)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            return _("its motor parameter {k} is {v!r}, not a number").format(k=k, v=v)
        bad = _outside(k, float(v), getattr(nominal, k))
        if bad:
            return bad
    return None


#: the channels each motor record needs (labkit.motor_ident: steady_levels, gains, prbs_record)
MOTOR_CHANNELS = {"exp41_dc_levels.csv": ("u", "va", "vt"),
                  "exp42_operating_point.csv": ("u", "va", "vt", "rpm"),
                  "exp43_prbs.csv": ("va", "vi", "vt")}


def record_title(cap) -> str:
    """A record's experiment and description as its metadata gives them, the description in the
    language labkit speaks (a record without one: its file)."""
    desc = _(cap.meta["description"]) if "description" in cap.meta else cap.source
    return f"{cap.meta.get('experiment', '?')} {desc}"


def _records(folder) -> str | None:
    """Why ``folder`` is not a folder of the motor's three records (or None): each record
    present, readable, with the channels chapter 3's identification reads."""
    from labkit.io import load as load_capture

    folder = Path(folder)
    if not folder.exists():
        return _("there is no such folder")
    if not folder.is_dir():
        return _("it is a file, not a folder of records")
    gone = [f for f in MOTOR_RECORDS if not (folder / f).is_file()]
    if gone:
        held = sorted(p.name for p in folder.iterdir())
        has = (_("it holds {files}").format(
            files=", ".join(held[:3]) + (", ..." if len(held) > 3 else "")) if held
            else _("it is empty"))
        return _("it lacks {files} ({has})").format(files=", ".join(gone), has=has)
    for name, need in MOTOR_CHANNELS.items():
        try:
            cap = load_capture(folder / name)
        except LabkitError as exc:
            return _("its {name} cannot be read ({exc})").format(name=name, exc=exc)
        missing = [c for c in need if c not in cap]
        if missing:
            return _(
                    "its {name} has channels {join_cap_names}, not {join_missing}").format(
                    name=name, join_cap_names=', '.join(cap.names), join_missing=', '.join(missing))
    return None


def _motor_records(plant: IdentifiedPlant) -> str | None:
    """A motor board file whose source is the folder of its three records (chapter 3 reads
    the records the board points to)."""
    bad = _motor(plant)
    if bad:
        return bad
    folder = resolve(plant.source) if plant.source else None
    if folder is None:
        return _("it records no source folder")
    bad = _records(folder)
    if bad:
        return _("its source {source}: {bad}").format(source=plant.source, bad=bad)
    return None


def _require_records(cls: "BoardClass", records) -> Path:
    """Chapter 3: the folder of the three records (given, or the source of a motor board
    file given instead), resolved; :class:`BoardClassError` naming ``records`` otherwise."""
    path = resolve(records)
    if path.suffix.lower() == ".json" and path.is_file():
        try:
            plant = load(records)
        except PlantFileError as exc:
            raise BoardClassError(_(
                    "{exc}; chapter {cls_chapter} needs {cls_needs}").format(
                    exc=exc, cls_chapter=cls.chapter, cls_needs=cls.needs)) from None
        problem = _motor_records(plant)
        if problem:
            raise BoardClassError(_(
                    "{records}: chapter {cls_chapter} needs {cls_needs}; {problem_replace_RANGE}. "
                    "Instead: {cls_fits}").format(
                    records=records, cls_chapter=cls.chapter, cls_needs=cls.needs, problem_replace_RANGE=problem.replace(RANGE, ''), cls_fits=cls.fits))
        return resolve(plant.source)
    problem = _records(path)
    if problem:
        raise BoardClassError(_(
                "{records}: chapter {cls_chapter} needs {cls_needs}; {problem}. Instead: "
                "{cls_fits}").format(
                records=records, cls_chapter=cls.chapter, cls_needs=cls.needs, problem=problem, cls_fits=cls.fits))
    return path


@dataclass(frozen=True)
class BoardClass:
    """The plants a chapter's method applies to: ``needs`` (what the chapter says it needs),
    ``problem(plant)`` (why a board is outside, or None) and ``fits`` (what to do instead)."""

    chapter: str
    needs: str
    problem: Callable[[IdentifiedPlant], str | None]
    fits: str


CLASSES = {
    "02": BoardClass("02", _(
            "a stable first-order board K/(tau s + 1) (seed 001 section 3.2.2: the PI is designed "
            "by matching a second-order loop to it)"), _first_order,
                     _(
                             "identify a first-order model (python -m labkit identify STEP.csv "
                             "--model first --save BOARD.json), or design higher orders in "
                             "chapter 4 (lead-lag) or chapter 6 (RST)")),
    "03": BoardClass("03", _(
            "the motor's three records (seed 001 experiments 4.1-4.3) in one folder: ") + ", ".join(MOTOR_RECORDS), _records,
                     _(
                             "record the three experiments (seed 001 sections 4.6.1-4.6.2) into "
                             "one folder as labkit logs (python -m labkit data regenerate --only "
                             "motor writes a bench's), or use the shipped data/motor")),
    "04": BoardClass("04", _(
            "a stable plant whose dominant poles are a complex pair (seed 000: the lead-lag "
            "cancels that pair)"), _dominant_complex_pair,
                     _(
                             "for real dominant poles use chapter 2's PI or chapter 6's RST; for "
                             "a capture with overshoot, identify with --model third or --model "
                             "second")),
    "05": BoardClass("05", _(
            "a motor board (labkit.motor_ident.board: the identified Ra, La, J, f, Kg, Kt that "
            "the state-space model of eq 4.18 is built from)"), _motor,
                     _(
                             "run chapter 3 on the motor's records, or use the shipped "
                             "data/boards/motor_identified.json")),
    "06": BoardClass("06", _(
            "a stable second-order board K wn^2/(s^2 + 2 zeta wn s + wn^2) without zeros (seed "
            "002: the Sallen-Key filter, eqs 1-5)"),
                     _second_order,
                     _(
                             "identify a second-order model (python -m labkit identify STEP.csv "
                             "--model second --save BOARD.json), or use chapter 4 for third order")),
}


def require(chapter: str, board) -> IdentifiedPlant:
    """The board file ``board`` read (:func:`labkit.plant.load`), checked against
    ``CLASSES[chapter]``; :class:`BoardClassError` naming the file when it is outside.
    Chapter 3 starts from the motor's records: ``board`` is their folder (or a motor board
    file naming it as its source) and the resolved folder is returned."""
    try:
        cls = CLASSES[str(chapter)]
    except KeyError:
        raise ValueError(_(
                "chapter {chapter!r}: board classes exist for {join_CLASSES}").format(
                chapter=chapter, join_CLASSES=', '.join(CLASSES))) from None
    if cls.chapter == "03":
        return _require_records(cls, board)
    if Path(str(board)).suffix.lower() != ".json" and resolve(board).is_dir():
        raise BoardClassError(_(
                "{board}: a folder, not a board file; chapter {cls_chapter} needs {cls_needs}").format(
                board=board, cls_chapter=cls.chapter, cls_needs=cls.needs))
    try:
        plant = load(board)
    except PlantFileError as exc:
        raise BoardClassError(_(
                "{exc}; chapter {cls_chapter} needs {cls_needs}").format(
                exc=exc, cls_chapter=cls.chapter, cls_needs=cls.needs)) from None
    problem = cls.problem(plant)
    if problem and problem.startswith(RANGE):
        raise BoardClassError(
            _(
                    "{board}: chapter {cls_chapter} is made for {cls_needs} within 0.5x-2x the "
                    "handout's parameters; {problem_len_RANGE}. Its design targets and period are "
                    "the handout's and are checked on that range only: use a board in range").format(
                    board=board, cls_chapter=cls.chapter, cls_needs=cls.needs, problem_len_RANGE=problem[len(RANGE):]))
    if problem:
        raise BoardClassError(_(
                "{board}: chapter {cls_chapter} needs {cls_needs}; {problem}. Instead: {cls_fits}").format(
                board=board, cls_chapter=cls.chapter, cls_needs=cls.needs, problem=problem, cls_fits=cls.fits))
    return plant


#: where a chapter writes the student's files: ``my_boards/`` in the folder the notebook runs
#: in (beside it in JupyterLab; the grading folder under autograde), never the repository's
WORK = Path("my_boards")


def write_design(chapter: str, controller, plant, target: str, notes: str = "") -> list[str]:
    """Save the chapter's design as ``my_boards/chNN_design.json`` (``labkit.export.
    save_design``, plant included, so its export checks the closed loop) and return the
    lines to print: where it went, the one command that exports its header, the one that
    builds the firmware with it."""
    if target not in ("arduino", "f28335"):
        raise ValueError(_("target {target!r}: 'arduino' or 'f28335'").format(target=target))
    path = WORK / f"ch{chapter}_design.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    export.save_design(controller, path, plant=plant, notes=notes)
    header = f"labkit_params_ch{chapter}.h"
    fw = Path(os.path.relpath(PROJECT_ROOT / "firmware")).as_posix()
    lines = [_(
            "design written: {path_as_posix} (beside this notebook)").format(
            path_as_posix=path.as_posix()),
             _(
                     "its header:     python -m labkit export {path_as_posix} --target {target} "
                     "-o {header}").format(
                     path_as_posix=path.as_posix(), target=target, header=header)]
    if target == "arduino":
        lines.append(_(
                "the firmware:   make -C {fw} arduino PARAMS={header}").format(
                fw=fw, header=header))
    else:
        lines.append(_(
                "the firmware:   {header} as labkit_params.h of the CCS project {fw}/f28335 (its "
                "README.md)").format(header=header, fw=fw))
    return lines
