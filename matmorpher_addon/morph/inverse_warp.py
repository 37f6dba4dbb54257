# SPDX-License-Identifier: GPL-3.0-or-later
"""The inverse of the morph's warp f_S at the texel centres. Uses no bpy.

Gauthier et al. 2021, §5.3: with the transport grid f (``target[l, k] = f(k/(N−1), l/(N−1))``)
and a blend field α_S (a scalar or a map over A's domain) the warp is
f_S(p) = (1 − α_S(p))·p + α_S(p)·f(p), and the morph reads A at p₁ = f_S⁻¹(q).

- :func:`rasterize_inverse` (:func:`rasterized_inverse` for p₁ alone): the exact inverse of the
  piecewise-linear f_S, by scan-converting the displaced grid (:class:`.rasterizer.Raster`) with
  the rest positions as attributes, and optionally f(v) for p₂ = f(p₁).
- :func:`fixed_point_inverse`: the iteration p ← q − α_S(p)·(f(p) − p), for the Blender
  material's UV path; it converges only where α_S·(f − id) is a contraction.
- :func:`check_alpha`, :func:`sample_alpha`, :func:`displaced_grid`, :func:`folded_triangles`:
  α validation and sampling, f_S at the vertices, the fold test.

The method (coverage rule, tiled copies, welding, filling, the fixed point's measured error)
is in docs/design/formulas.md, "Warp and its inverse".
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from .. import jit
from .. import notices
from ..errors import MatMorpherError
from ..progress import check
from ..transport.grid_geometry import evaluate_grid, grid_triangles, identity_grid, validate_grid
from .rasterizer import Raster

log = logging.getLogger(__name__)

__all__ = ["InverseWarpResult", "rasterize_inverse", "rasterized_inverse", "fixed_point_inverse", "check_alpha",
           "sample_alpha", "displaced_grid", "folded_triangles"]

_WELD_TOL_PX = 0.01
_SUBPIXEL = float(1 << 16)


@dataclass
class InverseWarpResult:
    """p_1 = f_S^{-1}(q) at the texel centres, with what the rasteriser saw."""

    p1: np.ndarray
    """(H, W, 2) float32 UV of the rest position seen at each texel centre (in [0, 1])."""
    p2: np.ndarray | None = None
    """(H, W, 2) float32 f(p1) on the rasterised triangles (``forward=True`` only)."""
    triangles: int = 0
    """triangles of the displaced grid (2 (N-1)^2)."""
    emitted: int = 0
    """texel writes by the grid itself (equals H*W when it covers each texel once)."""
    overlaps: int = 0
    """texels written more than once by the grid (0 for an unfolded grid)."""
    from_copies: int = 0
    """texels covered by the ±1-shifted copies (wrap)."""
    filled: int = 0
    """texels no triangle covered, given the fixed-point inverse instead."""
    welded: bool = False
    """opposite borders matched and were welded so the copies tile exactly."""
    min_area_px: float = 0.0
    """smallest signed triangle area of the displaced grid, in texels²."""
    compiled: bool = False
    """the scan conversion ran in the compiled kernel (``rasterizer_jit``)."""
    time_s: float = 0.0
    warnings: list[str] = field(default_factory=list)


# ----------------------------------------------------------------------------- grid helpers

def folded_triangles(target) -> int:
    """Number of triangles of the grid ``target`` (f itself, α = 1) with negative area.

    Parameters
    ----------
    target : (N, N, 2) array_like

    Returns
    -------
    int
        0 for a fold-free grid.
    """
    t = np.asarray(target, np.float64)
    tris = grid_triangles(t.shape[0])
    return int(np.count_nonzero(_signed_area_uv(t[..., 0].ravel()[tris], t[..., 1].ravel()[tris]) < 0))


def _bilinear_map(img: np.ndarray, uv: np.ndarray, wrap: bool) -> np.ndarray:
    """Bilinear sample of a (H, W) map at UV (texel centres at (c+0.5)/W, 1-(r+0.5)/H)."""
    h, w = img.shape
    x = uv[..., 0] * w - 0.5
    y = (1.0 - uv[..., 1]) * h - 0.5
    x0 = np.floor(x)
    y0 = np.floor(y)
    fx = x - x0
    fy = y - y0
    x0 = x0.astype(np.int64)
    y0 = y0.astype(np.int64)
    if wrap:
        xa, xb = x0 % w, (x0 + 1) % w
        ya, yb = y0 % h, (y0 + 1) % h
    else:
        xa, xb = np.clip(x0, 0, w - 1), np.clip(x0 + 1, 0, w - 1)
        ya, yb = np.clip(y0, 0, h - 1), np.clip(y0 + 1, 0, h - 1)
    top = img[ya, xa] * (1 - fx) + img[ya, xb] * fx
    bot = img[yb, xa] * (1 - fx) + img[yb, xb] * fx
    return top * (1 - fy) + bot * fy


def check_alpha(alpha):
    """A float in [0, 1] or a (h, w) float map, clamped with a warning; NaN is an error.

    The one validation of α in the engine (``frame.prepare_alpha`` adds the resampling to the
    working grid).

    Parameters
    ----------
    alpha : float or array_like
        A number, or a greyscale map (h, w) (or (h, w, C), C ≤ 4: its first channel).

    Returns
    -------
    float or (h, w) float32 ndarray
        In [0, 1].

    Raises
    ------
    MatMorpherError
        Not a number, NaN or infinite values, or a map that is not a greyscale image.
    """
    if np.ndim(alpha) == 0:
        try:
            a = float(alpha)
        except (TypeError, ValueError):
            raise MatMorpherError(f"alpha = {alpha!r}: use a number in [0, 1] or a greyscale map") from None
        if not np.isfinite(a):
            raise MatMorpherError(f"alpha = {alpha}: not a number; use a value in [0, 1]")
        if a < 0.0 or a > 1.0:
            notices.warn(f"alpha = {a:g} is outside [0, 1]; clamped to {min(max(a, 0.0), 1.0):g}", stacklevel=3)
        return min(max(a, 0.0), 1.0)
    m = np.asarray(alpha, dtype=np.float32)
    if m.ndim == 3 and m.shape[2] in (1, 2, 3, 4):
        m = m[..., 0]
    if m.ndim != 2 or min(m.shape) < 1:
        raise MatMorpherError(f"alpha map: expected a greyscale image (H, W), got shape {np.shape(alpha)}")
    if not np.all(np.isfinite(m)):
        raise MatMorpherError("alpha map: contains NaN or infinite values; repaint or re-export it")
    if m.min() < 0.0 or m.max() > 1.0:
        notices.warn(f"alpha map values range over [{m.min():g}, {m.max():g}], outside [0, 1]; clamped",
                     stacklevel=3)
        m = np.clip(m, 0.0, 1.0)
    return m


def sample_alpha(alpha, uv: np.ndarray, *, wrap: bool = True) -> np.ndarray | float:
    """α_S at UV positions: the scalar itself, or the map sampled bilinearly.

    Parameters
    ----------
    alpha : float or (h, w) ndarray
        A value or an α map over A's domain (texel centres at ((c + 0.5)/w, 1 − (r + 0.5)/h)).
    uv : (..., 2) ndarray
    wrap : bool
        Wrap around the map's borders (else clamp).

    Returns
    -------
    float or (...) ndarray
    """
    if np.ndim(alpha) == 0:
        return float(alpha)
    return _bilinear_map(np.asarray(alpha, np.float32), uv, wrap)


def displaced_grid(target, alpha, *, wrap: bool = True) -> np.ndarray:
    """f_S at the grid vertices, α_S sampled at each vertex's rest position.

    Parameters
    ----------
    target : (N, N, 2) array_like
        The transport grid.
    alpha : float or (h, w) ndarray
        α or an α map (values in [0, 1]).
    wrap : bool
        Sample the α map with wrap-around.

    Returns
    -------
    (N, N, 2) float64 ndarray
        rest + α_S(rest)·(f(rest) − rest).

    Raises
    ------
    MatMorpherError
        A bad grid or α (as :func:`validate_grid`).
    """
    t = validate_grid(target)
    alpha = check_alpha(alpha)
    rest = identity_grid(t.shape[0])
    a = sample_alpha(alpha, rest, wrap=wrap)
    a = np.asarray(a, np.float64)[..., None] if np.ndim(a) else a
    return rest + a * (t - rest)


# ----------------------------------------------------------------------------- the rasterised inverse

def _signed_area_uv(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Signed area of each triangle (T, 3) in a frame with y up (CCW positive)."""
    return 0.5 * ((x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0]))



def rasterize_inverse(target, alpha, shape, *, wrap: bool = True, forward: bool = False,
                      progress=None) -> InverseWarpResult:
    """f_S⁻¹ at the texel centres of an (H, W) image, with diagnostics (Gauthier et al. 2021, §5.3).

    The exact inverse of the piecewise-linear f_S: the displaced grid's triangles are scan-converted
    with the rest positions as attributes (docs/design/formulas.md, "The rasterised inverse").

    Parameters
    ----------
    target : (N, N, 2) array_like
        The transport grid, ``target[l, k] = f(k/(N−1), l/(N−1))``, in UV.
    alpha : float or (h, w) ndarray
        α or an α_S map over A's domain (any size; sampled bilinearly at the vertices' rest
        positions), values in [0, 1] (clamped with a warning).
    shape : (int, int)
        (H, W) of the output.
    wrap : bool
        The material tiles: cover the border with the ±1-shifted grid copies and sample the
        α map with wrap-around.
    forward : bool
        Also interpolate f(v) as a second attribute: ``result.p2`` = f(p₁) on the same
        triangles (the interpolant whose f_S the rasteriser inverts, so α = 1 gives p₂ = q).
    progress : Progress, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.

    Returns
    -------
    InverseWarpResult
        ``p1`` (H, W, 2) float32, ``p2`` with ``forward``, and what the rasteriser saw
        (overlaps, texels from the copies or filled, the smallest triangle, warnings).

    Raises
    ------
    MatMorpherError
        The grid is not (N, N, 2) of finite values, or the displaced grid folds over.
    Cancelled
        When ``progress`` returns False.
    """
    t0 = time.perf_counter()
    h, w = int(shape[0]), int(shape[1])
    if h < 1 or w < 1:
        raise MatMorpherError(f"output size {w}x{h} is empty; use a resolution of 1 pixel or more")
    t = validate_grid(target)
    alpha_c = check_alpha(alpha)
    n = t.shape[0]
    rest = identity_grid(n)
    disp = displaced_grid(t, alpha_c, wrap=wrap)
    # Pixel coordinates (x = col, y = row with rows downwards, centres at integers).
    # Snapped to 2^-16 texel (a GPU's sub-pixel grid, finer) so that shifting a copy by a
    # whole tile, and welding, are exact in float64.
    px = np.round((disp[..., 0] * w - 0.5) * _SUBPIXEL) / _SUBPIXEL
    py = np.round(((1.0 - disp[..., 1]) * h - 0.5) * _SUBPIXEL) / _SUBPIXEL
    result = InverseWarpResult(p1=np.empty((h, w, 2), np.float32))

    tris = grid_triangles(n)
    result.triangles = len(tris)
    area_uv = _signed_area_uv(disp[..., 0].ravel()[tris], disp[..., 1].ravel()[tris])
    result.min_area_px = float(area_uv.min() * w * h)
    folded = np.nonzero(area_uv < 0)[0]
    if len(folded):
        cell = folded[0] % ((n - 1) ** 2)
        l, k = divmod(int(cell), n - 1)
        uv = rest[l, k]
        where = "the α map makes the displaced grid fold" if np.ndim(alpha_c) else "the transport grid folds over"
        raise MatMorpherError(
            f"{where} at {len(folded)} of {len(tris)} triangles (first near u={uv[0]:.3f}, v={uv[1]:.3f}), "
            "so the warp has no inverse; "
            + ("smooth the α map (soften its brush edges)" if np.ndim(alpha_c)
               else "recompute the grid with a larger {lambda} (the transport solver never returns folds)"),
            setting="alpha_map" if np.ndim(alpha_c) else "lambda")

    welded = False
    if wrap:
        # Opposite borders that match up to rounding are made bit-identical so the copies tile exactly.
        dxr = np.abs(px[:, -1] - (px[:, 0] + w)).max()
        dyr = np.abs(py[:, -1] - py[:, 0]).max()
        dxt = np.abs(px[-1, :] - px[0, :]).max()
        dyt = np.abs(py[-1, :] - (py[0, :] - h)).max()
        if max(dxr, dyr, dxt, dyt) <= _WELD_TOL_PX:
            px[:, -1] = px[:, 0] + w
            py[:, -1] = py[:, 0]
            px[-1, :] = px[0, :]
            py[-1, :] = py[0, :] - h
            px[-1, -1] = px[0, 0] + w
            py[-1, -1] = py[0, 0] - h
            welded = True
    result.welded = welded

    xs = px.ravel()[tris]
    ys = py.ravel()[tris]
    attr = rest.reshape(-1, 2)[tris]
    if forward:
        attr = np.concatenate([attr, t.reshape(-1, 2)[tris]], axis=2)
    shifts = [(dx, dy) for dx in (-w, 0, w) for dy in (-h, 0, h) if (dx, dy) != (0, 0)] if wrap else []
    xmin, xmax, ymin, ymax = xs.min(1), xs.max(1), ys.min(1), ys.max(1)
    copy_sets = []
    for dx, dy in shifts:
        # Border texels outside the displaced square: the neighbouring tiles' grids cover them.
        near = np.nonzero((xmax + dx > -1) & (xmin + dx < w) & (ymax + dy > -1) & (ymin + dy < h))[0]
        if len(near):
            copy_sets.append((near, dx, dy))
    raster = None
    if jit.available():
        try:
            raster = Raster(h, w, attr.shape[2], compiled=True)
            ncov = _draw_grid(raster, result, xs, ys, attr, copy_sets, welded)
        except jit.KernelFailure as exc:
            jit.fall_back(log, "inverse warp", exc)
            raster = None
    compiled = raster is not None
    if raster is None:
        raster = Raster(h, w, attr.shape[2])
        ncov = _draw_grid(raster, result, xs, ys, attr, copy_sets, welded)
    result.compiled = compiled
    check(progress, 0.9, "inverse warp: grid rasterised", job="inverse warp")

    p1 = raster.outs[0]
    p2 = raster.outs[1] if forward else None
    if ncov < h * w:
        gaps = np.nonzero(~raster.covered)[0]
        result.filled = len(gaps)
        left = _fill_nearest(raster.outs, raster.covered, h, w, wrap)
        if len(left):  # nothing covered within reach: the fixed point, clamped or wrapped
            rows, cols = np.divmod(left, w)
            q = np.stack([(cols + 0.5) / w, 1.0 - (rows + 0.5) / h], axis=-1)
            pg = _fixed_point(t, alpha_c, q, 16, wrap)
            p1[left] = pg
            if forward:
                p2[left] = evaluate_grid(t, pg)
        msg = (f"inverse warp: {len(gaps)} texels ({100.0 * len(gaps) / (h * w):.2f}%) outside the displaced "
               "grid" + (" and its tiled copies" if wrap else "") + " take the nearest covered texel's value")
        log.info(msg)
        if len(gaps) > 0.01 * h * w:
            result.warnings.append(msg)
    if result.overlaps:
        log.info("inverse warp: %d texels covered twice (the grid's borders do not tile)", result.overlaps)
    result.p1 = p1.reshape(h, w, 2)
    if forward:
        result.p2 = p2.reshape(h, w, 2)
    result.time_s = time.perf_counter() - t0
    return result


def _draw_grid(raster: Raster, result: InverseWarpResult, xs, ys, attr, copy_sets, welded: bool) -> int:
    """Draw the displaced grid and its tiled copies into ``raster``, filling ``result``'s counts;
    returns the number of covered texels."""
    h, w = raster.h, raster.w
    if welded:
        # The copies tile exactly with the grid: one pass, every texel once.
        allx = np.concatenate([xs] + [xs[i] + dx for i, dx, _ in copy_sets])
        ally = np.concatenate([ys] + [ys[i] + dy for i, _, dy in copy_sets])
        alla = np.concatenate([attr] + [attr[i] for i, _, _ in copy_sets])
        group = np.concatenate([np.zeros(len(xs), np.int64)] + [np.ones(len(i), np.int64) for i, _, _ in copy_sets])
        counts = raster.draw(allx, ally, alla, group=group)
        result.emitted, result.from_copies = int(counts[0]), int(counts[1]) if len(counts) > 1 else 0
        ncov = int(np.count_nonzero(raster.covered))
        result.overlaps = result.emitted + result.from_copies - ncov
    else:
        result.emitted = raster.draw(xs, ys, attr)
        ncov = int(np.count_nonzero(raster.covered))
        result.overlaps = result.emitted - ncov
        if ncov < h * w and copy_sets:
            copies = 0
            for near, dx, dy in copy_sets:
                copies += raster.draw(xs[near] + dx, ys[near] + dy, attr[near], only_uncovered=True)
            result.from_copies = copies
            ncov = int(np.count_nonzero(raster.covered))
    return ncov


def _fill_nearest(outs, covered, h: int, w: int, wrap: bool, max_steps: int = 256) -> np.ndarray:
    """Give uncovered texels the attributes of a covered 4-neighbour, ring by ring (the
    border slivers a grid with sliding edges leaves are a few texels wide). Returns the
    texels still uncovered after ``max_steps`` rings."""
    gaps = np.nonzero(~covered)[0]
    for _ in range(max_steps):
        if len(gaps) == 0:
            break
        r, c = np.divmod(gaps, w)
        done = np.zeros(len(gaps), bool)
        for dr, dc in ((0, -1), (0, 1), (-1, 0), (1, 0)):
            rr, cc = r + dr, c + dc
            if wrap:
                rr %= h
                cc %= w
                ok = np.ones(len(gaps), bool)
            else:
                ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
            nb = np.where(ok, np.clip(rr, 0, h - 1) * w + np.clip(cc, 0, w - 1), 0)
            take = ok & ~done & covered[nb]
            for o in outs:
                o[gaps[take]] = o[nb[take]]
            done |= take
        if not done.any():
            break
        covered[gaps[done]] = True
        gaps = gaps[~done]
    return gaps


def rasterized_inverse(target, alpha, shape, *, wrap: bool = True) -> np.ndarray:
    """f_S^{-1}(q) at every texel centre q of ``shape`` = (H, W).

    The exact inverse of the piecewise-linear warp (paper §5.3): see
    :func:`rasterize_inverse` for parameters and the diagnostics record.

    Parameters
    ----------
    target, alpha, shape, wrap
        As for :func:`rasterize_inverse`.

    Returns
    -------
    (H, W, 2) float32 ndarray
        UV of the rest position seen at each texel centre.
    """
    return rasterize_inverse(target, alpha, shape, wrap=wrap).p1


# ----------------------------------------------------------------------------- fixed point

def _fixed_point(t: np.ndarray, alpha, q: np.ndarray, iterations: int, wrap: bool) -> np.ndarray:
    dtype = q.dtype
    disp = (t - identity_grid(t.shape[0])).astype(dtype)
    p = q.copy()
    for _ in range(iterations):
        pw = np.mod(p, 1.0) if wrap else np.clip(p, 0.0, 1.0)
        d = evaluate_grid(disp, pw)
        a = sample_alpha(alpha, pw, wrap=wrap)
        if np.ndim(a):
            d *= a[..., None].astype(dtype, copy=False)
        else:
            d *= dtype.type(a)
        p = q - d
    return np.mod(p, 1.0) if wrap else np.clip(p, 0.0, 1.0)


def fixed_point_inverse(target, alpha, shape, *, iterations: int = 16, wrap: bool = True) -> np.ndarray:
    """f_S^{-1} by the fixed-point iteration p <- q - α_S(p)(f(p) - p), from p = q.

    It converges where α_S·(f − id) is a contraction; its error against :func:`rasterized_inverse`
    is measured in docs/design/formulas.md, "The fixed-point inverse".

    Parameters
    ----------
    target : (N, N, 2) array_like
        The transport grid.
    alpha : float or (h, w) ndarray
        α or an α map over A's domain.
    shape : (int, int)
        (H, W) of the output.
    iterations : int
        Steps of the iteration (0: p = q).
    wrap : bool
        The displacement is read periodically and the result lies in [0, 1); without,
        it is clamped to [0, 1].

    Returns
    -------
    (H, W, 2) float32 ndarray
        UV at the texel centres.

    Raises
    ------
    MatMorpherError
        Negative ``iterations``, a bad grid or α.
    """
    from ..coords import texel_centres_uv

    h, w = int(shape[0]), int(shape[1])
    if iterations < 0:
        raise MatMorpherError(f"iterations = {iterations}: use 0 or more")
    t = validate_grid(target)
    alpha_c = check_alpha(alpha)
    q = texel_centres_uv(h, w).astype(np.float32)
    return _fixed_point(t, alpha_c, q, int(iterations), wrap).astype(np.float32)
