# SPDX-License-Identifier: GPL-3.0-or-later
"""The ends of relocated coarse curves: cut where a curve bends tighter than its scale resolves
(:func:`split_at_bends`), and prolonged along the full-size image's edge as far as an a-contrario
test validates (:func:`extend_ends`). Uses no bpy. The method and its measured settings:
``docs/design/smooth_contours.md`` §6.4."""

from __future__ import annotations

import logging
import math

import numpy as np

from .. import jit
from . import extension_jit
from .coverage import Cover
from .curve_arrays import chord_tangents, curve_spans, runs_of
from .relocation import FINAL_SIGMA, REFINE_SPACING, FineGradient, relocate
from .sampling import bilinear

__all__ = ["EXTEND_PER_FACTOR", "EXTEND_BACK_PER_FACTOR", "TANGENT_PER_FACTOR", "EXTEND_LENGTH_STEP",
           "SIGN_STOP_PER_FACTOR", "EXTEND_SHARE", "EXTEND_NULL_PATHS", "TRACK_TURNS", "TRACK_SHIFT_PX",
           "BEND_RADIUS_PER_FACTOR", "split_at_bends", "extend_ends", "track_edge"]

EXTEND_PER_FACTOR = 24.0
"""Longest prolongation tried beyond each end of a relocated curve of scale f, in units of f px, counted
from the curve's end."""
EXTEND_BACK_PER_FACTOR = 2.0
"""The prolongation starts this far (fine px, in units of f) inside the curve's end and replaces that end."""
TANGENT_PER_FACTOR = 4.0
"""Length (fine px, in units of f) of the chord before that point which gives the prolongation's direction."""
EXTEND_LENGTH_STEP = 0.5
"""Lengths tried: every this many f px (the scale's own resolution)."""
SIGN_STOP_PER_FACTOR = 2.0
"""A prolongation stops where the derivative across it sums to ≤ 0 over its last this many f px (the
footprint of the scale's own derivative, two coarse pixels)."""
EXTEND_SHARE = 0.5
"""Share of each coarse scale's ε that its curves' prolongations use (its detection keeps the rest)."""
EXTEND_NULL_PATHS = 1024
"""Random paths of the fine image, tracked like the prolongations, that give the null law of their statistic
(its median and MAD per length)."""
TRACK_TURNS = 1
"""At each step of f px a prolongation turns by one of −``TRACK_TURNS`` … +``TRACK_TURNS`` × the turn of
``TRACK_SHIFT_PX``, the one whose derivative across sums highest."""
TRACK_SHIFT_PX = 0.5
"""Lateral move (fine px) over one tracking step of f px that one turn makes."""
BEND_RADIUS_PER_FACTOR = 3.0
"""A relocated curve of scale f is cut where its radius of curvature (between the tangents ±f px away) is
below this many f px."""

log = logging.getLogger(__name__)


def split_at_bends(P: np.ndarray, sizes: np.ndarray, f: int, *, spacing: float = REFINE_SPACING
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Cut relocated coarse curves where they bend tighter than their scale can resolve.

    Scale f sees a corner as a round bend of radius 2–2.5f, which the relocation cannot place: the
    stretch where the radius of curvature, measured between the tangents f px before and after, is
    below ``BEND_RADIUS_PER_FACTOR`` · f is removed, and the two sides become curves of their own whose
    ends :func:`extend_ends` may prolong into the corner. Curves that bend more gently are untouched
    (``docs/design/smooth_contours.md`` §6.4).

    Parameters
    ----------
    P : (M, 2) ndarray
        Relocated curves in fine pixels, concatenated, ``spacing`` px apart.
    sizes : (C,) int ndarray
        Points per curve.
    f : int
        The scale's factor.
    spacing : float
        The curves' resampling, fine px.

    Returns
    -------
    P : (M', 2) ndarray
    sizes : (C',) int64 ndarray
        The pieces (runs of at least 2 points), same layout.
    """
    sizes = np.asarray(sizes, np.int64)
    if P.shape[0] == 0:
        return P, sizes
    h = max(1, int(round(f / spacing)))
    starts, ends = curve_spans(sizes)
    T = chord_tangents(P, starts, ends)
    i = np.arange(P.shape[0])
    ang = np.arctan2(T[:, 1], T[:, 0])
    a, b = np.maximum(i - h, starts), np.minimum(i + h, ends - 1)
    turn = np.abs(np.angle(np.exp(1j * (ang[b] - ang[a]))))
    arc = np.maximum((b - a) * spacing, 1e-9)
    bend = turn * BEND_RADIUS_PER_FACTOR * f > arc  # radius arc / turn below the limit
    if not bend.any():
        return P, sizes
    return runs_of(P, sizes, ~bend, 2)


def extend_ends(P: np.ndarray, sizes: np.ndarray, grad: "FineGradient", f: int, eps: float, *,
                spacing: float = REFINE_SPACING, seed: int = 0, cover: "Cover | None" = None,
                within: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Prolong relocated coarse curves at their ends as far as the fine image carries the edge, each
    prolongation tracked along the edge and validated a contrario.

    Each end is prolonged from ``EXTEND_BACK_PER_FACTOR``·f px inside it, first along the chord of the
    ``TANGENT_PER_FACTOR``·f px before, then step by step (f px each), each step turning by at most
    ``TRACK_TURNS`` × ``TRACK_SHIFT_PX`` towards where the derivative across is highest, up to
    ``EXTEND_PER_FACTOR``·f px past the end; the prolongation is kept up to the length where it is the
    most meaningful, if it is meaningful at all and reaches past the curve's end, and placed on the edge
    in the relocation passes of the curves themselves (:func:`.relocation.relocate`).

    The test. Along a candidate of k samples (``spacing`` px apart) the statistic is the sum S_k of the
    fine image's derivative across the path, towards the side the curve has bright (the 3 × 3 median
    smoothed at σ = ``FINAL_SIGMA``). Its law under the background model "no edge along this path" is
    measured on the image itself: S_k of ``EXTEND_NULL_PATHS`` paths from random places and directions,
    tracked the same way. A prolongation of k samples has
    p = P(S ≥ S_k) (a Gaussian tail with the null's median and MAD-based spread for that k) and
    NFA = N_T · p with N_T = (number of ends tried) × (lengths tried),
    and is kept when NFA ≤ ``eps``: so the prolongations of all curves of one scale add at most ``eps``
    false pieces on average, and no threshold is added. Why and how the settings were chosen:
    ``docs/design/smooth_contours.md`` §6.4.

    Parameters
    ----------
    P : (M, 2) ndarray
        The relocated curves in fine pixels, concatenated, points ``spacing`` px apart.
    sizes : (C,) int ndarray
        Points per curve.
    grad : FineGradient
        The fine image and its smoothed versions (its cache also keeps the null laws).
    f : int
        The scale's factor.
    eps : float
        The prolongations' share of the NFA budget, in (0, 1].
    spacing : float
        The curves' resampling, fine px.
    seed : int
        Of the null paths (the result is deterministic).
    cover, within
        What the finer scales kept, and the duplicate distance: a prolongation stops before its first
        point within ``within`` of it (it is for the edges that nothing found; the same edge found finer
        needs none, and a tangent run beside a curved edge found finer must not be taken for a new one).

    Returns
    -------
    P : (M', 2) float64 ndarray
    sizes : (C,) int64 ndarray
        The curves with their validated prolongations, same layout.
    """
    from scipy.special import log_ndtr

    sizes = np.asarray(sizes, np.int64)
    m = max(3, int(round(TANGENT_PER_FACTOR * f / spacing)))  # samples of the chord giving the tangent
    back = int(round(EXTEND_BACK_PER_FACTOR * f / spacing))  # samples of the end that the test may replace
    K = back + int(math.ceil(EXTEND_PER_FACTOR * f / spacing))
    first, last = np.cumsum(sizes) - sizes, np.cumsum(sizes) - 1
    closed = np.hypot(*(P[first] - P[last]).T) <= 2 * spacing if P.shape[0] else np.zeros(0, bool)
    # a closed curve has no end to prolong
    ok = np.nonzero((sizes >= max(2 * back + 2, back + m + 1)) & ~closed)[0]
    if ok.size == 0 or K < 1:
        return P, sizes
    starts = np.cumsum(sizes) - sizes
    G = grad.smoothed(FINAL_SIGMA)
    H, W = G.shape
    # ends: (point, outward direction, side); the right-hand normal of the curve's direction
    # is its bright side (the detector's convention, as in refine_on_fine). The prolongation starts ``back``
    # samples inside the curve, along the chord of the ``m`` samples before: the last ~2f px of a coarse
    # curve are where its scale's blur bends it (into a corner's rounding, or off towards a crossing band)
    a, b = starts[ok] + back, starts[ok] + sizes[ok] - 1 - back
    p_end = np.concatenate([P[b], P[a]])
    t = np.concatenate([P[b] - P[b - m], P[a] - P[a + m]])
    t /= np.maximum(np.hypot(t[:, 0], t[:, 1]), 1e-12)[:, None]
    sgn = np.concatenate([np.ones(ok.size), -np.ones(ok.size)])  # a head's outward direction is backwards

    c = max(1, int(round(f / spacing)))  # samples per step of the tracker
    steps = int(math.ceil(K / c))
    turns = np.arange(-TRACK_TURNS, TRACK_TURNS + 1) * (TRACK_SHIFT_PX / (c * spacing))

    def track(p0, d, side):
        return track_edge(G, grad.wrap, p0, d, side, c, steps, K, spacing, turns)

    # an end that lies on what a finer scale kept is not tried (its prolongation could only duplicate it,
    # and the tracking is the costly part)
    rows = np.arange(2 * ok.size)
    if cover is not None and cover.parts:
        rows = np.nonzero(~cover.covered(np.concatenate([P[last[ok]], P[first[ok]]]), within))[0]
    if rows.size == 0:
        return P, sizes
    S = np.zeros((2 * ok.size, K))
    C = np.zeros((2 * ok.size, K, 2))
    S[rows], C[rows] = track(p_end[rows], t[rows], sgn[rows])
    tried_row = np.zeros(2 * ok.size, bool)
    tried_row[rows] = True
    key = ("null", f, K, seed)
    if key not in grad.cache:  # the same tracker from random places and directions of the same image
        rng = np.random.default_rng(seed)
        R = EXTEND_NULL_PATHS
        ang = rng.uniform(0, 2 * math.pi, R)
        d0 = np.stack([np.cos(ang), np.sin(ang)], 1)
        lo = 0.0 if grad.wrap else K * spacing + 1
        p0 = np.stack([rng.uniform(lo, max(lo + 1, W - 1 - lo), R), rng.uniform(lo, max(lo + 1, H - 1 - lo), R)],
                      1)
        S0, _ = track(p0, d0, np.ones(R))
        mu = np.median(S0, axis=0)
        grad.cache[key] = (mu, np.maximum(1.4826 * np.median(np.abs(S0 - mu[None, :]), axis=0), 1e-12))
    mu, sd = grad.cache[key]
    log_p = log_ndtr(-(S - mu[None, :]) / sd[None, :]) / math.log(10)
    # lengths tried: every ``EXTEND_LENGTH_STEP``·f px (the scale's own resolution); fewer tests, lower N_T
    tried = np.arange(K) % max(1, int(round(EXTEND_LENGTH_STEP * f / spacing))) == \
        max(1, int(round(EXTEND_LENGTH_STEP * f / spacing))) - 1
    # an edge's contrast keeps its sign along it: a prolongation ends before the first length whose last
    # ``SIGN_STOP_PER_FACTOR``·f px sum the derivative to ≤ 0 (past a corner, or across a crossing band's flat
    # paint to the same border beyond it, which S alone would reach again)
    idx = np.nonzero(tried)[0]
    wn = max(1, int(round(SIGN_STOP_PER_FACTOR * f / spacing)))
    Sp = np.concatenate([np.zeros((S.shape[0], 1)), S], axis=1)
    inc = Sp[:, idx + 1] - Sp[:, np.maximum(idx + 1 - wn, 0)]
    stop = np.where((inc <= 0).any(axis=1), np.argmax(inc <= 0, axis=1), idx.size)
    allowed = np.zeros_like(S, bool)
    allowed[:, idx] = np.arange(idx.size)[None, :] < stop[:, None]
    if cover is not None and cover.parts:
        # past the curve's own end, no point may duplicate what a finer scale kept
        dup = cover.covered(C.reshape(-1, 2), within).reshape(C.shape[:2])
        dup[:, :back] = False
        allowed &= ~np.logical_or.accumulate(dup, axis=1)
    allowed &= tried_row[:, None]
    if not grad.wrap:  # a map that does not tile ends at its border: so do the prolongations
        inside = (C[..., 0] >= -0.5) & (C[..., 0] <= W - 0.5) & (C[..., 1] >= -0.5) & (C[..., 1] <= H - 0.5)
        allowed &= np.logical_and.accumulate(inside, axis=1)
    log_p = np.where(allowed, log_p, 0.0)
    log_nt = math.log10(rows.size * int(tried.sum()))
    best = np.argmin(log_p, axis=1)
    # kept when meaningful and reaching past the curve's own end (a shorter one would only swap the end's
    # relocated points for a straight stretch)
    take = np.where((log_nt + log_p[np.arange(best.size), best] <= math.log10(eps)) & (best + 1 > back), best + 1, 0)
    if not take.any():
        return P, sizes
    tail_n, head_n = np.zeros(sizes.size, np.int64), np.zeros(sizes.size, np.int64)
    tail_n[ok], head_n[ok] = take[:ok.size], take[ok.size:]
    where = np.full(sizes.size, -1)
    where[ok] = np.arange(ok.size)
    parts, flags, new_sizes = [], [], sizes.copy()
    for ci in range(sizes.size):
        s0, n = int(starts[ci]), int(sizes[ci])
        lo, hi = s0, s0 + n
        j = int(where[ci])
        head = tail = np.zeros((0, 2))
        if head_n[ci]:  # the prolongation replaces the curve's first ``back`` samples
            head = C[ok.size + j, :head_n[ci]][::-1]
            lo = s0 + back
        if tail_n[ci]:
            tail = C[j, :tail_n[ci]]
            hi = s0 + n - back
        parts.append(np.concatenate([head, P[lo:hi], tail]))
        flags.append(np.concatenate([np.ones(len(head), bool), np.zeros(hi - lo, bool), np.ones(len(tail), bool)]))
        new_sizes[ci] = parts[-1].shape[0]
    P, new = np.concatenate(parts), np.concatenate(flags)
    # the tracked prolongations are then placed on the fine image like the curves themselves (matched
    # filter, local fits): a curved border leaves its end's tangent (terraces: off by ~1 px after 10 px)
    grown = (head_n > 0) | (tail_n > 0)
    st = np.cumsum(new_sizes) - new_sizes
    idx = np.concatenate([np.arange(a, a + m_) for a, m_ in zip(st[grown].tolist(), new_sizes[grown].tolist())])
    # ...in the same passes as the curves of this scale (``relocate``): the tracked path wanders up to a few px
    # off the edge (each step turns towards a noisy maximum), which the last pass alone is too local to catch
    moved = relocate(P[idx], new_sizes[grown], grad, f, spacing=spacing, movable=new[idx])
    P[idx] = moved  # only the new stretches moved: the rest was placed already
    return P, new_sizes


def track_edge(G: np.ndarray, wrap: bool, p0: np.ndarray, d: np.ndarray, side: np.ndarray, c: int, steps: int,
               K: int, spacing: float, turns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Follow an edge of ``G`` from each start, one step of ``c`` samples at a time, each step turning by the
    one of ``turns`` whose derivative across the path sums highest (the prolongations' tracker and its null
    paths, :func:`extend_ends`).

    Parameters
    ----------
    G : (H, W) float64 ndarray
        The smoothed fine image.
    wrap : bool
        Periodic borders.
    p0, d : (n, 2) float64 ndarray
        Start points and directions (unit vectors).
    side : (n,) float64 ndarray
        +1 or −1: the derivative is taken towards ``side`` × the right-hand normal (the bright side).
    c, steps, K : int
        Samples per step, steps, samples kept (K ≤ c · steps).
    spacing : float
        Pixels between samples.
    turns : (T,) float64 ndarray
        The turns (radians) one step may take.

    Returns
    -------
    S : (n, K) float64 ndarray
        Cumulative sums of the derivative across the path, S_1..S_K.
    points : (n, K, 2) float64 ndarray
        The path's samples.
    """
    if jit.available():
        try:
            return jit.call(extension_jit.track_edge_paths, np.ascontiguousarray(G, np.float64), bool(wrap),
                            np.ascontiguousarray(p0, np.float64), np.ascontiguousarray(d, np.float64),
                            np.ascontiguousarray(side, np.float64), int(c), int(steps), int(K), float(spacing),
                            np.ascontiguousarray(turns, np.float64))
        except jit.KernelFailure as exc:
            jit.fall_back(log, "edge tracking", exc)
    n = p0.shape[0]
    ang = np.arctan2(d[:, 1], d[:, 0])
    cur = p0.copy()
    jj = np.arange(1, c + 1) * spacing
    vals, pts = [], []
    for _ in range(steps):
        th = ang[:, None] + turns[None, :]  # (n, T)
        ux, uy = np.cos(th), np.sin(th)
        X = cur[:, None, None, 0] + jj[None, None, :] * ux[..., None]
        Y = cur[:, None, None, 1] + jj[None, None, :] * uy[..., None]
        hx = (-0.5 * uy * side[:, None])[..., None]
        hy = (0.5 * ux * side[:, None])[..., None]
        v = bilinear(G, np.concatenate([(Y + hy).ravel(), (Y - hy).ravel()]),
                     np.concatenate([(X + hx).ravel(), (X - hx).ravel()]), wrap)
        half = X.size
        dv = (v[:half] - v[half:]).reshape(X.shape)  # (n, T, c)
        best_t = np.argmax(dv.sum(axis=2), axis=1)
        r = np.arange(n)
        vals.append(dv[r, best_t])
        pts.append(np.stack([X[r, best_t], Y[r, best_t]], axis=2))
        cur = pts[-1][:, -1]
        ang = th[r, best_t]
    return np.cumsum(np.concatenate(vals, axis=1)[:, :K], axis=1), np.concatenate(pts, axis=1)[:, :K]
