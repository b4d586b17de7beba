"""docs/coverage.md against docs/handout_items.json and the notebooks (issue 19).

Every item of the four handouts (``docs/handout_items.json``) has exactly one row; a row says
``yes`` with citations ``notebook.ipynb#cell-id `check``` or ``n/a`` with its reason; every cited
cell exists and computes the item (``labkit.handout_items.check_citation``: a code cell that
ran, not an nbgrader cell, with the check string in its outputs or its code outside comments);
the summary table counts the rows and says 100 %.

The notebooks are read from ``$LABKIT_NOTEBOOKS`` when it is set (a scratch copy with the
issue-19 patch applied), else from the repository's ``notebooks/``.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

import pytest

from labkit.handout_items import (SEEDS, Citation, CoverageError, check_citation, counts,
                                  load_items, parse_coverage, parse_summary)

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
NOTEBOOKS = Path(os.environ.get("LABKIT_NOTEBOOKS") or ROOT / "notebooks")
TEXT = (DOCS / "coverage.md").read_text(encoding="utf-8")
ITEMS = load_items(DOCS / "handout_items.json")
ROWS = parse_coverage(TEXT)


def test_the_item_list_is_itemised():
    for seed in SEEDS:
        ids = [i["id"] for i in ITEMS[seed]]
        assert len(ids) == len(set(ids)), f"handout {seed}: duplicate item ids"
        assert not [i for i in ids if re.search(r"\d+\s*-\s*\d+", i)], \
            f"handout {seed}: an item covers a range ({[i for i in ids if '-' in i]}); one item each"
    # the numbered equations run without gaps except where the handout's own numbering skips
    eqs = {s: {i["id"] for i in ITEMS[s] if i["kind"] == "equation"} for s in SEEDS}
    assert {f"eq {n}" for n in range(1, 26)} == eqs["000"]
    assert {f"eq {n}" for n in range(1, 50)} - eqs["002"] == {"eq 30"}
    assert {f"eq {n}" for n in range(1, 16)} == eqs["003"]
    assert len([e for e in eqs["001"] if e.startswith("eq 4.")]) == 42


@pytest.mark.parametrize("seed", SEEDS)
def test_every_item_has_exactly_its_row(seed):
    rows = [r.item for r in ROWS[seed]]
    items = [i["id"] for i in ITEMS[seed]]
    dup = sorted({r for r in rows if rows.count(r) > 1})
    assert not dup, f"handout {seed}: items with more than one row: {dup}"
    assert sorted(set(items) - set(rows)) == [], f"handout {seed}: items without a row"
    assert sorted(set(rows) - set(items)) == [], f"handout {seed}: rows for no listed item"


@pytest.mark.parametrize("seed", SEEDS)
def test_each_row_cites_cells_by_id_or_says_why_not(seed):
    for r in ROWS[seed]:
        assert r.status in ("yes", "n/a"), f"{seed} {r.item}: status {r.status!r}"
        if r.status == "yes":
            assert r.citations, f"{seed} {r.item}: 'yes' without a citation notebook#cell-id `check`"
        else:
            assert len(r.reason) >= 40 and not r.citations, \
                f"{seed} {r.item}: an n/a needs its reason (at least 40 characters)"
        assert not re.search(r"\bcells? \d", TEXT.split(f"| {r.item} |", 1)[1].split("\n", 1)[0]), \
            f"{seed} {r.item}: cite cells by id, not by number"


@pytest.mark.parametrize("seed", SEEDS)
def test_every_cited_cell_computes_its_item(seed):
    bad = []
    for r in ROWS[seed]:
        for c in r.citations:
            try:
                check_citation(c, NOTEBOOKS)
            except CoverageError as exc:
                bad.append(f"{seed} {r.item}: {exc}")
    assert not bad, f"{len(bad)} citation(s) do not hold (notebooks in {NOTEBOOKS}):\n" + "\n".join(bad)


def test_summary_counts_the_rows_and_is_complete():
    summary = parse_summary(TEXT)
    assert sorted(summary) == list(SEEDS)
    for seed in SEEDS:
        assert summary[seed] == counts(ROWS[seed]), f"summary row of handout {seed}"
        n, yes, na, pct = summary[seed]
        assert n == len(ITEMS[seed]) and yes + na == n and pct == 100, f"handout {seed} is not covered"


# -- the checker itself: a mention is not a computation ---------------------------------------------
def _nb(tmp_path, cells):
    nb = {"nbformat": 4, "nbformat_minor": 5, "metadata": {}, "cells": cells}
    (tmp_path / "00_x.ipynb").write_text(json.dumps(nb), encoding="utf-8")
    return tmp_path


def _code(cid, src, out=None, meta=None):
    outs = [] if out is None else [{"output_type": "stream", "name": "stdout", "text": out}]
    return {"cell_type": "code", "id": cid, "source": src, "metadata": meta or {},
            "outputs": outs, "execution_count": 1 if outs else None}


def test_checker_refuses_mentions_and_accepts_computations(tmp_path):
    d = _nb(tmp_path, [
        {"cell_type": "markdown", "id": "m1", "source": "eq 7 explained", "metadata": {}},
        _code("c1", "x = 1  # eq 7 here\nprint('y =', x)", "y = 1\n"),
        _code("c2", "z = solve_eq7()", None),
        _code("c3", "print('eq 7:', 2)", "eq 7: 2\n", meta={"nbgrader": {"solution": True}}),
        {"cell_type": "markdown", "id": "m2", "source": "end", "metadata": {}},
    ])
    check_citation(Citation("00_x.ipynb", "c1", "y = 1"), d)            # in the outputs
    check_citation(Citation("00_x.ipynb", "c1", "print('y ="), d)       # in the code
    check_citation(Citation("00_x.ipynb", "m1", "y = 1"), d)            # markdown -> next code cell
    for cid, chk, why in [("c1", "eq 7 here", "neither in the cell's outputs"),   # only in a comment
                          ("c2", "solve_eq7", "no outputs"),
                          ("c3", "eq 7:", "nbgrader"),
                          ("m2", "end", "not followed by a code cell"),
                          ("zz", "x", "no cell with id")]:
        with pytest.raises(CoverageError, match=why):
            check_citation(Citation("00_x.ipynb", cid, chk), d)
    with pytest.raises(CoverageError, match="not found"):
        check_citation(Citation("01_missing.ipynb", "c1", "x"), d)


def test_parser_reads_escaped_bars_and_reasons():
    text = ("## Seed 000 — x\n\n| item | what | where | status |\n|---|---|---|---|\n"
            "| eq 1 | a \\| b | 01_a.ipynb#abc `\\|e\\|_2`; 02_b.ipynb#i19-x `k =` | yes |\n"
            "| fig 9 | photo | n/a: a photograph of the parts, nothing to compute at all | n/a |\n")
    rows = parse_coverage(text)["000"]
    assert rows[0].what == "a | b"
    assert rows[0].citations == [Citation("01_a.ipynb", "abc", "|e|_2"), Citation("02_b.ipynb", "i19-x", "k =")]
    assert rows[1].reason.startswith("a photograph") and counts(rows) == (2, 1, 1, 100)
    with pytest.raises(CoverageError, match="4 columns"):
        parse_coverage("## Seed 001\n| eq 1 | a | yes |\n")
