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


def _fit_by_least_squares(v, sizes, half, w):
    """The local weighted quadratic fits one by one (``numpy.linalg.lstsq``), the windows that hold fewer
    than 5 samples of positive weight or less than 5 samples' worth of weight left in place."""
    out = v.copy()
    starts = np.repeat(np.cumsum(sizes) - sizes, sizes)
    ends = starts + np.repeat(sizes, sizes)
    for i in range(v.shape[0]):
        lo, hi = max(starts[i], i - half), min(ends[i], i + half + 1)
        wl = w[lo:hi]
        if (wl > 0).sum() < 5 or wl.sum() ** 2 / max((wl * wl).sum(), 1e-300) < 5:
            continue
        t = np.arange(lo, hi, dtype=np.float64) - i
        X = np.stack([np.ones_like(t), t, t * t], 1) * np.sqrt(wl)[:, None]
        out[i] = np.linalg.lstsq(X, v[lo:hi] * np.sqrt(wl)[:, None], rcond=None)[0][0]
    return out, starts, ends


def test_quadratic_fit_is_the_weighted_least_squares_fit_on_curves_of_any_length(kernel_path):
    """Both paths give the weighted least-squares parabola of each window, on short curves and on curves
    thousands of samples long with values far from 0 (where window sums taken as differences of running
    sums over all curves lose every digit), with zero weights in the windows."""
    rng = np.random.default_rng(1)
    for sizes in (rng.integers(1, 60, 40), np.array([5000, 3, 2500])):
        n = int(sizes.sum())
        v = 700.0 + rng.normal(size=(n, 2)).cumsum(axis=0)
        w = rng.uniform(0, 2, n) ** 2
        w[rng.random(n) < 0.3] = 0.0
        for half in (2, 8, 64):
            ref, starts, ends = _fit_by_least_squares(v, sizes, half, w)
            np.testing.assert_allclose(segment_quadratic(v, starts, ends, half, w), ref, rtol=0, atol=1e-8)
            flat, _, _ = _fit_by_least_squares(v, sizes, half, np.ones(n))
            np.testing.assert_allclose(segment_quadratic(v[:, 0], starts, ends, half), flat[:, 0], rtol=0, atol=1e-8)


def test_moving_average_stays_within_each_curve(kernel_path):
    """Both paths average over the window clipped to the sample's own curve (direct sums as reference)."""
    rng = np.random.default_rng(4)
    sizes = np.array([1, 7, 30, 2, 400])
    starts = np.repeat(np.cumsum(sizes) - sizes, sizes)
    ends = starts + np.repeat(sizes, sizes)
    v = rng.normal(size=(int(sizes.sum()), 3))
    for half in (0, 3, 50):
        ref = np.stack([v[max(s, i - half):min(e, i + half + 1)].mean(axis=0)
                        for i, (s, e) in enumerate(zip(starts, ends))])
        np.testing.assert_allclose(segment_mean(v, starts, ends, half), ref, rtol=0, atol=1e-12)
        np.testing.assert_allclose(segment_mean(v[:, 1], starts, ends, half), ref[:, 1], rtol=0, atol=1e-12)
