# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests of the smooth contour detector's output (contours/smooth/detect.py; docs/design/smooth_contours.md §5):
accuracy, the a-contrario guarantee on noise, structure, invariance, wrap-around, ε and seam points."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from matmorpher.matmorpher_addon.contours.smooth import detect_smooth_contours, detect_smooth_contours_ex
from procedural_edges import disk_image, square_distance, square_inside, supersampled, terraces, tileable_texture


def test_blurred_disk_reference_case():
    """smooth_contours.md §5.1: one closed curve, radial RMS < 0.1 px (reference: 146 points, RMS 0.049)."""
    img = disk_image(96, 47.3, 48.6, 25.7)
    curves = detect_smooth_contours(img, Q=1.0)
    assert len(curves) == 1
    c = curves[0]
    assert np.array_equal(c[0], c[-1]), "a closed curve repeats its first point"
    err = np.hypot(c[:, 0] - 47.3, c[:, 1] - 48.6) - 25.7
    assert np.sqrt(np.mean(err ** 2)) < 0.1
    assert abs(c.shape[0] - 146) <= 3
    # bright disk: positive shoelace sum with y down (brighter side on the right)
    area = 0.5 * np.sum(c[:-1, 0] * c[1:, 1] - c[1:, 0] * c[:-1, 1])
    assert area > 0
    assert abs(area - math.pi * 25.7 ** 2) < 0.02 * math.pi * 25.7 ** 2


def test_subpixel_accuracy_512_disk_and_rotated_square():
    n = 512
    disk = disk_image(n, 255.3, 260.7, 150.4, lo=60, hi=180, ss=4)
    res = detect_smooth_contours(disk)
    pts = np.concatenate(res)
    assert pts.shape[0] > 800
    d = np.abs(np.hypot(pts[:, 0] - 255.3, pts[:, 1] - 260.7) - 150.4)
    assert np.median(d) <= 0.1

    ang = math.radians(20.0)
    sq = 60 + 120 * supersampled(square_inside(250.6, 257.2, 130.0, ang), n, 4)
    sq = np.round(ndimage.gaussian_filter(sq, 1.0))
    res = detect_smooth_contours(sq)
    pts = np.concatenate(res)
    assert pts.shape[0] > 800
    d = np.abs(square_distance(pts, 250.6, 257.2, 130.0, ang))
    assert np.median(d) <= 0.1
    assert np.mean(d < 1.0) > 0.97  # no stray curves


@pytest.mark.parametrize("rounded", [True, False])
def test_pure_noise_gives_at_most_one_false_curve_on_average(rounded):
    counts = []
    for seed in range(10 if rounded else 5):
        rng = np.random.default_rng(seed)
        img = rng.normal(128.0, 30.0, (128, 128))
        if rounded:
            img = np.round(img)
        counts.append(len(detect_smooth_contours(img, Q=1.0 if rounded else 0.0)))
    assert np.mean(counts) <= 1.0, counts


def test_contrast_below_q_is_not_detected_and_above_is():
    def step(contrast, angle_deg):
        a = math.radians(angle_deg)
        img = 100 + contrast * supersampled(
            lambda x, y: (x - 31.7) * math.cos(a) + (y - 32.2) * math.sin(a) > 0, 64, 8)
        return img

    for ang in (0, 17, 45):
        assert detect_smooth_contours(step(1.5, ang), Q=1.0) == []
    assert len(detect_smooth_contours(step(4.0, 0), Q=1.0)) >= 1


def test_constant_and_tiny_images_give_nothing():
    assert detect_smooth_contours(np.full((64, 64), 7.0)) == []
    assert detect_smooth_contours(np.zeros((3, 3))) == []
    with pytest.raises(ValueError):
        detect_smooth_contours(np.zeros((4, 4, 3)))


def _structure_checks(img, curves, l_min):
    Y, X = img.shape
    G = ndimage.gaussian_filter(img.astype(float), 1.0)
    right_brighter = []
    for c in curves:
        assert c.ndim == 2 and c.shape[1] == 2 and c.dtype == np.float64
        assert c.shape[0] >= l_min + 1
        on_int = np.isclose(c, np.round(c), atol=1e-9).any(axis=1)
        assert on_int.all(), "every point has an integer coordinate"
        step = np.hypot(*np.diff(c, axis=0).T)
        assert step.max() < math.sqrt(13.0)
        assert (c[:, 0] >= 1.5).all() and (c[:, 0] <= X - 2.5).all()
        assert (c[:, 1] >= 1.5).all() and (c[:, 1] <= Y - 2.5).all()
        d = np.diff(c, axis=0)
        mid = 0.5 * (c[1:] + c[:-1])
        nr = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.maximum(step, 1e-12)[:, None]
        a = ndimage.map_coordinates(G, [mid[:, 1] + 1.5 * nr[:, 1], mid[:, 0] + 1.5 * nr[:, 0]], order=1)
        b = ndimage.map_coordinates(G, [mid[:, 1] - 1.5 * nr[:, 1], mid[:, 0] - 1.5 * nr[:, 0]], order=1)
        right_brighter.append(a > b)
    assert np.mean(np.concatenate(right_brighter)) > 0.95


def test_structural_properties_on_shapes_with_noise():
    rng = np.random.default_rng(1)
    n = 160
    img = disk_image(n, 60.2, 70.9, 35.0, lo=80, hi=160, round_=False, ss=4)
    img += 90 * supersampled(square_inside(115.0, 100.0, 25.0, 0.4), n, 4)
    img = np.round(img + rng.normal(0, 3.0, img.shape))
    res = detect_smooth_contours_ex(img, Q=2.0)
    assert len(res.curves) >= 2
    assert res.stats.edge_points > 0 and res.stats.pieces_accepted > 0
    _structure_checks(img, res.curves, res.stats.l_min)


def test_offset_invariance_and_power_of_two_scaling():
    img = tileable_texture(96)
    a = detect_smooth_contours(img, Q=2.0)
    b = detect_smooth_contours(img + 50.0, Q=2.0)
    c = detect_smooth_contours(2.0 * img, Q=4.0)
    assert len(a) == len(b) == len(c) and len(a) > 0
    for p, q, r in zip(a, b, c):
        assert p.shape == q.shape == r.shape
        assert np.allclose(p, q, atol=1e-9)
        assert np.array_equal(p, r)


def _match_fraction(a, b, size, tol=0.02):
    from scipy.spatial import cKDTree

    tree = cKDTree(np.mod(b + 0.5, size), boxsize=size)
    d, _ = tree.query(np.mod(a + 0.5, size))
    return np.mean(d < tol)


def test_wrap_half_shift_gives_the_same_contours_shifted():
    n = 128
    img = tileable_texture(n)
    a = np.concatenate(detect_smooth_contours(img, wrap=True))
    b = np.concatenate(detect_smooth_contours(np.roll(img, (n // 2, n // 2), axis=(0, 1)), wrap=True))
    assert a.shape[0] > 300
    b_back = b - n // 2
    assert _match_fraction(a, b_back, n) > 0.97
    assert _match_fraction(b_back, a, n) > 0.97
    # the points lie in the image and reach its borders (curves cross them, no border gap)
    assert a.min() >= -0.5 and a.max() < n - 0.5
    assert (a[:, 0] < 2).any() and (a[:, 0] > n - 3).any()
    # without wrapping, the borders give no points closer than 1.5 px
    c = np.concatenate(detect_smooth_contours(img, wrap=False))
    assert c.min() >= 1.5 and c.max() <= n - 2.5


def test_eps_lowers_the_threshold_monotonically():
    e = terraces(256, noise=10.0, seed=4, step=60.0)
    n = [detect_smooth_contours_ex(e.image, wrap=True, eps=x).stats.points for x in (1.0, 0.1, 1e-6)]
    assert n[0] >= n[1] >= n[2] and n[0] > n[2]
    with pytest.raises(ValueError):
        detect_smooth_contours_ex(e.image, eps=0.0)


def test_seam_points_close_the_gap_at_the_tile_border():
    """A tileable vertical band, detected wrapping: with ``seam_points`` each piece ends on the tile's border
    (y = −0.5 or y → 63.5), without it up to one point spacing short of it."""
    n = 64
    x = np.arange(n, dtype=np.float64)
    from scipy.special import ndtr

    img = np.repeat((60.0 + 100.0 * ndtr((6.0 - np.abs(x - 30.3)) / 1.0))[None, :], n, axis=0)
    img = img + 0.01 * np.random.default_rng(0).standard_normal((n, n))
    plain = detect_smooth_contours_ex(img, Q=0.0, wrap=True).curves
    seam = detect_smooth_contours_ex(img, Q=0.0, wrap=True, seam_points=True).curves
    assert len(seam) == len(plain) >= 2
    for a, b in zip(plain, seam):
        assert np.array_equal(b[1:-1], a) or np.array_equal(b[1:], a) or np.array_equal(b[:-1], a)
        ys = np.sort([b[0, 1], b[-1, 1]])
        assert ys[0] == pytest.approx(-0.5, abs=1e-6) and ys[1] == pytest.approx(63.5, abs=1e-6)
