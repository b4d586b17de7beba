"""Files in and out: captures, instrument files (Tektronix), labkit logs, shipped-data paths.

``from labkit.io import load`` reads any of them (see :func:`labkit.io.reader.load`), and
``read_json`` reads the kit's small JSON files (MODEL.json, DESIGN.json, board files) with the
same strictness.
"""

from labkit.io.capture import (MAX_ABS, MAX_FILE_BYTES, MAX_ROWS, Capture, CaptureError,
                               CaptureFormatError, CaptureWarning, LogWriter)
from labkit.io.jsonfile import JsonFileError, read_json
from labkit.io.reader import load

__all__ = ["Capture", "CaptureError", "CaptureFormatError", "CaptureWarning", "LogWriter",
           "JsonFileError", "MAX_ABS", "MAX_FILE_BYTES", "MAX_ROWS", "load", "read_json"]
