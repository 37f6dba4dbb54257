# SPDX-License-Identifier: GPL-3.0-or-later
"""Exact nearest neighbours of moving points (``transport/neighbours.py`` and its twin ``neighbours_jit.py``):
the cache, the ring search, the compiled and NumPy paths against the kd-tree."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from matmorpher.matmorpher_addon import jit
from matmorpher.matmorpher_addon.transport.neighbours import NeighbourCache
from transport_cases import line_network


def test_neighbour_cache_is_exact_on_subsets_and_seeded_points():
    """The kNN cache (point subsets, seeding from a neighbour, moving points) equals a fresh kd-tree query."""
    rng = np.random.default_rng(11)
    Q = rng.random((3000, 2))
    P = rng.random((900, 2))
    tree = cKDTree(Q)
    cache = NeighbourCache(5, len(P))
    sub = np.arange(0, len(P), 3)
    X = P.copy()
    for it in range(6):
        X = np.clip(X + rng.normal(0, 0.004, X.shape), 0, 1)
        rows = sub if it < 3 else None
        if it == 3:
            cache.seed((np.arange(len(P)) // 3) * 3)
        Xr = X if rows is None else X[rows]
        d, j = cache.forward(tree, Xr, Q, rows)
        d_ref, j_ref = tree.query(Xr, k=5)
        # the neighbours are exact; their distances are the float32 ones that chose them
        np.testing.assert_array_equal(np.sort(j, axis=1), np.sort(j_ref, axis=1))
        np.testing.assert_allclose(np.sort(d, axis=1), d_ref, rtol=0, atol=1e-6)
    np.testing.assert_allclose(cache.nearest(tree, X), tree.query(X, k=1)[0], rtol=0, atol=1e-6)


needs_jit = pytest.mark.skipif(not jit.available(), reason="numba not installed: only the NumPy path exists")


@needs_jit
def test_compiled_candidate_refresh_equals_numpy(monkeypatch):
    """The compiled kNN cache refresh gives the very same neighbours and distances as the NumPy code."""
    rng = np.random.default_rng(12)
    Q = rng.random((4000, 2))
    P = rng.random((1500, 2))
    tree = cKDTree(Q)
    runs = {}
    for use in (True, False):
        monkeypatch.setattr(jit, "_DISABLED", None if use else "switched off by the test")
        cache = NeighbourCache(7, len(P))
        X = P.copy()
        out = []
        for it in range(5):
            X = np.clip(X + np.random.default_rng(it).normal(0, 0.003, X.shape), 0, 1)
            out.append(cache.forward(tree, X, Q))
        runs[use] = (out, cache.requeried)
    for (d1, j1), (d2, j2) in zip(runs[True][0], runs[False][0]):
        np.testing.assert_array_equal(j1, j2)
        np.testing.assert_array_equal(d1, d2)
    assert runs[True][1] == runs[False][1]


def test_nearest_points_equal_the_kd_tree(monkeypatch):
    """The compiled grid search gives the kd-tree's exact nearest points: clustered, outside the square,
    duplicated, a single point, more queries than points; and the NumPy path (the kd-tree) the same."""
    from matmorpher.matmorpher_addon.transport.neighbours import nearest_points

    rng = np.random.default_rng(4)
    P = line_network()
    cases = [(P + rng.normal(0, 0.003, P.shape), rng.random((5000, 2))),
             (np.clip(P * 1.2 - 0.1, -0.15, 1.15), rng.random((3000, 2))),   # some points outside [0, 1]²
             (np.repeat(P[:50], 3, axis=0), P[::7]),
             (P[:1], rng.random((100, 2))),
             (rng.random((20, 2)) * 0.05 + 0.9, rng.random((9000, 2)))]      # one corner holds all points
    for use in (True, False):
        monkeypatch.setattr(jit, "_DISABLED", None if use else "switched off by the test")
        for X, q in cases:
            d, i = nearest_points(X, q)
            d0, i0 = cKDTree(X).query(q, k=1)
            np.testing.assert_allclose(d, d0, rtol=0, atol=1e-15)
            assert np.allclose(np.hypot(*(X[i] - q).T), d0, rtol=0, atol=1e-15)


@needs_jit
def test_ring_search_stops_at_the_nearest_unscanned_cell():
    """``knn_in_cells`` stops once no unscanned cell can hold a nearer point (the nearest side of the
    scanned square of cells, not r cell widths): the kd-tree's k nearest on points and queries that
    sit on and just beside the cell boundaries, far outside the square, and in a sparse corner."""
    from matmorpher.matmorpher_addon.transport.neighbours import _CellGrid

    rng = np.random.default_rng(9)
    g = 40
    lattice = np.stack(np.meshgrid(np.arange(g + 1) / g, np.arange(g + 1) / g), -1).reshape(-1, 2)
    points = np.concatenate([lattice[rng.random(len(lattice)) < 0.35], rng.random((600, 2)) * 0.3 + 0.7,
                             [[1.3, 0.5], [-0.2, 0.1]]])
    near_edges = np.concatenate([lattice + rng.choice([-1e-9, 1e-9, 0.0], lattice.shape),
                                 rng.random((3000, 2)), rng.random((200, 2)) * 1.6 - 0.3])
    tree = cKDTree(points)
    for k in (1, 8):
        grid = _CellGrid.build(points)
        d, j = grid.knn(np.clip(near_edges, -0.3, 1.3), np.arange(len(near_edges)), k)
        d0, _ = tree.query(np.clip(near_edges, -0.3, 1.3), k=k)
        np.testing.assert_allclose(d, d0.reshape(d.shape), rtol=0, atol=1e-15)


def test_neighbour_cache_queries_equal_with_and_without_kernels(monkeypatch):
    """The cache's fresh queries (the compiled grid search, or the kd-tree) give the very same neighbours
    and distances, on a moving point set that needs requeries every step."""
    rng = np.random.default_rng(21)
    Q = rng.random((6000, 2))
    positions = [rng.random((2500, 2))]
    for _ in range(3):
        positions.append(np.clip(positions[-1] + rng.normal(0, 0.01, positions[-1].shape), 0, 1))
    tree = cKDTree(Q)
    runs = {}
    for use in (True, False):
        monkeypatch.setattr(jit, "_DISABLED", None if use else "switched off by the test")
        cache = NeighbourCache(7, len(positions[0]))
        runs[use] = ([cache.forward(tree, X, Q) for X in positions], list(cache.requeried))
    for (d1, j1), (d0, j0) in zip(runs[True][0], runs[False][0]):
        np.testing.assert_array_equal(j1, j0)
        np.testing.assert_array_equal(d1, d0)
    assert runs[True][1] == runs[False][1] and sum(runs[True][1][1:]) > 0
