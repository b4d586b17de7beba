"""``load(path)``: read any capture the kit knows, choosing the reader from the content."""

from __future__ import annotations

from pathlib import Path

from labkit.io import tektronix
from labkit.io.capture import Capture, CaptureFormatError, load_csv, load_log

__all__ = ["load"]


def load(path, **kwargs) -> Capture:
    """Read any capture the kit knows, choosing the reader from the content:

    - a folder ``ALLnnnn`` (Tektronix: FnnnnCH1.CSV, FnnnnCH2.CSV, FnnnnRFA.CSV, FnnnnTEK.SET)
    - a Tektronix ``FnnnnCHx.CSV`` file (first field ``Record Length``)
    - a labkit log (first line ``# labkit-log v1``)
    - a plain CSV with a header row whose first column is time.
    """
    path = Path(path)
    if not path.exists():
        raise CaptureFormatError(path, "no such file or folder")
    if path.is_dir():
        return tektronix.load_folder(path, **kwargs)
    with open(path, "rb") as f:
        head = f.read(64)
    if head.startswith(b"Record Length"):
        return tektronix.load_csv(path, **kwargs)
    if head.startswith(b"# labkit-log"):
        return load_log(path)
    return load_csv(path)
