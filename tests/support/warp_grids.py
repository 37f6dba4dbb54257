# SPDX-License-Identifier: GPL-3.0-or-later
"""Transport grids for the tests of the inverse warp and its rasteriser (test-only)."""

from __future__ import annotations

import numpy as np


def rest_grid(n):
    s = np.linspace(0.0, 1.0, n)
    u, v = np.meshgrid(s, s)
    return np.stack([u, v], -1)


def smooth_grid(n, amp=0.03):
    """A periodic smooth deformation of the unit square (tiles exactly)."""
    r = rest_grid(n)
    u, v = r[..., 0], r[..., 1]
    du = amp * np.sin(2 * np.pi * u) * np.cos(2 * np.pi * v) + 0.5 * amp * np.sin(2 * np.pi * (u + 2 * v))
    dv = amp * np.cos(2 * np.pi * u + 1.0) * np.sin(2 * np.pi * v) + 0.02
    return r + np.stack([du, dv], -1)


def random_periodic_grid(n, grad, seed=0, kmax=3):
    """Sum of random low-frequency periodic waves, scaled so that max |∂d/∂u|, |∂d/∂v| = ``grad``."""
    rng = np.random.default_rng(seed)
    r = rest_grid(n)
    d = np.zeros((n, n, 2))
    for c in range(2):
        for _ in range(6):
            kx, ky = rng.integers(-kmax, kmax + 1, 2)
            if kx == 0 and ky == 0:
                continue
            d[..., c] += rng.normal() * np.sin(2 * np.pi * (kx * r[..., 0] + ky * r[..., 1]) + rng.uniform(0, 6.3))
    g = max(np.abs(np.diff(d, axis=0)).max(), np.abs(np.diff(d, axis=1)).max()) * (n - 1)
    return r + d * (grad / g)
