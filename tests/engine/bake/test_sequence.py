# SPDX-License-Identifier: GPL-3.0-or-later
"""Baking morphs to files: the command line's names, formats, atomicity, cancel, bad inputs (docs/design/product.md)."""

from __future__ import annotations

import numpy as np
import pytest

from matmorpher.matmorpher_addon.bake import sequence as bake_mod
from matmorpher.matmorpher_addon.errors import Cancelled, MatMorpherError
from matmorpher.matmorpher_addon.io.images import read_image
from matmorpher.matmorpher_addon.io.materials import load_material
from matmorpher.matmorpher_addon.morph.frame import MorphSettings, morph_frame
from matmorpher.matmorpher_addon.io.procedural import demo_pair

MAPS = ("albedo", "normal", "roughness", "metallic", "height")
RES = 48


@pytest.fixture(scope="module")
def pair():
    return demo_pair(RES)


@pytest.fixture(scope="module")
def grid():
    s = np.linspace(0.0, 1.0, 17)
    u, v = np.meshgrid(s, s)
    return np.stack([u + 0.02 * np.sin(2 * np.pi * v), v + 0.02 * np.sin(2 * np.pi * u)], -1)


def names(folder):
    return sorted(p.name for p in folder.iterdir())


def test_single_alpha_names(pair, grid, tmp_path):
    a, b = pair
    r = bake_mod.bake(a, b, grid, 0.5, tmp_path, fmt="png8")
    assert names(tmp_path) == sorted([f"{m}.png" for m in MAPS] + ["preview.png"])
    assert r.files[None]["albedo"] == tmp_path / "albedo.png"
    assert r.contact_sheet == tmp_path / "preview.png"
    sheet, _ = read_image(r.contact_sheet)
    assert sheet.shape[0] > 2 * 40 and sheet.shape[1] > 6 * 100  # two rows (full, linear) of six tiles


def test_sequence_names_and_alphas(pair, grid, tmp_path):
    a, b = pair
    alphas = bake_mod.frame_alphas(3)
    assert alphas == [0.0, 0.5, 1.0]
    r = bake_mod.bake(a, b, grid, alphas, tmp_path, fmt="exr", contact_sheet=False)
    expected = sorted(f"{m}_{i:04d}.exr" for m in MAPS for i in (1, 2, 3))
    assert names(tmp_path) == expected
    assert sorted(r.files) == [1, 2, 3] and r.contact_sheet is None


def test_rebake_shorter_sequence_removes_stale_frames(pair, grid, tmp_path):
    a, b = pair
    (tmp_path / "notes.txt").write_text("mine")
    bake_mod.bake(a, b, grid, [0.0, 0.3, 0.6, 1.0], tmp_path, contact_sheet=False)
    r = bake_mod.bake(a, b, grid, [0.0, 1.0], tmp_path, contact_sheet=False)
    assert names(tmp_path) == sorted([f"{m}_{i:04d}.png" for m in MAPS for i in (1, 2)] + ["notes.txt"])
    assert len(r.removed_stale) == 10
    assert (tmp_path / "notes.txt").read_text() == "mine"


@pytest.mark.parametrize("fmt, tol", [("png8", 1.0 / 255), ("png16", 2e-4), ("exr", 2e-3)])
def test_formats_round_trip(pair, grid, tmp_path, fmt, tol):
    a, b = pair
    settings = MorphSettings(mode="full")
    bake_mod.bake(a, b, grid, 0.4, tmp_path, fmt=fmt, settings=settings, contact_sheet=False)
    expected = morph_frame(a, b, grid, 0.4, settings)
    got = load_material(tmp_path, normal_convention="opengl")
    for m in ("albedo", "roughness", "metallic", "height"):
        err = np.abs(got.map(m) - np.clip(expected.map(m), 0, 1)).max()
        assert err <= tol * 1.01 + 1e-6, (m, err)
    cos = np.clip(np.sum(got.normal * expected.normal, -1), -1, 1)
    assert np.degrees(np.arccos(cos)).mean() < 0.5


def test_cancel_leaves_no_files(pair, grid, tmp_path):
    a, b = pair
    (tmp_path / "keep.txt").write_text("x")
    calls = []

    def progress(f, msg):
        calls.append(msg)
        return not msg.startswith("frame 2")  # cancel in the second frame

    with pytest.raises(Cancelled):
        bake_mod.bake(a, b, grid, [0.0, 0.5, 1.0], tmp_path, progress=progress)
    assert names(tmp_path) == ["keep.txt"]  # no frame 1, no hidden staging folder
    assert any(m.startswith("frame 1") for m in calls)


def test_error_midway_leaves_no_files(pair, grid, tmp_path):
    a, b = pair
    bad = np.full((RES, RES), np.nan, np.float32)
    with pytest.raises(MatMorpherError, match="alpha map"):
        bake_mod.bake(a, b, grid, bad, tmp_path)
    assert names(tmp_path) == []
    with pytest.warns(UserWarning, match="resampled"):
        r = bake_mod.bake(a, b, grid, np.full((10, 10), 0.5, np.float32), tmp_path / "small", contact_sheet=False)
    assert (tmp_path / "small" / "albedo.png").is_file() and r.alphas == [None]


def test_alpha_map_bake(pair, grid, tmp_path):
    a, b = pair
    amap = np.tile(np.linspace(0, 1, RES, dtype=np.float32), (RES, 1))
    r = bake_mod.bake(a, b, grid, amap, tmp_path, contact_sheet=True)
    assert r.alphas == [None]
    assert (tmp_path / "albedo.png").is_file() and (tmp_path / "preview.png").is_file()


def test_bad_inputs(pair, grid, tmp_path):
    a, b = pair
    with pytest.raises(MatMorpherError, match="format"):
        bake_mod.bake(a, b, grid, 0.5, tmp_path, fmt="jpg")
    small = demo_pair(32)[1]
    with pytest.raises(MatMorpherError, match="one grid"):
        bake_mod.bake(a, small, grid, 0.5, tmp_path)
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    with pytest.raises(MatMorpherError, match="output folder"):
        bake_mod.bake(a, b, grid, 0.5, blocker / "out")
    folded = grid.copy()
    folded[8, 8] = [0.95, 0.95]
    with pytest.raises(MatMorpherError, match="fold"):
        bake_mod.bake(a, b, folded, 0.3, tmp_path / "f")
    assert not (tmp_path / "f").exists()
    with pytest.raises(MatMorpherError, match="grid"):
        bake_mod.bake(a, b, np.zeros((4, 5, 2)), 0.3, tmp_path / "g")
    # A failure inside the frame loop removes the output folder the bake created.
    with pytest.raises(Cancelled):
        bake_mod.bake(a, b, grid, [0.0, 1.0], tmp_path / "h", progress=lambda f, m: f < 0.5)
    assert not (tmp_path / "h").exists()
    with pytest.raises(MatMorpherError, match="frames"):
        bake_mod.frame_alphas(0)


def test_parallel_frames_give_the_same_files(pair, grid, tmp_path):
    a, b = pair
    alphas = [0.0, 0.3, 0.7, 1.0]
    r1 = bake_mod.bake(a, b, grid, alphas, tmp_path / "one", frame_workers=1, contact_sheet=True)
    r2 = bake_mod.bake(a, b, grid, alphas, tmp_path / "two", frame_workers=2, contact_sheet=True)
    for number in r1.files:
        for m in MAPS:
            x, _ = read_image(r1.files[number][m])
            y, _ = read_image(r2.files[number][m])
            assert np.array_equal(x, y), (number, m)
    x, _ = read_image(r1.contact_sheet)
    y, _ = read_image(r2.contact_sheet)
    assert np.array_equal(x, y)


def test_contact_sheet_of_a_large_grid_is_morphed_reduced(pair, grid, tmp_path):
    a, b = pair
    amap = np.tile(np.linspace(0, 1, RES, dtype=np.float32), (RES, 1))
    r = bake_mod.bake(a, b, grid, amap, tmp_path / "m", contact_sheet_max=24, thumbnail_size=40)
    sheet, _ = read_image(r.contact_sheet)
    r2 = bake_mod.bake(a, b, grid, [0.0, 1.0], tmp_path / "s", contact_sheet_max=24, thumbnail_size=40)
    sheet2, _ = read_image(r2.contact_sheet)
    assert sheet2.shape[0] > sheet.shape[0] > 2 * 40  # 2 rows for one frame, 4 for two
    # The files themselves are full size.
    x, _ = read_image(r.files[None]["albedo"])
    assert x.shape[:2] == (RES, RES)


def _without_capture_date(data: bytes) -> bytes:
    """The file's bytes with an EXR header's ``capDate`` value (the time of writing, to the second)
    blanked: two writes of the same pixels a second apart differ only there."""
    key = b"capDate\x00string\x00"
    at = data.find(key)
    if at < 0:
        return data
    start = at + len(key) + 4
    size = int.from_bytes(data[at + len(key):start], "little")
    return data[:start] + b"\x00" * size + data[start + size:]


def _reference_file(path, array, map_name, fmt, level):
    """The writer the bake used before its files were quantised per band and the level became a
    setting, written out again here: whole-map float arithmetic, then OpenImageIO."""
    import OpenImageIO as oiio

    from matmorpher.matmorpher_addon.io.materials import srgb_to_linear

    arr = np.asarray(array, np.float32)
    if map_name == "normal":
        arr = (arr * 0.5 + 0.5).astype(np.float32)
    elif map_name == "albedo" and fmt == "exr":
        arr = srgb_to_linear(np.clip(arr, 0, 1))
    if arr.ndim == 2:
        arr = arr[:, :, None]
    if fmt == "png8":
        data, td = np.round(np.clip(arr, 0.0, 1.0) * 255.0).astype(np.uint8), oiio.UINT8
    elif fmt == "png16":
        data, td = np.round(np.clip(arr, 0.0, 1.0) * 65535.0).astype(np.uint16), oiio.UINT16
    else:
        data, td = arr.astype(np.float16), oiio.HALF
    spec = oiio.ImageSpec(arr.shape[1], arr.shape[0], arr.shape[2], td)
    spec.attribute("png:compressionLevel", level)
    if fmt == "exr":
        spec.attribute("compression", "zip")
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec) and out.write_image(np.ascontiguousarray(data))
    out.close()
    return path.read_bytes()


@pytest.mark.parametrize("fmt", ["png8", "png16", "exr"])
def test_files_are_byte_identical_to_the_whole_map_writer(pair, grid, tmp_path, fmt):
    """Per-band quantisation, the writer threads and the frames' overlap change no byte: each file
    equals the earlier writer's at the same zlib level; the default level gives the same pixels."""
    a, b = pair
    alphas = [0.0, 0.35, 1.0]
    r = bake_mod.bake(a, b, grid, alphas, tmp_path / "l3", fmt=fmt, compression=3, contact_sheet=False,
                      frame_workers=2, writer_threads=2)
    d = bake_mod.bake(a, b, grid, alphas, tmp_path / "default", fmt=fmt, contact_sheet=False, frame_workers=1)
    ext = bake_mod.FORMATS[fmt]
    for i, al in enumerate(alphas):
        m = morph_frame(a, b, grid, al)
        for name in MAPS:
            want = _reference_file(tmp_path / f"ref_{name}_{i}{ext}", m.map(name), name, fmt, 3)
            got = r.files[i + 1][name].read_bytes()
            assert _without_capture_date(got) == _without_capture_date(want), (fmt, al, name)
            x, _ = read_image(r.files[i + 1][name])
            y, _ = read_image(d.files[i + 1][name])
            assert np.array_equal(x, y), (fmt, al, name)


def test_png_compression_is_checked_before_any_work(pair, grid, tmp_path):
    a, b = pair
    for bad in (-1, 10, 2.5, True):
        with pytest.raises(MatMorpherError, match="zlib level"):
            bake_mod.bake(a, b, grid, 0.5, tmp_path / "c", compression=bad)
    assert not (tmp_path / "c").exists()
