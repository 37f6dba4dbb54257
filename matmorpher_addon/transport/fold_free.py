# SPDX-License-Identifier: GPL-3.0-or-later
r"""Fold-free along the whole morph path: a projection of grid steps onto safe grids. Uses no bpy.

The morph at α uses :math:`f_\alpha = \mathrm{id} + \alpha (f - \mathrm{id})`, so a grid is safe only
when every triangle of both diagonals of every cell keeps :math:`\det((1-\alpha) I + \alpha J) \ge m`
for every α ∈ [0, 1] (and, with bounds, its area ratio and anisotropy within them).
:func:`path_safe_step` moves a safe grid towards a new one as far as that stays true, vertex by
vertex; starting from the identity, every iterate and so the result is safe. The method:
``docs/design/formulas.md`` ("Transport grid", "Fold-free along the morph path"); the geometry:
:mod:`.grid_geometry`.
"""

from __future__ import annotations

import logging

import numpy as np

from .. import jit
from . import fold_free_jit
from .grid_geometry import cell_triangulation, jacobians_of, path_min_determinant

log = logging.getLogger(__name__)

__all__ = ["path_safe_step", "path_min_per_triangle", "within_bounds", "PATH_ALPHAS"]

# α samples for the per-triangle step bound (the exact minimum is checked after every round)
PATH_ALPHAS = np.linspace(1.0 / 16.0, 1.0, 16)


def path_min_per_triangle(v: np.ndarray, N: int) -> np.ndarray:
    """min over α ∈ [0, 1] of det((1−α) I + α J) on the four triangles of every cell of the flat grid
    v (N², 2) (both diagonals, :func:`.grid_geometry.grid_triangles`).

    Parameters
    ----------
    v : (N², 2) ndarray
        The grid's vertices, flat (row-major, as the solver keeps them).
    N : int
        Vertices per side.

    Returns
    -------
    (4 (N−1)²,) ndarray
        Per triangle, the smallest determinant along the morph path (1 at rest; ≤ 0: it folds).
    """
    tri, inv = cell_triangulation(N)
    return path_min_determinant(jacobians_of(v, tri, inv))[0]


def _smallest_root(c0: np.ndarray, c1: np.ndarray, c2: np.ndarray) -> np.ndarray:
    """Largest τ ∈ [0, 1] with c0 + c1 τ + c2 τ² ≥ 0 on all of [0, τ] (0 where c0 ≤ 0), per element."""
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        disc = c1 * c1 - 4.0 * c2 * c0
        sq = np.sqrt(np.maximum(disc, 0.0))
        quad = np.abs(c2) > 1e-14
        r1 = np.where(quad, (-c1 - sq) / (2.0 * c2), np.where(c1 < 0, -c0 / c1, np.inf))
        r2 = np.where(quad, (-c1 + sq) / (2.0 * c2), np.inf)
        real = ~quad | (disc >= 0)
        r1 = np.where(real & (r1 > 0), r1, np.inf)
        r2 = np.where(real & (r2 > 0), r2, np.inf)
    return np.clip(np.where(c0 <= 0, 0.0, np.minimum(r1, r2)), 0.0, 1.0)


def _det_quadratic(J0: np.ndarray, dJ: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """det(J0 + τ dJ) = q0 + q1 τ + q2 τ² for (..., 2, 2) arrays."""
    q0 = J0[..., 0, 0] * J0[..., 1, 1] - J0[..., 0, 1] * J0[..., 1, 0]
    q1 = (J0[..., 0, 0] * dJ[..., 1, 1] + J0[..., 1, 1] * dJ[..., 0, 0]
          - J0[..., 0, 1] * dJ[..., 1, 0] - J0[..., 1, 0] * dJ[..., 0, 1])
    q2 = dJ[..., 0, 0] * dJ[..., 1, 1] - dJ[..., 0, 1] * dJ[..., 1, 0]
    return q0, q1, q2


def _bounds_fraction(J0: np.ndarray, dJ: np.ndarray, bounds: tuple[float, float, float]) -> np.ndarray:
    """Largest τ keeping det J ∈ [area₀, area₁] and σ₁/σ₂ ≤ K at α = 1: three quadratics in τ
    (σ₁/σ₂ ≤ K ⇔ ‖J‖²_F ≤ (K + 1/K) det J)."""
    lo, hi, K = bounds
    q0, q1, q2 = _det_quadratic(J0, dJ)
    n0 = (J0 ** 2).sum(axis=(-2, -1))
    n1 = 2.0 * (J0 * dJ).sum(axis=(-2, -1))
    n2 = (dJ ** 2).sum(axis=(-2, -1))
    tau = _smallest_root(q0 - lo, q1, q2)
    if np.isfinite(hi):
        tau = np.minimum(tau, _smallest_root(hi - q0, -q1, -q2))
    if np.isfinite(K):
        c = K + 1.0 / K
        tau = np.minimum(tau, _smallest_root(c * q0 - n0, c * q1 - n1, c * q2 - n2))
    return tau


def within_bounds(J: np.ndarray, bounds: tuple[float, float, float] | None) -> np.ndarray:
    """Per triangle: det J ∈ [area₀, area₁] and σ₁/σ₂ ≤ K (True everywhere when bounds is None).

    Parameters
    ----------
    J : (T, 2, 2) ndarray
        The triangles' Jacobians.
    bounds : (area₀, area₁, K) or None
        ``TransportSettings``' area and anisotropy bounds (``settings.distortion_bounds``).

    Returns
    -------
    (T,) bool ndarray
        σ₁/σ₂ ≤ K is tested as ‖J‖²_F ≤ (K + 1/K) det J, no singular values needed.
    """
    if bounds is None:
        return np.ones(J.shape[0], bool)
    lo, hi, K = bounds
    det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
    ok = (det >= lo) & (det <= hi)
    if np.isfinite(K):
        ok &= (J ** 2).sum(axis=(1, 2)) <= (K + 1.0 / K) * det
    return ok


def _safe_fraction(J0: np.ndarray, dJ: np.ndarray, margin: float) -> np.ndarray:
    """Per triangle, the largest τ ∈ [0, 1] with det(I + α (J0 + τ dJ − I)) ≥ margin at every
    sampled α (smallest positive root of one quadratic in τ per α); 0 where J0 already fails."""
    al = PATH_ALPHAS[None, :]
    D0 = J0 - np.eye(2)
    # A = I + α D0 and B = α dJ, per (triangle, α): det(A + τ B) = det A + τ c1 + τ² det B
    a00 = 1.0 + al * D0[:, None, 0, 0]
    a01 = al * D0[:, None, 0, 1]
    a10 = al * D0[:, None, 1, 0]
    a11 = 1.0 + al * D0[:, None, 1, 1]
    b00, b01 = al * dJ[:, None, 0, 0], al * dJ[:, None, 0, 1]
    b10, b11 = al * dJ[:, None, 1, 0], al * dJ[:, None, 1, 1]
    c0 = a00 * a11 - a01 * a10 - margin
    c1 = a00 * b11 + a11 * b00 - a01 * b10 - a10 * b01
    c2 = b00 * b11 - b01 * b10
    return _smallest_root(c0, c1, c2).min(axis=1)


def _violations(v: np.ndarray, tri: np.ndarray, inv: np.ndarray, margin: float,
                bounds: tuple[float, float, float] | None) -> np.ndarray:
    J = jacobians_of(v, tri, inv)
    return (path_min_determinant(J)[0] < margin) | ~within_bounds(J, bounds)


def path_safe_step(v_old: np.ndarray, v_new: np.ndarray, N: int, margin: float,
                   bounds: tuple[float, float, float] | None = None,
                   max_rounds: int = 80) -> tuple[np.ndarray, bool]:
    """Project the step v_old → v_new onto grids safe along the α path.

    Parameters
    ----------
    v_old : (N², 2) ndarray
        A safe grid, flat (row-major), in UV: every triangle's path minimum ≥ ``margin``, and within
        ``bounds`` when given.
    v_new : (N², 2) ndarray
        Where the step goes.
    N : int
        Vertices per side.
    margin : float
        The smallest det((1−α) I + α J) allowed for any α ∈ [0, 1] (identity = 1).
    bounds : (area₀, area₁, K), optional
        det J ∈ [area₀, area₁] and σ₁/σ₂ ≤ K at α = 1 (``settings.distortion_bounds``).
    max_rounds : int
        Rounds of shortening before giving up.

    Returns
    -------
    v : (N², 2) ndarray
        Each vertex as far along its step as keeps every triangle safe; ``v_old`` itself (safe) when
        the rounds run out.
    converged : bool
        False when the rounds ran out.
    """
    tri_all, inv_all = cell_triangulation(N)
    if jit.available():
        out = np.empty_like(v_new)
        lo, hi, K = bounds if bounds is not None else (0.0, np.inf, np.inf)
        try:
            rounds = jit.call(fold_free_jit.path_safe_step, np.ascontiguousarray(v_old, np.float64),
                              np.ascontiguousarray(v_new, np.float64), tri_all, inv_all, PATH_ALPHAS,
                              float(margin), bounds is not None, float(lo), float(hi), float(K),
                              int(max_rounds), out)
        except jit.KernelFailure as exc:
            jit.fall_back(log, "fold-free projection", exc)
        else:
            if rounds == 0:
                return v_new, True
            return (out, True) if rounds > 0 else (v_old, False)
    step = v_new - v_old
    bad = np.nonzero(_violations(v_old + 1.0 * step, tri_all, inv_all, margin, bounds))[0]
    if len(bad) == 0:
        return v_new, True
    tau = np.ones(N * N)
    out = v_new
    for _ in range(max_rounds):
        tri, inv = tri_all[bad], inv_all[bad]
        J0 = jacobians_of(v_old, tri, inv)
        J1 = jacobians_of(v_old + tau[:, None] * step, tri, inv)
        # each triangle's step with its vertices' current fractions: J(τ') = J0 + τ' (J1 − J0)
        frac = _safe_fraction(J0, J1 - J0, margin)
        if bounds is not None:
            frac = np.minimum(frac, _bounds_fraction(J0, J1 - J0, bounds))
        frac *= 0.9
        # every vertex takes the smallest fraction its triangles ask for (of its fraction at the
        # start of the round, so the order of the triangles does not matter)
        start = tau.copy()
        for corner in range(3):
            ids = tri[:, corner]
            np.minimum.at(tau, ids, frac * start[ids])
        tau[tau < 1e-4] = 0.0
        out = v_old + tau[:, None] * step
        # only triangles touching a shortened vertex can have changed since the first check
        cand = np.nonzero((tau[tri_all] < 1.0).any(axis=1))[0]
        bad = cand[_violations(out, tri_all[cand], inv_all[cand], margin, bounds)]
        if len(bad) == 0:
            return out, True
    return v_old, False
