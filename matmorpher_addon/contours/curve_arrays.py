# SPDX-License-Identifier: GPL-3.0-or-later
"""Concatenated curves, the layout the multi-scale stages pass around: the points of many curves one
after the other, ``P`` (M, 2) float64 in pixels, with ``sizes`` (int64, points per curve). Per-point
spans of each curve, tangents, runs of masked points, arc-length resampling and filters along the
curves that never cross from one curve to the next. Uses no bpy."""

from __future__ import annotations

import logging

import numpy as np

from .. import jit
from . import curve_arrays_jit

log = logging.getLogger(__name__)

MOMENTS_RESTART = 32
"""The compiled quadratic fit carries its window's moments from sample to sample and sums them afresh every
this many samples (the drift of the shifted sums stays far below the fit's own precision)."""

__all__ = ["MOMENTS_RESTART", "curve_spans", "split_curves", "chord_tangents", "run_bounds", "runs_of",
           "resample_many", "segment_quadratic", "segment_mean"]


def curve_spans(sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each point's curve span, for concatenated curves.

    Parameters
    ----------
    sizes : (C,) int ndarray
        Points per curve.

    Returns
    -------
    starts, ends : (M,) int ndarray
        For each point, its curve's first index and one past its last.
    """
    starts = np.repeat(np.cumsum(sizes) - sizes, sizes)
    return starts, starts + np.repeat(sizes, sizes)


def split_curves(P: np.ndarray, sizes: np.ndarray) -> list[np.ndarray]:
    """The concatenated curves one by one (views of ``P``).

    Parameters
    ----------
    P : (M, 2) ndarray
        Concatenated curves.
    sizes : (C,) int ndarray
        Points per curve.

    Returns
    -------
    list of (n, 2) ndarray
    """
    return np.split(P, np.cumsum(sizes)[:-1]) if len(sizes) else []


def chord_tangents(P: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Tangents (not normalised) by central differences inside each curve, one-sided at its ends.

    Parameters
    ----------
    P : (M, 2) ndarray
        Concatenated curves.
    starts, ends : (M,) int ndarray
        As :func:`curve_spans` returns them.

    Returns
    -------
    (M, 2) ndarray
    """
    i = np.arange(P.shape[0])
    return P[np.minimum(i + 1, ends - 1)] - P[np.maximum(i - 1, starts)]


def run_bounds(mask: np.ndarray, sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The runs of ``mask``-ed points, cut at the curves' ends.

    Parameters
    ----------
    mask : (M,) bool ndarray
        Per point of the concatenated curves.
    sizes : (C,) int ndarray
        Points per curve.

    Returns
    -------
    first, stop : (R,) int ndarray
        First index and one past the last of each run.
    """
    first = np.zeros(mask.shape[0], bool)
    first[np.cumsum(sizes) - sizes] = True
    last = np.zeros(mask.shape[0], bool)
    last[np.cumsum(sizes) - 1] = True
    return (np.nonzero(mask & (first | ~np.roll(mask, 1)))[0],
            np.nonzero(mask & (last | ~np.roll(mask, -1)))[0] + 1)


def runs_of(P: np.ndarray, sizes: np.ndarray, mask: np.ndarray, min_len: float,
            spacing: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """The runs of ``mask``-ed points within each curve (a run never spans two curves) whose
    ``points × spacing`` is at least ``min_len``.

    Parameters
    ----------
    P : (M, 2) ndarray
        Concatenated curves.
    sizes : (C,) int ndarray
        Points per curve.
    mask : (M,) bool ndarray
        The points to keep.
    min_len, spacing : float
        Shortest run and the points' spacing, in the curves' units.

    Returns
    -------
    P : (M', 2) ndarray
    sizes : (R,) int64 ndarray
        The runs as concatenated curves.
    """
    a, b = run_bounds(mask, sizes)
    keep = (b - a) * spacing >= min_len
    a, b = a[keep], b[keep]
    if a.size == 0:
        return np.zeros((0, 2)), np.zeros(0, np.int64)
    idx = np.concatenate([np.arange(x, y) for x, y in zip(a.tolist(), b.tolist())])
    return P[idx], (b - a).astype(np.int64)


def resample_many(curves: list[np.ndarray], spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """All curves resampled every ``spacing`` px along their length (both ends kept), concatenated.

    One pass of NumPy for all curves (a scale holds hundreds to thousands).

    Parameters
    ----------
    curves : list of (n, 2) ndarray
    spacing : float
        In pixels.

    Returns
    -------
    points : (M, 2) float64 ndarray
        The curves one after the other.
    sizes : (len(curves),) int64 ndarray
        Points per curve.
    """
    curves = [np.asarray(c, np.float64) for c in curves if len(c) >= 2]
    if not curves:
        return np.zeros((0, 2)), np.zeros(0, np.int64)
    X = np.concatenate(curves)
    n = np.array([c.shape[0] for c in curves])
    first = np.cumsum(n) - n
    seg = np.hypot(*np.diff(X, axis=0).T)
    seg[first[1:] - 1] = 0.0  # no length between one curve's end and the next one's start
    s = np.concatenate([[0.0], np.cumsum(seg)])
    s0 = s[first]
    length = s[first + n - 1] - s0
    m = np.floor(length / spacing + 1e-9).astype(np.int64) + 1
    tail = length - (m - 1) * spacing > 0.5 * spacing
    sizes = m + tail
    owner = np.repeat(np.arange(len(curves)), sizes)
    k = np.arange(sizes.sum()) - np.repeat(np.cumsum(sizes) - sizes, sizes)
    t = np.minimum(k * spacing, length[owner])  # the extra last sample of a curve is its end
    # a strictly increasing abscissa: curve j's samples lie in its own stretch of s, offset by j
    # so np.interp never blends two curves (where one ends the next starts at the same s)
    key = s + np.repeat(np.arange(len(curves)), n) * 1.0
    tk = s0[owner] + t + owner * 1.0
    out = np.stack([np.interp(tk, key, X[:, 0]), np.interp(tk, key, X[:, 1])], axis=1)
    return out, sizes


def segment_quadratic(v: np.ndarray, starts: np.ndarray, ends: np.ndarray, half: int,
                      weights: np.ndarray | None = None) -> np.ndarray:
    """Local quadratic fit in the sample index over ±half samples, never across a curve's ends, evaluated at
    each sample (curves concatenated; ``starts``/``ends`` per sample), each sample weighted by ``weights``
    (default: all 1). The fit's value at the sample is the first unknown of the 3 × 3 normal equations in
    the moments Σ w·t^k (k ≤ 4) and Σ w·t^k·v (k ≤ 2) of the window, t = j − i the offset from the sample,
    solved by Cramer's rule. A window with fewer than 5 samples of positive weight, or less than 5
    samples' worth of weight (Kish's effective count (Σw)² / Σw²), keeps its sample: its parabola would
    be an extrapolation through two or three points.

    The moments are direct window sums (the curves laid end to end with ``half`` samples of zero weight
    between them, each moment a correlation with t^k), so they keep their precision on curves of any
    length; the compiled twin carries them from sample to sample instead.

    Parameters
    ----------
    v : (M,) or (M, D) ndarray
        The values along the concatenated curves.
    starts, ends : (M,) int ndarray
        As :func:`curve_spans` returns them.
    half : int
        Half-width of the window, samples.
    weights : (M,) ndarray, optional
        Non-negative weights.

    Returns
    -------
    ndarray
        The fitted values, the shape of ``v``.
    """
    n = v.shape[0]
    if n == 0:
        return np.asarray(v, np.float64).copy()
    v2 = np.asarray(v, np.float64).reshape(n, -1)
    wt = np.ones(n) if weights is None else np.asarray(weights, np.float64)
    if jit.available():
        try:
            fit = jit.call(curve_arrays_jit.segment_quadratic_2d, np.ascontiguousarray(v2), _index(starts),
                           _index(ends), int(half), np.ascontiguousarray(wt), weights is not None, MOMENTS_RESTART)
            return fit.reshape(v.shape)
        except jit.KernelFailure as exc:
            jit.fall_back(log, "quadratic fit along curves", exc)
    from scipy import ndimage

    half = int(half)
    # each sample's place on a line where the curves are ``half`` zero samples apart: no window reaches
    # from one curve into the next
    curve = np.cumsum(np.asarray(starts) == np.arange(n)) - 1
    place = np.arange(n) + half * (2 * curve + 1)
    length = int(place[-1]) + half + 1

    def moments(x, power):
        line = np.zeros(length)
        line[place] = x
        kern = np.arange(-half, half + 1, dtype=np.float64) ** power
        return ndimage.correlate1d(line, kern, mode="constant")[place]

    T = [moments(wt, k) for k in range(5)]
    TV = [np.stack([moments(wt * v2[:, d], k) for d in range(v2.shape[1])], axis=1) for k in range(3)]
    c0 = T[2] * T[4] - T[3] * T[3]
    c1 = T[2] * T[3] - T[1] * T[4]
    c2 = T[1] * T[3] - T[2] * T[2]
    det = T[0] * c0 + T[1] * c1 + T[2] * c2
    positive = np.rint(moments((wt > 0).astype(np.float64), 0))
    n_eff = T[0] ** 2 / np.maximum(moments(wt * wt, 0), 1e-300) if weights is not None else positive
    ok = (positive >= 5) & (n_eff >= 5) & (np.abs(det) > 1e-9 * np.maximum(np.abs(T[0] * c0), 1e-300))
    out = v2.copy()
    num = c0[:, None] * TV[0] + c1[:, None] * TV[1] + c2[:, None] * TV[2]
    out[ok] = num[ok] / det[ok, None]
    return out.reshape(v.shape)


def segment_mean(v: np.ndarray, starts: np.ndarray, ends: np.ndarray, half: int) -> np.ndarray:
    """Moving average over ±half samples that never crosses a curve's ends.

    Parameters
    ----------
    v : (M,) or (M, D) ndarray
        The values along the concatenated curves.
    starts, ends : (M,) int ndarray
        As :func:`curve_spans` returns them.
    half : int
        Half-width of the window, samples.

    Returns
    -------
    float64 ndarray
        The averages, the shape of ``v``.
    """
    if jit.available() and v.shape[0]:
        try:
            v2 = np.ascontiguousarray(np.asarray(v, np.float64).reshape(v.shape[0], -1))
            return jit.call(curve_arrays_jit.segment_mean_2d, v2, _index(starts), _index(ends),
                            int(half)).reshape(v.shape)
        except jit.KernelFailure as exc:
            jit.fall_back(log, "moving average along curves", exc)
    n = v.shape[0]
    cs = np.concatenate([np.zeros((1,) + v.shape[1:]), np.cumsum(v, axis=0)])
    i = np.arange(n)
    lo = np.maximum(starts, i - half)
    hi = np.minimum(ends, i + half + 1)
    cnt = (hi - lo).astype(np.float64)
    return (cs[hi] - cs[lo]) / (cnt[:, None] if v.ndim == 2 else cnt)


def _index(a: np.ndarray) -> np.ndarray:
    """``a`` as the contiguous int64 array the compiled filters take."""
    return np.ascontiguousarray(a, np.int64)
