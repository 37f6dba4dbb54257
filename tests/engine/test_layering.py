# SPDX-License-Identifier: GPL-3.0-or-later
"""The import graph of the project's modules: no cycle, and the engine imports nothing of Blender.

Read from the source (``ast``), so imports inside functions count too: a cycle hidden
behind a function-level import still ties the modules together.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("matmorpher_addon", "operators", "node_groups", "shaders")


def module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def import_graph(root: Path) -> dict[str, set[str]]:
    """Module -> the project modules it imports (anywhere in its body), named from ``root``.

    ``from pkg import name`` is an edge to ``pkg.name`` when that is a module, else to
    ``pkg``. A module's parent packages are not edges: Python runs them first, but an
    ``__init__`` that re-exports its submodules would otherwise close a loop with each.
    """
    files = [p for pkg in PACKAGES for p in (root / pkg).rglob("*.py")]
    modules = {module_name(p, root): p for p in files}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        edges: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [a.name.removeprefix("matmorpher.") for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[:len(package.split(".")) - (node.level - 1)] if package else []
                    mod = ".".join(base + ([node.module] if node.module else []))
                else:
                    mod = (node.module or "").removeprefix("matmorpher.")
                targets = [f"{mod}.{a.name}" if f"{mod}.{a.name}" in modules else mod for a in node.names]
            else:
                continue
            edges.update(t for t in targets if t in modules and t != name)
        graph[name] = edges
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_cycle_finder_finds_a_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_relative_imports_resolve(tmp_path):
    pkg = tmp_path / "operators"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from . import one\n")
    (pkg / "one.py").write_text("def f():\n    from .two import g\n")
    (pkg / "two.py").write_text("from ..operators import one\nfrom matmorpher.operators.one import f\n"
                                "import matmorpher.operators\n")
    graph = import_graph(tmp_path)
    assert graph["operators"] == {"operators.one"}
    assert graph["operators.one"] == {"operators.two"}
    assert graph["operators.two"] == {"operators", "operators.one"}
    assert cycles(graph) == [["operators", "operators.one", "operators.two"]]


def test_no_import_cycle_among_the_project_modules():
    graph = import_graph(ROOT)
    assert len(graph) > 50 and graph["operators.create_preview"], "the graph missed the modules"
    assert cycles(graph) == []


#: Which engine packages each may import (docs/design/product.md, "Layout and imports"): along the
#: pipeline, never back. "shared" is the engine's top-level modules.
ENGINE_IMPORTS = {
    "shared": set(),
    "io": {"shared"},
    "contours": {"shared"},
    "transport": {"shared", "contours"},
    "morph": {"shared", "io", "transport"},
    "bake": {"shared", "io", "transport", "morph"},
    "amplify": {"shared", "io", "contours", "transport", "morph", "bake"},
    "cli": {"shared", "io", "contours", "transport", "morph", "bake", "amplify"},
}


def engine_package(module: str) -> str | None:
    """The engine package of a module name (``matmorpher_addon.morph.frame`` -> ``morph``), "shared" for
    the engine's top-level modules, None outside the engine."""
    parts = module.split(".")
    if parts[0] != "matmorpher_addon":
        return None
    return parts[1] if len(parts) > 1 and parts[1] in ENGINE_IMPORTS else "shared"


def test_engine_packages_import_along_the_pipeline():
    graph = import_graph(ROOT)
    packages = {engine_package(m) for m in graph} - {None}
    assert packages == set(ENGINE_IMPORTS), packages
    wrong = []
    for module, targets in graph.items():
        source = engine_package(module)
        if source is None or module == "matmorpher_addon.jit_warmup":  # warms one kernel of each stage
            continue
        for target in targets:
            dest = engine_package(target)
            if dest is not None and dest != source and dest not in ENGINE_IMPORTS[source]:
                wrong.append(f"{module} -> {target}")
    assert not wrong, wrong


def test_the_engine_imports_neither_blender_nor_the_blender_layer():
    for path in (ROOT / "matmorpher_addon").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [node.module or ""] if node.level == 0 else [
                    ("." * node.level) + (node.module or "")]
            else:
                continue
            for n in names:
                top = n.removeprefix("matmorpher.").lstrip(".").split(".")[0]
                assert top not in ("bpy", "mathutils", "operators", "node_groups"), (path, n)


def test_every_package_is_listed_for_installation():
    """pyproject's explicit package list names every package folder (a non-editable install would drop
    an unlisted one without a word)."""
    import tomllib

    listed = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"])
    found = {"matmorpher"} | {
        "matmorpher." + ".".join(p.parent.relative_to(ROOT).parts)
        for p in ROOT.rglob("__init__.py")
        if p.parent != ROOT and not ({"tests", "tools", ".venv", "build", "docs"} & set(p.relative_to(ROOT).parts))
        and not any(part.startswith(".") or part.endswith(".egg-info") for part in p.relative_to(ROOT).parts)}
    assert found == listed, (sorted(found - listed), sorted(listed - found))
