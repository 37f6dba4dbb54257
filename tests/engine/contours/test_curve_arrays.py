# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests of the filters along concatenated curves (contours/curve_arrays.py)."""

from __future__ import annotations

import numpy as np

from matmorpher.matmorpher_addon.contours.curve_arrays import segment_mean, segment_quadratic


def test_quadratic_smoothing_keeps_arcs_in_place_and_curves_apart():
    """The relocation's smoothing: exact on a quadratic run (an arc's local shape), where a moving average
    pulls an arc inwards; two curves side by side never mix."""
    t = np.arange(40.0)
    quad = np.stack([t, 0.02 * (t - 17.0) ** 2], 1)
    line = np.stack([t, 50.0 + 0 * t], 1)
    v = np.concatenate([quad, line])
    sizes = np.array([40, 40])
    starts = np.repeat(np.cumsum(sizes) - sizes, sizes)
    ends = starts + np.repeat(sizes, sizes)
    out = segment_quadratic(v, starts, ends, 8)
    assert np.allclose(out, v, atol=1e-8)
    box = segment_mean(v, starts, ends, 8)
    assert np.abs(box[10:30, 1] - v[10:30, 1]).max() > 0.3  # the box filter lifts the parabola's bottom
    arc = np.stack([60 * np.cos(t / 60), 60 * np.sin(t / 60)], 1)  # radius 60 px, 1 px apart
    st = np.zeros(40, np.int64)
    en = np.full(40, 40)
    r = np.hypot(*segment_quadratic(arc, st, en, 8).T)
    assert np.abs(r - 60).max() < 0.01
