"""``read_json(path)``: the kit's small JSON files (MODEL.json, DESIGN.json, board files),
read as strictly as captures.

Refused, each with a :class:`JsonFileError` naming the file (and the line when the JSON
parser gives one): a path that is not a regular file (FIFO, device, link loop: see
``labkit.io.capture.check_path``), more than ``MAX_JSON_BYTES``, not UTF-8, not JSON,
nesting deeper than ``MAX_DEPTH``, NaN/Infinity, integers of more than ``MAX_INT_DIGITS``
digits, numbers of magnitude above ``max_abs`` (1e15 by default; 1e309 would otherwise be
read as Inf), duplicated keys.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from labkit import LabkitError
from labkit.io.capture import CaptureFormatError, check_path, read_bytes
from labkit.i18n import _

__all__ = ["JsonFileError", "read_json", "loads_strict", "MAX_JSON_BYTES", "MAX_DEPTH"]

MAX_JSON_BYTES = 1 << 20
MAX_DEPTH = 32
MAX_INT_DIGITS = 18


class JsonFileError(LabkitError, ValueError):
    """A JSON file of the kit that cannot be read (names the file, the line, the problem)."""

    def __init__(self, path, message: str, line: int | None = None, kind: str = "other"):
        self.path, self.line, self.reason = str(path), line, message
        #: what is wrong, for the callers that word it their way: "missing", "syntax"
        #: (not JSON, too deep), "encoding", "empty", "size" or "other"
        self.kind = kind
        where = f"{self.path}, line {line}" if line is not None else self.path
        super().__init__(f"{where}: {message}")


def _depth(text: str) -> tuple[int, int]:
    """Deepest nesting of [ and { outside strings, and the line where it is reached."""
    depth = best = 0
    line = best_line = 1
    in_str = esc = False
    for ch in text:
        if ch == "\n":
            line += 1
        if in_str:
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            if depth > best:
                best, best_line = depth, line
        elif ch in "]}":
            depth -= 1
    return best, best_line


def loads_strict(text: str, where: str = "<string>", max_abs: float = 1e15):
    """``json.loads`` with the refusals of the module docstring; raises JsonFileError."""
    depth, line = _depth(text)
    if depth > MAX_DEPTH:
        raise JsonFileError(where, _(
                "JSON nested {depth} levels deep (at most {MAX_DEPTH})").format(
                depth=depth, MAX_DEPTH=MAX_DEPTH),
                            line, kind="syntax")

    def pint(s):
        if len(s.lstrip("-")) > MAX_INT_DIGITS:
            raise ValueError(_(
                    "an integer of {len_s_lstrip} digits is out of range").format(
                    len_s_lstrip=len(s.lstrip('-'))))
        return int(s)

    def pfloat(s):
        x = float(s)
        if not math.isfinite(x) or abs(x) > max_abs:
            raise ValueError(_(
                    "the number {s_30} is out of range (|x| > {max_abs:g})").format(
                    s_30=s[:30], max_abs=max_abs))
        return x

    def pconst(name):
        raise ValueError(_("{name} is not a number labkit accepts").format(name=name))

    def pairs(items):
        out = {}
        for k, v in items:
            if k in out:
                raise ValueError(_("the key {k_40!r} appears twice").format(k_40=k[:40]))
            out[k] = v
        return out

    try:
        return json.loads(text, parse_int=pint, parse_float=pfloat, parse_constant=pconst,
                          object_pairs_hook=pairs)
    except json.JSONDecodeError as exc:
        raise JsonFileError(where, _(
                "not valid JSON: {exc_msg} (column {exc_colno})").format(
                exc_msg=exc.msg, exc_colno=exc.colno),
                            exc.lineno, kind="syntax") from None
    except (ValueError, RecursionError) as exc:
        raise JsonFileError(where, str(exc) or _("not valid JSON"), kind="syntax") from None


def read_json(path, what: str | None = None, max_abs: float = 1e15):
    """The parsed content of a small JSON file, or a JsonFileError naming it as ``what``
    (default: "JSON file")."""
    what = what or _("JSON file")
    path = Path(path)
    try:
        check_path(path)
        st = path.stat()
        if st.st_size > MAX_JSON_BYTES:
            raise JsonFileError(path, _(
                    "{what} of {st_st_size} bytes: more than the {MAX_JSON_BYTES} labkit reads").format(
                    what=what, st_st_size=st.st_size, MAX_JSON_BYTES=MAX_JSON_BYTES), kind="size")
        raw = read_bytes(path)
    except CaptureFormatError as exc:
        raise JsonFileError(path, f"{what}: {exc.reason}",
                            kind="missing" if exc.missing else "other") from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise JsonFileError(path, _(
                "{what} is not UTF-8 text (byte {exc_start})").format(
                what=what, exc_start=exc.start), kind="encoding") from None
    if not text.strip():
        raise JsonFileError(path, _("empty {what}").format(what=what), kind="empty")
    return loads_strict(text, str(path), max_abs)
