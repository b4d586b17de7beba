"""The system tools the firmware build, its tests and the browser test need, and the Debian
packages that bring them: one table for ``doctor``, the benchmarks and the tests' skips.

Python packages come from ``environment.txt``; these come from the system
(``.ci/run`` installs them on a bare Debian machine).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from labkit import LabkitError
from labkit.i18n import _

__all__ = ["TOOLS", "FIRMWARE", "SIMAVR", "ToolMissingError", "missing", "install_hint",
           "require"]

#: command -> (what it is for, the Debian packages that bring it)
TOOLS = {
    "make": ("firmware build", "make"),
    "gcc": ("firmware host tests", "gcc"),
    "avr-gcc": ("Arduino firmware build", "gcc-avr avr-libc binutils-avr"),
    "avr-nm": ("Arduino firmware build (symbols)", "binutils-avr"),
    "avr-size": ("Arduino firmware build (flash and RAM use)", "binutils-avr"),
    "simavr": ("firmware tests in simavr", "simavr libsimavr-dev libelf-dev pkg-config"),
    "chromium": ("browser test of the sliders", "chromium"),
}
#: what a build of the Arduino ELF and the simavr harness needs
FIRMWARE = ("make", "gcc", "avr-gcc", "avr-nm", "simavr")
SIMAVR = ("gcc", "avr-gcc", "avr-nm", "simavr")
#: Debian's Arduino core (the sketch built as the Arduino IDE builds it)
ARDUINO_CORE = Path("/usr/share/arduino/hardware/arduino/avr/cores/arduino")


class ToolMissingError(LabkitError):
    """A system tool is not installed (the message names the Debian packages)."""


def _present(tool: str) -> bool:
    if tool == "simavr":      # the harness links libsimavr: its headers, not only the command
        return shutil.which("simavr") is not None and Path("/usr/include/simavr").is_dir()
    return shutil.which(tool) is not None


def missing(tools=tuple(TOOLS)) -> list[str]:
    """The tools of ``tools`` that are not installed, in order."""
    unknown = [t for t in tools if t not in TOOLS]
    if unknown:
        raise ValueError(_(
                "unknown tools {unknown}: labkit.toolchain.TOOLS lists {join_TOOLS}").format(
                unknown=unknown, join_TOOLS=', '.join(TOOLS)))
    return [t for t in tools if not _present(t)]


def install_hint(tools) -> str:
    """``'sudo apt-get install gcc-avr avr-libc ...'`` for the packages that bring ``tools``."""
    pkgs = dict.fromkeys(p for t in tools for p in TOOLS[t][1].split())
    return "sudo apt-get install " + " ".join(pkgs)


def require(tools, what: str) -> None:
    """Raise :class:`ToolMissingError` naming the missing tools and their packages."""
    gone = missing(tools)
    if gone:
        raise ToolMissingError(_(
                "{what} need {join_gone}, not installed (Debian: {install_hint_gone})").format(
                what=what, join_gone=', '.join(gone), install_hint_gone=install_hint(gone)))
