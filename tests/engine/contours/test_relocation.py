# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests of the relocation of coarse curves on the fine image (contours/relocation.py)."""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.special import ndtr

from matmorpher.matmorpher_addon.contours.relocation import FineGradient, gaussian_smoothed, refine_on_fine
from matmorpher.matmorpher_addon.contours.scale_pyramid import median3
from procedural_edges import grain


def test_relocation_fit_leans_on_the_strong_stretch_where_the_edge_fades():
    """The relocation's local fits weight each located maximum by its height squared (inverse variance): where
    an edge's contrast drops (a grain blob eating into a border), the maxima found there are mostly grain and
    the fit follows the strong stretches around. Known answer: a straight edge at x = 48.3 whose contrast falls
    from 100 to 5 over 32 rows, grain σ 20; the curve starts 1 px off. Unweighted, the faded stretch ends up
    0.45 px off on 2 of 8 seeds (mean RMS 0.25); weighted, at most 0.2 px (mean RMS 0.13)."""
    H, W, x0 = 192, 96, 48.3
    y, x = np.mgrid[0:H, 0:W].astype(float)
    contrast = np.where(np.abs(y - 96) < 16, 5.0, 100.0)
    ys = np.arange(H - 5.0, 3.0, -1.0)  # upwards: the bright side (x > x0) is on the curve's right
    P = np.stack([np.full(ys.size, x0 + 1.0), ys], 1)
    rms, worst = [], []
    for seed in range(8):
        img = 80 + contrast * ndtr(x - x0) + grain((H, W), 20.0, seed=seed)
        grad = FineGradient(img, False, median=median3(img, wrap=False))
        Q = refine_on_fine(P, np.array([P.shape[0]]), grad, 4, reach=3.0, spacing=1.0, sigma=1.0, step=0.25,
                           long_half=16.0)
        err = (Q[:, 0] - x0)[np.abs(Q[:, 1] - 96) < 16]
        rms.append(np.sqrt(np.mean(err ** 2)))
        worst.append(np.abs(err).max())
    assert np.mean(rms) <= 0.18, rms
    assert max(worst) <= 0.3, worst


def test_gaussian_smoothing_is_scipys(kernel_path):
    """Both paths give ``scipy.ndimage.gaussian_filter`` truncated at 3σ with the relocation's borders
    (periodic, or mirrored about the edge texel), on images smaller than the kernel too; and a constant
    image stays constant (the weights sum to 1)."""
    rng = np.random.default_rng(6)
    for shape in ((40, 57), (3, 2), (1, 11)):
        img = rng.uniform(0, 255, shape)
        for sigma in (0.5, 1.0, 2.0):
            for wrap in (True, False):
                ref = ndimage.gaussian_filter(img, sigma, mode="wrap" if wrap else "mirror", truncate=3.0)
                np.testing.assert_allclose(gaussian_smoothed(img, sigma, wrap), ref, rtol=0, atol=1e-10)
    np.testing.assert_allclose(gaussian_smoothed(np.full((9, 9), 42.0), 2.0, False), 42.0, rtol=0, atol=1e-12)
