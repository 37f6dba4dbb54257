# SPDX-License-Identifier: GPL-3.0-or-later
"""Coverage of the multi-scale merge: which points of a coarse curve lie within a distance of what a
finer scale kept (periodic distances on tileable maps), and the runs of a coarse curve that remain.
Uses no bpy. The rule: ``docs/design/smooth_contours.md`` §6.5."""

from __future__ import annotations

import logging
import math

import numpy as np

from .. import jit
from . import coverage_jit
from .curve_arrays import curve_spans, run_bounds, runs_of, segment_mean

__all__ = ["COVER_SPACING", "MIN_RUN_PX", "RUN_PER_FACTOR", "COVER_PER_FACTOR", "PRE_COVER", "PRE_MARGIN",
           "Cover", "uncovered_runs", "merge_coarse_curves"]

COVER_SPACING = 0.5
"""Spacing (fine px) at which coarse curves are resampled for the coverage test."""
MIN_RUN_PX = 6.0
"""Shortest piece (fine px) of a partly covered coarse curve that is kept."""
RUN_PER_FACTOR = 4.0
"""...and at scale f at least ``RUN_PER_FACTOR · f`` px (the short remnants a finer curve leaves of a coarse
one are where the coarse curve rounds a junction)."""
COVER_PER_FACTOR = 0.5
"""At scale f a coarse point is a duplicate within at least ``COVER_PER_FACTOR · f`` px of a kept point."""
PRE_COVER = {2: 2.0}
"""Before relocating the curves of scale f, their points within ``PRE_COVER[f]`` px of finer ones are taken as
duplicates, and only the other runs (with ``PRE_MARGIN``·f px of context on each side, for the filters along
the curve) are relocated (scale 1/2 only: a coarse scale cannot separate edges closer than that)."""
PRE_MARGIN = 2.0
"""Context (in units of f px) kept on each side of the runs relocated after ``PRE_COVER``."""
CELL_PX = 2.0
"""Side (fine px) of the cells the compiled coverage test sorts the kept points into."""
MAX_PER_CELL = 64
"""Above this many kept points per cell on average (points piled up far more densely than curves lie),
the k-d tree answers instead of the cells."""

log = logging.getLogger(__name__)


class Cover:
    """Points kept so far, for the ``within cover_px`` test (periodic distances when wrapping).

    Parameters
    ----------
    shape : (int, int)
        (H, W) of the fine image.
    wrap : bool
        Tileable: distances wrap around the tile.
    cover_px : float
        Default distance (fine px) of :meth:`covered`.
    """

    def __init__(self, shape, wrap: bool, cover_px: float):
        self.h, self.w = shape
        self.wrap = wrap
        self.cover = cover_px
        self.parts: list[np.ndarray] = []
        self.count = 0
        self.tree = None
        self.cells = None
        # the compiled test's cells: when wrapping they tile the period (the last ones may be narrower), so
        # that the neighbour of the last cell is the first
        self.nx, self.ny = max(1, int(math.ceil(self.w / CELL_PX))), max(1, int(math.ceil(self.h / CELL_PX)))

    def _q(self, p):
        if not self.wrap:
            return p
        q = np.mod(p + 0.5, [self.w, self.h])
        return np.minimum(q, np.nextafter(np.array([self.w, self.h], np.float64), 0))

    def add(self, pts: np.ndarray) -> None:
        """Keep the (n, 2) points ``pts`` (x, y in fine pixels)."""
        if len(pts):
            self.parts.append(np.asarray(pts, np.float64))
            self.count += len(pts)
            self.tree = self.cells = None

    def covered(self, pts: np.ndarray, within: float | None = None) -> np.ndarray:
        """Whether each of the (n, 2) points lies within ``within`` px (default ``cover_px``) of a kept point:
        (n,) bool ndarray."""
        if not self.parts or len(pts) == 0:
            return np.zeros(len(pts), bool)
        tol = self.cover if within is None else float(within)
        if jit.available() and self.count <= MAX_PER_CELL * self.nx * self.ny:
            try:
                return self._covered_compiled(np.asarray(pts, np.float64), tol)
            except jit.KernelFailure as exc:
                jit.fall_back(log, "coverage test", exc)
        if self.tree is None:
            from scipy.spatial import cKDTree

            allp = self._q(np.concatenate(self.parts))
            self.tree = cKDTree(allp, boxsize=[self.w, self.h] if self.wrap else None)
        d, _ = self.tree.query(self._q(pts), distance_upper_bound=tol * (1 + 1e-9), workers=-1)
        return d <= tol

    def _covered_compiled(self, pts: np.ndarray, tol: float) -> np.ndarray:
        """:meth:`covered` by the cell grid of :mod:`.coverage_jit` (built once per set of kept points)."""
        if self.cells is None:
            allp = np.ascontiguousarray(self._q(np.concatenate(self.parts)))
            self.cells = jit.call(coverage_jit.cell_index, allp, CELL_PX, self.nx, self.ny)
        sorted_pts, first = self.cells
        return jit.call(coverage_jit.any_within, sorted_pts, first, CELL_PX, self.nx, self.ny,
                        np.ascontiguousarray(self._q(pts)), tol, self.wrap, float(self.w), float(self.h))


def uncovered_runs(P, sizes, cover, within, min_len, spacing, margin=0):
    """The runs of curve points farther than ``within`` px from the kept points, widened by ``margin`` samples
    on each side within their curve, at least ``min_len`` px long.

    Parameters
    ----------
    P : (M, 2) ndarray
        Curves in fine pixels, concatenated, ``spacing`` px apart.
    sizes : (C,) int ndarray
        Points per curve.
    cover : Cover
        What the finer scales kept.
    within, min_len, spacing : float
        Fine pixels.
    margin : int
        Samples.

    Returns
    -------
    P : (M', 2) ndarray
    sizes : (C',) int64 ndarray
        The runs, same layout.
    """
    if P.shape[0] == 0:
        return P, sizes
    free = ~cover.covered(P, within)
    if margin:
        free = segment_mean(free.astype(np.float64), *curve_spans(sizes), margin) > 0
    return runs_of(P, sizes, free, min_len, spacing)


def merge_coarse_curves(P: np.ndarray, sizes: np.ndarray, cover: "Cover", *, spacing: float = COVER_SPACING,
                        within: float | None = None,
                        min_run_px: float = MIN_RUN_PX) -> list[np.ndarray]:
    """The parts of coarse curves not within ``cover`` of what is kept, as runs of at least ``min_run_px`` px.

    Parameters
    ----------
    P, sizes
        The coarse curves on the fine grid, resampled every ``spacing`` px and concatenated
        (as :func:`resample_many` returns them).
    cover
        What the finer scales kept; the runs returned are added to it.
    spacing : float
        The resampling of ``P``, in fine pixels.
    min_run_px : float
        Shortest run kept, in fine pixels.

    Returns
    -------
    list of (n, 2) ndarray
        The new runs.
    """
    if P.shape[0] == 0:
        return []
    min_pts = max(2, int(math.ceil(min_run_px / spacing)) + 1)
    run_a, run_b = run_bounds(~cover.covered(P, within), sizes)
    kept = [P[a:b].copy() for a, b in zip(run_a.tolist(), run_b.tolist()) if b - a >= min_pts]
    # added once per scale (one tree per scale): the detector's curves of one scale do not retrace each other
    for p in kept:
        cover.add(p)
    return kept
