# SPDX-License-Identifier: GPL-3.0-or-later
r"""Geometry of a transport grid: rest grid, triangles, Jacobians along the morph path. Uses no bpy.

A transport grid is an ``(N, N, 2)`` array, ``target[l, k] = f(v_kl)`` with the rest
vertex :math:`v_{kl} = (k/(N-1), l/(N-1))` in UV. The bake's inverse warp and the
preview mesh draw it as triangles: each cell (l, k) is split along its
:math:`v_{00}`–:math:`v_{11}` diagonal into ``(00, 01, 11)`` and ``(00, 11, 10)``
(``01`` is one step along k). On a triangle f is affine, with a constant Jacobian J.

The morph at α does not use f but :math:`f_\alpha = \mathrm{id} + \alpha\,(f - \mathrm{id})`,
whose Jacobian is :math:`(1-\alpha) I + \alpha J`. With :math:`D = J - I`,

.. math:: \det((1-\alpha) I + \alpha J) = 1 + \alpha\,\mathrm{tr}\,D + \alpha^2 \det D,

a quadratic in α. A grid that is fold-free at α = 1 (det J > 0) can still fold in
between: the path is singular at some α ∈ (0, 1) exactly when J has a negative real
eigenvalue (a triangle turned by more than a right angle while squashed). The
minimum over [0, 1] lies at an end or at the vertex :math:`\alpha^* = -\mathrm{tr}\,D / (2 \det D)`
(when det D > 0 and α* ∈ (0, 1)): :func:`path_min_determinant` evaluates it exactly.

Distortion figures (:func:`distortion_report`) are per triangle at α = 1 and at the worst α:
the area ratio det J (identity 1) and the anisotropy σ₁/σ₂ of J (its singular values).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..errors import MatMorpherError

__all__ = [
    "identity_grid", "validate_grid", "evaluate_grid", "vertex_values_image", "grid_triangles", "rest_edge_inverses", "cell_triangulation", "jacobians_of", "triangle_jacobians", "path_min_determinant",
    "singular_values", "log_distortion_rms", "DistortionReport", "distortion_report", "path_folds",
]


def identity_grid(N: int) -> np.ndarray:
    """The identity map: target[l, k] = (k/(N-1), l/(N-1)).

    Parameters
    ----------
    N : int
        Vertices per side, 2 or more.

    Returns
    -------
    (N, N, 2) float64 ndarray

    Raises
    ------
    MatMorpherError
        N < 2.
    """
    if int(N) < 2:
        raise MatMorpherError(f"grid size N = {N}: must be at least 2")
    t = np.linspace(0.0, 1.0, int(N))
    xx, yy = np.meshgrid(t, t)
    return np.stack([xx, yy], axis=-1)


def validate_grid(target, name: str = "transport grid") -> np.ndarray:
    """Check a transport grid of finite UV values.

    Parameters
    ----------
    target : array_like
        The grid, (N, N, 2).
    name : str
        What it is, for the message (e.g. the ``--grid`` file).

    Returns
    -------
    (N, N, 2) float64 ndarray

    Raises
    ------
    MatMorpherError
        Wrong shape, N < 2, not numbers, NaN/Inf, or values far outside the UV square.
    """
    t = np.asarray(target)
    if t.ndim != 3 or t.shape[2] != 2 or t.shape[0] != t.shape[1]:
        raise MatMorpherError(
            f"{name}: expected an array of shape (N, N, 2), got {t.shape}; "
            "recompute it with `matmorpher transport`")
    if t.shape[0] < 2:
        raise MatMorpherError(f"{name}: N = {t.shape[0]} is too small; use a grid of N >= 2")
    if not np.issubdtype(t.dtype, np.number):
        raise MatMorpherError(f"{name}: values are {t.dtype}, not numbers; recompute the grid")
    t = t.astype(np.float64)
    if not np.all(np.isfinite(t)):
        raise MatMorpherError(f"{name}: contains NaN or infinite values; recompute the grid")
    if t.min() < -0.5 or t.max() > 1.5:
        raise MatMorpherError(
            f"{name}: values range over [{t.min():.3g}, {t.max():.3g}], far outside the UV square "
            "[0, 1]; is it a grid of absolute UV positions? Recompute it with `matmorpher transport`")
    return t


def evaluate_grid(target, uv) -> np.ndarray:
    """Bilinear f(uv) from the grid.

    Parameters
    ----------
    target : (N, N, 2) array_like
        ``target[l, k] = f(k/(N-1), l/(N-1))``.
    uv : (..., 2) array_like
        Points in UV, clamped to [0, 1].

    Returns
    -------
    (..., 2) ndarray
        float32 when ``uv`` is float32, float64 otherwise.
    """
    t = np.asarray(target)
    uv = np.asarray(uv)
    dtype = np.float32 if uv.dtype == np.float32 else np.float64
    t = t.astype(dtype, copy=False)
    n = t.shape[0]
    s = np.clip(uv[..., 0].astype(dtype, copy=False), 0.0, 1.0) * dtype(n - 1)
    r = np.clip(uv[..., 1].astype(dtype, copy=False), 0.0, 1.0) * dtype(n - 1)
    k0 = np.minimum(s.astype(np.int32), n - 2)
    l0 = np.minimum(r.astype(np.int32), n - 2)
    fs = (s - k0)[..., None]
    fr = (r - l0)[..., None]
    flat = t.reshape(-1, 2)
    i00 = l0 * n + k0
    a = flat[i00]
    b = flat[i00 + 1]
    c = flat[i00 + n]
    d = flat[i00 + n + 1]
    bottom = a + (b - a) * fs
    top = c + (d - c) * fs
    return bottom + (top - bottom) * fr


def vertex_values_image(values, name: str = "vertex values") -> np.ndarray:
    """Values at the vertices of an r × r grid as an (r, r) float32 image, row 0 at the top.

    The vertices are numbered like :func:`identity_grid` (index l·r + k, v = l/(r-1) up),
    images like the materials (row 0 is v = 1), so the rows are flipped. The Bake panel
    bakes the preview grid's painted α weights this way.

    Parameters
    ----------
    values : array_like, r² values (any shape)
        One value per vertex, in vertex order.
    name : str
        What the values are, for the error message.

    Returns
    -------
    (r, r) float32 array
        ``image[r - 1 - l, k] = values[l·r + k]``.

    Raises
    ------
    MatMorpherError
        When the count is not a square r² with r >= 2.
    """
    v = np.asarray(values, np.float32).ravel()
    r = int(round(np.sqrt(v.size)))
    if r < 2 or r * r != v.size:
        raise MatMorpherError(f"{name}: {v.size} values are not one per vertex of a square grid (r x r, r >= 2)")
    return np.ascontiguousarray(v.reshape(r, r)[::-1])


def grid_triangles(N: int, both_diagonals: bool = False) -> np.ndarray:
    """The grid's triangles as flat vertex indices (l·N + k), counter-clockwise in UV.

    First every cell's (00, 01, 11) triangle, then every cell's (00, 11, 10) one (the
    inverse warp's order).

    Parameters
    ----------
    N : int
        Vertices per side.
    both_diagonals : bool
        Also the other split's (00, 01, 10) and (01, 11, 10). The four are positive exactly
        when the bilinear cell is one-to-one (its corner Jacobians).

    Returns
    -------
    (2 (N-1)², 3) int ndarray
        (4 (N-1)², 3) with ``both_diagonals``.
    """
    l, k = np.meshgrid(np.arange(N - 1), np.arange(N - 1), indexing="ij")
    a = (l * N + k).ravel()
    b, c, d = a + 1, a + N + 1, a + N
    tris = [np.stack([a, b, c], 1), np.stack([a, c, d], 1)]
    if both_diagonals:
        tris += [np.stack([a, b, d], 1), np.stack([b, c, d], 1)]
    return np.concatenate(tris)


def rest_edge_inverses(N: int, tri: np.ndarray) -> np.ndarray:
    """Per triangle (a, b, c) of an N-grid, the inverse of its rest edge matrix [r_b − r_a, r_c − r_a] (UV units).

    So that J = [f_b − f_a, f_c − f_a] · inverse.

    Parameters
    ----------
    N : int
        Vertices per side.
    tri : (T, 3) int ndarray
        Triangles as :func:`grid_triangles` gives them.

    Returns
    -------
    (T, 2, 2) float64 ndarray
    """
    l, k = np.divmod(tri, N)
    r = np.stack([k, l], axis=-1).astype(np.float64) / (N - 1)       # (T, 3, 2) rest UV
    e1, e2 = r[:, 1] - r[:, 0], r[:, 2] - r[:, 0]                      # the columns of E
    det = e1[:, 0] * e2[:, 1] - e2[:, 0] * e1[:, 1]
    inv = np.empty((len(tri), 2, 2))                                    # closed form (faster than np.linalg.inv)
    inv[:, 0, 0], inv[:, 0, 1] = e2[:, 1] / det, -e2[:, 0] / det
    inv[:, 1, 0], inv[:, 1, 1] = -e1[:, 1] / det, e1[:, 0] / det
    return inv


@functools.lru_cache(maxsize=4)
def cell_triangulation(N: int) -> tuple[np.ndarray, np.ndarray]:
    """Both diagonals' triangles of an N-grid and their rest edge inverses, read-only, built once per process.

    What the path checks run on.

    Parameters
    ----------
    N : int
        Vertices per side.

    Returns
    -------
    tri : (4 (N-1)², 3) int ndarray
    inverses : (4 (N-1)², 2, 2) float64 ndarray
    """
    tri = grid_triangles(N, both_diagonals=True)
    inv = rest_edge_inverses(N, tri)
    tri.setflags(write=False)
    inv.setflags(write=False)
    return tri, inv


def jacobians_of(v: np.ndarray, tri: np.ndarray, inverses: np.ndarray) -> np.ndarray:
    """Jacobians J of the flat grid ``v`` on the triangles ``tri``.

    Parameters
    ----------
    v : (N², 2) ndarray
        Vertex targets, index l·N + k.
    tri : (T, 3) int ndarray
    inverses : (T, 2, 2) ndarray
        :func:`rest_edge_inverses` of ``tri``.

    Returns
    -------
    (T, 2, 2) ndarray
        ``J[:, i, j] = ∂f_i/∂u_j``.
    """
    a = v[tri[:, 0]]
    e1, e2 = v[tri[:, 1]] - a, v[tri[:, 2]] - a          # image edges, the columns of F
    i00, i01, i10, i11 = inverses[:, 0, 0], inverses[:, 0, 1], inverses[:, 1, 0], inverses[:, 1, 1]
    J = np.empty((len(tri), 2, 2))
    # F · inverse written out (the compiled projection computes the same products in this order)
    J[:, 0, 0] = e1[:, 0] * i00 + e2[:, 0] * i10
    J[:, 0, 1] = e1[:, 0] * i01 + e2[:, 0] * i11
    J[:, 1, 0] = e1[:, 1] * i00 + e2[:, 1] * i10
    J[:, 1, 1] = e1[:, 1] * i01 + e2[:, 1] * i11
    return J


def triangle_jacobians(target) -> np.ndarray:
    """Jacobian J of the affine map on every triangle of :func:`grid_triangles`.

    ``J[:, i, j] = ∂f_i/∂u_j`` in UV units (identity grid: J = I). Lower triangle (00, 01, 11):
    ∂f/∂u = (f₀₁ − f₀₀)/h, ∂f/∂v = (f₁₁ − f₀₁)/h; upper (00, 11, 10): ∂f/∂u = (f₁₁ − f₁₀)/h,
    ∂f/∂v = (f₁₀ − f₀₀)/h, with h = 1/(N−1).

    Parameters
    ----------
    target : (N, N, 2) array_like

    Returns
    -------
    (2 (N-1)², 2, 2) float64 ndarray
    """
    v = np.asarray(target, dtype=np.float64)
    N = v.shape[0]
    inv_h = N - 1
    v00, v01 = v[:-1, :-1], v[:-1, 1:]
    v10, v11 = v[1:, :-1], v[1:, 1:]
    du = np.concatenate([(v01 - v00).reshape(-1, 2), (v11 - v10).reshape(-1, 2)]) * inv_h
    dv = np.concatenate([(v11 - v01).reshape(-1, 2), (v10 - v00).reshape(-1, 2)]) * inv_h
    return np.stack([du, dv], axis=-1)


def path_min_determinant(J: np.ndarray, alpha_max: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Per triangle, min over α ∈ [0, alpha_max] of det((1−α) I + α J), and the α where it is reached.

    Exact: the determinant is the quadratic 1 + α tr D + α² det D (D = J − I), whose minimum is
    at an end of the interval or at its vertex.

    Parameters
    ----------
    J : (..., 2, 2) ndarray
    alpha_max : float
        The end of the α interval.

    Returns
    -------
    min, argmin : (...) ndarrays
    """
    J = np.asarray(J, dtype=np.float64)
    d00, d01 = J[..., 0, 0] - 1.0, J[..., 0, 1]
    d10, d11 = J[..., 1, 0], J[..., 1, 1] - 1.0
    tr = d00 + d11
    dt = d00 * d11 - d01 * d10
    am = float(alpha_max)
    end = 1.0 + am * tr + am * am * dt
    best = np.minimum(1.0, end)
    arg = np.where(end < 1.0, am, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        star = np.where(dt > 0, -tr / (2.0 * dt), -1.0)
    inside = (star > 0) & (star < am)
    mid = 1.0 + star * tr + star * star * dt
    use = inside & (mid < best)
    best = np.where(use, mid, best)
    arg = np.where(use, star, arg)
    return best, arg


def singular_values(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Singular values σ₁ ≥ σ₂ ≥ 0 of 2×2 matrices, in closed form.

    Parameters
    ----------
    J : (..., 2, 2) ndarray

    Returns
    -------
    s1, s2 : (...) ndarrays
    """
    a, b, c, d = J[..., 0, 0], J[..., 0, 1], J[..., 1, 0], J[..., 1, 1]
    # J = [[a, b], [c, d]]: σ₁,₂ = (‖(a+d, c−b)‖ ± ‖(a−d, c+b)‖) / 2
    p = 0.5 * np.hypot(a + d, c - b)
    q = 0.5 * np.hypot(a - d, c + b)
    return p + q, np.abs(p - q)


def log_distortion_rms(s1: np.ndarray, s2: np.ndarray) -> float:
    """√ mean((log det J)² + (log σ₁/σ₂)²) over triangles with singular values σ₁ ≥ σ₂.

    0 for rigid motions, growing as triangles are squashed, stretched or sheared (the
    morph's quality score uses it).

    Parameters
    ----------
    s1, s2 : ndarrays
        :func:`singular_values` of the triangles' Jacobians.

    Returns
    -------
    float
    """
    tiny = 1e-12
    d = np.log(np.maximum(s1 * s2, tiny)) ** 2 + np.log(np.maximum(s1, tiny) / np.maximum(s2, tiny)) ** 2
    return float(np.sqrt(d.mean()))


@dataclass
class DistortionReport:
    """How much a grid squashes and shears the texture, per triangle (identity: 1, 1, 1)."""

    triangles: int
    area_in_range: float
    """fraction of triangles whose area ratio det J lies in [1/4, 4]."""
    area_ratio_p01: float
    """1st percentile of det J (the most compressed triangles)."""
    anisotropy_p99: float
    """99th percentile of σ₁/σ₂ (inf for a degenerate triangle)."""
    min_jacobian: float
    """smallest det J at α = 1."""
    path_min_jacobian: float
    """smallest det((1−α) I + α J) over every α ∈ [0, 1] and every triangle of both diagonals' splits
    (so the bilinear cells of the preview mesh are one-to-one too)."""
    path_min_alpha: float
    """the α where that smallest determinant is reached."""
    path_folds: int
    """triangles whose determinant reaches 0 or below somewhere on [0, 1]."""
    log_distortion: float = 0.0
    """:func:`log_distortion_rms` of the bake's triangles."""

    def summary(self) -> str:
        return (f"{100 * self.area_in_range:.1f}% of triangles with area ratio in [1/4, 4], anisotropy p99 "
                f"{self.anisotropy_p99:.2f}, min Jacobian {self.min_jacobian:.3f}, on the α path "
                f"{self.path_min_jacobian:.3f} (α = {self.path_min_alpha:.2f})")


def distortion_report(target) -> DistortionReport:
    """The :class:`DistortionReport` of a grid (see the module docstring).

    Parameters
    ----------
    target : (N, N, 2) array_like

    Returns
    -------
    DistortionReport
        Area ratios and anisotropy at α = 1, the path's minimum Jacobian and where it is,
        the triangles that fold on the path, the log-distortion score.
    """
    J = triangle_jacobians(target)
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    s1, s2 = singular_values(J)
    with np.errstate(divide="ignore", invalid="ignore"):
        aniso = np.where(s2 > 0, s1 / s2, np.inf)
    # the path on all four triangles of every cell: the bake's and the bilinear preview's
    tri, inv = cell_triangulation(np.asarray(target).shape[0])
    pmin, parg = path_min_determinant(jacobians_of(np.asarray(target, np.float64).reshape(-1, 2), tri, inv))
    i = int(np.argmin(pmin))
    return DistortionReport(
        triangles=len(J), area_in_range=float(((det >= 0.25) & (det <= 4.0)).mean()),
        area_ratio_p01=float(np.percentile(det, 1)), anisotropy_p99=float(np.percentile(aniso, 99)),
        min_jacobian=float(det.min()), path_min_jacobian=float(pmin[i]), path_min_alpha=float(parg[i]),
        path_folds=int((pmin <= 0).sum()), log_distortion=log_distortion_rms(s1, s2))


def path_folds(target) -> tuple[int, float]:
    """Triangles (of both splits of every cell) that fold somewhere on α ∈ (0, 1], and the first α where one does.

    A triangle folds where its determinant 1 + α tr D + α² det D reaches 0.

    Parameters
    ----------
    target : (N, N, 2) array_like

    Returns
    -------
    (int, float)
        The count and the first α; (0, inf) for a grid that holds.
    """
    v = np.asarray(target, np.float64)
    tri, inv = cell_triangulation(v.shape[0])
    J = jacobians_of(v.reshape(-1, 2), tri, inv)
    pmin, _ = path_min_determinant(J)
    bad = pmin <= 0
    if not bad.any():
        return 0, float("inf")
    Jb = J[bad]
    d00, d01, d10, d11 = Jb[:, 0, 0] - 1.0, Jb[:, 0, 1], Jb[:, 1, 0], Jb[:, 1, 1] - 1.0
    tr, dt = d00 + d11, d00 * d11 - d01 * d10
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = np.sqrt(np.maximum(tr * tr - 4.0 * dt, 0.0))
        quad = np.abs(dt) > 1e-15
        roots = np.stack([np.where(quad, (-tr - disc) / (2 * dt), -1.0 / tr),
                          np.where(quad, (-tr + disc) / (2 * dt), np.inf)], axis=1)
    roots = np.where((roots > 0) & (roots <= 1.0 + 1e-12), roots, np.inf)
    return int(bad.sum()), float(np.clip(roots.min(), 0.0, 1.0))


def evaluate_grid_triangulated(target: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """f(uv) interpolated linearly on the grid's triangles (:func:`grid_triangles`' split of each cell
    along its v00–v11 diagonal), the interpolant the inverse warp's rasteriser inverts.

    The grid has two interpolants, and each caller uses the one its inverse matches, so that
    α = 1 returns B exactly: :func:`evaluate_grid` (bilinear) for the transport, the fixed-point
    inverse and the displacement image f(q) − q; this one for p₂ = f(p₁) after the rasterised
    inverse p₁ = f_S⁻¹(q) (``morph.frame.frame_points``, when the rasteriser did not interpolate
    p₂ itself). The two differ by up to ~0.1 texel on a coarse grid.

    Parameters
    ----------
    target : (N, N, 2) ndarray
        The transport grid.
    uv : (..., 2) ndarray
        Points in UV, clamped to [0, 1].

    Returns
    -------
    (..., 2) float32 ndarray
    """
    F32 = np.float32
    t = np.asarray(target, F32)
    n = t.shape[0]
    uv = np.asarray(uv, F32)
    tx = np.ascontiguousarray(t[..., 0]).ravel()
    ty = np.ascontiguousarray(t[..., 1]).ravel()
    flat_uv = uv.reshape(-1, uv.shape[-1])
    out = np.empty((flat_uv.shape[0], 2), F32)
    step = 1 << 16

    def band(s0: int) -> None:
        q = flat_uv[s0:s0 + step]
        # float32 and intp throughout: an int32 operand promotes float32 arithmetic to float64
        s = np.clip(q[:, 0], F32(0), F32(1))
        s *= F32(n - 1)
        r = np.clip(q[:, 1], F32(0), F32(1))
        r *= F32(n - 1)
        k0f = np.floor(s)
        np.minimum(k0f, F32(n - 2), out=k0f)
        l0f = np.floor(r)
        np.minimum(l0f, F32(n - 2), out=l0f)
        fs = s
        fs -= k0f
        fr = r
        fr -= l0f
        i00 = l0f.astype(np.intp)
        i00 *= n
        i00 += k0f.astype(np.intp)
        i11 = i00 + (n + 1)
        lower = fs >= fr  # triangle (v00, v10, v11) below the diagonal, else (v00, v01, v11)
        iside = np.where(lower, i00 + 1, i00 + n)
        a1 = np.where(lower, fs, fr)
        a2 = np.where(lower, fr, fs)
        for c, tab in enumerate((tx, ty)):
            v00 = np.take(tab, i00)
            side = np.take(tab, iside)
            v11 = np.take(tab, i11)
            v11 -= side
            v11 *= a2
            side -= v00
            side *= a1
            v00 += side
            v00 += v11
            out[s0:s0 + step, c] = v00

    from ..parallel import map_bands

    map_bands(band, range(0, flat_uv.shape[0], step))
    return out.reshape(uv.shape[:-1] + (2,))


__all__ += ["evaluate_grid_triangulated"]
