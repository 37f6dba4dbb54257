# SPDX-License-Identifier: GPL-3.0-or-later
"""Material loading (``io.materials``; docs/design/formulas.md, docs/design/product.md): real sets, normal
conventions, defaults, bad inputs, pairs on one grid."""

from __future__ import annotations

import re
import shutil
import warnings
from pathlib import Path

import numpy as np
import pytest

from matmorpher.matmorpher_addon import MatMorpherError
from matmorpher.matmorpher_addon.io.images import read_image, write_image
from matmorpher.matmorpher_addon.io.materials import load_material, load_pair


# ----------------------------------------------------------------------------- real sets

SOURCES_CONVENTION = {
    "paving_stones_130": "opengl", "facade_005": "opengl", "metal_plates_006": "opengl",
    "mossy_bricks_075b": "opengl", "wood_floor_040": "directx", "chainmail_004": "directx",
}


def _snapshot(folder: Path) -> dict[str, tuple[int, float]]:
    return {p.name: (p.stat().st_size, p.stat().st_mtime) for p in folder.iterdir()}


@pytest.mark.parametrize("name", sorted(SOURCES_CONVENTION))
def test_every_shared_set_loads_with_the_documented_convention(shared_set, name):
    folder = shared_set(name)
    before = _snapshot(folder)
    m = load_material(folder)
    m.validate()
    assert m.info.normal_convention == SOURCES_CONVENTION[name]
    assert m.info.normal_convention_detected
    assert np.allclose(np.linalg.norm(m.normal, axis=2), 1.0, atol=1e-4)
    assert 0.0 <= m.albedo.min() and m.albedo.max() <= 1.0
    assert _snapshot(folder) == before, "loading must never touch the source files"


def test_non_square_set_keeps_aspect_and_16_bit_height(shared_set):
    m = load_material(shared_set("mossy_bricks_075b"))
    assert m.resolution == (1024, 512)
    assert m.info.bit_depth["height"] == "uint16"
    assert len(np.unique(m.height)) > 256


def _flip_green(src: Path, dst: Path) -> None:
    pixels, _ = read_image(src)
    pixels = pixels.copy()
    pixels[:, :, 1] = 1.0 - pixels[:, :, 1]
    write_image(dst, pixels, "png8")


@pytest.mark.parametrize("name,expected", [("paving_stones_130", "directx"), ("wood_floor_040", "opengl")])
def test_green_flipped_copy_is_detected_as_the_other_convention(shared_set, tmp_path, name, expected):
    src = shared_set(name)
    folder = tmp_path / "neutral"
    folder.mkdir()
    shutil.copy(src / "height.jpg", folder / "height.jpg")
    _flip_green(src / "normal.jpg", folder / "nrm.png")  # neutral name: no GL/DX hint
    m = load_material(folder)
    assert m.info.normal_convention == expected
    # After the flip back on load, the in-memory normals equal the original set's (OpenGL).
    ref = load_material(src)
    assert np.mean(np.abs(m.normal[..., 1] - ref.normal[..., 1])) < 0.02


def test_convention_without_height_map_uses_integrability(shared_set, tmp_path):
    src = shared_set("metal_plates_006")
    for name, expected in (("gl", "opengl"), ("dx", "directx")):
        folder = tmp_path / name
        folder.mkdir()
        if name == "gl":
            shutil.copy(src / "normal.jpg", folder / "normal.jpg")
        else:
            _flip_green(src / "normal.jpg", folder / "normal.png")
        m = load_material(folder)
        assert m.info.normal_convention == expected
        assert any("integrated" in d for d in m.info.defaults_applied)


def test_forced_convention_flag(shared_set):
    m = load_material(shared_set("paving_stones_130"), normal_convention="directx")
    ref = load_material(shared_set("paving_stones_130"))
    assert m.info.normal_convention == "directx"
    assert np.allclose(m.normal[..., 1], -ref.normal[..., 1], atol=1e-6)


# ----------------------------------------------------------------------------- synthetic

def test_missing_maps_get_defaults_and_normals_from_height(tmp_path, write_set):
    m = load_material(write_set(tmp_path / "m"))
    assert np.all(m.metallic == 0)
    assert any("metallic" in d for d in m.info.defaults_applied)
    assert any("normal: missing, derived" in d for d in m.info.defaults_applied)
    assert m.normal[..., 2].min() < 0.999  # relief from the height


def test_gloss_map_is_inverted(tmp_path, write_set):
    folder = write_set(tmp_path / "g", **{"roughness.png": None})
    g = np.linspace(0, 1, 48, dtype=np.float32)[None, :].repeat(32, 0)
    write_image(folder / "wall_gloss.png", g, "png8")
    m = load_material(folder)
    assert np.allclose(m.roughness, 1 - np.round(g * 255) / 255, atol=1e-6)


def test_explicit_map_paths(tmp_path, write_set):
    folder = write_set(tmp_path / "x")
    m = load_material({"albedo": folder / "albedo.png", "height": folder / "height.png"})
    assert m.info.maps.keys() == {"albedo", "height"}
    with pytest.raises(MatMorpherError, match="bogus"):
        load_material({"bogus": folder / "albedo.png"})
    with pytest.raises(MatMorpherError, match="not found"):
        load_material({"albedo": folder / "nope.png"})


def test_two_channel_normal_is_reconstructed(tmp_path, write_set):
    folder = write_set(tmp_path / "n")
    n = np.zeros((32, 48, 2), np.float32)
    n[..., 0] = 0.5 + 0.3 * np.sin(np.arange(48) / 5)[None, :]
    n[..., 1] = 0.5
    write_image(folder / "normal.exr", n, "exr")
    m = load_material(folder)
    assert np.allclose(np.linalg.norm(m.normal, axis=2), 1, atol=1e-3)
    assert any("two-channel" in d for d in m.info.defaults_applied)
    expected_z = np.sqrt(1 - (2 * n[..., 0] - 1) ** 2)
    assert np.allclose(m.normal[..., 2], expected_z, atol=2e-3)


def test_zero_length_normals_are_fixed(tmp_path, write_set):
    folder = write_set(tmp_path / "z")
    n = np.full((32, 48, 3), 0.5, np.float32)
    n[..., 2] = 1.0
    n[5:10, 5:10] = 0.5  # encodes (0, 0, 0)
    write_image(folder / "normal.png", n, "png8")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = load_material(folder)
    assert np.all(np.isfinite(m.normal))
    assert np.allclose(m.normal[5:10, 5:10], [0, 0, 1], atol=1e-2)


def test_mismatched_sizes_in_one_set_are_resampled_with_a_warning(tmp_path, write_set):
    folder = write_set(tmp_path / "s")
    write_image(folder / "roughness.png", np.full((16, 24), 0.25, np.float32), "png8")
    with pytest.warns(UserWarning, match="roughness.png: 24x16 differs"):
        m = load_material(folder)
    assert m.roughness.shape == (32, 48)
    assert np.allclose(m.roughness, 64 / 255, atol=1e-3)


def test_pair_with_different_aspect_goes_to_one_grid(tmp_path, write_set):
    a = load_material(write_set(tmp_path / "a", 32, 64))
    b = load_material(write_set(tmp_path / "b", 48, 48))
    with pytest.warns(UserWarning, match="tiled 2x vertically"):  # 2:1 beside 1:1: tiled, not stretched
        ra, rb = load_pair(a, b)
    assert ra.resolution == rb.resolution == (64, 64)
    with pytest.warns(UserWarning, match="tiled"):
        ra, rb = load_pair(a, b, resolution=32)
    assert ra.resolution == rb.resolution == (32, 32)
    assert a.resolution == (64, 32), "the source record is not modified"


def test_nan_in_exr_is_replaced_with_a_warning(tmp_path, write_set, bumps):
    folder = write_set(tmp_path / "nan", **{"height.png": None})
    h = bumps(32, 48)
    h[3, 4] = np.nan
    h[7, 8] = np.inf
    write_image(folder / "height.exr", h, "exr")
    with pytest.warns(UserWarning, match="height.exr: 2 NaN/Inf values replaced"):
        m = load_material(folder)
    assert np.all(np.isfinite(m.height))


# ----------------------------------------------------------------------------- bad inputs

def test_truncated_png_error_and_nothing_written(tmp_path, write_set):
    folder = write_set(tmp_path / "t")
    data = (folder / "albedo.png").read_bytes()
    (folder / "albedo.png").write_bytes(data[: len(data) // 2])
    before = _snapshot(folder)
    with pytest.raises(MatMorpherError, match="albedo.png"):
        load_material(folder)
    assert _snapshot(folder) == before


def test_unreadable_exr_error(tmp_path, write_set):
    folder = write_set(tmp_path / "e", **{"height.png": None})
    (folder / "height.exr").write_bytes(b"v/1\x01not really an exr file" * 10)
    with pytest.raises(MatMorpherError, match="height.exr"):
        load_material(folder)


def test_one_channel_normal_map_error(tmp_path, write_set):
    folder = write_set(tmp_path / "o")
    write_image(folder / "normal.png", np.full((32, 48), 0.5, np.float32), "png8")
    with pytest.raises(MatMorpherError, match="normal.png: a one-channel image cannot be a normal map"):
        load_material(folder)


# ----------------------------------------------------------------------------- pairs

def _random_material(w, h, seed):
    from matmorpher.matmorpher_addon.material import Material, MaterialInfo

    rng = np.random.default_rng(seed)
    n = rng.normal(size=(h, w, 3)).astype(np.float32)
    n[..., 2] = np.abs(n[..., 2]) + 1
    n /= np.linalg.norm(n, axis=2, keepdims=True)
    return Material(albedo=rng.random((h, w, 3), dtype=np.float32), normal=n,
                    roughness=rng.random((h, w), dtype=np.float32), metallic=rng.random((h, w), dtype=np.float32),
                    height=rng.random((h, w), dtype=np.float32), info=MaterialInfo(name=f"m{seed}"))


def test_a_wide_tileable_material_is_tiled_not_stretched():
    """2:1 beside 1:1: the wide one is tiled 2x vertically, texels keep their shape."""
    from matmorpher.matmorpher_addon import notices

    wide, square = _random_material(64, 32, 1), _random_material(32, 32, 2)
    said = notices.Collector()
    with notices.collect(said):
        a, b = load_pair(wide, square)
    assert a.resolution == b.resolution == (64, 64)
    np.testing.assert_array_equal(a.albedo[:32], wide.albedo)
    np.testing.assert_array_equal(a.albedo[32:], wide.albedo)  # a tile, not a stretch
    assert "material A (64x32)" in said.messages[0] and "tiled 2x" in said.messages[0]
    assert not any("different aspects" in m for m in said.messages)
    with notices.collect(said):  # B the wide one, with a resolution: tiled too, and said too
        b2, a2 = load_pair(square, wide, resolution=32)
    assert a2.resolution == b2.resolution == (32, 32) and "material B" in said.messages[-1]


def test_other_aspects_are_resampled_with_a_notice_in_every_case():
    from matmorpher.matmorpher_addon import notices

    for resolution in (None, 40):
        said = notices.Collector()
        with notices.collect(said):
            a, b = load_pair(_random_material(48, 32, 1), _random_material(32, 32, 2), resolution=resolution)
        assert a.resolution == b.resolution
        assert len(said.messages) == 1 and "different aspects" in said.messages[0], said.messages
        assert re.search(r"B's 1\.(50|48)x horizontally", said.messages[0]), said.messages[0]
    said = notices.Collector()
    with notices.collect(said):  # same aspect, other size, resolution given: nothing to say
        load_pair(_random_material(64, 32, 1), _random_material(32, 16, 2), resolution=32)
    assert said.messages == []
