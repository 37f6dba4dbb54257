# SPDX-License-Identifier: GPL-3.0-or-later
"""Shared fixtures: the real CC0 material sets and small helpers."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]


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
