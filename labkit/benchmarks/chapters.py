"""``chapters_on_zoo``: each chapter 02-06 run with papermill on every board of its zoo
(:mod:`labkit.boardzoo`: 10 inside its class, 2-3 outside, and the corners of the class,
``boardzoo.corners``): completed / refused clearly /
crashed, per chapter, and the in-class boards that did not complete (by what was drawn)."""

from __future__ import annotations

import tempfile
from pathlib import Path

from labkit.boardzoo import NOTEBOOKS, corners, run_chapter, zoo


def measure(chapters=tuple(NOTEBOOKS), n: int = 10, seed: int = 2027) -> dict:
    """``{chapter: {"completed": k, "refused": k, "crashed": k, "in_class_not_completed":
    [...], "out_of_class_not_refused": [...]}}``."""
    out = {}
    with tempfile.TemporaryDirectory(prefix="labkit-zoo-") as tmp:
        for ch in chapters:
            counts = {"completed": 0, "refused": 0, "crashed": 0}
            bad_in, bad_out = [], []
            for b in zoo(ch, Path(tmp) / ch, n=n, seed=seed) + corners(ch, Path(tmp) / f"c{ch}"):
                o = run_chapter(ch, b.path, b.path.with_suffix(".ipynb"))
                counts[o.status] += 1
                if b.inside and o.status != "completed":
                    bad_in.append(f"{b.drawn}: {o.status} ({o.error[:160]})")
                if not b.inside and o.status != "refused":
                    bad_out.append(f"{b.drawn}: {o.status} ({o.error[:160]})")
            out[ch] = {**counts, "in_class_not_completed": bad_in,
                       "out_of_class_not_refused": bad_out}
    return out


def run():
    for ch, r in measure().items():
        total = r["completed"] + r["refused"] + r["crashed"]
        yield {"name": f"chapters_on_zoo_{ch}", "value": r["crashed"], "unit": "crashed",
               "detail": f"chapter {ch} on {total} zoo boards: {r['completed']} completed, "
                         f"{r['refused']} refused clearly, {r['crashed']} crashed",
               "in_class_not_completed": r["in_class_not_completed"],
               "out_of_class_not_refused": r["out_of_class_not_refused"]}
