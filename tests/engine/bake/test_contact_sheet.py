# SPDX-License-Identifier: GPL-3.0-or-later
"""Contact sheet and its GGX point-light shading (``DIR/preview.png``, docs/design/product.md)."""

from __future__ import annotations

import numpy as np

from matmorpher.matmorpher_addon.io.images import read_image
from matmorpher.matmorpher_addon.material import flat_material
from matmorpher.matmorpher_addon.bake.contact_sheet import COLUMNS, contact_sheet, shade, thumbnail
from matmorpher.matmorpher_addon.io.procedural import hex_tiles


def flat(rough, metal, albedo=0.8, n=64):
    m = flat_material(n, n)
    return m.with_maps(albedo=np.full((n, n, 3), albedo, np.float32), roughness=np.full((n, n), rough, np.float32),
                       metallic=np.full((n, n), metal, np.float32))


def test_shading_follows_the_light_and_the_brdf():
    light = (0.25, 0.75, 0.5)
    glossy = shade(flat(0.15, 0.0), light=light)
    rough = shade(flat(0.9, 0.0), light=light)
    assert glossy.shape == (64, 64, 3) and glossy.min() >= 0 and glossy.max() <= 1
    # The highlight of a glossy flat surface seen from above sits under the light (u=0.25, v=0.75).
    lum = glossy.mean(-1)
    r, c = np.unravel_index(np.argmax(lum), lum.shape)
    assert abs((c + 0.5) / 64 - 0.25) < 0.05 and abs(1 - (r + 0.5) / 64 - 0.75) < 0.05
    # A sharper, brighter peak than a rough one; the far corner is darker (falloff).
    assert glossy.max() > rough.max() + 0.05
    assert lum[-1, -1] < lum[r, c]
    # Metals have no diffuse: a rough dark-tinted metal away from the highlight is darker than the dielectric.
    metal = shade(flat(0.9, 1.0, albedo=0.3), light=light)
    dielectric = shade(flat(0.9, 0.0, albedo=0.3), light=light)
    assert metal[-5:, -5:].mean() < dielectric[-5:, -5:].mean()


def test_normals_change_the_shading():
    m = flat(0.5, 0.0)
    tilted = m.normal.copy()
    tilted[:, :32] = [0.5, 0.0, np.sqrt(0.75)]  # facing +u (away from a light at u = 0.25)
    away = shade(m.with_maps(normal=tilted.astype(np.float32)), light=(0.25, 0.5, 0.3))
    straight = shade(m, light=(0.25, 0.5, 0.3))
    assert away[:, :32].mean() < straight[:, :32].mean() - 0.02


def test_thumbnail_and_sheet_layout(tmp_path):
    m = hex_tiles((96, 64))
    row = thumbnail(m, 40)
    assert row.shape == (27, 6 * 40, 3)  # 40 * 64 / 96 rounded
    rows = [("full\na=0", row), ("linear\na=0", row)]
    sheet = contact_sheet(rows, tmp_path / "sheet.png")
    img, _ = read_image(tmp_path / "sheet.png")
    assert img.shape[:2] == sheet.shape[:2]
    assert sheet.shape[0] > 2 * 27 and sheet.shape[1] > 6 * 40
    assert len(COLUMNS) == 6
    # Without labels the sheet is just the rows and the gaps.
    bare = contact_sheet(rows, labels=False, gap=2)
    assert bare.shape == (2 * 27 + 3 * 2, 6 * 40 + 4, 3)
