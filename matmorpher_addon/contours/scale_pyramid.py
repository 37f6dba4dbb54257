# SPDX-License-Identifier: GPL-3.0-or-later
"""The images the multi-scale detector runs on: edge-preserving averages of the detection image by 2
and 4 (3 × 3 medians, then 2 × 2 averages), and the map from a coarse image's pixels back to the fine
grid. Uses no bpy. Why medians: ``docs/design/smooth_contours.md`` §6.2."""

from __future__ import annotations

import logging

import numpy as np

from .. import jit
from . import scale_pyramid_jit

log = logging.getLogger(__name__)

__all__ = ["MEDIAN_PASSES", "coarse_image", "median3", "scale_images", "to_fine_grid"]

MEDIAN_PASSES = {2: 1, 4: 2}
"""3 × 3 median passes applied before the 2 × 2 average that makes scale f from scale f/2 (two passes: about a
5 × 5 median's footprint)."""


def coarse_image(img: np.ndarray, factor: int, *, wrap: bool = True) -> np.ndarray:
    """Area average of ``img`` by ``factor`` (exact f × f blocks when the sides divide, else anti-aliased).

    Parameters
    ----------
    img : (H, W) ndarray
    factor : int
        1 returns ``img`` itself.
    wrap : bool
        Tileable image (periodic filter in the anti-aliased case).

    Returns
    -------
    (H / f, W / f) float64 ndarray
    """
    if factor == 1:
        return img
    h, w = img.shape
    if h % factor == 0 and w % factor == 0:
        return img.reshape(h // factor, factor, w // factor, factor).mean(axis=(1, 3), dtype=np.float64)
    from skimage.transform import resize

    return resize(np.asarray(img, np.float64), (max(1, round(h / factor)), max(1, round(w / factor))), order=1,
                  mode="wrap" if wrap else "edge", anti_aliasing=True, preserve_range=True)


def to_fine_grid(curve: np.ndarray, fine_shape, coarse_shape) -> np.ndarray:
    """A coarse-scale curve in the pixel coordinates of the fine image (pixel centres at integers).

    Parameters
    ----------
    curve : (n, 2) ndarray
        (x, y) in the coarse image's pixels.
    fine_shape, coarse_shape : (int, int)
        (H, W) of the two images.

    Returns
    -------
    (n, 2) float64 ndarray
    """
    sy = fine_shape[0] / coarse_shape[0]
    sx = fine_shape[1] / coarse_shape[1]
    out = np.empty_like(curve, dtype=np.float64)
    out[:, 0] = (curve[:, 0] + 0.5) * sx - 0.5
    out[:, 1] = (curve[:, 1] + 0.5) * sy - 0.5
    return out


def median3(img: np.ndarray, *, wrap: bool = True) -> np.ndarray:
    """Exact 3 × 3 median (borders periodic, or mirrored like scipy's "reflect"), by a sorting network: sort
    each vertical triple, then the median is med(max of the lows, med of the mids, min of the highs) across
    the three columns (the values of ``scipy.ndimage.median_filter``). Runs in the compiled twin
    :func:`.scale_pyramid_jit.median3_padded` where Numba is available.

    Parameters
    ----------
    img : (H, W) array_like
    wrap : bool
        Periodic borders (tileable maps); else mirrored.

    Returns
    -------
    (H, W) float64 ndarray
    """
    p = np.pad(np.asarray(img, np.float64), 1, mode="wrap" if wrap else "symmetric")
    if jit.available() and min(p.shape) >= 3:
        try:  # the same network texel by texel, one pass (same values)
            return jit.call(scale_pyramid_jit.median3_padded, p)
        except jit.KernelFailure as exc:
            jit.fall_back(log, "3 x 3 median", exc)
    a, b, c = p[:-2], p[1:-1], p[2:]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    mid, hi = np.minimum(hi, c), np.maximum(hi, c)
    lo, mid = np.minimum(lo, mid), np.maximum(lo, mid)
    maxlo = np.maximum(np.maximum(lo[:, :-2], lo[:, 1:-1]), lo[:, 2:])
    minhi = np.minimum(np.minimum(hi[:, :-2], hi[:, 1:-1]), hi[:, 2:])
    m0, m1, m2 = mid[:, :-2], mid[:, 1:-1], mid[:, 2:]
    medmid = np.maximum(np.minimum(m0, m1), np.minimum(np.maximum(m0, m1), m2))
    return np.maximum(np.minimum(maxlo, medmid), np.minimum(np.maximum(maxlo, medmid), minhi))


def scale_images(img: np.ndarray, factors, *, wrap: bool = True) -> tuple[dict[int, np.ndarray], np.ndarray]:
    """The images the detector runs on at each factor, and the fine image's 3 × 3 median (shared with the
    relocation). Factor 2^k is made from factor 2^(k−1) by ``MEDIAN_PASSES`` 3 × 3 medians, then a 2 × 2 average;
    other factors by the f × f average of the fine median.

    Parameters
    ----------
    img : (H, W) ndarray
        The detection image (factor 1).
    factors : iterable of int
        The scales' factors (1, 2, 4, ...).
    wrap : bool
        Periodic borders.

    Returns
    -------
    (dict, ndarray)
        Factor → image (factor 1 is ``img`` itself), and the 3 × 3 median of ``img``.
    """
    need = [int(f) for f in factors if int(f) > 1]
    out: dict[int, np.ndarray] = {1: img}
    med1 = median3(img, wrap=wrap) if need else img
    prev, f = img, 1
    while f * 2 <= max(need, default=1):
        f *= 2
        src = med1
        if f > 2:
            src = prev
            for _ in range(MEDIAN_PASSES.get(f, MEDIAN_PASSES[4])):
                src = median3(src, wrap=wrap)
        prev = out[f] = coarse_image(src, 2, wrap=wrap)
    for f in need:
        if f not in out:
            out[f] = coarse_image(med1, f, wrap=wrap)
    return out, med1
