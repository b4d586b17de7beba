"""``load(path)``: read any capture the kit knows, choosing the reader from the content.

This is the one reader every command and notebook uses. It is strict: a file it cannot read
exactly is refused with a :class:`~labkit.io.capture.CaptureFormatError` naming the file, the
line and what is wrong. What it checks on top of the format:

- the path: FIFOs, devices, sockets, symbolic link loops and dangling links are refused
  before anything is opened (nothing blocks); files above ``MAX_FILE_BYTES`` (64 MiB) or
  tables above ``MAX_ROWS`` (1,000,000 rows) are refused;
- units: a time column ``t [ms]``, ``t [us]``, ``time_ms`` (and Tektronix Horizontal Units
  ms/us) is converted to seconds (``meta["time_unit"]`` says so); a frequency axis (Hz: an
  FFT record) or an unknown time unit is refused;
- numbers: NaN, Inf and magnitudes above ``MAX_ABS`` (1e12) are refused;
- a torn last row (the writer was interrupted) is dropped with a
  :class:`~labkit.io.capture.CaptureWarning` and recorded in ``meta["torn_last_row"]``.
"""

from __future__ import annotations

import codecs
import stat
from pathlib import Path

from labkit.io import tektronix
from labkit.io.capture import Capture, check_path, load_csv, load_log, read_bytes

__all__ = ["load"]


def load(path, columns=None) -> Capture:
    """Read any capture the kit knows, choosing the reader from the content:

    - a folder ``ALLnnnn`` (Tektronix: FnnnnCH1.CSV, FnnnnCH2.CSV, FnnnnRFA.CSV, FnnnnTEK.SET)
    - a Tektronix ``FnnnnCHx.CSV`` file (first field ``Record Length``)
    - a labkit log (first line ``# labkit-log v1``)
    - a plain CSV with a header row whose first column is time.

    ``columns`` (tables and logs only): read only these channels; the other columns must
    still have their fields but need not hold numbers (a note, a timestamp).
    """
    path = Path(path)
    if stat.S_ISDIR(check_path(path, folder_ok=True).st_mode):
        return tektronix.load_folder(path)
    head = read_bytes(path, limit=64).removeprefix(codecs.BOM_UTF8)   # saved by Notepad
    if head.startswith(b"Record Length"):
        return tektronix.load_csv(path)
    if head.startswith(b"# labkit-log"):
        return load_log(path, columns=columns)
    return load_csv(path, columns=columns)
