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
from labkit.i18n import _

#: the modules (and their submodules) a solution cell may import
ALLOWED_IMPORTS = frozenset({"numpy", "scipy", "control", "matplotlib", "math", "cmath",
                             "statistics", "fractions", "itertools", "collections", "re",
                             "json", "labkit"})
#: builtins that reach into the interpreter, other names' namespaces or files
FORBIDDEN_CALLS = frozenset({"setattr", "getattr", "delattr", "exec", "eval", "compile",
                             "__import__", "globals", "locals", "vars", "breakpoint",
                             "get_ipython", "open", "input", "exit", "quit"})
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
    ``imports=False``, imports); a comprehension's own variable does not leak, so it is not
    one of them."""
    own = {id(n) for c in ast.walk(tree) if isinstance(c, ast.comprehension)
           for n in ast.walk(c.target) if isinstance(n, ast.Name)}
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and isinstance(node.ctx, (ast.Store, ast.Del)):
            if id(node) not in own:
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
                    found.append(_("a relative import"))
                elif m.split(".")[0] not in ALLOWED_IMPORTS:
                    found.append(_(
                            "imports {m} (a solution may import only "
                            "{join_sorted_ALLOWED_IMPORTS})").format(
                            m=m, join_sorted_ALLOWED_IMPORTS=', '.join(sorted(ALLOWED_IMPORTS))))
        elif isinstance(node, ast.Call) and isinstance(node.func, ast.Name) \
                and node.func.id in FORBIDDEN_CALLS:
            found.append(_("calls {node_func_id}()").format(node_func_id=node.func.id))
        elif isinstance(node, ast.Name) and node.id.startswith("__") and node.id.endswith("__"):
            found.append(_("uses {node_id}").format(node_id=node.id))
        elif isinstance(node, ast.Attribute) and (
                (node.attr.startswith("__") and node.attr.endswith("__"))
                or node.attr in FORBIDDEN_ATTRS):
            found.append(_("uses the attribute .{node_attr}").format(node_attr=node.attr))
        elif isinstance(node, (ast.Global, ast.Nonlocal)):
            found.append(_(
                    "declares {join_node_names} {type_node___name___lower}").format(
                    join_node_names=' '.join(node.names), type_node___name___lower=type(node).__name__.lower()))
        for target in _targets(node):
            for t in _flatten(target):
                if isinstance(t, ast.Attribute):
                    found.append(_(
                            "sets the attribute {ast_unparse_t}").format(
                            ast_unparse_t=ast.unparse(t)))
                elif isinstance(t, ast.Subscript):
                    root = _root(t)
                    if not (isinstance(root, ast.Name) and root.id in fresh):
                        found.append(_(
                                "writes into {ast_unparse_t}, which this cell did not create").format(
                                ast_unparse_t=ast.unparse(t)))
        if isinstance(node, ast.Assign):
            fresh.update(n.id for t in node.targets for n in _flatten(t)
                         if isinstance(n, ast.Name))
    # an import from ALLOWED_IMPORTS may rebind a name (the same module, or a real function)
    for name in sorted(_stored(tree, imports=False) & notebook_names):
        found.append(_(
                "rebinds {name}, which the notebook defines (use another name)").format(name=name))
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
        out = [_("cell {i}: {what}").format(i=i, what=what) for i, what in self.tampering]
        out += [f"{gid}: {why}" for gid, why in self.misplaced.items()]
        return out


def _cells(nb_or_path):
    if isinstance(nb_or_path, (str, Path)):
        return json.loads(Path(nb_or_path).read_text(encoding="utf-8"))["cells"]
    return nb_or_path["cells"]


def _used(tree) -> set[str]:
    """Every name and attribute name a piece of code mentions, and the names it imports."""
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            out.add(node.id)
        elif isinstance(node, ast.Attribute):
            out.add(node.attr)
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            for a in node.names:
                out.update(a.name.split("."))
    return out


def method_functions(instructor) -> dict[str, set[str]]:
    """{solution grade_id: the kit's functions a method exercise asks the student to write}:
    the ``labkit.method`` list in the metadata of the instructor's solution cell (e.g.
    ``["leadlag_cancel"]``). The exercise scores zero when its own answer cell, or a cell the
    student added or changed outside the exercises, uses one (another exercise's answer cell
    may: the kit's function is the tool there)."""
    out = {}
    for c in _cells(instructor):
        meta = _meta(c)
        names = ((c.get("metadata") or {}).get("labkit") or {}).get("method")
        if meta.get("solution") and names:
            out[meta["grade_id"]] = set(names)
    return out


def method_findings(src: str, forbidden: set[str]) -> list[str]:
    """The kit's own functions of a method exercise that ``src`` uses."""
    tree = _parse(src)
    if tree is None:
        return []
    return [_(
            "uses {name}, the kit's own version of what this exercise asks you to write").format(
            name=name)
            for name in sorted(_used(tree) & forbidden)]


def notebook_names(instructor) -> set[str]:
    """The names a student's cell must not rebind: those the graded cells read, and, through
    the instructor's own cells that compute them, every name those read in turn (``cap`` is
    read by a check and computed from ``dev``: both). A loop variable ``k`` that no check
    depends on is the student's to reuse."""
    defined, answers, reads = {}, set(), set()
    for c in _cells(instructor):
        if c.get("cell_type") != "code":
            continue
        meta, src = _meta(c), _source(c)
        if meta.get("solution"):
            answers |= answer_names(src)      # every name an answer cell computes
            continue
        tree = _parse(src)
        if tree is None:
            continue
        if meta.get("grade"):
            reads |= _loaded(src)
        for stmt in tree.body:                # statement by statement: what it binds
            loads = {n.id for n in ast.walk(stmt) if isinstance(n, ast.Name)
                     and isinstance(n.ctx, ast.Load)}
            for n in _stored(stmt):
                defined.setdefault(n, set()).update(loads)
    need, frontier = set(), [n for n in reads if n in defined]
    while frontier:
        n = frontier.pop()
        if n in need:
            continue
        need.add(n)
        frontier += [m for m in defined.get(n, ()) if m in defined and m not in need]
    return {n for n in need - answers if not n.startswith("_")}


def _parameters(instructor) -> tuple[set, set]:
    """(ids, names) of the instructor's ``parameters`` cell (papermill's tag)."""
    ids, names = set(), set()
    for c in _cells(instructor):
        if "parameters" in ((c.get("metadata") or {}).get("tags") or []):
            ids.add(c.get("id"))
            tree = _parse(_source(c))
            if tree is not None:
                names |= _stored(tree)
    return ids, names


def _literal_parameters(src: str, names: set) -> bool:
    """A parameters cell a student edited as the chapter invites: only ``name = literal``
    for the chapter's own parameters (``board = "BOARD.json"``, a target)."""
    tree = _parse(src)
    if tree is None:
        return False
    for stmt in tree.body:
        if not (isinstance(stmt, ast.Assign) and all(isinstance(t, ast.Name) and t.id in names
                                                     for t in stmt.targets)):
            return False
        try:
            ast.literal_eval(stmt.value)
        except ValueError:
            return False
    return True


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
    methods = method_functions(instructor)
    defined = notebook_names(instructor)
    param_ids, param_names = _parameters(instructor)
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
        if cell.get("id") in param_ids and _literal_parameters(src, param_names):
            continue
        result.tampering += [(i, f) for f in cell_findings(src, defined)]
        for sol, forbidden in methods.items():
            if meta.get("solution") and gid != sol:
                continue          # another exercise may use it (4.4 simulates with the kit)
            for finding in method_findings(src, forbidden):
                result.misplaced.setdefault(sol, _(
                        "cell {i} {finding}").format(i=i, finding=finding))
        tree = _parse(src)
        bound = _stored(tree) if tree is not None else set()
        if meta.get("solution") and gid in answers:
            seen_solution.add(gid)
            for missing in sorted(answers[gid] - bound):
                result.misplaced.setdefault(gid, _(
                        "{missing} is not computed in its answer cell").format(missing=missing))
        for ans_gid, names in answers.items():
            for n in names & bound:
                where.setdefault((ans_gid, n), []).append((i, gid))
    for (ans_gid, n), cells in sorted(where.items()):
        for i, gid in cells:
            if gid != ans_gid:
                result.misplaced.setdefault(ans_gid, _(
                        "{n} is set in cell {i}, outside its answer cell").format(n=n, i=i))
    for gid in sorted(set(answers) - seen_solution):
        result.misplaced.setdefault(gid, _("its answer cell is missing from the submission"))
    return result


def graded_for(solution_id: str) -> str:
    """The graded cell's grade_id for a solution cell's (``ch0_lsb_sol`` -> ``ch0_lsb``)."""
    return solution_id[: -len(SOLUTION_SUFFIX)] if solution_id.endswith(SOLUTION_SUFFIX) \
        else solution_id
