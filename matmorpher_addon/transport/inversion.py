# SPDX-License-Identifier: GPL-3.0-or-later
"""The inverse of a fold-free transport grid, sampled at its own rest vertices. Uses no bpy."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .fold_free import path_safe_step
from .grid_geometry import identity_grid
from .grid_geometry import evaluate_grid

__all__ = ["invert_grid"]


def _newton_bilinear(g: np.ndarray, u: np.ndarray, y: np.ndarray, iterations: int = 6) -> np.ndarray:
    """Refine preimages u of y under the bilinear grid map g (Newton, steps of at most a cell);
    a point keeps its previous value wherever a step does not reduce its residual."""
    N = g.shape[0]
    flat = g.reshape(-1, 2)
    h = 1.0 / (N - 1)

    def residual(u):
        return evaluate_grid(g, u) - y

    r = residual(u)
    for _ in range(iterations):
        gc = np.clip(u, 0.0, 1.0) * (N - 1)
        c = np.minimum(np.floor(gc).astype(np.int64), N - 2)
        f = gc - c
        base = c[:, 1] * N + c[:, 0]
        v00, v01, v10, v11 = flat[base], flat[base + 1], flat[base + N], flat[base + N + 1]
        fx, fy = f[:, :1], f[:, 1:]
        du = ((1 - fy) * (v01 - v00) + fy * (v11 - v10)) / h
        dv = ((1 - fx) * (v10 - v00) + fx * (v11 - v01)) / h
        det = du[:, 0] * dv[:, 1] - du[:, 1] * dv[:, 0]
        det = np.where(np.abs(det) < 1e-300, 1e-300, det)
        step = np.stack([(dv[:, 1] * r[:, 0] - dv[:, 0] * r[:, 1]) / det,
                         (-du[:, 1] * r[:, 0] + du[:, 0] * r[:, 1]) / det], axis=1)
        length = np.sqrt((step ** 2).sum(1))
        step *= np.minimum(1.0, h / np.maximum(length, 1e-300))[:, None]
        cand = np.clip(u - step, 0.0, 1.0)
        rc = residual(cand)
        better = (rc ** 2).sum(1) < (r ** 2).sum(1)
        u = np.where(better[:, None], cand, u)
        r = np.where(better[:, None], rc, r)
    return u


def invert_grid(target: np.ndarray, margin: float = 0.0,
                bounds: tuple[float, float, float] | None = None) -> tuple[np.ndarray, float]:
    """The inverse map g⁻¹ of a fold-free grid g, sampled at the grid's own rest vertices.

    Each cell of g is split along its (00)-(11) diagonal into two triangles (both
    positive when the cell's four corner Jacobians are); every rest vertex y is
    located in the image triangle that contains it (vectorised scan of each
    triangle's bounding box) and mapped back with its barycentric coordinates, so
    the inverse is exact for the piecewise-linear g, however strongly g compresses.
    Vertices no triangle claims (outside the image, e.g. a folded input) keep the
    nearest vertex's preimage. The sampled inverse is finally projected onto
    grids fold-free along the whole α path with ``margin`` (and within ``bounds``, see
    :func:`.fold_free.path_safe_step`), from the identity as in the solve: the inverse of a
    path-safe grid is path-safe (J⁻¹ has a negative eigenvalue exactly when J has), but its
    resampling at the rest vertices is not exactly.

    Parameters
    ----------
    target : (N, N, 2) ndarray
        The grid g.
    margin : float
        Smallest Jacobian determinant kept along the α path.
    bounds : (float, float, float), optional
        The distortion bounds of :func:`.fold_free.path_safe_step`.

    Returns
    -------
    inverse : (N, N, 2) ndarray
    residual : float
        max |g(u) − y| over the rest vertices y, g evaluated piecewise-linearly on the same triangles.
    """
    g = np.asarray(target, dtype=np.float64)
    N = g.shape[0]
    rest = identity_grid(N)
    l, k = np.meshgrid(np.arange(N - 1), np.arange(N - 1), indexing="ij")
    l, k = l.ravel(), k.ravel()
    tri = []
    for (dl1, dk1), (dl2, dk2) in (((0, 1), (1, 1)), ((1, 1), (1, 0))):
        tri.append(np.stack([np.stack([l, k], 1), np.stack([l + dl1, k + dk1], 1),
                             np.stack([l + dl2, k + dk2], 1)], axis=1))
    tri = np.concatenate(tri)                                  # (T, 3, 2) vertex (l, k)
    img = g[tri[..., 0], tri[..., 1]] * (N - 1)                # (T, 3, 2) image, index units
    pre = rest[tri[..., 0], tri[..., 1]]                       # (T, 3, 2) rest positions
    tiny = 1e-9
    lo = np.ceil(img.min(axis=1) - tiny).astype(np.int64).clip(0, N - 1)
    hi = np.floor(img.max(axis=1) + tiny).astype(np.int64).clip(0, N - 1)
    nx = np.maximum(hi[:, 0] - lo[:, 0] + 1, 0)
    ny = np.maximum(hi[:, 1] - lo[:, 1] + 1, 0)
    cnt = nx * ny
    t_id = np.repeat(np.arange(len(tri)), cnt)
    start = np.repeat(np.cumsum(cnt) - cnt, cnt)
    m = np.arange(len(t_id)) - start
    xi = lo[t_id, 0] + m % nx[t_id]
    yi = lo[t_id, 1] + m // nx[t_id]
    a, b_, c = img[t_id, 0], img[t_id, 1], img[t_id, 2]
    px, py = xi.astype(np.float64), yi.astype(np.float64)
    det = (b_[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b_[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    det = np.where(np.abs(det) < 1e-300, 1e-300, det)
    wb = ((px - a[:, 0]) * (c[:, 1] - a[:, 1]) - (py - a[:, 1]) * (c[:, 0] - a[:, 0])) / det
    wc = ((b_[:, 0] - a[:, 0]) * (py - a[:, 1]) - (b_[:, 1] - a[:, 1]) * (px - a[:, 0])) / det
    wa = 1.0 - wb - wc
    inside = (wa >= -1e-9) & (wb >= -1e-9) & (wc >= -1e-9)
    inv = np.full((N, N, 2), np.nan)
    sel = np.nonzero(inside)[0]
    u = (wa[sel, None] * pre[t_id[sel], 0] + wb[sel, None] * pre[t_id[sel], 1]
         + wc[sel, None] * pre[t_id[sel], 2])
    inv[yi[sel], xi[sel]] = u
    missing = np.isnan(inv[..., 0])
    if missing.any():
        flat = g.reshape(-1, 2)
        _, near = cKDTree(flat).query(rest[missing], k=1)
        inv[missing] = rest.reshape(-1, 2)[near]
    inv = _newton_bilinear(g, inv.reshape(-1, 2), rest.reshape(-1, 2)).reshape(N, N, 2)
    resid = float(np.sqrt(((evaluate_grid(g, inv.reshape(-1, 2)) - rest.reshape(-1, 2)) ** 2).sum(1)).max())
    inv = np.clip(inv, 0.0, 1.0)
    inv, _ = path_safe_step(rest.reshape(-1, 2), inv.reshape(-1, 2), N, margin, bounds)
    return inv.reshape(N, N, 2), resid
