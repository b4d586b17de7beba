"""``python -m labkit doctor``: check the installation and the board connection.

Prints one line per check (``ok``, ``WARN`` for optional parts, ``FAIL``) with what to do,
and exits with 0 when everything required is fine.
"""

from __future__ import annotations

import argparse
import importlib
import shutil
import sys
from pathlib import Path

from labkit.io.paths import PROJECT_ROOT
from labkit.toolchain import TOOLS, install_hint, missing
from labkit.i18n import N_, _
from labkit.i18n import _

HELP = N_("check the installation (packages, data, tools, serial ports) and say what to fix")

#: (import name, distribution name, minimum version, required): the core, then what the
#: README's steps use (notebooks, sliders, papermill, nbgrader, the tests)
PACKAGES = [
    ("numpy", "numpy", "1.26", True),
    ("scipy", "scipy", "1.11", True),
    ("control", "control", "0.10.1", True),
    ("matplotlib", "matplotlib", "3.8", True),
    ("serial", "pyserial", "3.5", True),
    ("threadpoolctl", "threadpoolctl", "3.1", True),
    ("ipywidgets", "ipywidgets", "8.1", False),
    ("jupyterlab", "jupyterlab", "4.0", False),
    ("ipympl", "ipympl", "0.9", False),
    ("papermill", "papermill", "2.4", False),
    ("nbgrader", "nbgrader", "0.9.6", False),
    ("nbval", "nbval", "0.11", False),
    ("pytest", "pytest", "8.0", False),
    ("playwright", "playwright", "1.40", False),
]
LABKIT_MODULES = ["labkit.io.paths", "labkit.io.capture", "labkit.controllers", "labkit.protocol",
                  "labkit.device", "labkit.export", "labkit.virtual.lti"]
ENVIRONMENT = PROJECT_ROOT / "environment.txt"


def register(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", default=None,
                   help=_("also open this serial port (or 'auto') and do the version handshake"))
    p.add_argument("--timeout", type=float, default=3.0)


def _version_tuple(v: str) -> tuple:
    out = []
    for part in v.split(".")[:3]:
        digits = "".join(ch for ch in part if ch.isdigit())
        out.append(int(digits) if digits else 0)
    return tuple(out)


class _Report:
    def __init__(self):
        self.failures = 0
        self.warnings = 0

    def ok(self, what: str) -> None:
        print(_("[  ok ] {what}").format(what=what))

    def warn(self, what: str, fix: str) -> None:
        self.warnings += 1
        print(_("[ WARN] {what}\n        -> {fix}").format(what=what, fix=fix))

    def fail(self, what: str, fix: str) -> None:
        self.failures += 1
        print(_("[ FAIL] {what}\n        -> {fix}").format(what=what, fix=fix))


def check_python(rep: _Report) -> None:
    v = sys.version_info
    if v >= (3, 11):
        rep.ok(f"Python {v.major}.{v.minor}.{v.micro}")
    else:
        rep.fail(_(
                "Python {v_major}.{v_minor} is too old").format(v_major=v.major, v_minor=v.minor), _("install Python >= 3.11"))


def check_packages(rep: _Report) -> None:
    from importlib import metadata

    for mod, dist, minimum, required in PACKAGES:
        report = rep.fail if required else rep.warn
        fix = _(
                "pip install -r environment.txt   (needs {dist} >= {minimum})").format(
                dist=dist, minimum=minimum)
        try:
            have = metadata.version(dist)
        except metadata.PackageNotFoundError:
            report(_("{dist} is not installed").format(dist=dist)
                   + ("" if required else _(" (optional)")), fix)
            continue
        if _version_tuple(have) < _version_tuple(minimum):
            report(_("{dist} {have} is older than {minimum}").format(
                dist=dist, have=have, minimum=minimum), fix)
            continue
        try:
            importlib.import_module(mod)
        except Exception as exc:  # an installed but broken package
            report(_(
                    "{dist} {have} is installed but 'import {mod}' fails: {exc}").format(
                    dist=dist, have=have, mod=mod, exc=exc), fix)
            continue
        rep.ok(f"{dist} {have}")


def check_labkit(rep: _Report) -> None:
    import labkit

    bad = []
    for mod in LABKIT_MODULES:
        try:
            importlib.import_module(mod)
        except Exception as exc:
            bad.append(f"{mod}: {exc}")
    if bad:
        rep.fail(_("labkit modules do not import: ") + "; ".join(bad),
                 _("reinstall with pip install -e . from the project folder"))
    else:
        rep.ok(_(
                "labkit {labkit___version} (protocol {labkit_PROTOCOL_VERSION}), "
                "{len_LABKIT_MODULES} modules import").format(
                labkit___version=labkit.__version__, labkit_PROTOCOL_VERSION=labkit.PROTOCOL_VERSION, len_LABKIT_MODULES=len(LABKIT_MODULES)))


def check_data(rep: _Report) -> None:
    from labkit.commands.data import GENERATORS
    from labkit.io.paths import data_dir

    parts = sorted(GENERATORS)
    root = data_dir()
    missing = [p for p in parts if not (root / p).is_dir() or not any((root / p).iterdir())]
    if missing:
        rep.fail(_(
                "shipped data missing in {root}: {join_missing}").format(
                root=root, join_missing=', '.join(missing)),
                 _("python -m labkit data regenerate"))
    else:
        n = sum(1 for p in parts for f in (root / p).rglob("*") if f.is_file())
        rep.ok(_("data in {root}: {parts} ({n} files)").format(root=root, parts=", ".join(parts),
                                                                n=n))


def pins(path=None) -> dict[str, str]:
    """``{distribution: version}`` of the lock file's (default: environment.txt) ``==`` pins
    that apply to this interpreter and platform (environment markers evaluated); {} without
    the file."""
    path = ENVIRONMENT if path is None else Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError:
        return {}
    try:
        from packaging.markers import Marker
    except ImportError:                     # no packaging: markers cannot be evaluated
        Marker = None
    out = {}
    for line in text.splitlines():
        req, _unused, marker = line.split("#", 1)[0].partition(";")
        if "==" not in req:
            continue
        if marker.strip() and (Marker is None or not Marker(marker.strip()).evaluate()):
            continue
        name, _unused, version = req.partition("==")
        out[_canonical(name)] = version.strip()
    return out


def _canonical(name: str) -> str:
    return name.strip().lower().replace("_", "-").replace(".", "-")


def check_pins(rep: _Report, path=None) -> None:
    """The installed versions against environment.txt's pins (the committed outputs were made
    with them: another version may change a printed digit, and nbval with it)."""
    from importlib import metadata

    want = pins(path)
    if not want:
        rep.warn(_(
                "no pins to compare with ({path_or_ENVIRONMENT} not found)").format(
                path_or_ENVIRONMENT=path or ENVIRONMENT),
                 _("run doctor from a checkout of the project"))
        return
    have = {}
    for name in want:               # the distribution found first, the one that is imported
        try:
            have[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            pass
    absent = sorted(n for n in want if n not in have)
    differ = sorted(f"{n} {have[n]} (pinned {v})" for n, v in want.items()
                    if n in have and have[n] != v)
    if not absent and not differ:
        rep.ok(_(
                "all {len_want} packages at environment.txt's pinned versions").format(
                len_want=len(want)))
        return
    parts = []
    if differ:
        parts.append(f"{len(differ)} differ: " + ", ".join(differ[:8])
                     + (" ..." if len(differ) > 8 else ""))
    if absent:
        parts.append(_("{n} not installed: ").format(n=len(absent)) + ", ".join(absent[:8])
                     + (" ..." if len(absent) > 8 else ""))
    rep.warn(_("not the pinned environment ({join_parts})").format(join_parts='; '.join(parts)),
             _(
                     "pip install -r environment.txt (in a fresh virtual environment) to get the "
                     "versions the notebooks' outputs were made with"))


def check_tools(rep: _Report) -> None:
    for tool, (what, _pkgs) in TOOLS.items():
        path = shutil.which(tool)
        if not missing([tool]):
            rep.ok(f"{tool}: {path}")
        else:
            rep.warn(_("{tool} not found (optional: {what})").format(tool=tool, what=what), install_hint([tool]))


def check_virtual(rep: _Report) -> None:
    try:
        from labkit.device import connect

        with connect() as dev:
            info = dev.version()
        rep.ok(_(
                "virtual device: handshake fw={info_get_fw} proto={info_get_proto}").format(
                info_get_fw=info.get('fw'), info_get_proto=info.get('proto')))
    except Exception as exc:
        rep.fail(_(
                "the virtual device does not work: {type_exc___name}: {exc}").format(
                type_exc___name=type(exc).__name__, exc=exc),
                 _(
                         "reinstall labkit (pip install -e .) and run python -m pytest "
                         "tests/test_device.py"))


def check_ports(rep: _Report) -> None:
    try:
        from serial.tools import list_ports

        from labkit.port import KNOWN_USB_IDS, _describe
    except ImportError as exc:
        rep.fail(_("cannot list serial ports: {exc}").format(exc=exc), _("pip install pyserial"))
        return
    ports = list(list_ports.comports())
    boards = [p for p in ports if (p.vid, p.pid) in KNOWN_USB_IDS]
    seen = "; ".join(_describe(p) for p in ports) or "none"
    if boards:
        rep.ok(_("lab board(s) on USB: ") + "; ".join(
            f"{_describe(p)} = {KNOWN_USB_IDS[(p.vid, p.pid)]}" for p in boards))
    else:
        rep.warn(_("no lab board on USB (serial ports seen: {seen})").format(seen=seen),
                 _(
                         "plug the board in with a data cable, or work with the virtual bench "
                         "(connect() without a port); on Linux add yourself to the 'dialout' group"))


def check_port(rep: _Report, port: str, timeout: float) -> None:
    from labkit import LabkitError
    from labkit.device import DevicePortBusyError, connect

    try:
        with connect(port=port, timeout=timeout, log=False) as dev:
            info = dev.version()
            st = dev.status()
        rep.ok(_(
                "board on {dev_port}: fw={info_get_fw} proto={info_get_proto} "
                "target={info_get_target} rate={info_get_rate} Hz, state={st_get_state} "
                "fault={st_get_fault}").format(
                dev_port=dev.port, info_get_fw=info.get('fw'), info_get_proto=info.get('proto'), info_get_target=info.get('target'), info_get_rate=info.get('rate'), st_get_state=st.get('state'), st_get_fault=st.get('fault')))
        if dev.link_log:
            rep.warn(_(
                    "the link to {dev_port} corrupted {len_dev_link_log} line(s) during the check "
                    "(resent): {dev_link_log_0}").format(
                    dev_port=dev.port, len_dev_link_log=len(dev.link_log), dev_link_log_0=dev.link_log[0]),
                     _("check the USB cable and the ground between the board and the bench"))
    except DevicePortBusyError as exc:
        rep.fail(str(exc), _("close the program that holds the port, then run doctor again"))
    except LabkitError as exc:
        rep.fail(_("handshake with {port} failed: {exc}").format(port=port, exc=exc),
                 _(
                         "flash the labkit firmware (firmware/arduino/README.md), close other "
                         "programs using the port, check the cable"))


def run(args) -> int:
    rep = _Report()
    check_python(rep)
    check_packages(rep)
    check_pins(rep)
    check_labkit(rep)
    check_data(rep)
    check_tools(rep)
    check_virtual(rep)
    check_ports(rep)
    if args.port:
        check_port(rep, args.port, args.timeout)
    print()
    if rep.failures:
        print(_(
                "doctor: {rep_failures} problem(s) to fix, {rep_warnings} warning(s).").format(
                rep_failures=rep.failures, rep_warnings=rep.warnings))
        return 1
    print(_(
            "doctor: the installation is fine ({rep_warnings} warning(s) about optional parts).").format(
            rep_warnings=rep.warnings))
    return 0
