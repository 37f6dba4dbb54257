# SPDX-License-Identifier: GPL-3.0-or-later
"""Procedural demo materials: deterministic, valid maps, tileable, normals with details."""

from __future__ import annotations

import numpy as np
import pytest

from matmorpher.matmorpher_addon.io import procedural as P
from matmorpher.matmorpher_addon.errors import MatMorpherError

MAPS = ("albedo", "normal", "roughness", "metallic", "height")


@pytest.mark.parametrize("make", [P.hex_tiles, P.wood_planks])
def test_valid_and_deterministic(make):
    m = make((96, 64))  # (W, H): any size, not only squares
    m.validate()
    assert m.shape == (64, 96)
    for name in MAPS:
        x = m.map(name)
        assert np.all(np.isfinite(x)) and x.min() >= -1.0 and x.max() <= 1.0, name
    assert np.allclose(np.linalg.norm(m.normal, axis=-1), 1.0, atol=1e-5)
    for name in ("albedo", "roughness", "metallic", "height"):
        assert m.map(name).min() >= 0.0 and m.map(name).max() <= 1.0
    assert m.metallic.max() > 0.5 and m.metallic.min() == 0.0   # some metal, mostly not
    assert m.height.std() > 0.1                                 # a real mesostructure
    again = make((96, 64))
    for name in MAPS:
        assert np.array_equal(m.map(name), again.map(name)), name
    other = make((96, 64), seed=99)
    assert not np.array_equal(m.albedo, other.albedo)


def seam_ok(x, rows, cols):
    """The tile's seam (last row/column against the first) looks like the interior lines at the
    same phase of the pattern's lattice: between ``r - 1`` and ``r`` for r in ``rows`` (and
    columns ``cols``; None: any interior column)."""
    seam_v = np.abs(x[0] - x[-1]).mean()
    inner_v = max(np.abs(x[r - 1] - x[r]).mean() for r in rows)
    seam_u = np.abs(x[:, 0] - x[:, -1]).mean()
    inner_u = (max(np.abs(x[:, c - 1] - x[:, c]).mean() for c in cols) if cols
               else np.abs(np.diff(x, axis=1)).mean())
    return seam_v < 1.5 * inner_v + 2e-3 and seam_u < 1.5 * inner_u + 2e-3


@pytest.mark.parametrize("make, kw, cols", [(P.hex_tiles, {"columns": 8}, range(20, 160, 20)),
                                            (P.wood_planks, {}, None)])
def test_tileable(make, kw, cols):
    """At 160 px, v = 0.2, 0.4, ... (rows 32, 64, ...) are row boundaries of both patterns'
    lattices and u = k/8 column boundaries of 8 hex columns: the seam must look like them."""
    m = make(160, **kw)
    rows = (32, 64, 96, 128)
    for name in ("albedo", "roughness", "height"):
        assert seam_ok(m.map(name), rows, cols), name
    # The criterion tells a seam: a ramp is no tile.
    assert not seam_ok(np.linspace(0, 1, 160)[None, :] * np.ones((160, 1)), rows, cols)
    assert not seam_ok(np.linspace(0, 1, 160)[:, None] * np.ones((1, 160)), rows, cols)


@pytest.mark.parametrize("make", [P.hex_tiles, P.wood_planks])
def test_normals_follow_height_plus_detail(make):
    m = make(128)
    k = 0.5 * P.NORMAL_STRENGTH
    h = m.height
    gx = (np.roll(h, -1, 1) - np.roll(h, 1, 1)) * k
    gy = (np.roll(h, 1, 0) - np.roll(h, -1, 0)) * k
    n = np.stack([-gx, -gy, np.ones_like(gx)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    ang = np.degrees(np.arccos(np.clip(np.sum(n * m.normal, -1), -1, 1)))
    # The height's normal (steep at the bevels and joints) ...
    tilt = np.degrees(np.arccos(np.clip(n[..., 2], -1, 1)))
    steep = tilt > 30.0
    assert steep.mean() > 0.02
    assert np.median(ang[steep] / tilt[steep]) < 0.3
    assert np.median(ang) < 8.0
    # ... plus details the height does not have.
    assert np.percentile(ang, 90) > 0.5


def test_demo_pair_and_bad_size():
    a, b = P.demo_pair(32)
    assert a.shape == b.shape == (32, 32) and "hex" in a.info.name and "wood" in b.info.name
    with pytest.raises(MatMorpherError, match="too small"):
        P.hex_tiles(2)
