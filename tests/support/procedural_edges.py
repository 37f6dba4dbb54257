# SPDX-License-Identifier: GPL-3.0-or-later
"""Tileable test images with known edges under grain noise, and the recall/precision of curves against them.
Uses no bpy.

The contour detector must find what an artist sees on noisy scanned materials:
painted road lines on asphalt, terrace edges in rock. These generators make such
images with the true edge positions known exactly, so the multi-scale detector
(``contours/multiscale.py``) is checked against a known answer rather than
against itself:

- :func:`painted_lines`: bands of paint (luma 0.30 → 0.70 by default, 12 px wide)
  with soft edges on an asphalt-like grain, vertical and at 45° (both tile);
  the true edges are the outline of the bands' union (each band's two borders, less where they run
  inside another band: the paint is flat there).
- :func:`terraces`: a staircase of a smooth periodic field (levels of a few
  low-frequency waves) with soft risers, under the same grain; the true edges are
  the level lines, found on a 4× supersampled grid.
- :func:`grain`: the noise alone, periodic. Real grain is not white: aggregates
  and pores are a few pixels across, so it is a sum of white noise filtered at
  three widths (0.7, 1.5 and 3 px), with a heavy tail (a few bright and dark
  stones), normalised to the requested standard deviation in 0–255 levels.
- :func:`disk_image`, :func:`square_inside` / :func:`square_distance`, :func:`tileable_texture`:
  shapes for the single-scale detector's tests (a supersampled disk, a turned square and
  its exact boundary distance, periodic blobs).

Images are float64 on the 0–255 scale, pixel centres at integers, x = column,
y = row (the detector's convention). :func:`edge_scores` gives the fraction of
true edge points with a curve point within ``tol`` px (recall) and of curve points
with a true edge within ``tol`` (precision), distances wrapping around the tile.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage
from scipy.special import ndtr

from matmorpher.matmorpher_addon.material import Material, MaterialInfo

__all__ = ["EdgeImage", "EdgeScores", "grain", "painted_lines", "terraces", "edge_scores", "road_material",
           "terrace_material", "supersampled", "disk_image", "square_inside", "square_distance", "tileable_texture"]


@dataclass
class EdgeImage:
    """A test image and its true edges."""

    image: np.ndarray
    """(H, W) float64, 0–255."""
    edges: np.ndarray
    """(n, 2) points (x, y) densely sampled (≤ 0.25 px apart) on the true edges."""
    contrast: float
    """step height of one edge in 0–255 levels."""
    noise: float
    """standard deviation of the grain in 0–255 levels."""
    kind: str = ""
    hidden: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    """(k, 2) points of the shapes' borders that are no edge of the image (a painted band's border where it
    runs inside another band), left out of ``edges``; kept to show what earlier versions of the benchmark
    counted as missed."""


@dataclass
class EdgeScores:
    recall: float
    """fraction of true edge points with a curve point within tol."""
    precision: float
    """fraction of curve points with a true edge point within tol (1.0 when there are no curve points)."""
    points: int
    """curve points scored."""
    extra: dict = field(default_factory=dict)


def _periodic_blur(white: np.ndarray, sigma: float) -> np.ndarray:
    """Gaussian filtering on the torus (FFT), so the grain tiles."""
    h, w = white.shape
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    gain = np.exp(-2.0 * (math.pi * sigma) ** 2 * (fx * fx + fy * fy))
    return np.fft.irfft2(np.fft.rfft2(white) * gain, s=(h, w))


def grain(shape, sigma: float, seed: int = 0) -> np.ndarray:
    """Tileable grain noise, zero mean, standard deviation ``sigma`` (0–255 levels).

    Parameters
    ----------
    shape : (H, W)
    sigma : float
        Standard deviation in 0–255 levels.
    seed : int

    Returns
    -------
    (H, W) float64 ndarray
        Correlated over a few pixels (white noise filtered at several scales, heavy-tailed), as
        scanned textures are.
    """
    h, w = shape
    rng = np.random.default_rng(seed)
    out = np.zeros((h, w))
    for width, amp in ((0.7, 1.0), (1.5, 0.8), (3.0, 0.5)):
        layer = _periodic_blur(rng.standard_normal((h, w)), width)
        out += amp * layer / max(layer.std(), 1e-12)
    # heavy tail: stones brighter or darker than the binder
    out = np.sign(out) * np.abs(out) ** 1.3
    out -= out.mean()
    return out * (sigma / max(out.std(), 1e-12))


def painted_lines(size: int = 512, *, noise: float = 20.0, seed: int = 0, low: float = 0.30, high: float = 0.70,
                  width: float = 12.0, softness: float = 1.0, bands: int = 3) -> EdgeImage:
    """Painted bands on grain: ``bands`` vertical ones and one at 45° (``size`` × ``size``, tileable).

    Parameters
    ----------
    size : int
        Side in px.
    noise : float
        Grain σ in 0–255 levels (:func:`grain`).
    seed : int
    low, high : float
        Asphalt and paint luma in [0, 1].
    width : float
        Band width in px.
    softness : float
        σ in px of the paint's edge profile (an erf).
    bands : int
        Vertical bands (one 45° band is added).

    Returns
    -------
    EdgeImage
        The image (0–255 levels) and its true edges, which lie at ± width/2 from each band's
        centre line and outside the other bands (``hidden``: the borders' points inside them).
    """
    n = int(size)
    y, x = np.mgrid[0:n, 0:n].astype(np.float64)
    paint = np.zeros((n, n))
    edges = []
    t = np.arange(0.0, n, 0.25)
    half = width / 2.0
    for b in range(bands):
        cx = (b + 0.5) * n / bands + 0.13 * n / bands  # off the pixel grid's symmetry
        d = np.abs((x - cx + n / 2) % n - n / 2)
        paint = np.maximum(paint, ndtr((half - d) / softness))
        for side in (-half, half):
            edges.append(np.stack([np.mod(cx + side + 0.5, n) - 0.5 + 0 * t, t - 0.5], 1))
    # one band at 45°: distance to x − y = c, periodic in the direction (1, −1)·n
    c = 0.37 * n
    diag = np.sqrt(0.5)
    s = (x - y - c) * diag
    period = n * diag
    d = np.abs((s + period / 2) % period - period / 2)
    paint = np.maximum(paint, ndtr((half - d) / softness))
    for side in (-half, half):
        off = side / diag
        ex = np.mod(t + c + off + 0.5, n) - 0.5
        edges.append(np.stack([ex, np.mod(t + 0.5, n) - 0.5], 1))
    # where two bands cross, the paint is the larger of the two (np.maximum above): a band's border that
    # runs inside the other band is no edge of the image (the paint is flat there). The true edges are the
    # outline of the union of the bands: the borders' points outside every other band.
    owner = np.repeat(np.arange(len(edges)) // 2, [e.shape[0] for e in edges])
    pts = np.concatenate(edges)
    inside = np.zeros(pts.shape[0], bool)
    for b in range(bands + 1):
        if b < bands:
            cx = (b + 0.5) * n / bands + 0.13 * n / bands
            d = np.abs((pts[:, 0] - cx + n / 2) % n - n / 2)
        else:
            s_ = (pts[:, 0] - pts[:, 1] - c) * diag
            d = np.abs((s_ + period / 2) % period - period / 2)
        inside |= (owner != b) & (d < half - 1e-9)
    img = 255.0 * (low + (high - low) * paint) + grain((n, n), noise, seed)
    return EdgeImage(image=img, edges=pts[~inside], contrast=255.0 * (high - low), noise=noise,
                     kind="painted lines", hidden=pts[inside])


def _terrace_field(u, v, phases):
    """A smooth periodic field on the unit torus, in [0, 1]."""
    f = 0.5 + 0.22 * np.sin(2 * math.pi * (u + phases[0])) + 0.18 * np.sin(2 * math.pi * (v + phases[1])) \
        + 0.08 * np.sin(2 * math.pi * (u + 2 * v + phases[2]))
    return f


def terraces(size: int = 512, *, noise: float = 20.0, seed: int = 0, levels: int = 6, step: float = 30.0,
             softness: float = 1.0) -> EdgeImage:
    """Terraces: ``levels`` level lines of a smooth periodic field, each a soft step of ``step`` levels.

    Parameters
    ----------
    size : int
        Side in px.
    noise : float
        Grain σ in 0–255 levels.
    seed : int
    levels : int
        Number of level lines (risers).
    step : float
        Height of each riser in 0–255 levels.
    softness : float
        σ in px of each riser (an erf across the level line).

    Returns
    -------
    EdgeImage
        The image and its true edges (from a 4× supersampled level crossing).
    """
    n = int(size)
    phases = np.random.default_rng(1000 + seed).random(3)
    thresholds = 0.5 + 0.45 * (np.arange(levels) + 0.5 - levels / 2) / (levels / 2) * 0.9

    def field_px(x, y):
        return _terrace_field((x + 0.5) / n, (y + 0.5) / n, phases)

    y, x = np.mgrid[0:n, 0:n].astype(np.float64)
    f = field_px(x, y)
    # |∇f| in 1/px, analytic
    u, v = (x + 0.5) / n, (y + 0.5) / n
    two_pi = 2 * math.pi
    fu = 0.22 * two_pi * np.cos(two_pi * (u + phases[0])) + 0.08 * two_pi * np.cos(two_pi * (u + 2 * v + phases[2]))
    fv = 0.18 * two_pi * np.cos(two_pi * (v + phases[1])) + 0.16 * two_pi * np.cos(two_pi * (u + 2 * v + phases[2]))
    grad = np.hypot(fu, fv) / n
    h = np.zeros((n, n))
    for t in thresholds:
        h += ndtr((f - t) / np.maximum(grad, 1e-9) / softness)
    img = 40.0 + step * h + grain((n, n), noise, seed)
    # true edges: level crossings along the rows and columns of a 4× finer grid
    k = 4
    fine = (np.arange(n * k) + 0.5) / k - 0.5
    fy, fx = np.meshgrid(fine, fine, indexing="ij")
    ff = field_px(fx, fy)
    pts = []
    for t in thresholds:
        g = ff - t
        for axis in (0, 1):
            a = g
            b = np.roll(g, -1, axis=axis)
            cross = (a < 0) != (b < 0)
            r, c = np.nonzero(cross)
            frac = a[r, c] / (a[r, c] - b[r, c])
            if axis == 1:
                px = fine[c] + frac / k
                py = fine[r]
            else:
                px = fine[c]
                py = fine[r] + frac / k
            pts.append(np.stack([np.mod(px + 0.5, n) - 0.5, np.mod(py + 0.5, n) - 0.5], 1))
    # a steep terrace (low |∇f|) is still one edge; where |∇f| vanishes the riser is wide and soft: those
    # stretches are kept as true edges too (the recall tests measure it where the riser is sharp)
    return EdgeImage(image=img, edges=np.concatenate(pts), contrast=step, noise=noise, kind="terraces")


def edge_scores(curves, truth: np.ndarray, shape, *, tol: float = 1.0, wrap: bool = True) -> EdgeScores:
    """Recall of ``truth`` by the points of ``curves`` and their precision, within ``tol`` px.

    Parameters
    ----------
    curves : sequence of (n, 2) arrays
        Detected curves, pixel (x, y).
    truth : (m, 2) ndarray
        True edge points, pixel (x, y), densely sampled.
    shape : (H, W)
    tol : float
        Distance in px within which a point counts as found (recall) or as true (precision).
    wrap : bool
        Distances on the torus (tileable images).

    Returns
    -------
    EdgeScores
        Recall, precision and the number of curve points scored.
    """
    from scipy.spatial import cKDTree

    h, w = shape
    pts = np.concatenate([np.asarray(c, np.float64) for c in curves]) if len(curves) else np.zeros((0, 2))

    def tree(p):
        if wrap:
            q = np.mod(p + 0.5, [w, h])
            return cKDTree(np.minimum(q, np.nextafter([w, h], 0)), boxsize=[w, h]), q
        return cKDTree(p), p

    t_truth, q_truth = tree(truth)
    if pts.shape[0] == 0:
        return EdgeScores(recall=0.0, precision=1.0, points=0)
    t_pts, q_pts = tree(pts)
    d_truth, _ = t_pts.query(np.minimum(q_truth, np.nextafter([w, h], 0)) if wrap else q_truth)
    d_pts, _ = t_truth.query(np.minimum(q_pts, np.nextafter([w, h], 0)) if wrap else q_pts)
    return EdgeScores(recall=float(np.mean(d_truth <= tol)), precision=float(np.mean(d_pts <= tol)),
                      points=int(pts.shape[0]))


def _material(height01, albedo_grey01, roughness01, name) -> Material:
    from matmorpher.matmorpher_addon.io.procedural import procedural_normals

    h = np.asarray(height01, np.float32)
    alb = np.repeat(np.clip(albedo_grey01, 0, 1).astype(np.float32)[..., None], 3, axis=2)
    info = MaterialInfo(name=name, bit_depth={k: "float" for k in ("albedo", "normal", "roughness", "metallic",
                                                                   "height")})
    return Material(albedo=alb, normal=procedural_normals(h), roughness=np.clip(roughness01, 0, 1).astype(np.float32),
                    metallic=np.zeros_like(h), height=h, info=info)


def road_material(size: int = 512, *, noise: float = 20.0, seed: int = 0) -> tuple[Material, EdgeImage]:
    """Asphalt with painted lines: the lines are in the albedo only (height and roughness are grain).

    Parameters
    ----------
    size : int
    noise : float
        Grain σ in 0–255 levels.
    seed : int

    Returns
    -------
    (Material, EdgeImage)
        The material and the true edges of its albedo (for ``auto`` channel tests).
    """
    lines = painted_lines(size, noise=noise, seed=seed)
    n = int(size)
    height = 0.5 + grain((n, n), 40.0, seed + 11) / 255.0
    rough = 0.7 + grain((n, n), 25.0, seed + 12) / 255.0
    return _material(height, lines.image / 255.0, rough, "procedural road"), lines


def terrace_material(size: int = 512, *, noise: float = 20.0, seed: int = 0) -> tuple[Material, EdgeImage]:
    """Rock terraces: the structure is in the height; the albedo is grain.

    Parameters
    ----------
    size : int
    noise : float
        Grain σ in 0–255 levels.
    seed : int

    Returns
    -------
    (Material, EdgeImage)
        The material and the true edges of its height.
    """
    ter = terraces(size, noise=noise, seed=seed, step=60.0)
    n = int(size)
    albedo = 0.35 + grain((n, n), 30.0, seed + 21) / 255.0
    rough = 0.8 + grain((n, n), 20.0, seed + 22) / 255.0
    return _material(ter.image / 255.0, albedo, rough, "procedural terraces"), ter


# ------------------------------------------------------------------ noise-free shapes for the single-scale detector

def supersampled(inside, n: int, ss: int = 8) -> np.ndarray:
    """Coverage of the set ``inside(x, y)`` per pixel (x = column, y = row, centres at integers)."""
    t = (np.arange(n * ss) + 0.5) / ss - 0.5
    xx, yy = np.meshgrid(t, t)
    return inside(xx, yy).astype(np.float64).reshape(n, ss, n, ss).mean(axis=(1, 3))


def disk_image(n, cx, cy, r, lo=50.0, hi=150.0, blur=1.0, ss=8, round_=True):
    """An n × n disk of radius r at (cx, cy), level ``hi`` on ``lo``, blurred by σ = ``blur`` px, rounded."""
    img = lo + (hi - lo) * supersampled(lambda x, y: (x - cx) ** 2 + (y - cy) ** 2 < r * r, n, ss)
    img = ndimage.gaussian_filter(img, blur) if blur else img
    return np.round(img) if round_ else img


def square_inside(cx, cy, half, angle):
    """The predicate ``inside(x, y)`` of a square of half-side ``half`` at (cx, cy) turned by ``angle`` rad."""
    c, s = math.cos(angle), math.sin(angle)

    def inside(x, y):
        u = (x - cx) * c + (y - cy) * s
        v = -(x - cx) * s + (y - cy) * c
        return (np.abs(u) < half) & (np.abs(v) < half)
    return inside


def square_distance(pts, cx, cy, half, angle):
    """Signed distance of (n, 2) points to that square's boundary (positive outside)."""
    c, s = math.cos(angle), math.sin(angle)
    u = (pts[:, 0] - cx) * c + (pts[:, 1] - cy) * s
    v = -(pts[:, 0] - cx) * s + (pts[:, 1] - cy) * c
    # distance to the boundary of the square |u|,|v| <= half
    du, dv = np.abs(u) - half, np.abs(v) - half
    outside = np.hypot(np.maximum(du, 0), np.maximum(dv, 0))
    inside = np.minimum(-du, -dv)
    return np.where((du > 0) | (dv > 0), outside, inside)


def tileable_texture(n=128, seed=3):
    """A periodic image with blobs crossing the borders (sum of periodic Gaussians, thresholded, blurred)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float64)
    f = np.zeros((n, n))
    for _ in range(12):
        cx, cy = rng.uniform(0, n, 2)
        r = rng.uniform(6, 16)
        dx = (xx - cx + n / 2) % n - n / 2
        dy = (yy - cy + n / 2) % n - n / 2
        f += np.exp(-(dx * dx + dy * dy) / (2 * r * r))
    img = np.where(f > 0.5, 170.0, 70.0)
    img = ndimage.gaussian_filter(img, 1.2, mode="wrap")
    return np.round(img + rng.normal(0, 2.0, img.shape))
