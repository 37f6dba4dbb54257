# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests of the coverage test of the multi-scale merge (contours/coverage.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from matmorpher.matmorpher_addon import jit
from matmorpher.matmorpher_addon.contours import coverage
from matmorpher.matmorpher_addon.contours.coverage import Cover

needs_jit = pytest.mark.skipif(not jit.available(), reason="numba not installed: only the NumPy path exists")


def _brute_force(kept, queries, tol, shape, wrap):
    """Within ``tol`` of a kept point, by all pairwise distances (periodic on the tile when wrapping)."""
    h, w = shape
    d = np.abs(queries[:, None, :] - kept[None, :, :])
    if wrap:
        d = np.mod(d, [w, h])
        d = np.minimum(d, [w, h] - d)
    return (np.hypot(d[..., 0], d[..., 1]) <= tol).any(axis=1)


@pytest.mark.parametrize("wrap", [True, False])
def test_covered_is_within_the_distance_of_a_kept_point(wrap, kernel_path):
    """Both paths (cells, k-d tree) answer as the pairwise distances do, across the tile's seams when
    wrapping, for points inside and outside the image, at several distances (points on a half-pixel
    lattice sit exactly at some of them)."""
    rng = np.random.default_rng(3)
    for shape in ((64, 96), (9, 5)):
        h, w = shape
        cover = Cover(shape, wrap, 1.0)
        parts = [rng.uniform([-2, -2], [w + 2, h + 2], (60, 2)), np.round(rng.uniform(0, w, (40, 2)) * 2) / 2]
        for p in parts:
            cover.add(p)
        kept = np.concatenate(parts)
        if wrap:  # the coverage of a tileable map compares positions on the tile
            kept = cover._q(kept)
        q = np.concatenate([rng.uniform([-4, -4], [w + 4, h + 4], (3000, 2)),
                            np.round(rng.uniform(0, w, (500, 2)) * 2) / 2])
        qq = cover._q(q) if wrap else q
        for tol in (0.5, 1.0, 2.0, 4.5):
            assert np.array_equal(cover.covered(q, tol), _brute_force(kept, qq, tol, shape, wrap)), (shape, tol)
        assert np.array_equal(cover.covered(q), _brute_force(kept, qq, 1.0, shape, wrap))


@needs_jit
def test_cells_and_tree_agree_on_a_large_set():
    """The compiled cells and the k-d tree agree point for point on curves of a 1024² map."""
    rng = np.random.default_rng(8)
    t = np.linspace(0, 1, 4000)
    for wrap in (True, False):
        cover = Cover((1024, 1024), wrap, 1.0)
        for k in range(30):
            a, b = rng.uniform(-10, 1034, 2), rng.uniform(-10, 1034, 2)
            cover.add(a + t[:, None] * (b - a))
        q = rng.uniform(-10, 1034, (100_000, 2))
        got = cover.covered(q, 2.0)
        tree = cKDTree(cover._q(np.concatenate(cover.parts)), boxsize=[1024, 1024] if wrap else None)
        d, _ = tree.query(cover._q(q), distance_upper_bound=2.0 * (1 + 1e-9))
        assert np.array_equal(got, d <= 2.0)


@needs_jit
def test_points_piled_far_more_densely_than_curves_go_to_the_tree(monkeypatch):
    """Thousands of points in a few cells would make each query scan them all: the tree answers then."""
    calls = []
    monkeypatch.setattr(Cover, "_covered_compiled", lambda self, pts, tol: calls.append(1))
    cover = Cover((6, 6), False, 1.0)
    cover.add(np.random.default_rng(0).uniform(0, 6, (coverage.MAX_PER_CELL * 9 + 1, 2)))
    assert cover.covered(np.array([[3.0, 3.0]])).tolist() == [True]
    assert not calls
