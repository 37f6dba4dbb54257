# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.scale_pyramid`: the 3 × 3 median of ``median3``. Uses no bpy.

The same sorting network as the NumPy code, texel by texel in one pass over the padded image;
a median is a selection, not arithmetic, so both give the same values.
"""

from __future__ import annotations

import numpy as np

from .. import jit

__all__ = ["median3_padded"]


@jit.kernel
def median3_padded(p):
    """3 × 3 median of a padded image.

    Per row: each column's vertical triple sorted into (lo, mid, hi); per texel the median is
    med(max of the three lows, med of the three mids, min of the three highs), the network of
    ``scale_pyramid.median3``.

    Parameters
    ----------
    p : (H + 2, W + 2) float64 ndarray
        The image padded by one texel on every side.

    Returns
    -------
    (H, W) float64 ndarray
    """
    hp, wp = p.shape
    h, w = hp - 2, wp - 2
    out = np.empty((h, w))
    lo = np.empty(wp)
    mid = np.empty(wp)
    hi = np.empty(wp)
    for i in range(h):
        for j in range(wp):
            a = p[i, j]
            b = p[i + 1, j]
            c = p[i + 2, j]
            l0 = min(a, b)
            h0 = max(a, b)
            m0 = min(h0, c)
            hi[j] = max(h0, c)
            lo[j] = min(l0, m0)
            mid[j] = max(l0, m0)
        for j in range(w):
            maxlo = max(max(lo[j], lo[j + 1]), lo[j + 2])
            minhi = min(min(hi[j], hi[j + 1]), hi[j + 2])
            x, y, z = mid[j], mid[j + 1], mid[j + 2]
            medmid = max(min(x, y), min(max(x, y), z))
            out[i, j] = max(min(maxlo, medmid), min(max(maxlo, medmid), minhi))
    return out
