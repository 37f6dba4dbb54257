# SPDX-License-Identifier: GPL-3.0-or-later
"""Material loading and saving (docs/design/formulas.md; docs/design/product.md): real sets, conventions, bad inputs."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from matmorpher.matmorpher_addon import MatMorpherError
from matmorpher.matmorpher_addon.cli import main
from matmorpher.matmorpher_addon.io.images import read_image, write_image
from matmorpher.matmorpher_addon.io.materials import classify_map_file, load_material, load_pair, save_map, save_material
from matmorpher.matmorpher_addon.io.normal_maps import integrate_normals_frankot_chellappa

SOURCES_CONVENTION = {
    "paving_stones_130": "opengl", "facade_005": "opengl", "metal_plates_006": "opengl",
    "mossy_bricks_075b": "opengl", "wood_floor_040": "directx", "chainmail_004": "directx",
}


def _snapshot(folder: Path) -> dict[str, tuple[int, float]]:
    return {p.name: (p.stat().st_size, p.stat().st_mtime) for p in folder.iterdir()}


# ----------------------------------------------------------------------------- real sets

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


# ----------------------------------------------------------------------------- names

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


# ----------------------------------------------------------------------------- synthetic

def _bumps(h=96, w=128):
    y, x = np.mgrid[0:h, 0:w]
    return (0.5 + 0.25 * np.sin(2 * np.pi * x / w * 3) * np.cos(2 * np.pi * y / h * 2)
            + 0.1 * np.sin(2 * np.pi * (x / w + 2 * y / h))).astype(np.float32)


def test_normals_to_height_round_trip():
    height = _bumps()
    rows, cols = height.shape
    # Analytic normals of the height field (OpenGL: dh/dv = -dh/d_row), relief 20 texels per unit.
    y, x = np.mgrid[0:rows, 0:cols]
    k = 20.0
    dhdx = 0.25 * 3 * 2 * np.pi / cols * np.cos(2 * np.pi * x / cols * 3) * np.cos(2 * np.pi * y / rows * 2) \
        + 0.1 * 2 * np.pi / cols * np.cos(2 * np.pi * (x / cols + 2 * y / rows))
    dhdr = -0.25 * 2 * 2 * np.pi / rows * np.sin(2 * np.pi * x / cols * 3) * np.sin(2 * np.pi * y / rows * 2) \
        + 0.1 * 4 * np.pi / rows * np.cos(2 * np.pi * (x / cols + 2 * y / rows))
    n = np.stack([-k * dhdx, k * dhdr, np.ones_like(dhdx)], axis=2)
    n = (n / np.linalg.norm(n, axis=2, keepdims=True)).astype(np.float32)
    integrated = integrate_normals_frankot_chellappa(n)
    assert np.corrcoef(integrated.ravel(), height.ravel())[0, 1] >= 0.99
    # And a wrong-convention field does not reproduce it: the test can fail.
    flipped = n.copy()
    flipped[..., 1] *= -1
    assert np.corrcoef(integrate_normals_frankot_chellappa(flipped).ravel(), height.ravel())[0, 1] < 0.9


def _write_set(folder: Path, h=32, w=48, **overrides):
    folder.mkdir(parents=True, exist_ok=True)
    height = _bumps(h, w)
    maps = {"albedo.png": np.dstack([height, 0.5 * height, 1 - height]), "height.png": height,
            "roughness.png": 1 - height}
    maps.update(overrides)
    for name, arr in maps.items():
        if arr is not None:
            write_image(folder / name, arr, "png16" if name.startswith("height") else "png8")
    return folder


def test_missing_maps_get_defaults_and_normals_from_height(tmp_path):
    m = load_material(_write_set(tmp_path / "m"))
    assert np.all(m.metallic == 0)
    assert any("metallic" in d for d in m.info.defaults_applied)
    assert any("normal: missing, derived" in d for d in m.info.defaults_applied)
    assert m.normal[..., 2].min() < 0.999  # relief from the height


def test_gloss_map_is_inverted(tmp_path):
    folder = _write_set(tmp_path / "g", **{"roughness.png": None})
    g = np.linspace(0, 1, 48, dtype=np.float32)[None, :].repeat(32, 0)
    write_image(folder / "wall_gloss.png", g, "png8")
    m = load_material(folder)
    assert np.allclose(m.roughness, 1 - np.round(g * 255) / 255, atol=1e-6)


def test_explicit_map_paths(tmp_path):
    folder = _write_set(tmp_path / "x")
    m = load_material({"albedo": folder / "albedo.png", "height": folder / "height.png"})
    assert m.info.maps.keys() == {"albedo", "height"}
    with pytest.raises(MatMorpherError, match="bogus"):
        load_material({"bogus": folder / "albedo.png"})
    with pytest.raises(MatMorpherError, match="not found"):
        load_material({"albedo": folder / "nope.png"})


def test_two_channel_normal_is_reconstructed(tmp_path):
    folder = _write_set(tmp_path / "n")
    n = np.zeros((32, 48, 2), np.float32)
    n[..., 0] = 0.5 + 0.3 * np.sin(np.arange(48) / 5)[None, :]
    n[..., 1] = 0.5
    write_image(folder / "normal.exr", n, "exr")
    m = load_material(folder)
    assert np.allclose(np.linalg.norm(m.normal, axis=2), 1, atol=1e-3)
    assert any("two-channel" in d for d in m.info.defaults_applied)
    expected_z = np.sqrt(1 - (2 * n[..., 0] - 1) ** 2)
    assert np.allclose(m.normal[..., 2], expected_z, atol=2e-3)


def test_zero_length_normals_are_fixed(tmp_path):
    folder = _write_set(tmp_path / "z")
    n = np.full((32, 48, 3), 0.5, np.float32)
    n[..., 2] = 1.0
    n[5:10, 5:10] = 0.5  # encodes (0, 0, 0)
    write_image(folder / "normal.png", n, "png8")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = load_material(folder)
    assert np.all(np.isfinite(m.normal))
    assert np.allclose(m.normal[5:10, 5:10], [0, 0, 1], atol=1e-2)


def test_mismatched_sizes_in_one_set_are_resampled_with_a_warning(tmp_path):
    folder = _write_set(tmp_path / "s")
    write_image(folder / "roughness.png", np.full((16, 24), 0.25, np.float32), "png8")
    with pytest.warns(UserWarning, match="roughness.png: 24x16 differs"):
        m = load_material(folder)
    assert m.roughness.shape == (32, 48)
    assert np.allclose(m.roughness, 64 / 255, atol=1e-3)


def test_pair_with_different_aspect_goes_to_one_grid(tmp_path):
    a = load_material(_write_set(tmp_path / "a", 32, 64))
    b = load_material(_write_set(tmp_path / "b", 48, 48))
    with pytest.warns(UserWarning, match="tiled 2x vertically"):  # 2:1 beside 1:1: tiled, not stretched
        ra, rb = load_pair(a, b)
    assert ra.resolution == rb.resolution == (64, 64)
    with pytest.warns(UserWarning, match="tiled"):
        ra, rb = load_pair(a, b, resolution=32)
    assert ra.resolution == rb.resolution == (32, 32)
    assert a.resolution == (64, 32), "the source record is not modified"


def test_nan_in_exr_is_replaced_with_a_warning(tmp_path):
    folder = _write_set(tmp_path / "nan", **{"height.png": None})
    h = _bumps(32, 48)
    h[3, 4] = np.nan
    h[7, 8] = np.inf
    write_image(folder / "height.exr", h, "exr")
    with pytest.warns(UserWarning, match="height.exr: 2 NaN/Inf values replaced"):
        m = load_material(folder)
    assert np.all(np.isfinite(m.height))


# ----------------------------------------------------------------------------- bad inputs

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


def test_truncated_png_error_and_nothing_written(tmp_path):
    folder = _write_set(tmp_path / "t")
    data = (folder / "albedo.png").read_bytes()
    (folder / "albedo.png").write_bytes(data[: len(data) // 2])
    before = _snapshot(folder)
    with pytest.raises(MatMorpherError, match="albedo.png"):
        load_material(folder)
    assert _snapshot(folder) == before


def test_unreadable_exr_error(tmp_path):
    folder = _write_set(tmp_path / "e", **{"height.png": None})
    (folder / "height.exr").write_bytes(b"v/1\x01not really an exr file" * 10)
    with pytest.raises(MatMorpherError, match="height.exr"):
        load_material(folder)


def test_one_channel_normal_map_error(tmp_path):
    folder = _write_set(tmp_path / "o")
    write_image(folder / "normal.png", np.full((32, 48), 0.5, np.float32), "png8")
    with pytest.raises(MatMorpherError, match="normal.png: a one-channel image cannot be a normal map"):
        load_material(folder)


# ----------------------------------------------------------------------------- saving

@pytest.mark.parametrize("fmt,tol", [("png8", 0.5 / 255 + 1e-6), ("png16", 0.5 / 65535 + 1e-6), ("exr", 1e-3)])
def test_save_and_reload_each_format(tmp_path, fmt, tol):
    m = load_material(_write_set(tmp_path / "src"))
    paths = save_material(tmp_path / "out", m, fmt)
    assert {p.name for p in (tmp_path / "out").iterdir()} == {p.name for p in paths.values()}
    back = load_material(tmp_path / "out", normal_convention="opengl")
    for name in ("albedo", "roughness", "metallic", "height"):
        assert np.max(np.abs(back.map(name) - m.map(name))) <= tol * (4 if name == "albedo" and fmt == "exr" else 1)
    assert np.degrees(np.arccos(np.clip((back.normal * m.normal).sum(2), -1, 1))).mean() < 0.5


def test_interrupted_write_leaves_no_complete_looking_file(tmp_path, monkeypatch):
    import matmorpher.matmorpher_addon.io.images as image_io

    calls = {}
    real_replace = os.replace

    def failing_replace(src, dst):
        calls["src"] = src
        raise KeyboardInterrupt  # interrupted between writing and renaming

    monkeypatch.setattr(image_io.os, "replace", failing_replace)
    with pytest.raises(KeyboardInterrupt):
        save_map(tmp_path / "albedo.png", np.zeros((4, 4, 3), np.float32))
    monkeypatch.setattr(image_io.os, "replace", real_replace)
    assert list(tmp_path.iterdir()) == [], "neither the final name nor the temporary file remains"


# ----------------------------------------------------------------------------- command line

def test_info_json(shared_set, capsys):
    assert main(["info", str(shared_set("mossy_bricks_075b")), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["resolution"] == [1024, 512]
    assert report["normal_convention"] == "opengl"
    assert report["bit_depth"]["height"] == "uint16"
    assert set(report["maps"]) == {"albedo", "normal", "roughness", "height"}
    assert "metallic: missing, 0" in report["defaults_applied"]


def test_info_text_and_directx(shared_set, capsys):
    assert main(["info", str(shared_set("wood_floor_040"))]) == 0
    out = capsys.readouterr().out
    assert "directx (detected)" in out and "metallic   (missing)" in out


def test_info_bad_folder_is_one_line_exit_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "matmorpher", "info", str(tmp_path / "missing")],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "material folder not found" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_info_on_an_albedo_only_folder_says_what_was_done(tmp_path, capsys):
    """No normal map: the height is flat, not "integrated from the normal map" (issue 14.13)."""
    from matmorpher.matmorpher_addon.cli import main
    from matmorpher.matmorpher_addon.io.images import write_image

    write_image(tmp_path / "albedo.png", np.random.default_rng(0).random((16, 16, 3), dtype=np.float32), "png8")
    assert main(["info", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "integrated from the normal map" not in out
    assert "height: missing, flat" in out and "normal: missing, flat" in out
    m = load_material(tmp_path)
    assert np.all(m.height == 0.5) and np.all(m.normal[..., 2] == 1.0)
    # with a normal map the height is still integrated from it
    write_image(tmp_path / "normal.png", np.full((16, 16, 3), (0.5, 0.5, 1.0), np.float32), "png8")
    assert any("integrated from the normal map" in d for d in load_material(tmp_path).info.defaults_applied)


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
    """2:1 beside 1:1: the wide one is tiled 2x vertically, texels keep their shape (issue 14.10)."""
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


def test_info_text_without_a_normal_map(tmp_path, capsys):
    # no normal file: no convention was detected or given, so none is printed as if it were
    from matmorpher.matmorpher_addon.io.images import write_image

    (tmp_path / "m").mkdir()
    write_image(tmp_path / "m" / "albedo.png", np.full((16, 16, 3), 0.5, np.float32), "png8")
    assert main(["info", str(tmp_path / "m")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "normal     (no normal map file)" in lines and not any("opengl" in ln for ln in lines), lines
