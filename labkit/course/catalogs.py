"""Translation catalogs: the English sources cut into units, and gettext ``.po`` files.

One source, several editions. The English notebooks, ``README.md``, ``docs/instructor.md``
and labkit's own messages stay the source; what a translator works on is a catalog:

- ``notebooks/locale/<lang>/<notebook>.po``: one entry per paragraph of a markdown cell and
  per string literal a code cell shows (``print``, ``Markdown``, figure titles and axis
  labels, ``label=``/``hint=`` keywords, ``assert`` messages, and the labels a cell holds in
  list, tuple and dict literals until it prints them), keyed by the cell id (``msgctxt``) and
  the English text (``msgid``);
- ``docs/locale/<lang>/<doc>.po``: one entry per paragraph, keyed by its section heading;
- ``labkit/locale/<lang>/LC_MESSAGES/labkit.po`` (compiled to ``labkit.mo``, which
  :mod:`labkit.i18n` reads): every ``_("...")`` and ``N_("...")`` in labkit's code.

:func:`update` merges a catalog with its source: an unchanged unit keeps its translation; a
unit whose English changed keeps the old translation marked **fuzzy** (with the old English
as ``#| msgid``), so the edition is not built from it until a translator checks it; a new
unit is added untranslated; a unit that left the source is dropped. :func:`problems` lists
what stops an edition (missing, fuzzy, a placeholder, number or formula the translation lost,
a table header wider than its column).
"""

from __future__ import annotations

import ast
import difflib
import io
import json
import re
from collections import Counter
from dataclasses import dataclass
from datetime import datetime, timezone
from functools import lru_cache
from pathlib import Path

from labkit import LabkitError
from labkit.i18n import LOCALES, _
from labkit.io.paths import PROJECT_ROOT

#: the editions the kit ships besides the English source
EDITIONS = ("pt_BR",)
NOTEBOOKS = PROJECT_ROOT / "notebooks"
#: documents translated paragraph by paragraph: source -> the edition's file name pattern
DOCS = {"README.md": "README.{lang}.md", "docs/instructor.md": "docs/instructor.{lang}.md"}
_LETTERS = re.compile(r"[^\W\d_]{2,}")
_MARKER = re.compile(r"^\s*#{0,3}\s*(BEGIN|END) (SOLUTION|HIDDEN TESTS|MARK SCHEME)\s*$")
_FENCE = re.compile(r"^\s*(```|~~~)")
#: a number as the checks that both editions show the same numbers read it
NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:[eE][-+]?\d+)?")
_MATH = re.compile(r"\$\$.+?\$\$|\$[^$]+\$", re.S)
_PLACEHOLDER = re.compile(r"\{[^{}]*\}|%\(\w+\)\w|%[sdrgf]")
#: calls whose string arguments a code cell shows
_SHOWN_CALLS = {"print", "Markdown", "set_title", "set_xlabel", "set_ylabel", "suptitle",
                "title", "xlabel", "ylabel", "text", "annotate", "legend", "looks_like",
                "display_markdown", "warn"}
_SHOWN_KEYWORDS = {"label", "title", "hint", "xlabel", "ylabel", "description", "help"}


class CatalogError(LabkitError):
    """A catalog that cannot be read, or an edition that cannot be built from it."""


@dataclass(frozen=True)
class Unit:
    """One translatable piece of a source: its key (``context``, ``text``) and where it is."""

    context: str | None
    text: str
    where: str
    kind: str            # "markdown", "code" or "message"


# --- cutting sources into units --------------------------------------------------------

def blocks(text: str) -> list[tuple[str, bool]]:
    """Markdown cut into blocks, each with whether it is translated: ``"".join`` of the
    blocks is the text. Paragraphs split on blank lines; a fenced block or a ``$$`` display
    stays whole; an nbgrader marker line is a block of its own, never translated."""
    out: list[tuple[str, bool]] = []
    cur: list[str] = []
    fence = math = False

    def flush():
        if cur:
            body = "".join(cur)
            out.append((body, bool(_LETTERS.search(body))))
            cur.clear()

    for line in text.splitlines(keepends=True):
        if not fence and not math and _MARKER.match(line):
            flush()
            out.append((line, False))
            continue
        if not fence and not math and not line.strip():
            flush()
            out.append((line, False))
            continue
        if _FENCE.match(line):
            fence = not fence
        elif not fence and line.count("$$") % 2:
            math = not math
        cur.append(line)
    flush()
    # a block's trailing newline belongs to the separator, so a translation need not end in one
    fixed: list[tuple[str, bool]] = []
    for body, tr in out:
        if tr and body.endswith("\n"):
            fixed += [(body[:-1], True), ("\n", False)]
        else:
            fixed.append((body, tr))
    return fixed


def _code_source(src: str) -> str:
    """A cell's code with IPython magics and shell lines blanked (same length, so the
    offsets of every literal hold)."""
    return "".join("#" + line[1:] if line.startswith(("%", "!")) else line
                   for line in src.splitlines(keepends=True))


def _is_text(node) -> bool:
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return bool(_LETTERS.search(_PLACEHOLDER.sub("", node.value)))
    if isinstance(node, ast.JoinedStr):          # its text, and the words held in its fields
        return bool(_LETTERS.search("".join(           # ({'overshoot %':>12s}, {'a' if x else 'b'})
            v.value if isinstance(v, ast.Constant) else " ".join(_field_words(v.value))
            for v in node.values)))
    return False


def _field_words(e) -> list[str]:
    """The quoted words of an f-string's field: a header, or either branch of a choice."""
    if isinstance(e, ast.Constant) and isinstance(e.value, str):
        return [e.value]
    if isinstance(e, ast.IfExp):
        return _field_words(e.body) + _field_words(e.orelse)
    return []


def _is_label(node) -> bool:
    """A literal that reads as words (two or more, with a space between): a case name, a row
    or a legend label held in a list, a tuple or a dict until a later line prints it."""
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        text = node.value
    elif isinstance(node, ast.JoinedStr):
        text = "".join(v.value for v in node.values if isinstance(v, ast.Constant))
    else:
        return False
    text = _PLACEHOLDER.sub("", text)
    return len(_LETTERS.findall(text)) >= 2 and bool(re.search(r"\S\s+\S", text))


def _code_tree(src: str):
    try:
        return ast.parse(_code_source(src))
    except SyntaxError:
        return None


def _shown_nodes(tree, keys: frozenset) -> list:
    """The nodes of the string literals a cell shows: the arguments of the calls that print or
    draw, and the labels held in list, tuple and dict literals (not those compared, and not a
    label whose text the notebook also uses as a key: ``keys``)."""
    found: list = []

    def take(node):
        if _is_text(node):
            found.append(node)
        elif isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Mod)):
            take(node.left)
            take(node.right)
        elif isinstance(node, ast.IfExp):
            take(node.body)
            take(node.orelse)
        elif isinstance(node, ast.BoolOp):
            for v in node.values:
                take(v)
        elif isinstance(node, (ast.Tuple, ast.List)):
            for e in node.elts:
                take(e)
        elif isinstance(node, (ast.GeneratorExp, ast.ListComp)):
            take(node.elt)
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                and node.func.attr in ("join", "format"):
            take(node.func.value)
            for a in node.args:
                take(a)

    def label(node):
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            for e in node.elts:
                label(e)
        elif isinstance(node, ast.Dict):
            for e in (*node.keys, *node.values):
                if e is not None:
                    label(e)
        elif isinstance(node, ast.BinOp) and isinstance(node.op, (ast.Add, ast.Mod)):
            label(node.left)
            label(node.right)
        elif _is_label(node) and not (isinstance(node, ast.Constant) and node.value in keys):
            found.append(node)

    compared = {id(n) for c in ast.walk(tree) if isinstance(c, ast.Compare)       # and indices
                for n in ast.walk(c)} | {id(n) for c in ast.walk(tree)
                                         if isinstance(c, ast.Subscript) for n in ast.walk(c.slice)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Call):
            f = node.func
            name = f.id if isinstance(f, ast.Name) else f.attr if isinstance(f, ast.Attribute) \
                else ""
            if name in _SHOWN_CALLS:
                for a in node.args:
                    take(a)
            for kw in node.keywords:
                if kw.arg in _SHOWN_KEYWORDS:
                    take(kw.value)
        elif isinstance(node, ast.Assert) and node.msg is not None:
            take(node.msg)
        elif isinstance(node, (ast.Tuple, ast.List, ast.Set, ast.Dict)) \
                and id(node) not in compared:
            label(node)
    return found


def lookup_keys(sources) -> frozenset:
    """The strings a notebook's code uses other than by showing them (an index, a compared
    value, an argument): a label with one of these texts stays as it is, so that a lookup by
    the English text still finds it."""
    keys: set = set()
    for src in sources:
        tree = _code_tree(src)
        if tree is None:
            continue
        shown = {id(n) for n in _shown_nodes(tree, frozenset())}
        inside_f = {id(v) for j in ast.walk(tree) if isinstance(j, ast.JoinedStr)   # its text,
                    for f in j.values for v in (f, getattr(f, "value", None))     # and a header
                    if isinstance(v, ast.Constant)}                               # in a field
        keys |= {n.value for n in ast.walk(tree)
                 if isinstance(n, ast.Constant) and isinstance(n.value, str)
                 and id(n) not in shown and id(n) not in inside_f}
    return frozenset(keys)


def shown_literals(src: str, keys: frozenset = frozenset()) -> list[tuple[int, int, str]]:
    """The string literals a code cell shows (see ``_shown_nodes``): (start, end, source
    text) by character offset, in source order, not overlapping."""
    code = _code_source(src)
    tree = _code_tree(src)
    if tree is None:
        return []
    lines = code.splitlines(keepends=True)
    starts = [0]
    for line in lines:
        starts.append(starts[-1] + len(line))

    def offset(lineno, col):
        line = lines[lineno - 1]
        return starts[lineno - 1] + len(line.encode()[:col].decode())

    spans = sorted({(offset(n.lineno, n.col_offset), offset(n.end_lineno, n.end_col_offset))
                    for n in _shown_nodes(tree, keys)})
    out, last = [], -1
    for a, b in spans:
        if a >= last:
            out.append((a, b, src[a:b]))
            last = b
    return out


def cell_source(cell: dict) -> str:
    """A notebook cell's source as one string (the JSON holds a string or a list of lines)."""
    src = cell["source"]
    return "".join(src) if isinstance(src, list) else src


def code_sources(nb: dict) -> list[str]:
    return [cell_source(c) for c in nb["cells"] if c["cell_type"] == "code"]


def notebook_units(path: Path) -> list[Unit]:
    """Every translatable unit of a notebook, in cell order."""
    nb = json.loads(Path(path).read_text(encoding="utf-8"))
    keys = lookup_keys(code_sources(nb))
    units: list[Unit] = []
    for cell in nb["cells"]:
        src = cell_source(cell)
        cid = cell.get("id")
        where = f"{Path(path).name}#{cid}"
        if cell["cell_type"] == "markdown":
            units += [Unit(cid, b, where, "markdown") for b, tr in blocks(src) if tr]
        elif cell["cell_type"] == "code":
            units += [Unit(cid, t, where, "code") for _a, _b, t in shown_literals(src, keys)]
    return units


def markdown_units(path: Path) -> list[Unit]:
    """A document's paragraphs, each keyed by the heading of its section."""
    text = Path(path).read_text(encoding="utf-8")
    units, heading = [], "(top)"
    for body, tr in blocks(text):
        if body.startswith("#"):
            heading = body.lstrip("#").strip()
        if tr:
            units.append(Unit(heading, body, f"{path.name} § {heading}", "markdown"))
    return units


def message_units(package: Path = PROJECT_ROOT / "labkit") -> list[Unit]:
    """Every message labkit's code marks with ``_("...")`` or ``N_("...")``."""
    units = []
    for path in sorted(Path(package).rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        rel = path.relative_to(package.parent).as_posix()
        for node in ast.walk(tree):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
                    and node.func.id in ("_", "N_") and node.args
                    and isinstance(node.args[0], ast.Constant)
                    and isinstance(node.args[0].value, str)):
                units.append(Unit(None, node.args[0].value, f"{rel}:{node.lineno}", "message"))
    return units


# --- catalogs --------------------------------------------------------------------------

@dataclass(frozen=True)
class Source:
    """One source and its catalog in one language."""

    name: str
    path: Path
    catalog: Path
    kind: str            # "notebook", "doc" or "messages"

    def units(self) -> list[Unit]:
        if self.kind == "notebook":
            return notebook_units(self.path)
        if self.kind == "doc":
            return markdown_units(self.path)
        return message_units(self.path)


def sources(lang: str, notebooks_dir: Path = NOTEBOOKS) -> list[Source]:
    """Every source the ``lang`` edition is made of, with its catalog."""
    if lang not in EDITIONS:
        raise CatalogError(_("language {lang!r}: the kit's editions are {editions}").format(
            lang=lang, editions=", ".join(EDITIONS)))
    out = [Source("labkit", PROJECT_ROOT / "labkit",
                  LOCALES / lang / "LC_MESSAGES" / "labkit.po", "messages")]
    for doc in DOCS:
        p = PROJECT_ROOT / doc
        out.append(Source(doc, p, PROJECT_ROOT / "docs" / "locale" / lang / f"{p.stem}.po",
                          "doc"))
    for p in sorted(Path(notebooks_dir).glob("*.ipynb")):
        out.append(Source(p.name, p, Path(notebooks_dir) / "locale" / lang / f"{p.stem}.po",
                          "notebook"))
    return out


def read(path: Path, lang: str):
    """The catalog at ``path`` (an empty one when there is none yet)."""
    from babel.messages.catalog import Catalog
    from babel.messages.pofile import read_po
    if not Path(path).exists():
        return Catalog(locale=lang, project="labkit", fuzzy=False)
    try:
        with open(path, "rb") as f:
            cat = read_po(f, locale=lang, abort_invalid=True)
    except Exception as exc:     # babel raises its own PoFileError, or ValueError
        raise CatalogError(_("{path}: not a readable gettext catalog: {why}").format(
            path=path, why=exc)) from None
    # babel does not read back the old English of a fuzzy entry (``#| msgid``): restore it
    for key, prev in _previous_ids(Path(path).read_text(encoding="utf-8")).items():
        m = cat.get(key[1], context=key[0])
        if m is not None:
            m.previous_id = [prev]
    return cat


def _po_string(lines: list[str]) -> str:
    return "".join(ast.literal_eval(x) for x in lines)


def _previous_ids(text: str) -> dict:
    """(msgctxt, msgid) -> the ``#| msgid`` of each entry that has one."""
    out = {}
    for block in re.split(r"\n\s*\n", text):
        if "#| msgid" not in block:
            continue
        parts: dict[str, list[str]] = {}
        cur = None
        for line in block.splitlines():
            m = re.match(r'^(#\| )?(msgid|msgctxt) (".*")$', line)
            if m:
                cur = ("prev_" if m.group(1) else "") + m.group(2)
                parts[cur] = [m.group(3)]
            elif cur and re.match(r'^(#\| )?".*"$', line):
                parts[cur].append(line[3:] if line.startswith("#| ") else line)
            else:
                cur = None
        if "prev_msgid" in parts and "msgid" in parts:
            ctx = _po_string(parts["msgctxt"]) if "msgctxt" in parts else None
            out[(ctx, _po_string(parts["msgid"]))] = _po_string(parts["prev_msgid"])
    return out


def write(catalog, path: Path) -> None:
    from babel.messages.pofile import write_po
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    write_po(buf, catalog, width=0, omit_header=False, include_previous=True,
             sort_output=False, no_location=False)
    text = re.sub(rb'"POT-Creation-Date: [^"]*"\n', b"", buf.getvalue())
    text = re.sub(rb'"PO-Revision-Date: [^"]*"\n', b"", text)
    for field in (b"Generated-By", b"Plural-Forms", b"Report-Msgid-Bugs-To", b"Last-Translator",
                  b"Language-Team"):
        text = re.sub(rb'"' + field + rb': [^"]*"\n', b"", text)
    text = text.replace(b"labkit VERSION", b"labkit")
    if not path.exists() or path.read_bytes() != text:
        path.write_bytes(text)


@dataclass
class Merge:
    """What :func:`update` did to one catalog."""

    name: str
    entries: int = 0
    new: int = 0
    fuzzy: int = 0
    untranslated: int = 0
    dropped: int = 0

    def line(self) -> str:
        return _("{name}: {entries} entries, {untranslated} untranslated, {fuzzy} fuzzy "
                 "({new} new, {dropped} dropped)").format(**vars(self))


def update(source: Source, lang: str) -> Merge:
    """Merge ``source``'s catalog with the source's units now (see the module's docstring)."""
    from babel.messages.catalog import Catalog, Message
    old = read(source.catalog, lang)
    old_msgs = [m for m in old if m.id]
    by_key = {(m.context, m.id): m for m in old_msgs}
    by_id: dict[str, object] = {}
    for m in old_msgs:
        if m.string and "fuzzy" not in m.flags:
            by_id.setdefault(m.id, m)
    new = Catalog(locale=lang, project="labkit", fuzzy=False,
                  header_comment=f"# {lang} catalog of {source.name} (labkit course catalogs)")
    report = Merge(source.name)
    used: set = set()
    units: dict[tuple, list[Unit]] = {}
    for u in source.units():
        units.setdefault((u.context, u.text), []).append(u)
    pending = []
    for key, us in units.items():
        m = by_key.get(key)
        if m is not None:
            used.add(key)
            pending.append((us, m.string, set(m.flags), m.previous_id))
        else:
            pending.append((us, None, set(), None))
    unused = [m for m in old_msgs if (m.context, m.id) not in used]
    for us, string, flags, prev in pending:
        u = us[0]
        if string is None:
            report.new += 1
            same = [m for m in unused if m.context == u.context] if u.context else unused
            best = difflib.get_close_matches(u.text, [m.id for m in same], n=1, cutoff=0.5)
            moved = by_id.get(u.text)
            if moved is not None:
                string, flags = moved.string, set()
            elif best:
                m = next(m for m in same if m.id == best[0])
                unused.remove(m)
                string, flags, prev = m.string, {"fuzzy"}, m.id
            else:
                string = ""
        flags.discard("python-format")
        if "fuzzy" not in flags:
            prev = None
        loc = [(x.where.split(":")[0], int(x.where.split(":")[1])) for x in us] \
            if u.kind == "message" else []
        comments = [x.where for x in us] if u.kind != "message" else []
        new[u.text] = Message(u.text, string, locations=loc, flags=flags,
                              auto_comments=comments, previous_id=prev or (),
                              context=u.context)
        report.entries += 1
        report.fuzzy += "fuzzy" in flags
        report.untranslated += not string
    report.dropped = len(unused)
    write(new, source.catalog)
    if source.kind == "messages":
        compile_mo(source.catalog, lang)
    return report


def compile_mo(po: Path, lang: str) -> Path:
    """Compile a ``.po`` to the ``.mo`` beside it (fuzzy entries left out)."""
    from babel.messages.mofile import write_mo
    mo = Path(po).with_suffix(".mo")
    buf = io.BytesIO()
    cat = read(po, lang)
    # the .po carries no creation date, so Babel would write the time of compiling: a fixed
    # one keeps the .mo the same bytes for the same .po
    cat.creation_date = datetime(2000, 1, 1, tzinfo=timezone.utc)
    write_mo(buf, cat, use_fuzzy=False)
    if not mo.exists() or mo.read_bytes() != buf.getvalue():
        mo.write_bytes(buf.getvalue())
    return mo


# --- what stops an edition -------------------------------------------------------------

def _numbers(text: str) -> Counter:
    return Counter(float(x) for x in NUMBER.findall(_MATH.sub(" ", text)))


def _fields(text: str) -> Counter:
    return Counter(_PLACEHOLDER.findall(text))


def _parse_literal(src: str):
    """The expression a literal's source is, or None (in brackets: a literal may span lines,
    by implicit concatenation)."""
    try:
        return ast.parse("(" + src.strip() + "\n)", mode="eval").body
    except SyntaxError:
        return None


def _literal_fields(src: str):
    """(kind, formatted expressions) of a string literal's source, or None if it is not one."""
    node = _parse_literal(src)
    if isinstance(node, ast.Constant) and isinstance(node.value, str):
        return ("str", Counter())
    if isinstance(node, ast.JoinedStr):
        def text(e):           # a quoted word in a field (a table's header, either branch of
            if isinstance(e, ast.Constant) and isinstance(e.value, str):    # a choice) may be
                return ast.Constant("")                                     # translated
            if isinstance(e, ast.IfExp):
                return ast.IfExp(e.test, text(e.body), text(e.orelse))
            return e

        def field(v):
            return ast.dump(ast.FormattedValue(text(v.value), v.conversion, v.format_spec))
        return ("f", Counter(field(v) for v in node.values if isinstance(v, ast.FormattedValue)))
    return None


def _headers(src: str) -> list[tuple[str, int]]:
    """(text, width) of each table header held in an f-string's field ({'overshoot %':>12s})."""
    node = _parse_literal(src)
    out = []
    for j in ast.walk(node) if node is not None else ():
        if isinstance(j, ast.FormattedValue) and isinstance(j.value, ast.Constant) \
                and isinstance(j.value.value, str) and isinstance(j.format_spec, ast.JoinedStr):
            spec = "".join(v.value for v in j.format_spec.values if isinstance(v, ast.Constant))
            m = re.fullmatch(r"[<>^]?(\d+)s?", spec)
            if m:
                out.append((j.value.value, int(m.group(1))))
    return out


def entry_problems(kind: str, msgid: str, msgstr: str) -> list[str]:
    """What a translation lost of its English: placeholders, the expressions of an
    f-string, the formulas and numbers of a paragraph."""
    if kind == "message":
        if _fields(msgid) != _fields(msgstr):
            return [_("placeholders {a} became {b}").format(
                a=sorted(_fields(msgid)), b=sorted(_fields(msgstr)))]
        return []
    if kind == "code":
        a, b = _literal_fields(msgid), _literal_fields(msgstr)
        if b is None:
            return [_("the translation is not a string literal")]
        if a != b:
            return [_("the translation's formatted values differ from the English")]
        return [_("the header {text!r} is wider than its column ({width})").format(
                    text=t, width=w) for t, w in _headers(msgstr) if len(t) > w]
    out = []
    def formulas(text):
        return Counter(" ".join(m.split()) for m in _MATH.findall(text))
    if formulas(msgid) != formulas(msgstr):
        out.append(_("the formulas ($...$) differ from the English"))
    if not _FENCE.match(msgid) and _numbers(msgid) != _numbers(msgstr):
        out.append(_("the numbers differ from the English: {a} vs {b}").format(
            a=sorted((_numbers(msgid) - _numbers(msgstr)).elements()),
            b=sorted((_numbers(msgstr) - _numbers(msgid)).elements())))
    for line in msgid.splitlines():
        if _MARKER.match(line) and line not in msgstr.splitlines():
            out.append(_("the nbgrader marker {line!r} is missing").format(line=line))
    return out


GLOSSARY = PROJECT_ROOT / "docs" / "glossario.md"


def _plural_pattern(term: str) -> str:
    """A regex for a Portuguese term in the singular or the plural (each word)."""
    words = []
    for w in term.split():
        e = re.escape(w)
        if len(w) <= 3:
            words.append(e)
        elif w.endswith("ção"):
            words.append(re.escape(w[:-2]) + "(?:ão|ões)")
        elif w.endswith("l"):
            words.append(re.escape(w[:-1]) + "(?:l|is)")
        elif w.endswith(("r", "z", "s")):
            words.append(e + "(?:es)?")
        else:
            words.append(e + "s?")
    return r"\b" + r"[\s-]+".join(words) + r"\b"


@lru_cache(maxsize=None)
def glossary(path: Path = GLOSSARY) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """(English term, its Portuguese forms) for every row of the glossary."""
    rows = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0] not in ("English", "---") and not set(cells[0]) <= {"-"}:
            rows.append((cells[0], tuple(a.strip() for a in cells[1].split(" / "))))
    return tuple(rows)


def _prose(text: str) -> str:
    """A text without its code: inline code, formulas and (f-string) fields left out."""
    text = re.sub(r"`[^`]*`", " ", text)
    return _PLACEHOLDER.sub(" ", _MATH.sub(" ", text))


def glossary_problems(msgid: str, msgstr: str) -> list[str]:
    """Glossary terms the English uses whose Portuguese the translation lacks."""
    src, out = _prose(msgid), []
    dst = _prose(msgstr)
    for en, pts in glossary():
        if re.search(r"(?<![\w-])" + re.escape(en) + r"(?:s|es)?(?![\w-])", src, re.I) and not any(
                re.search(_plural_pattern(pt), dst, re.I) for pt in pts):
            out.append(_("the glossary's {pt!r} for {en!r} is missing").format(pt=pts[0], en=en))
    return out


def _shown(path: Path) -> str:
    """A path as the user knows it: relative to the project when inside it."""
    try:
        return str(Path(path).relative_to(PROJECT_ROOT))
    except ValueError:
        return str(path)


def problems(source: Source, lang: str, cat=None) -> list[str]:
    """Every reason the ``lang`` edition of ``source`` cannot be built now, one line each
    (``cat``: the catalog, if it is read already)."""
    cat = read(source.catalog, lang) if cat is None else cat
    have = {(m.context, m.id): m for m in cat if m.id}
    out = []
    for u in source.units():
        m = have.get((u.context, u.text))
        head = f"{_shown(source.catalog)}: {u.where}: {u.text[:60]!r}"
        if m is None:
            out.append(_("{head}: no entry (run: python -m labkit course catalogs {lang})").format(
                head=head, lang=lang))
        elif "fuzzy" in m.flags:
            out.append(_("{head}: fuzzy (the English changed since it was translated)").format(
                head=head))
        elif not m.string:
            out.append(_("{head}: not translated").format(head=head))
        else:
            out += [f"{head}: {p}" for p in entry_problems(u.kind, u.text, m.string)
                    + (glossary_problems(u.text, m.string) if lang == "pt_BR" else [])]
    return sorted(set(out), key=out.index)


def translations(source: Source, lang: str, cat=None) -> dict[tuple, str]:
    """(context, English) -> translation, for the complete entries of a catalog."""
    cat = read(source.catalog, lang) if cat is None else cat
    return {(m.context, m.id): m.string for m in cat
            if m.id and m.string and "fuzzy" not in m.flags}
