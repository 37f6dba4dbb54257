# SPDX-License-Identifier: GPL-3.0-or-later
"""The automatic choice of contour channels (``channels="auto"`` of :func:`.extraction.material_contours`).
Uses no bpy.

Every channel is surveyed at half the detection size (scales 1 and 1/2 there: the full size's
1/2 and 1/4, a quarter of the work of a full detection). Kept: the channel whose curves explain
the largest fraction of its own gradient energy (:func:`explained_energy`: the energy of the
channel smoothed at σ = 1 px within 2 px of a curve point; among channels within ``AUTO_TIE``
of the best, the one with most points, since clean maps all explain nearly 100 %), plus any other
that explains at least ``AUTO_SHARE`` as much and whose curves are not mostly (``AUTO_OVERLAP``)
within 1 px of those already kept (height and the normal's z often trace the same edges).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .coverage import Cover
from .multiscale import ScaleReport

__all__ = ["AUTO_SHARE", "AUTO_OVERLAP", "AUTO_TIE", "AUTO_MIN_SCORE", "ChannelChoice", "ChannelDetection",
           "explained_energy", "choose_channels"]

AUTO_SHARE = 0.5
"""A further channel is kept by ``auto`` if it explains at least this share of the best channel's fraction."""
AUTO_OVERLAP = 0.5
"""... and if less than this fraction of its points lie within 1 px of the channels already kept."""
AUTO_TIE = 0.05
"""Channels whose explained fractions are this close to the best one's count as tied (most points first)."""
AUTO_MIN_SCORE = 0.02
"""A channel whose curves explain less of its gradient energy than this is never kept by ``auto`` (noise)."""


@dataclass
class ChannelChoice:
    """The automatic choice of channels (``channels="auto"``)."""

    chosen: tuple[str, ...]
    scores: dict[str, float]
    """channel -> fraction of its gradient energy its curves explain (0: constant or no curves)."""
    points: dict[str, int]
    """channel -> points its curves hold (resampled), chosen or not."""
    reasons: dict[str, str] = field(default_factory=dict)
    """channel -> why it was left out."""


@dataclass
class ChannelDetection:
    """One channel's multi-scale detection (before the channels are pooled)."""

    name: str
    """the contour channel."""
    curves: list[np.ndarray]
    """(n, 2) resampled polylines in detection-image pixels (x = column, y = row)."""
    q: float | None
    """the Q the detector ran with (None: a constant channel, not detected)."""
    raw: int
    """points output by the detector, before resampling."""
    scales: list[ScaleReport]
    """what each scale found."""
    image: np.ndarray
    """the 0–255 image the detector saw at factor 1 (normalised for the height)."""

    @property
    def points(self) -> int:
        return int(sum(c.shape[0] for c in self.curves))


def explained_energy(g: np.ndarray, curves: list[np.ndarray], *, tileable: bool = True,
                     radius: float = 2.0) -> float:
    """Fraction of the gradient energy of ``g`` (smoothed at σ = 1 px) within ``radius`` px of a curve point.

    Why this measure: grain spreads its gradient energy everywhere, a structure
    concentrates it on its edges; a channel whose validated curves sit where its
    energy is explains a large share of it, a channel of grain with a few curves a
    small one. Dense points (≤ 1 px apart) are assumed, as the resampled curves are.

    Parameters
    ----------
    g : (H, W) ndarray
        The image the detector saw.
    curves : list of (n, 2) ndarray
        Curves in its pixel units.
    tileable : bool
        Periodic smoothing and distances.
    radius : float
        In pixels.

    Returns
    -------
    float
        In [0, 1]; 0 for a flat image or no curve.
    """
    from scipy import ndimage

    if not curves:
        return 0.0
    mode = "wrap" if tileable else "nearest"
    G = ndimage.gaussian_filter(np.asarray(g, np.float64), 1.0, mode=mode)
    gx = ndimage.correlate1d(G, [-0.5, 0.0, 0.5], axis=1, mode=mode)
    gy = ndimage.correlate1d(G, [-0.5, 0.0, 0.5], axis=0, mode=mode)
    E = gx * gx + gy * gy
    total = float(E.sum())
    if not total > 0:
        return 0.0
    h, w = g.shape
    pts = np.concatenate(curves)
    ix = np.mod(np.rint(pts[:, 0]).astype(np.int64), w) if tileable else np.clip(np.rint(pts[:, 0]), 0, w - 1).astype(np.int64)
    iy = np.mod(np.rint(pts[:, 1]).astype(np.int64), h) if tileable else np.clip(np.rint(pts[:, 1]), 0, h - 1).astype(np.int64)
    hit = np.zeros((h, w), bool)
    hit[iy, ix] = True
    r = int(math.ceil(radius))
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    near = ndimage.binary_dilation(hit, structure=(xx * xx + yy * yy) <= radius * radius + 1e-9,
                                   border_value=0) if not tileable else \
        ndimage.maximum_filter(hit, footprint=(xx * xx + yy * yy) <= radius * radius + 1e-9, mode="wrap")
    return float(E[near].sum() / total)


def choose_channels(detections: list[ChannelDetection], *, tileable: bool = True) -> ChannelChoice:
    """The channels ``auto`` keeps (the rule of the module docstring): best explained energy first, then others.

    Parameters
    ----------
    detections : list
        One survey detection per channel (what :func:`material_contours` made of each).
    tileable : bool
        As for :func:`explained_energy`.

    Returns
    -------
    ChannelChoice
        The chosen channels in order, and every channel's score, points and reason.
    """
    scores = {d.name: explained_energy(d.image, d.curves, tileable=tileable) for d in detections}
    points = {d.name: d.points for d in detections}
    order = sorted((d for d in detections if d.curves), key=lambda d: -scores[d.name])
    if order:
        # clean maps explain nearly all their energy (a binary metallic mask: 100 %): among the channels
        # within AUTO_TIE of the best, the one with the most structure (points) comes first
        top = scores[order[0].name]
        tied = [d for d in order if scores[d.name] >= top - AUTO_TIE]
        lead = max(tied, key=lambda d: d.points)
        order.remove(lead)
        order.insert(0, lead)
    reasons: dict[str, str] = {d.name: ("constant" if d.q is None else "no contours")
                               for d in detections if not d.curves}
    chosen: list[str] = []
    if order:
        h, w = order[0].image.shape
        cover = Cover((h, w), tileable, 1.0)
        best = scores[order[0].name]
        for d in order:
            sc = scores[d.name]
            if chosen and sc < AUTO_SHARE * best:
                reasons[d.name] = f"explains {sc:.0%} of its gradient energy (< {AUTO_SHARE:.0%} of {chosen[0]}'s)"
                continue
            if chosen and sc < AUTO_MIN_SCORE:
                reasons[d.name] = f"explains only {sc:.1%} of its gradient energy"
                continue
            pts = np.concatenate(d.curves)
            overlap = float(cover.covered(pts).mean()) if chosen else 0.0
            if overlap >= AUTO_OVERLAP:
                reasons[d.name] = f"{overlap:.0%} of its points repeat {', '.join(chosen)}"
                continue
            chosen.append(d.name)
            cover.add(pts)
    return ChannelChoice(chosen=tuple(chosen), scores=scores, points=points, reasons=reasons)
