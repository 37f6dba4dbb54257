# SPDX-License-Identifier: GPL-3.0-or-later
"""The inverse of a transport grid (``transport/inversion.py``)."""

from __future__ import annotations

import numpy as np

from matmorpher.matmorpher_addon import transport as tg
from transport_cases import smooth_warp


def test_invert_grid_round_trip():
    N = 20
    u = tg.identity_grid(N).reshape(-1, 2)
    g = smooth_warp(u, 0.02).reshape(N, N, 2)
    inv, resid = tg.invert_grid(g)
    assert resid < 1e-9
    back = tg.evaluate_grid(g, inv.reshape(-1, 2))
    np.testing.assert_allclose(back, u, atol=1e-9)


def test_invert_grid_strong_compression_stays_fold_free():
    N = 33
    u = tg.identity_grid(N)
    c = 0.95   # derivative 1 - c cos(2πx): compresses 20x around x = 0 and 1, stretches around 0.5

    def warp(t):
        return t - c * np.sin(2 * np.pi * t) / (2 * np.pi)
    g = np.stack([warp(u[..., 0]), warp(u[..., 1])], axis=-1)
    assert tg.grid_jacobians(g).min() > 0
    inv, resid = tg.invert_grid(g)
    assert resid < 1e-3
    assert (tg.grid_jacobians(inv) > 0).all()
    # compare with the exact 1-D inverse at the vertices
    t = np.linspace(0, 1, 20001)
    exact = np.interp(u[..., 0], warp(t), t)
    assert np.abs(inv[..., 0] - exact).max() < 0.02
