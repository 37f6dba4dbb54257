# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.coverage`: the "within a distance of a kept point" test on a grid of cells
instead of a k-d tree. Uses no bpy.

The kept points are sorted into square cells (a counting sort); a query looks at the cells within
its distance and stops at the first point close enough. Distances are Euclidean, periodic across the
tile when wrapping, as ``scipy.spatial.cKDTree(boxsize=...)`` measures them.
"""

from __future__ import annotations

import math

import numpy as np

from .. import jit

__all__ = ["cell_index", "any_within"]


@jit.kernel
def _cell(c, size, n):
    """The cell, of ``n`` along the axis, holding coordinate ``c`` (clamped to the first or last)."""
    k = int(math.floor(c / size))
    return min(max(k, 0), n - 1)


@jit.kernel
def _neighbour(c, d, n, wrap):
    """Cell c + d of n along an axis: periodic, or −1 past the ends."""
    g = c + d
    if wrap:
        return g % n
    return g if 0 <= g < n else -1


@jit.kernel
def cell_index(pts, size, nx, ny):
    """The points sorted by cell.

    Parameters
    ----------
    pts : (N, 2) float64 ndarray
        (x, y) points.
    size : float
        Side of a cell.
    nx, ny : int
        Cells along x and y.

    Returns
    -------
    sorted_pts : (N, 2) float64 ndarray
        The points, those of cell 0 first (cells numbered row by row).
    first : (nx · ny + 1,) int64 ndarray
        The points of cell k are ``sorted_pts[first[k]:first[k + 1]]``.
    """
    n = pts.shape[0]
    cell = np.empty(n, np.int64)
    first = np.zeros(nx * ny + 1, np.int64)
    for i in range(n):
        c = _cell(pts[i, 1], size, ny) * nx + _cell(pts[i, 0], size, nx)
        cell[i] = c
        first[c + 1] += 1
    for k in range(nx * ny):
        first[k + 1] += first[k]
    fill = first[:-1].copy()
    out = np.empty((n, 2))
    for i in range(n):
        c = cell[i]
        out[fill[c], 0] = pts[i, 0]
        out[fill[c], 1] = pts[i, 1]
        fill[c] += 1
    return out, first


@jit.kernel
def any_within(sorted_pts, first, size, nx, ny, q, tol, wrap, w, h):
    """Whether each query point lies within ``tol`` of one of the indexed points.

    Parameters
    ----------
    sorted_pts, first
        As :func:`cell_index` returns them.
    size : float
        Side of a cell.
    nx, ny : int
        Cells along x and y.
    q : (Q, 2) float64 ndarray
        Query points (x, y), in the same frame as the indexed points.
    tol : float
        Distance.
    wrap : bool
        Periodic distances on a ``w`` × ``h`` tile (the points lie in [0, w) × [0, h)).
    w, h : float
        The tile's size.

    Returns
    -------
    (Q,) bool ndarray
    """
    out = np.zeros(q.shape[0], np.bool_)
    r = int(tol // size) + 1
    for i in range(q.shape[0]):
        qx, qy = q[i, 0], q[i, 1]
        cx, cy = _cell(qx, size, nx), _cell(qy, size, ny)
        found = False
        for dy in range(-r, r + 1):
            gy = _neighbour(cy, dy, ny, wrap)
            if gy < 0:
                continue
            for dx in range(-r, r + 1):
                gx = _neighbour(cx, dx, nx, wrap)
                if gx < 0:
                    continue
                c = gy * nx + gx
                for k in range(first[c], first[c + 1]):
                    ex = abs(sorted_pts[k, 0] - qx)
                    ey = abs(sorted_pts[k, 1] - qy)
                    if wrap:
                        ex = min(ex, w - ex)
                        ey = min(ey, h - ey)
                    if math.sqrt(ex * ex + ey * ey) <= tol:
                        found = True
                        break
                if found:
                    break
            if found:
                break
        out[i] = found
    return out
