# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests of the ends of coarse curves (contours/extension.py): the cut at tight bends and the validated
prolongations along the fine image's edge."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage
from scipy.special import ndtr

from matmorpher.matmorpher_addon import jit
from matmorpher.matmorpher_addon.contours.extension import extend_ends, split_at_bends, track_edge
from matmorpher.matmorpher_addon.contours.relocation import FineGradient
from matmorpher.matmorpher_addon.contours.scale_pyramid import median3
from procedural_edges import grain


def test_split_at_bends_cuts_corners_not_arcs():
    """A 45° corner rounded with radius 8 px (what scale 1/4 makes of it) is cut out; an arc of radius 40 px
    and a straight line are left whole."""
    f = 4
    leg = np.arange(0.0, 40.0)
    phi = np.arange(1.0, 19.0) / 8.0  # 1 px steps along a 135° bend of radius 8
    bend = np.stack([40 + 8 * np.sin(phi), 8 - 8 * np.cos(phi)], 1)
    d = np.array([np.cos(3 * np.pi / 4), np.sin(3 * np.pi / 4)])
    corner = np.concatenate([np.stack([leg, 0 * leg], 1), bend,
                             bend[-1] + np.arange(1.0, 41.0)[:, None] * d[None]])
    arc = 40 * np.stack([np.cos(leg / 40), np.sin(leg / 40)], 1) + 200
    line = np.stack([leg, leg * 0 + 300], 1)
    P = np.concatenate([corner, arc, line])
    sizes = np.array([len(corner), len(arc), len(line)])
    Q, s = split_at_bends(P, sizes, f)
    assert list(s[-2:]) == [len(arc), len(line)] and np.array_equal(Q[-len(arc) - len(line):], P[len(corner):])
    assert len(s) == 4 and s[0] + s[1] < len(corner) - 8 and min(s[:2]) >= 30  # the two sides, bend cut out


def _step_corner(noise, seed):
    """A bright rectangle's corner: bright for x < 40.3 and y < 80 (σ 1 px soft), grain σ ``noise``."""
    n = 128
    y, x = np.mgrid[0:n, 0:n].astype(np.float64)
    from scipy.special import ndtr

    img = 60.0 + 100.0 * ndtr((40.3 - x) / 1.0) * ndtr((80.0 - y) / 1.0) + grain((n, n), noise, seed)
    return img


def test_prolongation_follows_the_edge_to_its_corner():
    """A curve relocated on x = 40.3 from y = 25 to 55 (its bright side on its right, as the detector orients
    curves) is prolonged at its tail to the corner at y = 80 (where the contrast ends) and at its head to the
    image's border (the map does not tile), on the edge; a curve across flat grain is not."""
    f = 4
    img = _step_corner(10.0, 0)
    med = median3(img, wrap=False)
    grad = FineGradient(img, False, median=med)
    y = np.arange(25.0, 56.0)
    curve = np.stack([40.3 + 0 * y, y], 1)
    flat = np.stack([100.0 + 0 * y, y], 1)  # x = 100: grain only
    P, s = extend_ends(np.concatenate([curve, flat]), np.array([len(y), len(y)]), grad, f, eps=0.05,
                       spacing=1.0)
    c, g = P[:s[0]], P[s[0]:]
    assert 77 <= c[-1, 1] <= 84 and -0.5 <= c[0, 1] <= 4, (c[0], c[-1])
    assert np.abs(c[:, 0] - 40.3).max() < 0.5
    assert s[1] == len(y) and np.array_equal(g, flat)


def test_prolongation_passes_a_grain_blob_on_the_border():
    """A curve on x = 40.3 from y = 20 to 50 along a long straight edge (to y = 190) whose contrast is reversed
    over 3 rows at y = 100–102 (what a grain blob does to a border under heavy grain): the prolongation goes on
    past the blob, to about its longest reach (24f px past the end), on the edge. With the contrast's sign
    tested over each length step (f/2 px) instead of the scale's derivative footprint (2f px) it stopped at
    y ≈ 98 on every seed."""
    f = 4
    n = 256
    y, x = np.mgrid[0:n, 0:n].astype(np.float64)
    bright = ndtr((40.3 - x) / 1.0) * ndtr((190.0 - y) / 1.0)
    blob = (y >= 100) & (y < 103) & (np.abs(x - 40.3) < 5)
    bright = np.where(blob, 1.0 - bright, bright)
    yy = np.arange(20.0, 51.0)
    curve = np.stack([40.3 + 0 * yy, yy], 1)
    for seed in range(3):
        img = 60.0 + 100.0 * bright + grain((n, n), 10.0, seed)
        grad = FineGradient(img, False, median=median3(img, wrap=False))
        P, s = extend_ends(curve, np.array([len(yy)]), grad, f, eps=0.05, spacing=1.0)
        assert P[-1, 1] >= 130, (seed, P[-1])
        assert np.abs(P[:, 0] - 40.3).max() < 0.6, seed


def test_prolongations_on_pure_noise_stay_within_their_budget():
    """Fake curves at random on grain: the prolongations accepted at ε = 1 stay ≤ 1 on average (the null law
    comes from random paths of the same image)."""
    f = 4
    counts = []
    for seed in range(4):
        img = 128.0 + grain((256, 256), 30.0, seed)
        grad = FineGradient(img, True, median=median3(img))
        rng = np.random.default_rng(seed)
        curves = []
        for _ in range(60):
            p0 = rng.uniform(0, 256, 2)
            a = rng.uniform(0, 2 * np.pi)
            t = np.arange(40.0)[:, None]
            curves.append(p0 + t * np.array([np.cos(a), np.sin(a)]))
        P, s = extend_ends(np.concatenate(curves), np.full(60, 40), grad, f, eps=1.0, spacing=1.0)
        counts.append(int(np.sum(s != 40)))
    assert np.mean(counts) <= 1.0, counts


@pytest.mark.skipif(not jit.available(), reason="numba not installed: only the NumPy path exists")
@pytest.mark.parametrize("wrap", [True, False])
def test_compiled_tracker_follows_the_numpy_paths(monkeypatch, wrap):
    """The compiled tracker takes the NumPy tracker's turns and sums, for paths that stay inside the image
    (outside it a clamped image is flat, every turn ties and either may win; the prolongations and their
    null paths never go there), and follows a straight step edge without turning."""
    rng = np.random.default_rng(0)
    G = ndimage.gaussian_filter(rng.uniform(0, 255, (300, 400)), 2.0)
    n = 600
    p0 = rng.uniform([110, 110], [290, 190], (n, 2))
    a = rng.uniform(0, 2 * np.pi, n)
    d = np.stack([np.cos(a), np.sin(a)], 1)
    side = np.where(rng.random(n) < 0.5, 1.0, -1.0)
    turns = np.array([-1.0, 0.0, 1.0]) * (0.5 / 4)
    S1, P1 = track_edge(G, wrap, p0, d, side, 4, 24, 96, 1.0, turns)
    monkeypatch.setattr(jit, "_DISABLED", "switched off by the test")
    S2, P2 = track_edge(G, wrap, p0, d, side, 4, 24, 96, 1.0, turns)
    monkeypatch.setattr(jit, "_DISABLED", None)
    np.testing.assert_allclose(S1, S2, rtol=0, atol=1e-8)
    np.testing.assert_allclose(P1, P2, rtol=0, atol=1e-8)
    edge = np.where(np.arange(200)[None, :] < 100, 50.0, 150.0) * np.ones((120, 1))  # dark left, bright right
    S, P = track_edge(ndimage.gaussian_filter(edge, 1.0), wrap, np.array([[99.5, 20.0]]), np.array([[0.0, 1.0]]),
                      np.array([-1.0]), 2, 20, 40, 1.0, np.array([-0.25, 0.0, 0.25]))
    np.testing.assert_allclose(P[0, :, 0], 99.5, atol=1e-9)  # straight down the edge
    assert np.all(np.diff(S[0]) > 0)  # every sample adds the edge's derivative
