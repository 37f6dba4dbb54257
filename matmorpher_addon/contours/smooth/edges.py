# SPDX-License-Identifier: GPL-3.0-or-later
"""Edge points of the smooth contour detector (§2.1–2.3): Gaussian pre-filter, difference image,
central-difference gradient, non-maximum suppression with a one-axis sub-pixel correction."""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from ... import jit
from . import edges_jit
from .constants import SIGMA, TAU

__all__ = ["edge_points", "kernels_loaded"]


def kernels_loaded() -> bool:
    """Whether the detector's compiled kernels are already compiled or loaded in this process (else the
    first compiled detection loads them from the on-disk cache, or compiles them once per installation).

    Returns
    -------
    bool
        False without Numba (:func:`..jit.available`).
    """
    return jit.available() and bool(getattr(edges_jit.edge_points, "signatures", ()))


def _gaussian_kernel() -> np.ndarray:
    """The 9 taps of the pre-filter g_σ (§2.1): sampled, radius ⌈σ√(6 ln 10)⌉, normalised."""
    r = math.ceil(SIGMA * math.sqrt(2.0 * 3.0 * math.log(10.0)))
    t = np.arange(-r, r + 1, dtype=np.float64)
    k = np.exp(-t * t / (2.0 * SIGMA * SIGMA))
    return k / k.sum()


def edge_points(image: np.ndarray, compiled: bool = False):
    """The difference image D (§2.1) and the edge points of §2.3 in column-major order (x outer, y inner).

    Parameters
    ----------
    image : (Y, X) float64 ndarray
        Grey levels.
    compiled : bool
        Pre-filter, gradient and selection by :func:`.edges_jit.prefilter` and
        :func:`.edges_jit.edge_points` (the same values); a failure raises :class:`..jit.KernelFailure`
        (the detection falls back as a whole).

    Returns
    -------
    D : (Y, X) float64 ndarray
        ``image − g_σ ∗ image``.
    px, py : (E,) float64 ndarray
        Sub-pixel positions (x = column, y = row).
    ix, iy : (E,) int64 ndarray
        Their pixels.
    gx, gy : (E,) float64 ndarray
        The gradient of §2.2 there (central differences of the blurred image, without the ½).
    """
    Y, X = image.shape
    k = _gaussian_kernel()
    kernels = compiled and X >= 5 and Y >= 5
    if kernels:
        G = jit.call(edges_jit.prefilter, np.ascontiguousarray(image, np.float64), k)
    else:
        G = ndimage.correlate1d(ndimage.correlate1d(image, k, axis=1, mode="reflect"), k, axis=0, mode="reflect")
    D = image - G
    if kernels:
        return (D,) + tuple(jit.call(edges_jit.edge_points, G))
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
