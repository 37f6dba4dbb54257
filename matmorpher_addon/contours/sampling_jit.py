# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.sampling`: bilinear interpolation at scattered points. Uses no bpy.

Per point: the coordinate wrapped into the image (periodic) or clamped to it, the four texels
around it and their weights, as ``scipy.ndimage.map_coordinates(order=1)`` with ``mode="grid-wrap"``
or ``"nearest"`` computes them (the same values up to the order of the four products' sum).
"""

from __future__ import annotations

import math

import numpy as np

from .. import jit

__all__ = ["bilinear_at", "bilinear_flat"]


@jit.kernel
def _corner(c, n, wrap):
    """Lower texel, upper texel and the upper one's weight along one axis of n texels."""
    if 0.0 <= c and c < n - 1:  # inside: what both border rules give, without the wrap's division
        i0 = int(c)
        return i0, i0 + 1, c - i0
    if wrap:
        c = c - n * math.floor(c / n)
        i0 = int(math.floor(c))
        if i0 >= n:  # c rounded up to n
            i0 = n - 1
        t = c - i0
        i1 = i0 + 1
        if i1 >= n:
            i1 -= n
        return i0, i1, t
    if c <= 0.0:
        return 0, 0, 0.0
    if c >= n - 1:
        return n - 1, n - 1, 0.0
    i0 = int(math.floor(c))
    return i0, i0 + 1, c - i0


@jit.kernel
def bilinear_at(img, y, x, wrap):
    """The image interpolated bilinearly at one point (row ``y``, column ``x``)."""
    h, w = img.shape
    r0, r1, ty = _corner(y, h, wrap)
    c0, c1, tx = _corner(x, w, wrap)
    return ((1.0 - ty) * ((1.0 - tx) * img[r0, c0] + tx * img[r0, c1])
            + ty * ((1.0 - tx) * img[r1, c0] + tx * img[r1, c1]))


@jit.kernel
def bilinear_flat(img, y, x, wrap):
    """The image interpolated bilinearly at the points (y[k], x[k]).

    Parameters
    ----------
    img : (H, W) float64 ndarray
    y, x : (N,) float64 ndarray
        Rows and columns, pixel centres at integers.
    wrap : bool
        Periodic borders; else clamped to the edge.

    Returns
    -------
    (N,) float64 ndarray
    """
    out = np.empty(y.shape[0])
    for k in range(y.shape[0]):
        out[k] = bilinear_at(img, y[k], x[k], wrap)
    return out
