"""What a submission's own code may do: the check outside the kernel that a solution cell
cannot switch off.

A graded cell's hidden part compares the answer inline, with exact floats and no function a
student can replace (``docs/instructor.md``). What it still trusts is the notebook's state
(``np``, ``dev``, the board) and the modules it calls to recompute the answer. A solution cell
runs in the same kernel, so it could replace them: ``labkit.course.check = ...``,
``np.isclose = ...``, ``builtins.abs = ...``, ``K = 0``, or set an answer in an earlier cell
and leave its own answer cell untouched. This module reads the submitted notebook's code
*statically*, beside the instructor version, before any of it runs, so nothing the student
executes can change its verdict. :func:`audit` returns

- ``tampering``: constructs that reach outside the student's own names (attribute stores,
  imports outside :data:`ALLOWED_IMPORTS`, ``setattr``/``exec``/``eval``/``globals``/...,
  dunder attributes, frames, IPython magics and shell escapes, ``global``, rebinding a name
  the notebook defines). Any of them scores the whole notebook zero.
- ``misplaced``: per exercise, an answer not computed in its own answer cell (missing there,
  or set in another cell). That exercise scores zero.

Cells the grader restores from the instructor version (graded and locked cells) and cells
identical to the instructor's are trusted; every other code cell, the solution cells and any
cell a student added, is read. ``python -m labkit course audit NOTEBOOK`` lets a student see
the findings before handing in (they never contain an answer).
"""

from __future__ import annotations

import ast
import json
from dataclasses import dataclass, field
from pathlib import Path

#: the modules (and their submodules) a solution cell may import
ALLOWED_IMPORTS = frozenset({"numpy", "scipy", "control", "matplotlib", "math", "cmath",
                             "statistics", "fractions", "itertools", "collections", "re",
                             "json", "labkit"})
#: builtins that reach into the interpreter, other names' namespaces or files
FORBIDDEN_CALLS = frozenset({"setattr", "delattr", "exec", "eval", "compile", "__import__",
                             "globals", "locals", "vars", "breakpoint", "get_ipython", "open",
                             "input", "exit", "quit"})
#: attributes that reach frames, tracing or the interpreter
FORBIDDEN_ATTRS = frozenset({"f_locals", "f_globals", "f_back", "f_builtins", "gi_frame",
                             "tb_frame", "cr_frame", "_getframe", "settrace", "setprofile"})

SOLUTION_SUFFIX = "_sol"


def _meta(cell) -> dict:
    return (cell.get("metadata") or {}).get("nbgrader") or {}


def _source(cell) -> str:
    src = cell.get("source", "")
    return "".join(src) if isinstance(src, list) else src


def _python(src: str) -> str:
    """The cell as Python: IPython's magics and ``!`` escapes become ``get_ipython()`` calls,
    which the audit forbids."""
    try:
        from IPython.core.inputtransformer2 import TransformerManager
    except ImportError:  # pragma: no cover - IPython comes with Jupyter
        return src
    return TransformerManager().transform_cell(src)


def _solution_region(src: str) -> str:
    lines, inside, out = src.splitlines(), False, []
    for ln in lines:
        if "### BEGIN SOLUTION" in ln:
            inside = True
        elif "### END SOLUTION" in ln:
            inside = False
        elif inside:
            out.append(ln)
    return "\n".join(out)


def _stored(tree, imports: bool = True) -> set[str]:
    """The plain names a piece of code binds (assignments, loops, defs and, unless
    ``imports=False``, imports)."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and isinstance(node.ctx, (ast.Store, ast.Del)):
            out.add(node.id)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            out.add(node.name)
        elif imports and isinstance(node, (ast.Import, ast.ImportFrom)):
            for a in node.names:
                out.add((a.asname or a.name).split(".")[0])
    return out


def _parse(src: str):
    try:
        return ast.parse(_python(src))
    except SyntaxError:
        return None  # it fails when it runs, and scores nothing: not the audit's business


def _loaded(src: str) -> set[str]:
    tree = _parse(src)
    return {n.id for n in ast.walk(tree) if isinstance(n, ast.Name)
            and isinstance(n.ctx, ast.Load)} if tree is not None else set()


def answer_names(instructor_solution_source: str, graded_source: str | None = None) -> set[str]:
    """The answers an exercise asks for: the public names its instructor solution binds
    between ``### BEGIN SOLUTION`` and ``### END SOLUTION`` that its graded cell reads (all
    of them when ``graded_source`` is not given)."""
    tree = _parse(_solution_region(instructor_solution_source))
    names = {n for n in _stored(tree) if not n.startswith("_")} if tree else set()
    return names & _loaded(graded_source) if graded_source is not None else names


def exercise_answers(instructor) -> dict[str, set[str]]:
    """{solution grade_id: its answer names} of an instructor notebook (the graded cell of
    ``X_sol`` is ``X``)."""
    cells = _cells(instructor)
    graded = {_meta(c).get("grade_id"): _source(c) for c in cells
              if _meta(c).get("grade") and c.get("cell_type") == "code"}
    return {_meta(c)["grade_id"]: answer_names(_source(c),
                                               graded.get(graded_for(_meta(c)["grade_id"])))
            for c in cells if _meta(c).get("solution") and c.get("cell_type") == "code"}


def _root(node):
    while isinstance(node, (ast.Attribute, ast.Subscript, ast.Starred)):
        node = node.value
    return node


def _targets(node):
    if isinstance(node, (ast.Assign,)):
        return node.targets
    if isinstance(node, (ast.AugAssign, ast.AnnAssign)):
        return [node.target]
    if isinstance(node, (ast.For, ast.AsyncFor, ast.comprehension)):
        return [node.target]
    if isinstance(node, ast.withitem):
        return [node.optional_vars] if node.optional_vars is not None else []
    if isinstance(node, ast.Delete):
        return node.targets
    return []


def _flatten(target):
    if isinstance(target, (ast.Tuple, ast.List)):
        for t in target.elts:
            yield from _flatten(t)
    else:
        yield target


def cell_findings(src: str, notebook_names: set[str]) -> list[str]:
    """What in one cell's code reaches outside the student's own names (empty: nothing)."""
    tree = _parse(src)
    if tree is None:
        return []
    found = []
    fresh = set()  # names this cell binds by plain assignment, in order of the source
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            mods = [a.name for a in node.names] if isinstance(node, ast.Import) \
                else [node.module or ""]
            for m in mods:
                if node.__class__ is ast.ImportFrom and node.level:
                    found.append("a relative import")
                elif m.split(".")[0] not in ALLOWED_IMPORTS:
                    found.append(f"imports {m} (a solution may import only "
                                 f"{', '.join(sorted(ALLOWED_IMPORTS))})")
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id in FORBIDDEN_CALLS:
            found.append(f"calls {node.func.id}()")
        elif isinstance(node, ast.Name) and node.id.startswith("__") and node.id.endswith("__"):
            found.append(f"uses {node.id}")
        elif isinstance(node, ast.Attribute) and (
                (node.attr.startswith("__") and node.attr.endswith("__"))
                or node.attr in FORBIDDEN_ATTRS):
            found.append(f"uses the attribute .{node.attr}")
        elif isinstance(node, (ast.Global, ast.Nonlocal)):
            found.append(f"declares {' '.join(node.names)} {type(node).__name__.lower()}")
        for target in _targets(node):
            for t in _flatten(target):
                if isinstance(t, ast.Attribute):
                    found.append(f"sets the attribute {ast.unparse(t)}")
                elif isinstance(t, ast.Subscript):
                    root = _root(t)
                    if not (isinstance(root, ast.Name) and root.id in fresh):
                        found.append(f"writes into {ast.unparse(t)}, which this cell did not "
                                     "create")
        if isinstance(node, ast.Assign):
            fresh.update(n.id for t in node.targets for n in _flatten(t)
                         if isinstance(n, ast.Name))
    # an import from ALLOWED_IMPORTS may rebind a name (the same module, or a real function)
    for name in sorted(_stored(tree, imports=False) & notebook_names):
        found.append(f"rebinds {name}, which the notebook defines (use another name)")
    return list(dict.fromkeys(found))


@dataclass
class Audit:
    """The audit of one submitted notebook against its instructor version."""

    name: str
    #: (cell index, what) for every construct that reaches outside the student's names
    tampering: list = field(default_factory=list)
    #: grade_id -> why that exercise's answer is not its answer cell's
    misplaced: dict = field(default_factory=dict)

    @property
    def clean(self) -> bool:
        return not self.tampering and not self.misplaced

    def lines(self) -> list[str]:
        out = [f"cell {i}: {what}" for i, what in self.tampering]
        out += [f"{gid}: {why}" for gid, why in self.misplaced.items()]
        return out


def _cells(nb_or_path):
    if isinstance(nb_or_path, (str, Path)):
        return json.loads(Path(nb_or_path).read_text(encoding="utf-8"))["cells"]
    return nb_or_path["cells"]


def notebook_names(instructor) -> set[str]:
    """The public names the instructor version's own cells (not its answers) define: the
    state the hidden tests recompute from, which a student's cell must not rebind."""
    inst = _cells(instructor)
    names, answers = set(), set()
    for c in inst:
        if c.get("cell_type") != "code":
            continue
        if _meta(c).get("solution"):
            answers |= answer_names(_source(c))   # every name an answer cell computes
        else:
            tree = _parse(_source(c))
            if tree is not None:
                names |= _stored(tree)
    return {n for n in names - answers if not n.startswith("_")}


def audit(submitted, instructor, name: str = "") -> Audit:
    """Read the code a student wrote in ``submitted`` (a path or a notebook dict) beside the
    ``instructor`` version; see the module's docstring for what is reported."""
    sub, inst = _cells(submitted), _cells(instructor)
    result = Audit(name or (Path(submitted).stem if isinstance(submitted, (str, Path)) else ""))
    trusted_src = {_source(c) for c in inst if c.get("cell_type") == "code"
                   and not _meta(c).get("solution")}
    restored = {_meta(c).get("grade_id") for c in inst
                if _meta(c).get("grade") or _meta(c).get("locked")}
    answers = exercise_answers(instructor)
    defined = notebook_names(instructor)
    where = {}  # answer name -> the cells that bind it
    seen_solution = set()
    for i, cell in enumerate(sub):
        if cell.get("cell_type") != "code":
            continue
        meta, src = _meta(cell), _source(cell)
        gid = meta.get("grade_id")
        if gid in restored and not meta.get("solution"):
            continue
        if not meta.get("solution") and src in trusted_src:
            continue
        result.tampering += [(i, f) for f in cell_findings(src, defined)]
        tree = _parse(src)
        bound = _stored(tree) if tree is not None else set()
        if meta.get("solution") and gid in answers:
            seen_solution.add(gid)
            for missing in sorted(answers[gid] - bound):
                result.misplaced.setdefault(gid, f"{missing} is not computed in its answer "
                                                 "cell")
        for ans_gid, names in answers.items():
            for n in names & bound:
                where.setdefault((ans_gid, n), []).append((i, gid))
    for (ans_gid, n), cells in sorted(where.items()):
        for i, gid in cells:
            if gid != ans_gid:
                result.misplaced.setdefault(ans_gid, f"{n} is set in cell {i}, outside its "
                                                     "answer cell")
    for gid in sorted(set(answers) - seen_solution):
        result.misplaced.setdefault(gid, "its answer cell is missing from the submission")
    return result


def graded_for(solution_id: str) -> str:
    """The graded cell's grade_id for a solution cell's (``ch0_lsb_sol`` -> ``ch0_lsb``)."""
    return solution_id[: -len(SOLUTION_SUFFIX)] if solution_id.endswith(SOLUTION_SUFFIX) \
        else solution_id
