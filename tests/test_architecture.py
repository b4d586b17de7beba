"""The package's shape: no import cycles (top-level or inside functions), data flows one way."""

from __future__ import annotations

import ast
from pathlib import Path

import labkit

PKG = Path(labkit.__file__).resolve().parent


def _module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in PKG.rglob("*.py")}
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for mod, path in modules.items():
        is_pkg = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = mod.split(".") if is_pkg else mod.split(".")[:-1]
                    anchor = anchor[: len(anchor) - node.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            for t in targets:
                if t in modules and t != mod:
                    graph[mod].add(t)
    return graph


def _cycles(graph):
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    # package __init__ files that only re-export their own submodules are not cycles
    graph = _graph()
    for mod in graph:
        graph[mod] = {t for t in graph[mod] if not (t.startswith(mod + ".") or mod.startswith(t + "."))}
    assert _cycles(graph) == []


def test_layers_do_not_reach_up():
    """Lower layers never import the ones built on them (capture -> ... -> ui/commands)."""
    graph = _graph()
    upper = ("labkit.ui", "labkit.commands", "labkit.cli", "labkit.benchmarks")
    lower = ("labkit.io", "labkit.boards", "labkit.metrics", "labkit.specs", "labkit.identify",
             "labkit.design", "labkit.virtual", "labkit.controllers", "labkit.protocol")
    bad = [(m, t) for m, ts in graph.items() if m.startswith(lower)
           for t in ts if t.startswith(upper)]
    assert bad == []


# -- one loop, one ZOH, one quantiser, one PID factory, one name for the period -----------
#: modules that must import at module top (design/__init__.py is a deliberate lazy facade)
TOP_IMPORTS = ("labkit.loop", "labkit.controllers", "labkit.boards", "labkit.specs",
               "labkit.design.pid", "labkit.design.leadlag", "labkit.design.rst",
               "labkit.design.statefeedback", "labkit.design.rmrac", "labkit.virtual",
               "labkit.ui", "labkit.benchmarks.placement", "labkit.benchmarks.rst",
               "labkit.benchmarks.ch1", "labkit.benchmarks.pid_motor")


def _sources():
    for p in PKG.rglob("*.py"):
        yield _module_name(p), p, ast.parse(p.read_text(encoding="utf-8"))


def test_imports_at_module_top():
    late = []
    for mod, path, tree in _sources():
        if not (mod in TOP_IMPORTS or mod.startswith(tuple(t + "." for t in TOP_IMPORTS))):
            continue
        for fn in ast.walk(tree):
            if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
                late += [f"{mod}:{n.lineno}" for n in ast.walk(fn)
                         if isinstance(n, (ast.Import, ast.ImportFrom))]
    assert late == []


def test_one_zoh_one_quantiser_one_pid_factory():
    """ZOH only through labkit.virtual.lti.zoh (python-control/scipy); the converters of the
    loop only through labkit.boards.BoardSpec; no second PID factory (discrepancy/ is
    chapter 7's; the scope's 8-bit waveform format in io/ is not a loop converter)."""
    loop_side = ("labkit.loop", "labkit.controllers", "labkit.design", "labkit.virtual",
                 "labkit.ui", "labkit.export", "labkit.device")
    bad = []
    for mod, path, tree in _sources():
        if mod.startswith("labkit.discrepancy"):
            continue
        for n in ast.walk(tree):
            if isinstance(n, ast.Name) and n.id == "expm" or \
                    isinstance(n, ast.Attribute) and n.attr == "expm":
                bad.append(f"{mod}: expm")
            if isinstance(n, ast.ImportFrom) and any(a.name == "expm" for a in n.names):
                bad.append(f"{mod}: imports expm")
            if isinstance(n, ast.FunctionDef) and n.name.startswith("quantiz") and \
                    mod.startswith(loop_side):
                bad.append(f"{mod}: def {n.name}")
            if isinstance(n, ast.FunctionDef) and n.name == "from_gains":
                bad.append(f"{mod}: def from_gains")
    assert bad == []


def test_period_is_called_Ts():
    """Public functions of the controller, design and loop modules name the sample period
    ``Ts``; ``h`` survives only as a keyword-only alias of simulate_pid (notebooks)."""
    import inspect

    import labkit.controllers
    import labkit.design.leadlag
    import labkit.design.pid
    import labkit.design.rmrac
    import labkit.design.rst
    import labkit.design.statefeedback
    import labkit.loop

    allowed = {("simulate_pid", "h")}
    bad = []
    for m in (labkit.controllers, labkit.loop, labkit.design.pid, labkit.design.leadlag,
              labkit.design.rst, labkit.design.statefeedback, labkit.design.rmrac):
        for name, obj in vars(m).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != m.__name__:
                continue
            funcs = [obj] if inspect.isfunction(obj) else [
                f for k, f in vars(obj).items() if inspect.isfunction(f) and not k.startswith("_")
            ] + [f.__func__ for f in vars(obj).values() if isinstance(f, classmethod)] \
                if inspect.isclass(obj) else []
            for f in funcs:
                for p in inspect.signature(f).parameters:
                    if p == "h" and (f.__name__, p) not in allowed:
                        bad.append(f"{m.__name__}.{f.__qualname__}({p})")
    assert bad == []
