# SPDX-License-Identifier: GPL-3.0-or-later
"""Normal maps: integrating normals to a height (Frankot–Chellappa, ``io.normal_maps``)."""

from __future__ import annotations

import numpy as np

from matmorpher.matmorpher_addon.io.normal_maps import integrate_normals_frankot_chellappa


def test_normals_to_height_round_trip(bumps):
    height = bumps()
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
