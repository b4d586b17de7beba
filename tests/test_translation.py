"""The Portuguese edition: one source (the English notebooks, README, instructor guide and
labkit's messages), gettext catalogs, and the editions written from them.

- every catalog is complete: no missing, untranslated or fuzzy entry; no placeholder, f-string
  field, formula, number or nbgrader marker lost; every glossary term the English uses is
  translated by its glossary entry;
- the committed pt_BR edition is what the catalogs write now (a changed English paragraph
  without its translation fails here, by name);
- both editions print the same numbers, cell by cell;
- cutting and reassembling is exact (identity catalogs give back the English), and a changed
  paragraph goes fuzzy, which stops the edition;
- labkit speaks Portuguese with ``LABKIT_LANG=pt_BR`` (or a pt_BR locale), in its messages and
  on the command line, and every message of labkit's code goes through the catalog.
"""

from __future__ import annotations

import ast
import json
import os
import re
import shutil
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from labkit import i18n
from labkit.course import catalogs, editions
from labkit.io.paths import PROJECT_ROOT

LANG = "pt_BR"
SOURCES = catalogs.sources(LANG)
NOTEBOOK_SOURCES = [s for s in SOURCES if s.kind == "notebook"]
EDITION = editions.edition_dir(LANG)


@pytest.mark.parametrize("source", SOURCES, ids=[s.name for s in SOURCES])
def test_catalog_is_complete_and_faithful(source):
    found = catalogs.problems(source, LANG)
    assert not found, f"{len(found)} problem(s), e.g.:\n" + "\n".join(found[:15])


def _cells(path: Path) -> list[dict]:
    return json.loads(path.read_text(encoding="utf-8"))["cells"]


def _src(cell) -> str:
    s = cell["source"]
    return "".join(s) if isinstance(s, list) else s


@pytest.mark.parametrize("source", NOTEBOOK_SOURCES, ids=[s.path.stem for s in NOTEBOOK_SOURCES])
def test_the_edition_is_what_the_catalogs_write(source):
    want = editions.translate_notebook(source, LANG)["cells"]
    have = _cells(EDITION / source.path.name)
    assert [c.get("id") for c in have] == [c.get("id") for c in want]
    for h, w in zip(have, want):
        assert _src(h) == _src(w), (f"notebooks/{LANG}/{source.path.name}#{h.get('id')} is not "
                                    f"what its catalog writes: run python -m labkit course "
                                    f"translate {LANG}")
        assert h.get("metadata", {}).get("nbgrader") == w.get("metadata", {}).get("nbgrader")
    first = next(c for c in have if c["cell_type"] == "code")
    assert _src(first).startswith(editions.LANGUAGE_LINE.format(lang=LANG))


@pytest.mark.parametrize("doc", sorted(catalogs.DOCS))
def test_the_documents_are_what_the_catalogs_write(doc):
    source = next(s for s in SOURCES if s.name == doc)
    target = editions.doc_target(doc, LANG)
    assert target.read_text(encoding="utf-8") == editions.translate_doc(source, LANG), (
        f"{target.name} is not what its catalog writes: run python -m labkit course translate "
        f"{LANG}")


def _printed(cell, kinds=("text/plain", "text/markdown", "text/latex")) -> str:
    """What a code cell printed (its streams) and displayed (as ``kinds``), one text."""
    text = []
    for out in cell.get("outputs", []):
        if out.get("output_type") == "stream":
            text.append("".join(out["text"]))
        for key in kinds:
            v = out.get("data", {}).get(key)
            if v:
                text.append("".join(v))
    return "\n".join(text)


def _printed_numbers(cell) -> Counter:
    # a png's bytes or an object's address are not figures
    joined = re.sub(r"0x[0-9a-f]+|<Figure size [^>]*>", " ", _printed(cell))
    return Counter(float(x) for x in catalogs.NUMBER.findall(joined))


@pytest.mark.parametrize("source", NOTEBOOK_SOURCES, ids=[s.path.stem for s in NOTEBOOK_SOURCES])
def test_both_editions_print_the_same_numbers(source):
    en = {c.get("id"): c for c in _cells(source.path) if c["cell_type"] == "code"}
    pt = {c.get("id"): c for c in _cells(EDITION / source.path.name) if c["cell_type"] == "code"}
    assert en.keys() == pt.keys()
    differ = [cid for cid in en if _printed_numbers(en[cid]) != _printed_numbers(pt[cid])]
    assert not differ, (f"{source.path.name}: cells whose printed numbers differ between the "
                        f"editions: {differ}")
    assert sum(sum(_printed_numbers(c).values()) for c in pt.values()) > 0


#: words that Portuguese text does not use: two on one printed line read as English
_ENGLISH = re.compile(r"\b(the|of|and|with|is|are|to|from|for|by|this|that|which|than|not)\b")


@pytest.mark.parametrize("source", NOTEBOOK_SOURCES, ids=[s.path.stem for s in NOTEBOOK_SOURCES])
def test_the_edition_prints_portuguese(source):
    """Every line the pt_BR edition prints or displays reads as Portuguese (no two English
    function words on it); the C header a chapter prints stays the firmware's English."""
    english = [(c.get("id"), ln.strip()) for c in _cells(EDITION / source.path.name)
               for ln in _printed(c, kinds=("text/markdown",)).splitlines()
               if len(_ENGLISH.findall(ln)) >= 2
               and not ln.lstrip().startswith(("/*", "*", "#define"))]
    assert not english, f"{source.path.name}: English in the outputs: {english[:5]}"


def _identity(source) -> dict:
    """A table that translates every unit of ``source`` by itself."""
    return {(u.context, u.text): u.text for u in source.units()}


@pytest.mark.parametrize("source", NOTEBOOK_SOURCES[:3] + [s for s in SOURCES if s.kind == "doc"],
                         ids=lambda s: s.name)
def test_cutting_and_reassembling_is_exact(source):
    table = _identity(source)
    if source.kind == "doc":
        assert editions.translate_doc(source, LANG, table) == source.path.read_text(
            encoding="utf-8")
        return
    back = editions.translate_notebook(source, LANG, table)["cells"]
    english = _cells(source.path)
    line = editions.LANGUAGE_LINE
    for a, b in zip(english, back):
        sa, sb = _src(a), _src(b)
        if sb.startswith(line.format(lang=LANG)):
            sa = sa.replace(line.format(lang="en"), line.format(lang=LANG), 1)
        assert sa == sb, a.get("id")


def test_a_changed_paragraph_goes_fuzzy_and_stops_the_edition(tmp_path):
    nb_dir = tmp_path / "notebooks"
    (nb_dir / "locale" / LANG).mkdir(parents=True)
    name = "00_start_here"
    shutil.copy(PROJECT_ROOT / "notebooks" / f"{name}.ipynb", nb_dir)
    shutil.copy(PROJECT_ROOT / "notebooks" / "locale" / LANG / f"{name}.po",
                nb_dir / "locale" / LANG)
    (src,) = [s for s in catalogs.sources(LANG, nb_dir) if s.kind == "notebook"]
    assert catalogs.problems(src, LANG) == []
    nb = json.loads(src.path.read_text(encoding="utf-8"))
    cell = next(c for c in nb["cells"] if c["cell_type"] == "markdown")
    old = _src(cell)
    para = next(b for b, tr in catalogs.blocks(old) if tr)
    cell["source"] = old.replace(para, para + " One more sentence.", 1)
    src.path.write_text(json.dumps(nb), encoding="utf-8")
    merge = catalogs.update(src, LANG)
    assert merge.fuzzy == 1 and merge.untranslated == 0, merge
    (entry,) = [m for m in catalogs.read(src.catalog, LANG) if "fuzzy" in m.flags]
    assert entry.context == cell["id"] and list(entry.previous_id) == [para]
    # the old English survives the next merge too (babel alone does not read it back)
    catalogs.update(src, LANG)
    (again,) = [m for m in catalogs.read(src.catalog, LANG) if "fuzzy" in m.flags]
    assert list(again.previous_id) == [para] and again.string == entry.string
    found = catalogs.problems(src, LANG)
    assert len(found) == 1 and "fuzzy" in found[0] and cell["id"] in found[0], found
    with pytest.raises(catalogs.CatalogError, match="not complete"):
        editions.translate_notebook(src, LANG)


def test_glossary_terms_are_matched_in_singular_and_plural():
    gp = catalogs.glossary_problems
    assert gp("the overshoot and the settling time", "o sobressinal e o tempo de acomodação") == []
    assert gp("two closed loops, state feedback", "duas malhas fechadas, realimentação de estados") == []
    assert gp("the plant", "o processo") == ["the glossary's 'planta' for 'plant' is missing"]
    assert gp("`plant` is a name", "`plant` é um nome") == []          # code is not prose
    terms = dict(catalogs.glossary())
    for en in ("pole placement", "overshoot", "settling time", "rise time", "dead zone",
               "state observer", "robust tracking", "RST controller", "Diophantine equation",
               "zero-order hold", "quantisation"):
        assert en in terms, en


def test_catalog_checks_catch_what_a_translation_can_lose():
    ep = catalogs.entry_problems
    assert ep("message", "{path}: no such file", "{path}: arquivo inexistente") == []
    assert ep("message", "{path}: no such file", "{caminho}: arquivo inexistente")
    assert ep("code", 'f"Kp = {Kp:.3g}"', 'f"Kp vale {Kp:.3g}"') == []
    assert ep("code", 'f"Kp = {Kp:.3g}"', 'f"Kp vale {Kp:.2g}"')
    assert ep("code", 'f"Kp = {Kp:.3g}"', 'Kp vale {Kp:.3g}')
    assert ep("markdown", "zeta 0.5912 from $PO$", "zeta 0,5912 a partir de $PO$")
    assert ep("markdown", "from $PO$", "de $P_O$")
    assert ep("markdown", "### BEGIN SOLUTION\ntext", "texto")
    # a table's header may be translated, within its column; either branch of a choice too
    def f(text):
        return 'f"' + text + '"'
    assert ep("code", f("{'rise':>6s}{x:6.1f}"), f("{'subida':>6s}{x:6.1f}")) == []
    assert ep("code", f("{'rise':>6s}{x:6.1f}"), f("{'subida [ms]':>6s}{x:6.1f}"))
    assert ep("code", f("{'a' if x else 'b'}"), f("{'c' if x else 'd'}")) == []
    assert ep("code", f("{'a' if x else 'b'}"), f("{'c' if y else 'd'}"))


def test_the_pt_BR_edition_is_released_and_graded(tmp_path, monkeypatch):
    """``course release/autograde`` on the Portuguese edition: the student version is
    Portuguese, the instructor's answers score full marks (the same points as the English),
    and an unanswered notebook is told why in Portuguese."""
    from labkit import course
    name = "00_start_here.ipynb"
    monkeypatch.setenv("LABKIT_LANG", "pt_BR")
    (released,) = course.release(tmp_path / "aluno", [name], source=EDITION)
    text = released.read_text(encoding="utf-8")
    assert "BEGIN HIDDEN TESTS" not in text and "Rubrica" not in text
    (tmp_path / "done").mkdir()
    shutil.copy(EDITION / name, tmp_path / "done" / name)
    (full,) = course.autograde(tmp_path / "done", EDITION, [name]).notebooks
    (en,) = [p for p in course.graded_notebooks(course.NOTEBOOKS, [name])]
    assert full.score == full.max_score > 0 and full.crashes == [] and full.audit == []
    assert full.max_score + sum(full.manual.values()) == sum(
        c["points"] for c in course.graded_cells(en))          # the same points as the English
    (blank,) = course.autograde(tmp_path / "aluno", EDITION, [name]).notebooks
    assert blank.score == 0 and blank.feedback
    pt = [v for (_ctx, en), v in catalogs.translations(SOURCES[0], LANG).items() if v != en]
    for gid, why in blank.feedback.items():           # each says why, in Portuguese
        assert any(_template_matches(t, why) for t in pt), (gid, why)


# --- labkit's own messages -----------------------------------------------------------------

def test_the_language_follows_labkit_lang_then_the_locale(monkeypatch):
    for var in ("LABKIT_LANG", "LC_ALL", "LC_MESSAGES", "LANG"):
        monkeypatch.delenv(var, raising=False)
    assert i18n.language() == "en"
    monkeypatch.setenv("LANG", "pt_BR.UTF-8")
    assert i18n.language() == "pt_BR"
    monkeypatch.setenv("LABKIT_LANG", "en")
    assert i18n.language() == "en"
    monkeypatch.setenv("LABKIT_LANG", "pt_BR")
    monkeypatch.setenv("LANG", "C.UTF-8")
    assert i18n.language() == "pt_BR"
    monkeypatch.setenv("LABKIT_LANG", "xx")
    with pytest.warns(UserWarning, match="LABKIT_LANG='xx'"):
        i18n._warn_unknown.cache_clear()
        assert i18n.language() == "en"


def test_a_labkit_error_speaks_portuguese(monkeypatch, tmp_path):
    from labkit.plant import PlantFileError, load
    msgs = {m.id: m.string for m in catalogs.read(SOURCES[0].catalog, LANG) if m.id}
    monkeypatch.setenv("LABKIT_LANG", "en")
    with pytest.raises(PlantFileError) as en:
        load(tmp_path / "nope.json")
    monkeypatch.setenv("LABKIT_LANG", "pt_BR")
    with pytest.raises(PlantFileError) as pt:
        load(tmp_path / "nope.json")
    assert str(en.value) != str(pt.value)
    assert any(_template_matches(t, str(pt.value)) for t in msgs.values() if t), str(pt.value)


def test_a_records_description_is_shown_in_portuguese(monkeypatch, tmp_path):
    """The motor records carry their English description (data, as a scope's header does);
    chapter 3 shows it in the language labkit speaks, and a record without one by its file."""
    from labkit import chapters
    from labkit.io import load
    from labkit.virtual import motor
    motor.generate_data(tmp_path, 7)
    cap = load(tmp_path / "motor" / "exp42_operating_point.csv")
    assert cap.meta["description"] == motor.EXPERIMENTS["exp42_operating_point.csv"]
    monkeypatch.setenv("LABKIT_LANG", "en")
    assert chapters.record_title(cap) == "4.2 " + motor.EXPERIMENTS["exp42_operating_point.csv"]
    monkeypatch.setenv("LABKIT_LANG", "pt_BR")
    assert chapters.record_title(cap).startswith("4.2 experimento 4.2: níveis em torno do ponto")
    plain = tmp_path / "plain.csv"
    plain.write_text("t,u\n0,1\n0.001,1\n")
    assert chapters.record_title(load(plain)) == f"? {load(plain).source}"


def test_the_compiled_catalog_is_the_po():
    po = catalogs.read(SOURCES[0].catalog, LANG)
    want = {m.id: m.string for m in po if m.id and m.string and "fuzzy" not in m.flags}
    t = i18n.translations(LANG)
    assert {k: t.gettext(k) for k in want} == want
    assert len(want) == len([m for m in po if m.id])       # nothing left out of the .mo


def _template_matches(template: str, text: str) -> bool:
    """Every literal piece of ``template`` (between its placeholders) is in ``text``, in
    order, and the pieces hold some words."""
    pieces = [p for p in re.split(r"\{[^{}]*\}|%\(\w+\)\w|%[sdrgf]", template) if p.strip()]
    if sum(len(p) for p in pieces) < 12:
        return False
    at = 0
    for p in pieces:
        at = text.find(p, at)
        if at < 0:
            return False
        at += len(p)
    return True


#: (arguments, what the English line says) of command lines with a user's mistake
BAD_COMMANDS = [
    (["nosuchcommand"], "unknown command"),
    (["metrics"], "the following arguments are required"),
    (["metrics", "/no/such/capture.csv"], "capture.csv"),
    (["identify", "x.csv", "--model", "ninth"], "invalid choice"),
    (["export", "/no/such/design.json", "--target", "arduino"], "no such design file"),
    (["course", "catalogs", "fr"], "editions"),
    (["course", "release", "out", "--edition", "xx"], "editions"),
    (["diagnose", "/no/such/record.csv", "--model", "/no/such/model.json"], "model file"),
]


@pytest.mark.parametrize("argv,english", BAD_COMMANDS, ids=[a[0][0] + str(i)
                                                           for i, a in enumerate(BAD_COMMANDS)])
def test_the_command_line_speaks_portuguese(argv, english, tmp_path):
    def run(lang):
        env = dict(os.environ, LABKIT_LANG=lang)
        return subprocess.run([sys.executable, "-m", "labkit", *argv], capture_output=True,
                              text=True, env=env, cwd=tmp_path, timeout=120)
    en, pt = run("en"), run("pt_BR")
    assert en.returncode == pt.returncode == 2, (en.stderr, pt.stderr)
    assert english in en.stderr, en.stderr
    assert len(pt.stderr.strip().splitlines()) == 1 and "Traceback" not in pt.stderr
    assert pt.stderr != en.stderr, pt.stderr
    msgs = [m.string for m in catalogs.read(SOURCES[0].catalog, LANG)
            if m.id and m.string and m.string != m.id]
    assert any(_template_matches(t, pt.stderr) for t in msgs), pt.stderr
    assert "erro:" in pt.stderr and "error:" not in pt.stderr


def test_the_help_speaks_portuguese(tmp_path):
    env = dict(os.environ, LABKIT_LANG="pt_BR")
    out = subprocess.run([sys.executable, "-m", "labkit", "identify", "--help"],
                         capture_output=True, text=True, env=env, timeout=120).stdout
    assert out.startswith("uso:"), out[:80]
    assert "opções" in out


_SKIP = ("labkit/benchmarks/", "labkit/boardzoo.py", "labkit/i18n.py")
#: the virtual firmware's protocol replies (ERR CODE text): English, as the C firmware's,
#: and ASCII on the wire (firmware/PROTOCOL.md)
_PROTOCOL = ("_Err",)


def test_every_message_of_labkit_goes_through_the_catalog():
    """No raise, print or warning in labkit's code with a literal message of its own: each goes
    through ``_()`` (so the catalog has it)."""
    loose = []
    for path in sorted((PROJECT_ROOT / "labkit").rglob("*.py")):
        rel = path.relative_to(PROJECT_ROOT).as_posix()
        if rel.startswith(_SKIP):
            continue
        tree = ast.parse(path.read_text(encoding="utf-8"))
        english = {id(n) for w in ast.walk(tree) if isinstance(w, ast.With)
                   and any("speaking" in ast.unparse(i.context_expr) for i in w.items)
                   for n in ast.walk(w)}          # protocol text, English on purpose
        for node in ast.walk(tree):
            args = []
            if id(node) in english:
                continue
            if isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call):
                args = node.exc.args
                if getattr(node.exc.func, "id", None) in _PROTOCOL:
                    continue
            elif isinstance(node, ast.Call) and getattr(node.func, "id", getattr(
                    node.func, "attr", None)) in ("print", "warn"):
                args = node.args[:1]
            for a in args:
                text = ("".join(v.value for v in a.values if isinstance(v, ast.Constant))
                        if isinstance(a, ast.JoinedStr) else a.value
                        if isinstance(a, ast.Constant) and isinstance(a.value, str) else "")
                if re.search(r"[A-Za-z]{3}", text):
                    loose.append(f"{rel}:{node.lineno}")
    assert not loose, "messages not through labkit.i18n._: " + ", ".join(loose)
