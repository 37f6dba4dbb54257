# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests of the bilinear sampling the relocation reads the fine image with (contours/sampling.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from matmorpher.matmorpher_addon import jit
from matmorpher.matmorpher_addon.contours.sampling import bilinear

needs_jit = pytest.mark.skipif(not jit.available(), reason="numba not installed: only the NumPy path exists")


def _points(rng, shape, n):
    h, w = shape
    y = rng.uniform(-6, h + 6, n)
    x = rng.uniform(-6, w + 6, n)
    # the awkward places: texel centres, the last texel, just below zero, the seam's far side
    y[:8] = [0.0, h - 1.0, h - 1e-12, -1e-15, h, 2.0 * h + 0.25, -h - 0.5, 3.0]
    x[:8] = [w - 1.0, 0.0, w - 1e-12, w, -1e-15, 0.5, w - 0.5, -2.0 * w]
    return y, x


@pytest.mark.parametrize("wrap", [True, False])
def test_values_are_scipys_linear_interpolation(wrap, kernel_path):
    """Both paths give ``map_coordinates(order=1)`` with the border the relocation uses: periodic for a
    tileable map, the edge texel repeated otherwise (inside and outside the image)."""
    rng = np.random.default_rng(5)
    for shape in ((37, 53), (1, 9), (4, 1)):
        img = rng.normal(100, 40, shape)
        y, x = _points(rng, shape, 4000)
        ref = ndimage.map_coordinates(img, np.stack([y, x]), order=1, mode="grid-wrap" if wrap else "nearest")
        got = bilinear(img, y.reshape(40, 100), x.reshape(40, 100), wrap)
        assert got.shape == (40, 100)
        np.testing.assert_allclose(got.ravel(), ref, rtol=0, atol=1e-11)


@needs_jit
def test_a_plane_is_interpolated_exactly():
    """An independent check: bilinear interpolation reproduces a plane a + b·x + c·y exactly inside the
    image, and the clamped border holds the edge row's values outside it."""
    h, w = 20, 30
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    img = 3.0 + 0.5 * xx - 0.25 * yy
    rng = np.random.default_rng(2)
    y, x = rng.uniform(0, h - 1, 500), rng.uniform(0, w - 1, 500)
    np.testing.assert_allclose(bilinear(img, y, x, False), 3.0 + 0.5 * x - 0.25 * y, atol=1e-12)
    np.testing.assert_allclose(bilinear(img, np.full(5, -4.0), np.arange(5.0), False), 3.0 + 0.5 * np.arange(5.0))
