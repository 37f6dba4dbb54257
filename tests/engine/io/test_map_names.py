# SPDX-License-Identifier: GPL-3.0-or-later
"""Which file is which map: names of plain, ambientCG and Poly Haven sets; folders without maps (``io.map_names``)."""

from __future__ import annotations

import pytest

from matmorpher.matmorpher_addon import MatMorpherError
from matmorpher.matmorpher_addon.io.map_names import classify_map_file
from matmorpher.matmorpher_addon.io.materials import load_material


@pytest.mark.parametrize("filename,kind,hint", [
    ("PavingStones130_1K_Color.jpg", "albedo", None),
    ("PavingStones130_1K_NormalGL.jpg", "normal", "opengl"),
    ("PavingStones130_1K_NormalDX.png", "normal", "directx"),
    ("WoodFloor040_1K_Normal.jpg", "normal", None),
    ("Metal032_2K_Metalness.png", "metallic", None),
    ("Bricks_Displacement.tif", "height", None),
    ("brick_wall_diff_1k.png", "albedo", None),
    ("metal_plate_diff_1k.png", "albedo", None),
    ("brick_wall_nor_gl_1k.exr", "normal", "opengl"),
    ("brick_wall_nor_dx_1k.exr", "normal", "directx"),
    ("brick_wall_rough_1k.png", "roughness", None),
    ("brick_wall_metal_1k.png", "metallic", None),
    ("brick_wall_disp_4k.png", "height", None),
    ("BaseColor.TGA", "albedo", None),
    ("wall_Glossiness.png", "gloss", None),
    ("preview.png", None, None),
    ("albedo.txt", None, None),
])
def test_map_names(filename, kind, hint):
    assert classify_map_file(filename) == (kind, hint)


def test_missing_folder_error(tmp_path):
    with pytest.raises(MatMorpherError, match="material folder not found"):
        load_material(tmp_path / "nowhere")


def test_folder_without_maps_error(tmp_path):
    (tmp_path / "readme.txt").write_text("hello")
    (tmp_path / "photo.png").write_bytes(b"")
    with pytest.raises(MatMorpherError, match="no recognisable map") as info:
        load_material(tmp_path)
    # the hint is what a command-line or sidebar user can do: rename the files (neither can
    # pass per-map paths, which the message used to suggest)
    assert "albedo.png" in str(info.value) and "_NormalGL" in str(info.value)
    assert "explicit" not in str(info.value)
