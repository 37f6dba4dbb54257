# SPDX-License-Identifier: GPL-3.0-or-later
"""The one place where image-array indices and UV coordinates are converted. Uses no bpy.

Engine images are arrays ``[row, col, channel]`` with row 0 at the top, as files
store them. UV follows Blender: origin at the bottom-left corner of the image,
u to the right, v up, the image covering [0, 1]^2. Texel (row r, col c) has its
centre at ``u = (c + 0.5) / W``, ``v = 1 - (r + 0.5) / H``.

Continuous pixel coordinates follow the IPOL convention used by the contour
detector: ``x = column``, ``y = row``, pixel centres at integers.
"""

from __future__ import annotations

import numpy as np


def texel_centres_uv(height: int, width: int, rows: tuple[int, int] | None = None) -> np.ndarray:
    """UV of every texel centre: ((c + 0.5)/W, 1 − (r + 0.5)/H), row 0 at the top.

    Parameters
    ----------
    height, width : int
    rows : (int, int), optional
        Only the rows ``r0 <= r < r1`` (the same values as those rows of the whole array).

    Returns
    -------
    (height, width, 2) float64 ndarray
        ``(r1 - r0, width, 2)`` with ``rows``.
    """
    r0, r1 = (0, height) if rows is None else rows
    u = (np.arange(width) + 0.5) / width
    v = 1.0 - (np.arange(r0, r1) + 0.5) / height
    uu, vv = np.meshgrid(u, v)
    return np.stack([uu, vv], axis=-1)


def pixel_xy_to_uv(xy: np.ndarray, height: int, width: int) -> np.ndarray:
    """IPOL pixel coordinates (x = col, y = row, centres at integers) to UV.

    Parameters
    ----------
    xy : (..., 2) array_like
    height, width : int
        The image's size.

    Returns
    -------
    (..., 2) float64 ndarray
    """
    xy = np.asarray(xy, dtype=np.float64)
    u = (xy[..., 0] + 0.5) / width
    v = 1.0 - (xy[..., 1] + 0.5) / height
    return np.stack([u, v], axis=-1)


def uv_to_pixel_xy(uv: np.ndarray, height: int, width: int) -> np.ndarray:
    """UV to IPOL pixel coordinates (x = col, y = row, centres at integers): the inverse of :func:`pixel_xy_to_uv`.

    Parameters
    ----------
    uv : (..., 2) array_like
    height, width : int
        The image's size.

    Returns
    -------
    (..., 2) float64 ndarray
    """
    uv = np.asarray(uv, dtype=np.float64)
    x = uv[..., 0] * width - 0.5
    y = (1.0 - uv[..., 1]) * height - 0.5
    return np.stack([x, y], axis=-1)
