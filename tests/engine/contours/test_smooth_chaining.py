# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests of the chaining of edge points (contours/smooth/chaining.py, §2.4–2.6)."""

from __future__ import annotations

import numpy as np

from matmorpher.matmorpher_addon.contours.smooth import chaining
from matmorpher.matmorpher_addon.contours.smooth.base import SmoothContourStats
from matmorpher.matmorpher_addon.contours.smooth.edges import edge_points
from procedural_edges import tileable_texture


def test_chaining_links_are_consistent():
    img = tileable_texture(96)
    D, px, py, ix, iy, gx, gy = edge_points(img)
    stats = SmoothContourStats()
    nxt, prv = chaining._chain(img.shape, px, py, ix, iy, gx, gy, stats)
    has = np.nonzero(nxt >= 0)[0]
    assert np.array_equal(prv[nxt[has]], has)
    assert stats.links > 0
    # links join points at most two pixels apart (5x5 window), or bridge one removed corner
    d = np.maximum(np.abs(ix[nxt[has]] - ix[has]), np.abs(iy[nxt[has]] - iy[has]))
    assert d.max() <= 3


def test_greedy_pass_matches_scalar_simulation():
    """The cluster-parallel greedy pass gives the same links as the plain scalar loop over all events."""
    img = np.round(np.random.default_rng(5).normal(128, 30, (64, 64)))
    D, px, py, ix, iy, gx, gy = edge_points(img)
    s1 = SmoothContourStats()
    a = chaining._chain(img.shape, px, py, ix, iy, gx, gy, s1)
    old = chaining._greedy_contested.__defaults__
    try:
        chaining._greedy_contested.__defaults__ = (0,)  # every cluster through the scalar loop
        s2 = SmoothContourStats()
        b = chaining._chain(img.shape, px, py, ix, iy, gx, gy, s2)
    finally:
        chaining._greedy_contested.__defaults__ = old
    assert s1.contested_events > 100
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
