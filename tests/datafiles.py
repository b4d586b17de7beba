"""Comparing a regenerated data file with the shipped one, number by number.

The generators are seeded, so what they write is the shipped file up to floating-point
round-off: a least-squares fit or an ODE solver on another CPU, BLAS or library version moves
the 15th-17th significant digit, never the 9th. So text is compared exactly and numbers to
``RTOL`` relative (``ATOL`` absolute near zero). That still fails on every change that matters:
another seed, generator, model, quantiser or bench parameter moves a number by far more,
and a different file layout changes the text.
"""

from __future__ import annotations

import math
import re

#: nine significant digits: above round-off, below any real change of the generated data
RTOL = 1e-9
ATOL = 1e-12
_NUMBER = re.compile(rb"([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)")


def first_difference(shipped: bytes, regenerated: bytes, rtol: float = RTOL,
                     atol: float = ATOL) -> str | None:
    """``None`` when the two files hold the same text and numbers within the tolerance,
    else where and how they first differ (line number, the two tokens)."""
    a_lines, b_lines = shipped.splitlines(), regenerated.splitlines()
    if len(a_lines) != len(b_lines):
        return f"{len(a_lines)} lines shipped, {len(b_lines)} regenerated"
    for n, (la, lb) in enumerate(zip(a_lines, b_lines), start=1):
        if la == lb:
            continue
        ta, tb = _NUMBER.split(la), _NUMBER.split(lb)
        if len(ta) != len(tb):
            return f"line {n}: {la[:80]!r} != {lb[:80]!r}"
        for i, (x, y) in enumerate(zip(ta, tb)):
            if x == y:
                continue
            if i % 2 == 0:                       # text between numbers
                return f"line {n}: text {x[:60]!r} != {y[:60]!r}"
            fx, fy = float(x), float(y)
            if not (math.isfinite(fx) and math.isfinite(fy)
                    and abs(fx - fy) <= atol + rtol * max(abs(fx), abs(fy))):
                return f"line {n}: {x.decode()} != {y.decode()} (more than rtol {rtol:g})"
    return None
