"""labkit: the Python side of a digital-control laboratory course kit.

Kept light on purpose: importing labkit imports nothing heavy (no Jupyter, no widgets,
no python-control). Import the submodule you need, e.g. ``from labkit import metrics``.
"""

from labkit.i18n import _

__version__ = "0.1.0"

#: Version of the serial protocol spoken with the firmware (see firmware/PROTOCOL.md).
PROTOCOL_VERSION = 2


class LabkitError(Exception):
    """Base class of every error a user can cause (bad file, bad argument, no device...)."""


def require_version(minimum: str) -> None:
    """Fail early, with a clear message, when a notebook needs a newer labkit."""
    have = tuple(int(p) for p in __version__.split(".")[:3])
    need = tuple(int(p) for p in minimum.split(".")[:3])
    if have < need:
        raise LabkitError(
            _(
                    "this notebook needs labkit >= {minimum}, but {version} is installed; run: "
                    "pip install -r environment.txt").format(minimum=minimum, version=__version__)
        )
