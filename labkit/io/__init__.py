"""Files in and out: captures, instrument files (Tektronix), labkit logs, shipped-data paths.

``from labkit.io import load`` reads any of them (see :func:`labkit.io.reader.load`).
"""

from labkit.io.capture import Capture, CaptureError, CaptureFormatError, LogWriter
from labkit.io.reader import load

__all__ = ["Capture", "CaptureError", "CaptureFormatError", "LogWriter", "load"]
