# SPDX-License-Identifier: GPL-3.0-or-later
"""Synthetic contour point sets with known answers for the transport's tests (test-only)."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

__all__ = ["line_network", "smooth_warp", "mean_nearest"]


def line_network(spacing=1 / 8, step=1 / 512):
    """Points on horizontal and vertical lines: a synthetic contour set in UV."""
    t = np.arange(0, 1, step) + step / 2
    c = np.arange(spacing / 2, 1, spacing)
    a = np.stack(np.meshgrid(c, t), -1).reshape(-1, 2)
    return np.concatenate([a, a[:, ::-1]])


def smooth_warp(p, amp):
    """A smooth periodic deformation that keeps the square's edges sliding."""
    x, y = p[:, 0], p[:, 1]
    return np.stack([x + amp * np.sin(2 * np.pi * x) * np.cos(2 * np.pi * y),
                     y + amp * np.sin(2 * np.pi * y) * np.cos(2 * np.pi * x)], 1)


def mean_nearest(X, Y):
    return float(cKDTree(Y).query(X)[0].mean())
