"""No import cycles inside ``core/`` (issue 15), counting imports inside functions too.

The graph: every ``import`` / ``from ... import`` anywhere in a module of ``core`` (module level or
inside a function) that names another module of ``core`` (``from .io import load_volume`` names
``core.volume.io``; ``from . import cli_render`` names ``core.volume.cli_render``). A package's
``__init__`` running before its submodules is not an edge. Cycles are the strongly connected
components of more than one module.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

#: Cycles known and owned elsewhere (issue 15 names them); remove an entry when it is fixed --
#: the test fails on a listed cycle that no longer exists, so the list cannot go stale.
KNOWN = {frozenset({"core.render.cli", "core.render.hapt"})}


def _modules() -> dict:
    mods = {}
    for p in (ROOT / "core").rglob("*.py"):
        parts = list(p.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mods[".".join(parts)] = p
    return mods


def import_graph() -> dict:
    mods = _modules()
    graph = {m: set() for m in mods}
    for mod, path in mods.items():
        package = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = package[:len(package) - node.level + 1] if node.level else []
                target = ".".join(base + (node.module.split(".") if node.module else []))
                targets = [f"{target}.{a.name}" if f"{target}.{a.name}" in mods else target for a in node.names]
            graph[mod].update(t for t in targets if t in mods and t != mod)
    return graph


def cycles(graph) -> list:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]
    for start in graph:
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = counter[0]
        counter[0] += 1
        stack.append(start)
        on.add(start)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = set()
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.add(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    out.append(frozenset(comp))
    return out


def test_detector_finds_a_planted_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(g) == [frozenset({"a", "b", "c"})]


def test_function_level_imports_are_edges():
    g = import_graph()
    assert "core.volume.io.off" in g["core.volume.io"]  # load_volume imports its readers inside
    assert "core.volume.cli_render" in g["core.volume.__main__"]  # build_parser imports it inside


def test_no_import_cycles_in_core():
    found = set(cycles(import_graph()))
    new = found - KNOWN
    assert not new, f"import cycles in core/: {[sorted(c) for c in new]}"
    gone = KNOWN - found
    assert not gone, f"fixed, remove from KNOWN: {[sorted(c) for c in gone]}"
    assert not any(m.startswith("core.volume") for c in found for m in c)
