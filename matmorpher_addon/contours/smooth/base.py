# SPDX-License-Identifier: GPL-3.0-or-later
"""What the smooth contour detector's stages share: the result records, the stage clock, ragged
index ranges and the progress report."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ...progress import check

__all__ = ["SmoothContourStats", "SmoothContourResult", "stage_clock", "ragged", "check_progress"]

stage_clock = time.process_time
"""Clock of the per-stage diagnostics (CPU time, meaningful on a shared machine); ``time_s`` is wall-clock."""


@dataclass
class SmoothContourStats:
    """Diagnostics of one detection."""

    image_size: tuple[int, int] = (0, 0)
    """(X, Y) = (columns, rows) of the image the detector ran on (padded when wrapping)."""
    l_min: int = 0
    edge_points: int = 0
    links: int = 0
    contested_events: int = 0
    """greedy chaining steps that compete for a point (the rest of the links are set at once)."""
    largest_cluster: int = 0
    """most contested steps that depend on each other (vectorised rounds of the greedy pass)."""
    corner_removals: int = 0
    chains: int = 0
    chained_points: int = 0
    chains_long: int = 0
    """chains with at least L_min + 1 points (the only ones that can hold a piece)."""
    pieces_tested: int = 0
    """pieces that fitted a line or an arc and were tested (as the reference counts its regions)."""
    pieces_evaluated: int = 0
    """Mann–Whitney evaluations, speculative ones included."""
    pieces_accepted: int = 0
    pieces_pretest_rejected: int = 0
    """evaluated pieces rejected by the binned upper bound of U, without a sort."""
    region_samples: int = 0
    batches: int = 0
    compiled: bool = False
    """whether the detection ran in the compiled kernels (the ``*_jit`` twins) or in NumPy."""
    curves: int = 0
    points: int = 0
    time_s: float = 0.0
    """wall-clock seconds of the whole detection."""
    stage_s: dict[str, float] = field(default_factory=dict)
    """CPU seconds per stage: edges, chains (ch_* cumulative inside it), fits, validation (ev_* inside it)."""


@dataclass
class SmoothContourResult:
    """The curves of one detection and its diagnostics."""

    curves: list[np.ndarray]
    """(n, 2) float64 arrays of (x = column, y = row), pixel centres at integers."""
    stats: SmoothContourStats


def ragged(starts: np.ndarray, lengths: np.ndarray):
    """Flattened index ranges: ``starts[r] … starts[r] + lengths[r] − 1`` for every row r, concatenated.

    Parameters
    ----------
    starts, lengths : (R,) int64 ndarray

    Returns
    -------
    pos : (N,) int64 ndarray
        The indices, N = ``lengths.sum()``.
    row : (N,) int64 ndarray
        The row of each.
    off : (R,) int64 ndarray
        Where each row's indices begin in ``pos``.
    """
    lengths = np.asarray(lengths, np.int64)
    total = int(lengths.sum())
    off = np.cumsum(lengths) - lengths
    row = np.repeat(np.arange(starts.size), lengths)
    pos = np.arange(total)
    pos += (starts - off)[row]
    return pos, row, off


def check_progress(progress, fraction: float, message: str) -> None:
    """The detector's cancel check (:func:`..progress.check`, job "contour detection")."""
    check(progress, fraction, message, job="contour detection")
