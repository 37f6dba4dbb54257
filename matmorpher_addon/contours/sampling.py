# SPDX-License-Identifier: GPL-3.0-or-later
"""Bilinear samples of an image at many points, the values the relocation and the prolongation of
coarse curves read off the fine image. Uses no bpy.

The values are those of ``scipy.ndimage.map_coordinates(..., order=1)`` with the borders periodic
(``mode="grid-wrap"``, tileable maps) or clamped to the edge (``mode="nearest"``); the compiled twin
(:mod:`.sampling_jit`) computes the same interpolation point by point without SciPy's generic spline
machinery.
"""

from __future__ import annotations

import logging

import numpy as np

from .. import jit
from . import sampling_jit

log = logging.getLogger(__name__)

__all__ = ["bilinear"]


def bilinear(img: np.ndarray, y: np.ndarray, x: np.ndarray, wrap: bool) -> np.ndarray:
    """The image interpolated bilinearly at the points (``y``, ``x``) (rows, columns; pixel centres at
    integers).

    Parameters
    ----------
    img : (H, W) float64 ndarray
    y, x : ndarray
        Coordinates, any shape (the same for both), in pixels.
    wrap : bool
        Periodic borders; else each coordinate is clamped to the image.

    Returns
    -------
    float64 ndarray
        The values, the shape of ``y``.
    """
    y = np.asarray(y, np.float64)
    x = np.asarray(x, np.float64)
    if jit.available():
        try:
            out = jit.call(sampling_jit.bilinear_flat, np.ascontiguousarray(img, np.float64), y.ravel(),
                           x.ravel(), bool(wrap))
            return out.reshape(y.shape)
        except jit.KernelFailure as exc:
            jit.fall_back(log, "bilinear sampling", exc)
    from scipy import ndimage

    return ndimage.map_coordinates(img, np.stack([y.ravel(), x.ravel()]), order=1,
                                   mode="grid-wrap" if wrap else "nearest").reshape(y.shape)
