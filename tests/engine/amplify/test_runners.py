# SPDX-License-Identifier: GPL-3.0-or-later
"""Where ``matmorpher amplify`` runs its tasks (``amplify.runners``): the only module that imports Dask."""

from __future__ import annotations

from pathlib import Path


def test_only_the_runner_imports_dask():
    """The engine stays free of Dask: only ``amplify/runners.py`` imports it, inside its functions."""
    import ast

    root = Path(__file__).resolve().parents[3] / "matmorpher_addon"
    users = []
    for path in sorted(root.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n.split(".")[0] in ("dask", "distributed") for n in names):
                users.append(path.relative_to(root).as_posix())
                assert node not in tree.body, f"{path.name} imports Dask at module level"
    assert set(users) == {"amplify/runners.py"}
