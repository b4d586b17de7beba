"""The kit's editions in other languages, written from the English source and the catalogs.

``python -m labkit course translate pt_BR`` writes ``notebooks/pt_BR/`` (every chapter, the
same cells with the same ids, nbgrader metadata, solutions and hidden tests; the text from
``notebooks/locale/pt_BR/*.po``; a first line that makes labkit speak the edition's
language), executes it, and writes ``README.pt-BR.md`` and ``docs/instructor.pt-BR.md``
from their catalogs. It refuses while a catalog has a missing or fuzzy entry
(:func:`labkit.course.catalogs.problems`), so an edition never mixes languages silently.
"""

from __future__ import annotations

import json
from pathlib import Path

from labkit.course import catalogs
from labkit.course.catalogs import (CatalogError, Source, blocks, code_sources, lookup_keys,
                                    shown_literals)
from labkit.i18n import _
from labkit.io.paths import PROJECT_ROOT

#: the line each notebook's first code cell starts with (the English source's says "en")
LANGUAGE_LINE = 'import os; os.environ["LABKIT_LANG"] = "{lang}"  # labkit speaks {lang}\n'


def translate_markdown(text: str, context, table: dict) -> str:
    """A markdown text with each translated block replaced (``context``: the cell id, or
    None for a document, whose blocks are keyed by their section heading)."""
    out, heading = [], "(top)"
    for body, tr in blocks(text):
        if context is None and body.startswith("#"):
            heading = body.lstrip("#").strip()
        key = (context if context is not None else heading, body)
        out.append(table[key] if tr else body)
    return "".join(out)


def translate_code(src: str, context, table: dict, keys: frozenset = frozenset()) -> str:
    out, last = [], 0
    for a, b, lit in shown_literals(src, keys):
        out += [src[last:a], table[(context, lit)]]
        last = b
    out.append(src[last:])
    return "".join(out)


def translate_notebook(source: Source, lang: str, table: dict | None = None) -> dict:
    """The ``lang`` edition of one notebook (outputs cleared), as notebook JSON; ``table``
    (context, English) -> translation replaces the catalog (no check then)."""
    table = _complete(source, lang) if table is None else table
    nb = json.loads(source.path.read_text(encoding="utf-8"))
    keys = lookup_keys(code_sources(nb))
    first_code = True
    for cell in nb["cells"]:
        src = catalogs.cell_source(cell)
        if cell["cell_type"] == "markdown":
            src = translate_markdown(src, cell.get("id"), table)
        elif cell["cell_type"] == "code":
            src = translate_code(src, cell.get("id"), table, keys)
            if first_code:
                english = LANGUAGE_LINE.format(lang="en")
                src = LANGUAGE_LINE.format(lang=lang) + (
                    src[len(english):] if src.startswith(english) else src)
                first_code = False
            cell["outputs"], cell["execution_count"] = [], None
        cell["source"] = src
    nb.setdefault("metadata", {})["labkit"] = {"edition": lang, "source": f"../{source.path.name}"}
    return nb


def translate_doc(source: Source, lang: str, table: dict | None = None) -> str:
    return translate_markdown(source.path.read_text(encoding="utf-8"), None,
                              _complete(source, lang) if table is None else table)


def _complete(source: Source, lang: str) -> dict:
    cat = catalogs.read(source.catalog, lang)
    found = catalogs.problems(source, lang, cat)
    if found:
        more = _(" (and {n} more)").format(n=len(found) - 1) if len(found) > 1 else ""
        raise CatalogError(_("{source}: the {lang} catalog is not complete: {first}{more}").format(
            source=source.name, lang=lang, first=found[0], more=more))
    return catalogs.translations(source, lang, cat)


def doc_target(doc: str, lang: str) -> Path:
    return PROJECT_ROOT / catalogs.DOCS[doc].format(lang=lang.replace("_", "-"))


def edition_dir(lang: str, notebooks_dir: Path = catalogs.NOTEBOOKS) -> Path:
    return Path(notebooks_dir) / lang


def build(lang: str, notebooks=None, execute: bool = True,
          notebooks_dir: Path = catalogs.NOTEBOOKS) -> list[Path]:
    """Write (and execute) the ``lang`` edition; returns the files written."""
    import nbformat
    written = []
    srcs = catalogs.sources(lang, notebooks_dir)
    for s in srcs:
        if s.kind == "doc" and not notebooks:
            target = doc_target(s.name, lang)
            target.write_text(translate_doc(s, lang), encoding="utf-8")
            written.append(target)
    wanted = [s for s in srcs if s.kind == "notebook"
              and (not notebooks or s.path.name in notebooks or s.path.stem in notebooks)]
    if notebooks and len(wanted) < len(set(notebooks)):
        raise CatalogError(_("--notebook {names}: not all are notebooks of {folder}").format(
            names=", ".join(notebooks), folder=notebooks_dir))
    out_dir = edition_dir(lang, notebooks_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for s in wanted:
        nb = nbformat.from_dict(translate_notebook(s, lang))
        target = out_dir / s.path.name
        if execute:
            from nbclient.exceptions import CellExecutionError
            from nbconvert.preprocessors import ExecutePreprocessor
            try:
                ExecutePreprocessor(timeout=1200, kernel_name="python3").preprocess(
                    nb, {"metadata": {"path": str(out_dir)}})
            except CellExecutionError as exc:
                cell = next((c for c in nb.cells for o in c.get("outputs", [])
                             if o.get("output_type") == "error"), {})
                raise CatalogError(_(
                    "{target}: cell {cell} raised {error}: {value} (the English notebook runs; "
                    "look at that cell's entries in {catalog}: a translated string the code "
                    "uses, not only shows)").format(
                    target=target, cell=cell.get("id", "?"), error=exc.ename,
                    value=exc.evalue, catalog=s.catalog)) from None
        nbformat.write(nb, target)
        written.append(target)
    return written
