"""Files the kit writes (headers, DESIGN.json, board files): checked before the work, written
atomically.

- :func:`output_problem`: why a path cannot be written as a file (a folder, a FIFO, a
  device, a socket, a dangling link), or None. Each writer raises its own
  error with it, naming the path the user gave.
- :func:`write_atomic`: the bytes go to a temporary file beside the target, which then
  replaces it (``os.replace``): an interrupted or failed write leaves the old file intact.
  The new file gets the mode a plain ``open()`` would give it: the old file's, or
  ``0o666`` less the umask (not the ``0600`` of ``tempfile.mkstemp``).
"""

from __future__ import annotations

import os
import stat
import tempfile
from pathlib import Path

from labkit.io.capture import file_kind
from labkit.i18n import _

__all__ = ["output_problem", "write_atomic"]


def output_problem(path) -> str | None:
    """Why ``path`` cannot be written as a regular file, or None when it can."""
    path = Path(path)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        if os.path.islink(path):
            return _(
                    "is a dangling symbolic link (to {os_readlink_path!r})").format(
                    os_readlink_path=os.readlink(path))
        return None
    except OSError:                                 # the write itself says why
        return None
    except ValueError as exc:                       # NUL byte in the path
        return _("is not a valid path ({exc})").format(exc=exc)
    if stat.S_ISDIR(st.st_mode):
        return _("is a folder: give a file name")
    if not stat.S_ISREG(st.st_mode):
        return _(
                "is {file_kind_st_st_mode}, not a file: labkit writes regular files only").format(
                file_kind_st_st_mode=file_kind(st.st_mode))
    return None


def _new_file_mode(path: Path) -> int:
    """The mode ``open(path, "w")`` would leave: the existing file's, else 0o666 & ~umask."""
    try:
        return stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


def write_atomic(path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file beside it and ``os.replace``;
    raises OSError (naming ``path``, never the temporary file) when it cannot."""
    path = Path(path)
    mode = _new_file_mode(path)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, path)
        tmp = None
    except OSError as exc:
        raise OSError(exc.errno, exc.strerror or str(exc), str(path)) from None
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except OSError:
                pass
