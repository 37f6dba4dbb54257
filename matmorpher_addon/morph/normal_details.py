# SPDX-License-Identifier: GPL-3.0-or-later
"""Coarse normals from height, the height factor, and RNM detail maps (paper §5.2.1–5.2.2). Uses no bpy.

- **Coarse normal** (docs/design/formulas.md, "Height and normals"): n^h(h) = normalize(−S_x H, −S_y H, h)
  with the 3×3 Sobel filters, wrap-around borders for tileable maps (else the edge
  texel repeated), and y pointing *up* (OpenGL) although arrays store row 0 at the
  top: ``S_y = Σ w·(H[row−1] − H[row+1])``. S_x, S_y are 8× the per-texel
  derivatives.
- **Height factor** h (paper §5.2.1): argmin_h Σ arccos(n^h(h)·n). The objective is
  convex in practice, so instead of the authors' 128 brute-force maps a bounded
  Brent search (``scipy.optimize.minimize_scalar``) over log h runs on a
  block-averaged copy (≤ ``max_size`` px): downsampling by k multiplies Sobel
  gradients by k, so h_full = h_down / k.
- **Details** (Reoriented Normal Mapping, Barré-Brisebois & Hill 2012):
  getDetails(b, n) = R_b⁻¹·n, addDetails(b, d) = R_b·d, R_b the shortest-arc
  rotation z → b; the two round-trip exactly (docs/design/formulas.md). The arithmetic is the
  same as ``shaders.morph_programs.add_details``/``get_details`` (tests hold them
  together), fused here for speed.

All work is float32, in bands of rows (cache-sized), O(pixels).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field

import numpy as np

log = logging.getLogger(__name__)

__all__ = [
    "sobel_gradients", "coarse_normal", "coarse_normal_rows", "get_details", "add_details",
    "HeightFactorResult", "height_factor", "DetailResult", "compute_details", "detail_rows", "angle_deg",
]

F32 = np.float32
_CHUNK = 64
#: Rows per band of the detail pass: ~16 rows of a 4K map keep its ~10 temporaries in L2.
_DETAIL_ROWS = 16

#: Search range of the height factor at full resolution. The paper searches h ∈ [0, 1], a
#: range that depends on how gradients are scaled: with Sobel in texels (docs/design/formulas.md)
#: the six shared 1K sets give h = 0.29 … 6.5 (convex objective, clear minimum), so
#: the search covers eight decades in log h instead.
FACTOR_MIN = 1e-4
FACTOR_MAX = 1e4


def _pad_cols(rows: np.ndarray, wrap: bool) -> np.ndarray:
    """(h, w) -> (h, w + 2) with one column each side (wrapped or repeated)."""
    h, w = rows.shape
    p = np.empty((h, w + 2), F32)
    p[:, 1:-1] = rows
    if wrap:
        p[:, 0] = rows[:, -1]
        p[:, -1] = rows[:, 0]
    else:
        p[:, 0] = rows[:, 0]
        p[:, -1] = rows[:, -1]
    return p


def _sobel_rows(ext: np.ndarray, wrap: bool) -> tuple[np.ndarray, np.ndarray]:
    """Sobel (S_x, S_y up) of the interior rows of ``ext`` (h + 2 rows; first/last are halo)."""
    p = _pad_cols(np.asarray(ext, F32), wrap)
    vs = p[:-2] + p[2:]
    vs += p[1:-1]
    vs += p[1:-1]
    sx = vs[:, 2:] - vs[:, :-2]
    hs = p[:, :-2] + p[:, 2:]
    hs += p[:, 1:-1]
    hs += p[:, 1:-1]
    sy = hs[:-2] - hs[2:]  # y up: the row above (r − 1) is +y
    return sx, sy


def _row_band(height: np.ndarray, r0: int, r1: int, wrap: bool) -> np.ndarray:
    H = height.shape[0]
    rows = np.arange(r0 - 1, r1 + 1)
    rows = rows % H if wrap else np.clip(rows, 0, H - 1)
    if r0 >= 1 and r1 + 1 <= H:
        return height[r0 - 1:r1 + 1]
    return np.take(height, rows, axis=0)


def sobel_gradients(height: np.ndarray, wrap: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Sobel gradients (S_x, S_y) of a height map, S_y with y up (docs/design/formulas.md).

    Parameters
    ----------
    height : (H, W) ndarray
    wrap : bool
        Periodic borders (else the edge rows and columns repeat).

    Returns
    -------
    S_x, S_y : (H, W) float32 ndarrays
    """
    height = np.asarray(height, F32)
    H, W = height.shape
    sx = np.empty((H, W), F32)
    sy = np.empty((H, W), F32)
    for r0 in range(0, H, _CHUNK):
        r1 = min(H, r0 + _CHUNK)
        sx[r0:r1], sy[r0:r1] = _sobel_rows(_row_band(height, r0, r1, wrap), wrap)
    return sx, sy


def coarse_normal_rows(ext: np.ndarray, factor: float, wrap: bool, *, out: np.ndarray | None = None,
                       sx_scale: float = 1.0, sy_scale: float = 1.0, planar: bool = False) -> np.ndarray:
    """n^h of the interior rows of ``ext`` ((h + 2, W) with one halo row each side) -> (h, W, 3).

    Parameters
    ----------
    ext : (h + 2, W) float32 ndarray
        Height rows with one halo row above and below (wrapped or clamped by the caller).
    factor : float
        The height factor h of the material (paper §5.2.1).
    wrap : bool
        Wrap-around Sobel along the rows (tileable materials).
    out : ndarray, optional
        Where to write the result.
    sx_scale, sy_scale : float
        Rescale the gradients (the NumPy backend's ``height_normal`` when the output grid
        differs from the materials' grid).
    planar : bool
        Write (3, h, W) instead (the NumPy backend's vector layout).

    Returns
    -------
    (h, W, 3) or (3, h, W) float32 ndarray
        Unit normals.
    """
    sx, sy = _sobel_rows(ext, wrap)
    if sx_scale != 1.0:
        sx *= F32(sx_scale)
    if sy_scale != 1.0:
        sy *= F32(sy_scale)
    f = F32(factor)
    inv = sx * sx
    inv += sy * sy
    inv += f * f
    np.sqrt(inv, out=inv)
    np.divide(F32(1), inv, out=inv)
    if out is None:
        out = np.empty((3,) + sx.shape if planar else sx.shape + (3,), F32)
    ox, oy, oz = (out[0], out[1], out[2]) if planar else (out[..., 0], out[..., 1], out[..., 2])
    np.multiply(sx, inv, out=ox)
    np.negative(ox, out=ox)
    np.multiply(sy, inv, out=oy)
    np.negative(oy, out=oy)
    np.multiply(inv, f, out=oz)
    return out


def coarse_normal(height: np.ndarray, factor: float, wrap: bool = True) -> np.ndarray:
    """n^h(factor) = normalize(−S_x H, −S_y H, factor) of a height map (paper §5.2.1).

    Parameters
    ----------
    height : (H, W) ndarray
    factor : float
        The height factor h.
    wrap : bool
        Periodic borders.

    Returns
    -------
    (H, W, 3) float32 ndarray
        Unit OpenGL normals.
    """
    height = np.asarray(height, F32)
    H, W = height.shape
    out = np.empty((H, W, 3), F32)
    for r0 in range(0, H, _CHUNK):
        r1 = min(H, r0 + _CHUNK)
        coarse_normal_rows(_row_band(height, r0, r1, wrap), factor, wrap, out=out[r0:r1])
    return out


def add_details(base: np.ndarray, detail: np.ndarray) -> np.ndarray:
    """RNM addDetails(b, d) = R_b·d for unit vectors (docs/design/formulas.md).

    t = b + z, u = (−dₓ, −d_y, d_z): r = t·(t·u)/t_z − u, a reflection, so unit in,
    unit out.

    Parameters
    ----------
    base, detail : (..., 3) ndarrays
        Unit vectors: the base normal b and the detail d.

    Returns
    -------
    (..., 3) float32 ndarray
    """
    b = np.asarray(base, F32)
    d = np.asarray(detail, F32)
    tz = b[..., 2] + F32(1)
    k = (-b[..., 0] * d[..., 0] - b[..., 1] * d[..., 1] + tz * d[..., 2]) / np.maximum(tz, F32(1e-6))
    out = np.empty(np.broadcast_shapes(b.shape, d.shape), F32)
    out[..., 0] = b[..., 0] * k + d[..., 0]
    out[..., 1] = b[..., 1] * k + d[..., 1]
    out[..., 2] = tz * k - d[..., 2]
    return out


def get_details(base: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """RNM getDetails(b, n) = R_b⁻¹·n = addDetails((−bₓ, −b_y, b_z), n), the inverse of :func:`add_details`.

    Parameters
    ----------
    base, normal : (..., 3) ndarrays
        Unit vectors.

    Returns
    -------
    (..., 3) float32 ndarray
        The detail d with addDetails(b, d) = n.
    """
    b = np.array(base, F32, copy=True)
    b[..., :2] *= -1
    return add_details(b, normal)


def angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between vectors in degrees (robust near 0).

    Parameters
    ----------
    a, b : (..., 3) ndarrays

    Returns
    -------
    (...) ndarray
    """
    a = np.asarray(a, np.float64)
    b = np.asarray(b, np.float64)
    c = np.linalg.norm(np.cross(a, b), axis=-1)
    d = np.sum(a * b, axis=-1)
    return np.degrees(np.arctan2(c, d))


# ----------------------------------------------------------------- height factor
@dataclass
class HeightFactorResult:
    """The height factor h of one material and how it was found."""

    factor: float
    """h at the material's own resolution."""
    mean_angle_deg: float
    """mean arccos(n^h(h)·n) at the optimum, on the downsampled map, degrees."""
    downsample: int
    evaluations: int
    time_s: float
    at_bound: bool
    warnings: list[str] = field(default_factory=list)


def _block_mean(a: np.ndarray, k: int) -> np.ndarray:
    """Mean over k × k blocks (the image cropped to a multiple of k), float32.

    Summed as k strided row slices then k strided column slices: two passes over the
    data (``reshape(...).mean(axis=(1, 3))`` would reduce over strided axes).
    """
    a = np.asarray(a, F32)
    if k == 1:
        return a
    H, W = a.shape[:2]
    h, w = H // k, W // k
    rows = a[0:h * k:k, :w * k].copy()
    for i in range(1, k):
        rows += a[i:h * k:k, :w * k]
    out = rows[:, 0::k].copy()
    for j in range(1, k):
        out += rows[:, j::k]
    out *= F32(1.0 / (k * k))
    return out


def height_factor(height: np.ndarray, normal: np.ndarray, *, wrap: bool = True, max_size: int = 512,
                  bounds: tuple[float, float] = (FACTOR_MIN, FACTOR_MAX)) -> HeightFactorResult:
    """argmin_h Σ arccos(n^h(h)·n) by a bounded Brent search over log h (paper §5.2.1).

    A flat (constant) height map has no factor to find: h = 1.

    Runs on a block-averaged copy whose longer side is ≤ ``max_size`` (factor k),
    and returns h for the full-resolution map (h_down / k).

    Parameters
    ----------
    height : (H, W) ndarray
    normal : (H, W, 3) ndarray
        The material's unit OpenGL normals.
    wrap : bool
        Periodic borders.
    max_size : int
        Longer side of the copy the search runs on.
    bounds : (float, float)
        The range of h searched.

    Returns
    -------
    HeightFactorResult
        h, the mean angle at the optimum, the downsampling, the evaluations, the time; a
        result at a bound is reported in ``warnings`` (the normal map is flatter/steeper
        than any h in range would make it).
    """
    from scipy.optimize import minimize_scalar

    t0 = time.perf_counter()
    height = np.asarray(height, F32)
    H, W = height.shape
    k = max(1, int(math.ceil(max(H, W) / max_size)))
    hd = _block_mean(height, k)
    nd = _block_mean(np.asarray(normal, F32), k)
    # not in place: with k = 1 ``nd`` is the caller's normal map itself (renormalising it in place
    # changed the material by ~1 ulp per call and made repeated bakes differ)
    nd = nd / np.maximum(np.linalg.norm(nd, axis=-1, keepdims=True), F32(1e-12))
    sx, sy = sobel_gradients(hd, wrap)
    if not np.any(sx) and not np.any(sy):
        # a flat height map: every h gives n^h = z, the factor is irrelevant
        return HeightFactorResult(factor=1.0, mean_angle_deg=float(np.degrees(np.mean(np.arccos(
            np.clip(nd[..., 2], -1, 1))))), downsample=k, evaluations=0, time_s=time.perf_counter() - t0,
            at_bound=False, warnings=[])
    # angle(n^h(h), n) = 2·asin(|n^h(h) − n| / 2): well conditioned near 0, unlike arccos
    # of the dot product in float32 (whose noise floor, ~0.02°, would flatten the minimum)
    nx, ny, nz = (np.ascontiguousarray(nd[..., i]) for i in range(3))
    g2 = sx * sx + sy * sy
    evals = [0]

    def objective(log_h: float) -> float:
        h = F32(math.exp(log_h))
        inv = F32(1) / np.sqrt(g2 + h * h)
        dx = sx * inv
        dx += nx  # −(−sx/L) … the sign is folded: |a − b| with a_x = −sx/L
        dy = sy * inv
        dy += ny
        dz = inv * h
        dz -= nz
        d = dx * dx
        d += dy * dy
        d += dz * dz
        np.sqrt(d, out=d)
        d *= F32(0.5)
        np.minimum(d, F32(1), out=d)
        evals[0] += 1
        return 2.0 * float(np.mean(np.arcsin(d), dtype=np.float64))

    lo, hi = math.log(bounds[0] * k), math.log(bounds[1] * k)
    res = minimize_scalar(objective, bounds=(lo, hi), method="bounded", options={"xatol": 1e-4})
    h_down = math.exp(float(res.x))
    at_bound = abs(res.x - lo) < 1e-3 or abs(res.x - hi) < 1e-3
    warns = []
    if at_bound:
        warns.append(f"height factor search ended at its bound ({h_down / k:.4g}); the normal map does not "
                     f"match the height map's gradients well")
    return HeightFactorResult(factor=h_down / k, mean_angle_deg=math.degrees(float(res.fun)), downsample=k,
                              evaluations=evals[0], time_s=time.perf_counter() - t0, at_bound=at_bound,
                              warnings=warns)


# ----------------------------------------------------------------- details
@dataclass
class DetailResult:
    """Height factor, detail map d = getDetails(n^h, n), timing (paper Alg. 2, lines 1–4)."""

    factor: HeightFactorResult
    detail: np.ndarray
    """(H, W, 3) float32 unit vectors."""
    time_s: float


def detail_rows(height: np.ndarray, normal: np.ndarray, factor: float, wrap: bool, r0: int, r1: int, *,
                out: np.ndarray) -> np.ndarray:
    """d = getDetails(n^h(factor), n) of rows r0 … r1 − 1 into ``out`` ((r1 − r0, W, 3), any strides).

    The banded kernel of :func:`compute_details` (≤ ~16 rows of a 4K map keep its
    temporaries in cache).

    Parameters
    ----------
    height : (H, W) float32 ndarray
    normal : (H, W, 3) float32 ndarray
    factor : float
        The height factor h.
    wrap : bool
        Tileable material (wrap-around Sobel).
    r0, r1 : int
        The rows to compute.
    out : (r1 − r0, W, 3) ndarray
        Any strides.

    Returns
    -------
    ndarray
        ``out``.
    """
    f = F32(factor)
    W = height.shape[1]
    sx, sy = _sobel_rows(_row_band(height, r0, r1, wrap), wrap)
    # b = n^h = (−sx, −sy, f)/L; d = addDetails(b', n), b' = (sx, sy, f)/L the mirrored base
    # (docs/design/formulas.md). With s = f + L (= L·t_z) and K = k/L:
    #   K = (s·n_z − sx·n_x − sy·n_y) / (s·L);  d = (sx·K + n_x, sy·K + n_y, s·K − n_z)
    L = sx * sx
    L += sy * sy
    L += f * f
    np.sqrt(L, out=L)
    sL = L + f
    # de-interleave once (contiguous planes; a transposed copy is cheaper than moveaxis)
    nx, ny, nz = np.ascontiguousarray(normal[r0:r1].reshape(-1, 3).T).reshape(3, r1 - r0, W)
    K = sL * nz
    t = sx * nx
    K -= t
    np.multiply(sy, ny, out=t)
    K -= t
    L *= sL
    K /= L
    sx *= K
    sx += nx
    sy *= K
    sy += ny
    sL *= K
    sL -= nz
    return np.stack([sx, sy, sL], axis=-1, out=out)


def compute_details(height: np.ndarray, normal: np.ndarray, *, wrap: bool = True,
                    factor: float | None = None, max_size: int = 512,
                    out: np.ndarray | None = None) -> DetailResult:
    """Height factor (unless given) and the detail map, in one banded pass over the image (paper Alg. 2, lines 1–4).

    Parameters
    ----------
    height : (H, W) ndarray
    normal : (H, W, 3) ndarray
        Unit OpenGL normals.
    wrap : bool
        Periodic borders.
    factor : float, optional
        A known height factor (skips :func:`height_factor`).
    max_size : int
        As for :func:`height_factor`.
    out : (H, W, 3) float32 ndarray, optional
        An array or view that receives the details in place.

    Returns
    -------
    DetailResult
        The height factor record, d = getDetails(n^h, n) (unit vectors) and the time.
    """
    t0 = time.perf_counter()
    height = np.asarray(height, F32)
    normal = np.asarray(normal, F32)
    if factor is None:
        hf = height_factor(height, normal, wrap=wrap, max_size=max_size)
    else:
        hf = HeightFactorResult(factor=float(factor), mean_angle_deg=float("nan"), downsample=1, evaluations=0,
                                time_s=0.0, at_bound=False)
    H, W = height.shape
    detail = np.empty((H, W, 3), F32) if out is None else out

    def band(r0: int) -> None:
        r1 = min(H, r0 + _DETAIL_ROWS)
        detail_rows(height, normal, hf.factor, wrap, r0, r1, out=detail[r0:r1])

    from ..parallel import map_bands

    map_bands(band, range(0, H, _DETAIL_ROWS))
    return DetailResult(factor=hf, detail=detail, time_s=time.perf_counter() - t0)
