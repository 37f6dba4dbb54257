# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.relocation`: the separable Gaussian smoothing of the fine image. Uses no bpy.

The same filter as ``scipy.ndimage.gaussian_filter`` with the weights :mod:`.relocation` computes
(the columns filtered first, then the rows; borders periodic or mirrored as SciPy's ``"wrap"`` and
``"mirror"``), the same values up to the order of the sums.
"""

from __future__ import annotations

import numpy as np

from .. import jit

__all__ = ["separable_filter"]


@jit.kernel
def _source(i, n, wrap):
    """The texel that index i (possibly outside 0..n−1) reads: periodic, or mirrored about the end texels."""
    if n == 1:
        return 0
    if wrap:
        return i % n
    period = 2 * n - 2
    i = abs(i) % period
    return period - i if i >= n else i


@jit.kernel
def separable_filter(img, weights, wrap):
    """The image correlated with ``weights`` along its columns, then along its rows.

    Parameters
    ----------
    img : (H, W) float64 ndarray
    weights : (2r + 1,) float64 ndarray
        Symmetric weights, centred.
    wrap : bool
        Periodic borders; else mirrored (d c b | a b c d | c b a).

    Returns
    -------
    (H, W) float64 ndarray
    """
    h, w = img.shape
    r = (weights.shape[0] - 1) // 2
    tmp = np.zeros((h, w))
    for i in range(h):
        for k in range(-r, r + 1):
            src = _source(i + k, h, wrap)
            wk = weights[k + r]
            for j in range(w):
                tmp[i, j] += wk * img[src, j]
    out = np.zeros((h, w))
    row = np.empty(w + 2 * r)
    for i in range(h):
        for j in range(-r, w + r):
            row[j + r] = tmp[i, _source(j, w, wrap)]
        # tap by tap over the whole row (a loop the compiler vectorises); each output still sums its
        # taps in order from 0, as one accumulator per output would
        line = out[i]
        for k in range(2 * r + 1):
            wk = weights[k]
            for j in range(w):
                line[j] += wk * row[j + k]
    return out
