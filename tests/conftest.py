# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared fixtures: the real CC0 material sets and small helpers."""

from __future__ import annotations

import importlib.util
import os
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
# test-only helpers (procedural test images with known answers) live outside the shipped tree
sys.path.insert(0, str(REPO_ROOT / "tests" / "support"))


def shared_materials_root() -> Path | None:
    """``$MATMORPHER_MATERIALS`` or ``../shared/materials`` beside the checkout, if present."""
    env = os.environ.get("MATMORPHER_MATERIALS")
    candidates = [Path(env)] if env else []
    candidates.append(REPO_ROOT.parent / "shared" / "materials")
    for c in candidates:
        if c.is_dir() and any(p.is_dir() for p in c.iterdir()):
            return c
    return None


SHARED_SETS = (
    "paving_stones_130", "facade_005", "metal_plates_006",
    "mossy_bricks_075b", "wood_floor_040", "chainmail_004",
)


@pytest.fixture(scope="session")
def load_script():
    """``load_script("tools/build_extension.py")``: a script of the repository (a tool or a benchmark,
    not a package module) imported as a module, once per session."""
    loaded: dict[Path, object] = {}

    def load(relative: str):
        path = REPO_ROOT / relative
        if path not in loaded:
            spec = importlib.util.spec_from_file_location(path.stem, path)
            module = importlib.util.module_from_spec(spec)
            sys.modules.setdefault(path.stem, module)  # dataclasses look their module up
            spec.loader.exec_module(module)
            loaded[path] = module
        return loaded[path]
    return load


@pytest.fixture(scope="session")
def materials_root() -> Path:
    root = shared_materials_root()
    if root is None:
        pytest.skip("shared material sets not found (../shared/materials or $MATMORPHER_MATERIALS)")
    return root


@pytest.fixture(scope="session")
def shared_set(materials_root):
    """Path of one named shared set: ``shared_set("wood_floor_040")``."""
    def get(name: str) -> Path:
        p = materials_root / name
        if not p.is_dir():
            pytest.skip(f"shared material set {name} not found under {materials_root}")
        return p
    return get


@pytest.fixture(scope="session")
def demo_folders(tmp_path_factory):
    """``demo_folders(name, resolution, seed)``: the demo's two generated materials saved as material folders
    ``<tmp>/<name>/tiles`` and ``.../planks`` (what the command line reads); returns that folder."""
    from matmorpher.matmorpher_addon.cli.commands.demo import save_demo_material
    from matmorpher.matmorpher_addon.io.procedural import demo_pair

    def make(name: str, resolution: int, seed: int) -> Path:
        root = tmp_path_factory.mktemp(name)
        a, b = demo_pair(resolution, seed=seed)
        save_demo_material(root / "tiles", a)
        save_demo_material(root / "planks", b)
        return root

    return make
