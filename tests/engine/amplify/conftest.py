# SPDX-License-Identifier: GPL-3.0-or-later
"""A small library of three generated materials for the amplify tests."""

from __future__ import annotations

from pathlib import Path

import pytest


def _save_library(root: Path, resolution: int = 64) -> Path:
    from matmorpher.matmorpher_addon.io import procedural
    from matmorpher.matmorpher_addon.cli.commands.demo import save_demo_material

    save_demo_material(root / "tiles", procedural.hex_tiles(resolution, seed=1))
    save_demo_material(root / "wood" / "planks", procedural.wood_planks(resolution, seed=2))
    save_demo_material(root / "road", procedural.road_markings(resolution, seed=3))
    return root


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    return _save_library(tmp_path_factory.mktemp("amplify_library"))


@pytest.fixture(scope="session")
def save_library():
    """``save_library(root, resolution=64)``: the three materials saved under ``root``; returns ``root``."""
    return _save_library
