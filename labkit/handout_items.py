"""The handouts' items (``docs/handout_items.json``) and where the notebooks compute them
(``docs/coverage.md``), read and checked.

``docs/handout_items.json`` lists every numbered equation, figure, table, observation,
procedure, question and specification of the four handouts, extracted once from their text.
``docs/coverage.md`` has one table row per item::

    | eq 22 | closed loop FTMF(z) | 04_pole_placement.ipynb#i19-eq22 `roots of the printed a(z)` | yes |
    | fig 9 | a photograph | n/a: nothing to compute, ... | n/a |

Each citation names a notebook and an nbformat **cell id** (not a cell number: numbers move)
and a check string. :func:`check_citation` accepts it only when the cell (or, for a markdown
cell, the code cell right after it) is a code cell that ran (it has outputs), has no
``nbgrader`` metadata (those cells are rewritten by the grading tools), and holds the check
string in its outputs or in its code outside comments: a mention in prose or in a comment is
not a computation. A ``|`` inside a table cell is written ``\\|``.
"""

from __future__ import annotations

import io
import json
import re
import tokenize
from dataclasses import dataclass, field
from pathlib import Path

from labkit import LabkitError
from labkit.i18n import _

__all__ = ["CoverageError", "Citation", "CoverageRow", "load_items", "parse_coverage",
           "parse_summary", "counts", "cell_evidence", "check_citation", "SEEDS"]

SEEDS = ("000", "001", "002", "003")
KINDS = {"equation", "figure", "table", "observation", "procedure", "question", "specification"}
_CITE = re.compile(r"([0-9]{2}[a-z]?_[A-Za-z0-9_]+\.ipynb)#([A-Za-z0-9_-]+)\s+`((?:[^`\\]|\\.)+)`")
_SPLIT = re.compile(r"(?<!\\)\|")
MIN_REASON = 40            # characters: an n/a says why, not just "n/a"


class CoverageError(LabkitError):
    """A coverage row or citation that does not hold (missing cell, no computation, ...)."""


@dataclass(frozen=True)
class Citation:
    notebook: str
    cell_id: str
    check: str

    def __str__(self) -> str:
        return f"{self.notebook}#{self.cell_id} `{self.check}`"


@dataclass
class CoverageRow:
    seed: str
    item: str
    what: str
    status: str
    citations: list[Citation] = field(default_factory=list)
    reason: str = ""


def load_items(path) -> dict[str, list[dict]]:
    """``docs/handout_items.json`` as ``{seed: [item, ...]}``; raises :class:`CoverageError`
    naming the problem when the file is not a list of items per handout."""
    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise CoverageError(_(
                "{path}: cannot read the item list ({exc})").format(path=path, exc=exc)) from exc
    out = {}
    for seed in SEEDS:
        items = data.get(seed)
        if not isinstance(items, list) or not items:
            raise CoverageError(_(
                    "{path}: no item list for handout {seed}").format(path=path, seed=seed))
        for it in items:
            missing = {"id", "kind", "section", "what"} - set(it)
            if missing or it["kind"] not in KINDS:
                raise CoverageError(_(
                        "{path}: handout {seed}, item {it!r}: needs id, kind (one of "
                        "{sorted_KINDS}), section and what").format(
                        path=path, seed=seed, it=it, sorted_KINDS=sorted(KINDS)))
        out[seed] = items
    return out


def _cells(line: str) -> list[str]:
    parts = _SPLIT.split(line.strip())
    return [p.strip().replace("\\|", "|") for p in parts[1:-1]]


def parse_coverage(text: str) -> dict[str, list[CoverageRow]]:
    """The per-handout tables of ``docs/coverage.md`` (sections ``## Seed NNN``)."""
    rows: dict[str, list[CoverageRow]] = {s: [] for s in SEEDS}
    seed = None
    for n, line in enumerate(text.splitlines(), 1):
        m = re.match(r"^## Seed (\d{3})\b", line)
        if m:
            seed = m.group(1)
            continue
        if line.startswith("## "):
            seed = None
        if seed is None or not line.startswith("|") or line.startswith("|---") or line.startswith("| item "):
            continue
        cells = _cells(line)
        if len(cells) != 4:
            raise CoverageError(_(
                    "coverage.md line {n}: a row has 4 columns (item, what, where, status), this "
                    "one {len_cells}: {line_80}").format(
                    n=n, len_cells=len(cells), line_80=line[:80]))
        item, what, where, status = cells
        row = CoverageRow(seed, item, what, status)
        raw_where = _SPLIT.split(line.strip())[3]
        if status == "n/a":
            row.reason = where[4:].strip() if where.startswith("n/a:") else ""
        else:
            row.citations = [Citation(nb, cid, chk.replace("\\|", "|").replace("\\`", "`"))
                             for nb, cid, chk in _CITE.findall(raw_where)]
        rows[seed].append(row)
    return rows


def parse_summary(text: str) -> dict[str, tuple[int, int, int, int]]:
    """The summary table: ``{seed: (items, yes, n/a, covered %)}``."""
    out = {}
    for m in re.finditer(r"^\| (\d{3}) [^|]*\| (\d+) \| (\d+) \| (\d+) \| (\d+) % \|\s*$", text, re.M):
        out[m.group(1)] = tuple(int(g) for g in m.groups()[1:])
    return out


def counts(rows: list[CoverageRow]) -> tuple[int, int, int, int]:
    """``(items, yes, n/a, covered %)`` of one handout's rows; an n/a counts as covered only
    with its reason."""
    yes = sum(r.status == "yes" for r in rows)
    na = sum(r.status == "n/a" and len(r.reason) >= MIN_REASON for r in rows)
    n = len(rows)
    return n, yes, na, (round(100 * (yes + na) / n) if n else 0)


def _strip_comments(src: str) -> str:
    """The code without its comments (IPython magics and shell lines dropped)."""
    lines = ["" if ln.lstrip().startswith(("%", "!")) else ln for ln in src.splitlines()]
    code = "\n".join(lines) + "\n"
    try:
        toks = [t for t in tokenize.generate_tokens(io.StringIO(code).readline)
                if t.type != tokenize.COMMENT]
        return tokenize.untokenize(toks)
    except (tokenize.TokenError, IndentationError, SyntaxError):
        return "\n".join(ln.split("#", 1)[0] for ln in lines)


def _output_text(cell: dict) -> str:
    parts = []
    for out in cell.get("outputs", []):
        text = out.get("text")
        if text is None:
            text = out.get("data", {}).get("text/plain", "")
        parts.append("".join(text) if isinstance(text, list) else str(text))
    return "".join(parts)


def cell_evidence(notebook: Path, cell_id: str) -> tuple[str, str]:
    """``(code without comments, output text)`` of the code cell a citation points at: the
    cell ``cell_id`` itself, or the code cell right after it when it is a markdown cell.
    Raises :class:`CoverageError` naming what is missing."""
    notebook = Path(notebook)
    try:
        nb = json.loads(notebook.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise CoverageError(_(
                "{notebook_name}: cannot read the notebook ({exc})").format(
                notebook_name=notebook.name, exc=exc)) from exc
    cells = nb.get("cells", [])
    ids = [c.get("id") for c in cells]
    if cell_id not in ids:
        raise CoverageError(_(
                "{notebook_name}: no cell with id {cell_id!r}").format(
                notebook_name=notebook.name, cell_id=cell_id))
    k = ids.index(cell_id)
    cell = cells[k]
    if cell.get("cell_type") == "markdown":
        if k + 1 >= len(cells) or cells[k + 1].get("cell_type") != "code":
            raise CoverageError(_(
                    "{notebook_name}#{cell_id}: a markdown cell not followed by a code cell").format(
                    notebook_name=notebook.name, cell_id=cell_id))
        cell = cells[k + 1]
    if cell.get("cell_type") != "code":
        raise CoverageError(_(
                "{notebook_name}#{cell_id}: not a code cell").format(
                notebook_name=notebook.name, cell_id=cell_id))
    if "nbgrader" in cell.get("metadata", {}):
        raise CoverageError(_(
                "{notebook_name}#{cell_get_id}: an nbgrader cell (rewritten by the grading "
                "tools): cite the kit's own computation").format(
                notebook_name=notebook.name, cell_get_id=cell.get('id')))
    if not cell.get("outputs"):
        raise CoverageError(_(
                "{notebook_name}#{cell_get_id}: the code cell has no outputs (not run)").format(
                notebook_name=notebook.name, cell_get_id=cell.get('id')))
    return _strip_comments("".join(cell.get("source", ""))), _output_text(cell)


def check_citation(citation: Citation, notebook_dir) -> None:
    """Raise :class:`CoverageError` unless the cited cell computes the item (see the module
    docstring)."""
    path = Path(notebook_dir) / citation.notebook
    if not path.is_file():
        raise CoverageError(_(
                "{citation}: notebook {citation_notebook} not found in {notebook_dir}").format(
                citation=citation, citation_notebook=citation.notebook, notebook_dir=notebook_dir))
    code, out = cell_evidence(path, citation.cell_id)
    if citation.check not in out and citation.check not in code:
        raise CoverageError(_(
                "{citation}: the check string is neither in the cell's outputs nor in its code "
                "outside comments").format(citation=citation))
