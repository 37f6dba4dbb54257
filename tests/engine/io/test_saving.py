# SPDX-License-Identifier: GPL-3.0-or-later
"""Saving maps (``io.saving``): each format round-trips, banded storage, atomic writes."""

from __future__ import annotations

import os

import numpy as np
import pytest

from matmorpher.matmorpher_addon.io.materials import load_material
from matmorpher.matmorpher_addon.io.saving import encode_map, save_map, save_material, stored_map


@pytest.mark.parametrize("fmt,tol", [("png8", 0.5 / 255 + 1e-6), ("png16", 0.5 / 65535 + 1e-6), ("exr", 1e-3)])
def test_save_and_reload_each_format(tmp_path, fmt, tol, write_set):
    m = load_material(write_set(tmp_path / "src"))
    paths = save_material(tmp_path / "out", m, fmt)
    assert {p.name for p in (tmp_path / "out").iterdir()} == {p.name for p in paths.values()}
    back = load_material(tmp_path / "out", normal_convention="opengl")
    for name in ("albedo", "roughness", "metallic", "height"):
        assert np.max(np.abs(back.map(name) - m.map(name))) <= tol * (4 if name == "albedo" and fmt == "exr" else 1)
    assert np.degrees(np.arccos(np.clip((back.normal * m.normal).sum(2), -1, 1))).mean() < 0.5


def test_interrupted_write_leaves_no_complete_looking_file(tmp_path, monkeypatch):
    import matmorpher.matmorpher_addon.io.images as io_images

    calls = {}
    real_replace = os.replace

    def failing_replace(src, dst):
        calls["src"] = src
        raise KeyboardInterrupt  # interrupted between writing and renaming

    monkeypatch.setattr(io_images.os, "replace", failing_replace)
    with pytest.raises(KeyboardInterrupt):
        save_map(tmp_path / "albedo.png", np.zeros((4, 4, 3), np.float32))
    monkeypatch.setattr(io_images.os, "replace", real_replace)
    assert list(tmp_path.iterdir()) == [], "neither the final name nor the temporary file remains"


def test_stored_map_bands_equal_the_whole_map():
    """Bands of 7 rows (not dividing the height) give the whole map's stored values, clipping included."""
    from matmorpher.matmorpher_addon.io.images import quantize

    rng = np.random.default_rng(3)
    for shape, name in (((50, 31, 3), "albedo"), ((50, 31, 3), "normal"), ((50, 31), "height")):
        arr = (rng.random(shape, dtype=np.float32) * 1.4 - 0.2).astype(np.float32)
        for fmt in ("png8", "png16", "exr"):
            whole = quantize(encode_map(arr, name, fmt), fmt)
            banded = stored_map(arr, name, fmt, rows=7)
            assert banded.dtype == whole.dtype and np.array_equal(banded, whole), (name, fmt)
