# SPDX-License-Identifier: GPL-3.0-or-later
"""Edge points of the smooth contour detector (§2.1–2.3): Gaussian pre-filter, difference image,
central-difference gradient, non-maximum suppression with a one-axis sub-pixel correction."""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from ... import jit as _jit
from . import kernels_jit as _kernels
from .constants import SIGMA, TAU


def _gaussian_kernel() -> np.ndarray:
    r = math.ceil(SIGMA * math.sqrt(2.0 * 3.0 * math.log(10.0)))
    t = np.arange(-r, r + 1, dtype=np.float64)
    k = np.exp(-t * t / (2.0 * SIGMA * SIGMA))
    return k / k.sum()


def _edge_points(image: np.ndarray, compiled: bool = False):
    """The difference image D and the edge points of §2.3 in column-major order:
    (D, px, py, ix, iy, gx, gy); ``compiled``: gradient and selection by the kernel (same values)."""
    Y, X = image.shape
    k = _gaussian_kernel()
    G = ndimage.correlate1d(image, k, axis=1, mode="reflect")
    G = ndimage.correlate1d(G, k, axis=0, mode="reflect")
    D = image - G
    if compiled and X >= 5 and Y >= 5:
        return (D,) + tuple(_jit.call(_kernels.edge_points, G))
    gx = np.zeros_like(G)
    gy = np.zeros_like(G)
    gx[:, 1:-1] = G[:, 2:] - G[:, :-2]
    gy[1:-1, :] = G[2:, :] - G[:-2, :]
    m = np.sqrt(gx * gx + gy * gy)
    if X < 5 or Y < 5:
        e = np.zeros(0, np.int64)
        return D, e.astype(float), e.astype(float), e, e, e.astype(float), e.astype(float)
    c = m[2:-2, 2:-2]
    left, right = m[2:-2, 1:-3], m[2:-2, 3:-1]
    up, down = m[1:-3, 2:-2], m[3:-1, 2:-2]
    H = (c - left >= TAU) & ~(right - c >= TAU)
    V = (c - up >= TAU) & ~(down - c >= TAU)
    agx = np.abs(gx[2:-2, 2:-2])
    agy = np.abs(gy[2:-2, 2:-2])
    both = H & V
    along_x_both = np.minimum(left, right) < np.minimum(up, down)
    use_x = (both & along_x_both) | (H & ~V & (agx >= agy))
    use_y = (both & ~along_x_both) | (V & ~H & (agy >= agx))
    edge = use_x | use_y
    # column-major order: x outer, y inner
    ex, ey = np.nonzero(edge.T)
    ux = use_x.T[ex, ey]
    cc = c.T[ex, ey]
    a = np.where(ux, left.T[ex, ey], up.T[ex, ey])
    b = np.where(ux, right.T[ex, ey], down.T[ex, ey])
    delta = (a - b) / (2.0 * (a - 2.0 * cc + b))
    ix = ex + 2
    iy = ey + 2
    px = ix + np.where(ux, delta, 0.0)
    py = iy + np.where(ux, 0.0, delta)
    return D, px, py, ix.astype(np.int64), iy.astype(np.int64), gx[iy, ix], gy[iy, ix]
