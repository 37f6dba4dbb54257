# SPDX-License-Identifier: GPL-3.0-or-later
"""Exact k nearest neighbours of moving points, reusing earlier answers; the nearest point of a moving
set. Uses no bpy.

The exactness test and the ring search: ``docs/design/formulas.md`` ("Transport grid", "Solving").
"""

from __future__ import annotations

import logging

import numpy as np
from scipy.spatial import cKDTree

from .. import jit
from . import neighbours_jit
from ..parallel import default_threads, map_bands

log = logging.getLogger(__name__)

__all__ = ["NeighbourCache", "CACHE_EXTRA", "nearest_points"]


class NeighbourCache:
    """Exact k nearest neighbours of moving query points, reusing earlier kd-tree answers.

    Each query point keeps the ``kc > k`` nearest targets of the position it was
    last queried at (centre x0, radius r = distance to the kc-th). At a new
    position x, with shift σ = ‖x - x0‖ and d_k the k-th smallest distance among
    the kept candidates, every target within d_k of x lies within d_k + σ ≤ r of
    x0, i.e. among the candidates: the answer is exact. Points failing the test
    (or never queried) are queried again (the compiled ring search, else the kd-tree). Queries may
    be for any subset ``rows`` of the n points (coarse-to-fine iterations); distances are computed
    in float32 (returned as float64).

    Parameters
    ----------
    k : int
        Neighbours per point.
    n : int
        Number of query points (all of P).
    extra : int
        Candidates kept beyond the k (:data:`CACHE_EXTRA` in the solve).
    """

    def __init__(self, k: int, n: int, extra: int = 6):
        self.k = k
        self.n = n
        self.extra = extra
        self.cand = None
        self.requeried: list[int] = []
        self._grid = None   # the targets bucketed for the compiled search (built at the first query)

    def forward(self, tree: cKDTree, X: np.ndarray, targets: np.ndarray,
                rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The k nearest targets of the points X, nearest first.

        Parameters
        ----------
        tree : cKDTree
            A kd-tree of ``targets`` (the same targets at every call).
        X : (len(rows), 2) ndarray
            The query points' current positions, UV.
        targets : (m, 2) ndarray
            The targets Q, UV.
        rows : (len(X),) int ndarray, optional
            Which of the n points X holds (all when None).

        Returns
        -------
        d : (len(X), k) float64 ndarray
            Distances (computed in float32), UV.
        j : (len(X), k) int32 ndarray
            Indices into ``targets``.
        """
        k = self.k
        kc = min(k + self.extra, tree.n)
        if self.cand is None:
            self.tx = targets[:, 0].astype(np.float32)
            self.ty = targets[:, 1].astype(np.float32)
            self.cand = np.zeros((self.n, kc), dtype=np.int32)
            self.radius = np.full(self.n, -1.0, dtype=np.float32)   # never queried: always fails
            self.x0 = np.zeros((self.n, 2), dtype=np.float32)
        rows = np.arange(self.n) if rows is None else rows
        X32 = X.astype(np.float32)
        radius = self.radius[rows]
        fresh = radius < 0
        if fresh.all():
            bad = np.arange(len(rows))
            d2 = np.empty((len(rows), kc), dtype=np.float32)
            cand = np.empty((len(rows), kc), dtype=np.int32)
        else:
            cand, d2, bad = self._refresh(X32, rows, radius, fresh, k, tree.n)
        if len(bad):
            d, j = self._query(tree, targets, X, bad, kc)
            cand[bad] = j
            d2[bad] = d * d
            rb = rows[bad]
            self.x0[rb] = X32[bad]
            self.radius[rb] = d[:, -1]
        self.cand[rows] = cand
        self.requeried.append(len(bad))
        j = cand[:, :k]
        # the float32 distances that chose the neighbours (the weights are float32 anyway):
        # no second gather of the targets
        d = np.sqrt(d2[:, :k], dtype=np.float64)
        return d, j

    def _query(self, tree: cKDTree, targets: np.ndarray, X: np.ndarray, bad: np.ndarray, kc: int):
        """The kc nearest targets of the points X[bad], nearest first: the compiled ring search over
        the targets (bucketed once; exact, the kd-tree's very answers), else the kd-tree."""
        if self._grid is None:
            self._grid = _CellGrid.build(targets) or False
        found = self._grid.knn(X, bad, kc) if self._grid else None
        if found is not None:
            return found
        d, j = tree.query(X[bad], k=kc, workers=-1 if len(bad) >= _THREADED_QUERY else 1)
        if kc == 1:
            d, j = d[:, None], j[:, None]
        return d, j

    def _refresh(self, X32, rows, radius, fresh, k, n_targets):
        """The cached candidates of ``rows`` at the points X32, sorted by (distance², index), their
        float32 distances², and the rows whose k nearest may lie outside the candidates."""
        cand = self.cand[rows]
        if jit.available():
            # the same arithmetic and order as the NumPy code below, in one compiled loop per point
            d2 = np.empty(cand.shape, np.float32)
            badm = np.empty(len(rows), np.bool_)
            try:
                nbad = jit.call(neighbours_jit.refresh_candidates, self.tx, self.ty, cand, X32, self.x0[rows],
                                radius, k, n_targets, d2, badm)
            except jit.KernelFailure as exc:
                jit.fall_back(log, "transport", exc)
                nbad = 0
            if nbad:
                return cand, d2, np.nonzero(badm)[0]
            # a failure, or no bad row (nbad = 0): the NumPy code below, which recomputes the same answer
            # (returning here when nbad = 0 would save that time)
            cand = self.cand[rows]
        kc = cand.shape[1]
        shift = np.sqrt(((X32 - self.x0[rows]) ** 2).sum(1))
        d2 = (self.tx[cand] - X32[:, :1]) ** 2 + (self.ty[cand] - X32[:, 1:]) ** 2
        # sort each row by distance, carrying the candidate along: non-negative float32 bits
        # order like the floats, so one sort of (d² bits << 32 | index) sorts both
        key = (d2.view(np.uint32).astype(np.uint64) << np.uint64(32)) | cand.view(np.uint32)
        key.sort(axis=1)
        d2 = (key >> np.uint64(32)).astype(np.uint32).view(np.float32)
        cand = (key & np.uint64(0xFFFFFFFF)).astype(np.uint32).view(np.int32)
        bad = np.nonzero(fresh | ((np.sqrt(d2[:, k - 1]) + shift > radius * (1 - 1e-5))
                                  & (kc < n_targets)))[0]
        return cand, d2, bad

    def seed(self, donor: np.ndarray) -> None:
        """Points never queried borrow the candidates, centre and radius of ``donor[i]`` (a
        queried point nearby, e.g. its neighbour along the curve): still exact, since the test
        only needs the candidates to be the kc nearest of *some* centre x0 with radius r."""
        if self.cand is None:
            return
        new = np.nonzero(self.radius < 0)[0]
        src = donor[new]
        ok = self.radius[src] >= 0
        new, src = new[ok], src[ok]
        self.cand[new] = self.cand[src]
        self.x0[new] = self.x0[src]
        self.radius[new] = self.radius[src]

    def nearest(self, tree: cKDTree, X: np.ndarray) -> np.ndarray:
        """Exact distance of every point X (all n) to its nearest target, from the candidates."""
        X32 = X.astype(np.float32)
        d2 = ((self.tx[self.cand] - X32[:, :1]) ** 2 + (self.ty[self.cand] - X32[:, 1:]) ** 2).min(axis=1)
        d = np.sqrt(d2).astype(np.float64)
        shift = np.sqrt(((X32 - self.x0) ** 2).sum(1))
        bad = np.nonzero((d + shift > self.radius * (1 - 1e-5)) & (self.cand.shape[1] < tree.n))[0]
        if len(bad):
            d[bad] = tree.query(X[bad], k=1, workers=-1)[0]
        return d


CACHE_EXTRA = 6


_THREADED_QUERY = 4000
"""kd-tree queries of fewer points run on one thread (starting the worker threads costs more)."""


def nearest_points(X: np.ndarray, queries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The nearest point of X (n, 2) to every query (m, 2, in [0, 1]²): distances and indices.

    The reverse pairs of every other iteration and the final registration need this for a new
    X each time (the moved points), so a kd-tree would be built for one query pass. With the
    compiled kernels the points are bucketed into a grid of about two per cell and each
    query scans rings of cells outwards until no unscanned cell can hold a nearer point
    (``neighbours_jit.knn_in_cells`` with k = 1: exact, the same answers as ``cKDTree.query(k=1)``
    up to the order of exact ties). Without them: ``cKDTree``.

    Parameters
    ----------
    X : (n, 2) array_like
        The points searched (the moved points).
    queries : (m, 2) array_like
        The query points, in [0, 1]² (X may stray outside).

    Returns
    -------
    ((m,) float64 ndarray, (m,) int ndarray)
        Distances and indices into X.
    """
    X = np.asarray(X, np.float64)
    queries = np.asarray(queries, np.float64)
    grid = _CellGrid.build(X) if len(X) and len(queries) else None
    found = grid.knn(queries, np.arange(len(queries)), 1) if grid is not None else None
    if found is not None:
        return found[0][:, 0], found[1][:, 0]
    return cKDTree(X, balanced_tree=False, compact_nodes=False).query(queries, k=1, workers=-1)


class _CellGrid:
    """Points bucketed into a g × g grid of cells (about two per cell) for the compiled ring search
    (``neighbours_jit.bucket_points`` / ``knn_in_cells``)."""

    def __init__(self, points: np.ndarray):
        self.g = max(1, int(np.sqrt(len(points) / 2.0)))
        self.px = np.ascontiguousarray(points[:, 0], np.float64)
        self.py = np.ascontiguousarray(points[:, 1], np.float64)
        self.start = np.empty(self.g * self.g + 1, np.int64)
        self.order = np.empty(len(points), np.int64)

    @classmethod
    def build(cls, points: np.ndarray) -> "_CellGrid | None":
        """The grid of ``points`` ((n, 2), n ≥ 1), or None without the compiled kernels (or after one failed)."""
        if not jit.available():
            return None
        grid = cls(points)
        try:
            jit.call(neighbours_jit.bucket_points, grid.px, grid.py, grid.g, grid.start, grid.order)
        except jit.KernelFailure as exc:
            jit.fall_back(log, "transport", exc)
            return None
        return grid

    def knn(self, queries: np.ndarray, rows: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The k nearest points of the grid (nearest first) of the queries ``rows`` of ``queries`` (m, 2):
        (len(rows), k) distances and indices, or None after a kernel failure. In bands of rows on the
        engine's threads when there are enough."""
        qx = np.ascontiguousarray(queries[:, 0], np.float64)
        qy = np.ascontiguousarray(queries[:, 1], np.float64)
        d = np.empty((len(rows), k))
        j = np.empty((len(rows), k), np.int64)
        bands = max(1, min(default_threads(), len(rows) // _THREADED_QUERY))
        edges = [len(rows) * b // bands for b in range(bands + 1)]

        def band(b):
            lo, hi = edges[b], edges[b + 1]
            try:
                jit.call(neighbours_jit.knn_in_cells, self.px, self.py, self.g, self.start, self.order, qx, qy, k,
                         rows[lo:hi], d[lo:hi], j[lo:hi])
            except jit.KernelFailure as exc:
                jit.fall_back(log, "transport", exc)
                return False
            return True

        return (d, j) if all(map_bands(band, range(bands))) else None
