# SPDX-License-Identifier: GPL-3.0-or-later
"""The 3 × 3 median of ``multiscale_contours.median3`` as a compiled kernel. Uses no bpy.

The NumPy code runs a sorting network over whole-image arrays (some twenty passes of
float64 temporaries); this kernel runs the same network texel by texel in one pass over
the padded image. A median is a selection, not arithmetic, so both give the same values.
Without Numba (``jit.available()`` False) the NumPy code runs.
"""

from __future__ import annotations

import numpy as np

from ..jit import kernel as _jit

__all__ = ["median3_padded"]


@_jit
def median3_padded(p):
    """3 × 3 median of the (H + 2, W + 2) padded image ``p``: (H, W) float64.

    Per row: each column's vertical triple sorted into (lo, mid, hi); per texel the median is
    med(max of the three lows, med of the three mids, min of the three highs), the network of the
    NumPy code."""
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
