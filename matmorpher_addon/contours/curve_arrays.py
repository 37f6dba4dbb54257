# SPDX-License-Identifier: GPL-3.0-or-later
"""Concatenated curves, the layout the multi-scale stages pass around: the points of many curves one
after the other, ``P`` (M, 2) float64 in pixels, with ``sizes`` (int64, points per curve). Per-point
spans of each curve, tangents, runs of masked points, arc-length resampling and filters along the
curves that never cross from one curve to the next. Uses no bpy."""

from __future__ import annotations

import numpy as np

__all__ = ["curve_spans", "chord_tangents", "run_bounds", "runs_of", "resample_many", "segment_quadratic",
           "segment_mean"]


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
    (default: all 1; a window whose weights are all 0 keeps its sample in place). Sums of w·t^k and w·t^k·v
    over each window (t = j − i, the offset from the sample) come from cumulative sums, so all curves go in
    one pass. A window of fewer than 5 samples (or 5 samples' worth of weight) keeps its sample.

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
    i = np.arange(n)
    lo = np.maximum(starts, i - half)
    hi = np.minimum(ends, i + half + 1)
    # centre the index on each curve's start so the powers stay small (|j| < the curve's size)
    j = (i - starts).astype(np.float64)
    c = j  # the sample's own centred index

    def window(a):
        cs = np.concatenate([np.zeros((1,) + a.shape[1:]), np.cumsum(a, axis=0)])
        return cs[hi] - cs[lo]

    wt = np.ones(n) if weights is None else np.asarray(weights, np.float64)
    s = [window(wt * j ** m) for m in range(5)]
    w = [window((wt * j ** m)[:, None] * v) for m in range(3)]
    # moments of t = j − c from those of j (binomial expansion)
    binom = ((1,), (1, 1), (1, 2, 1), (1, 3, 3, 1), (1, 4, 6, 4, 1))
    T = [sum(binom[k][m] * s[m] * (-c) ** (k - m) for m in range(k + 1)) for k in range(5)]
    TV = [sum(binom[k][m] * w[m] * ((-c) ** (k - m))[:, None] for m in range(k + 1)) for k in range(3)]
    # the fit's value at t = 0 is the first unknown of the 3 × 3 normal equations [T0 T1 T2; T1 T2 T3; T2 T3 T4]:
    # Cramer's rule on all samples at once
    c0 = T[2] * T[4] - T[3] * T[3]
    c1 = T[2] * T[3] - T[1] * T[4]
    c2 = T[1] * T[3] - T[2] * T[2]
    det = T[0] * c0 + T[1] * c1 + T[2] * c2
    # at least 5 samples' worth of weight ((Σw)² / Σw², Kish's effective count): a window whose weight sits on
    # two or three samples would extrapolate a parabola through them
    n_eff = T[0] ** 2 / np.maximum(window(wt * wt), 1e-300) if weights is not None else (hi - lo)
    ok = ((hi - lo) >= 5) & (n_eff >= 5) & (np.abs(det) > 1e-9 * np.maximum(np.abs(T[0] * c0), 1e-300))
    out = v.copy()
    num = c0[:, None] * TV[0] + c1[:, None] * TV[1] + c2[:, None] * TV[2]
    out[ok] = num[ok] / det[ok, None]  # windows of < 5 samples (a curve's shortest ends) keep their place
    return out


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
    n = v.shape[0]
    cs = np.concatenate([np.zeros((1,) + v.shape[1:]), np.cumsum(v, axis=0)])
    i = np.arange(n)
    lo = np.maximum(starts, i - half)
    hi = np.minimum(ends, i + half + 1)
    cnt = (hi - lo).astype(np.float64)
    return (cs[hi] - cs[lo]) / (cnt[:, None] if v.ndim == 2 else cnt)
