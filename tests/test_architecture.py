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
