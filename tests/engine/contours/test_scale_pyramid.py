# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests of the multi-scale detector's images (contours/scale_pyramid.py): the exact 3 × 3 median on both
paths, the coarse images and their map back to the fine grid."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from matmorpher.matmorpher_addon.contours.scale_pyramid import coarse_image, median3, scale_images


@pytest.mark.parametrize("compiled", [True, False])
def test_median3_is_the_exact_median(compiled, monkeypatch):
    """Both paths (the compiled kernel and the NumPy network) against SciPy's median filter."""
    from matmorpher.matmorpher_addon import jit

    if compiled and not jit.available():
        pytest.skip("Numba not available")
    monkeypatch.setattr(jit, "_DISABLED", None if compiled else "switched off by the test")
    rng = np.random.default_rng(0)
    a = np.round(rng.normal(100, 30, (37, 50)))  # ties included
    assert np.array_equal(median3(a, wrap=True), ndimage.median_filter(a, 3, mode="wrap"))
    assert np.array_equal(median3(a, wrap=False), ndimage.median_filter(a, 3, mode="reflect"))
    b = rng.random((3, 1))  # thinner than the window: borders on every side
    assert np.array_equal(median3(b, wrap=False), ndimage.median_filter(b, 3, mode="reflect"))
    images, med = scale_images(a[:36, :48], (1, 2, 4))
    assert images[2].shape == (18, 24) and images[4].shape == (9, 12)
    assert np.allclose(images[2], coarse_image(med, 2))
