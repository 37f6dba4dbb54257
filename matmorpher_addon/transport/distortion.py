# SPDX-License-Identifier: GPL-3.0-or-later
"""The distortion energy of the transport solve: what a viewer sees squash and shear. Uses no bpy.

:class:`DistortionTerm` holds, on every triangle of the bake's triangulation, a local–global
(SLIM) proxy of the symmetric Dirichlet energy, β Σ_t a_t w_t ‖J_t − R_t‖²_F: its local step
(the weights w_t and rotations R_t of the current grid) and its part of the shared matrix and of
each axis' right-hand side. The formulas and why: ``docs/design/formulas.md`` ("Transport grid",
"The distortion energy").
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .grid_geometry import singular_values, triangle_jacobians

__all__ = ["DistortionTerm", "symmetric_weight"]

# local vertex numbers of a cell in the solver's pattern (00, 01, 10, 11) and the two triangles
# of the bake's split: lower (00, 01, 11), upper (00, 11, 10)
_LOWER, _UPPER = (0, 1, 3), (0, 3, 2)
# gradient stencils (rows ∂/∂u, ∂/∂v) over those three vertices, in grid steps
_G_LOWER = np.array([[-1.0, 1.0, 0.0], [0.0, -1.0, 1.0]])
_G_UPPER = np.array([[0.0, 1.0, -1.0], [-1.0, 0.0, 1.0]])


def _g(sigma: np.ndarray) -> np.ndarray:
    return (sigma + 1.0) * (sigma * sigma + 1.0) / sigma ** 3


def symmetric_weight(s1: np.ndarray, s2: np.ndarray, floor: float = 0.05) -> np.ndarray:
    """The symmetric distortion weight w = max(g(σ₂), g(1/σ₁)) / 4 of each triangle (1 at rest).

    g(σ) = (σ + 1)(σ² + 1)/σ³. σ₂ below ``floor`` (or a flipped triangle) counts as
    ``floor``, σ₁ above 1/floor as 1/floor, so the weight stays finite.

    Parameters
    ----------
    s1, s2 : ndarrays
        Singular values σ₁ ≥ σ₂ of the triangles' Jacobians.
    floor : float
        The smallest σ₂ (and 1/σ₁) the weight sees.

    Returns
    -------
    ndarray
        w, same shape, >= 1.
    """
    s2 = np.maximum(s2, floor)
    inv1 = np.maximum(1.0 / np.maximum(s1, 1e-300), floor)
    return 0.25 * np.maximum(_g(s2), _g(inv1))


class DistortionTerm:
    """E_D on an N×N grid: the local step, and its matrix and right-hand side for the solver's pattern.

    Both are fixed linear maps of the per-triangle coefficients, built once as sparse matrices:
    ``matrix_data(coef) = M · coef`` and ``rhs(coef, R) = G · [coef R]`` (one product each)."""

    def __init__(self, N: int, cell_slots: np.ndarray, n_pattern: int, max_rotation_deg: float = 45.0):
        self.N = N
        self.n_pattern = n_pattern
        self.max_rotation = np.deg2rad(float(max_rotation_deg))
        nc = (N - 1) * (N - 1)
        n_tri = 2 * nc
        cl, ck = np.divmod(np.arange(nc), N - 1)
        base = cl * N + ck
        cverts = np.stack([base, base + 1, base + N, base + N + 1], axis=1)
        m_rows, m_cols, m_vals = [], [], []
        g_rows, g_cols, g_vals = [], [], []
        for kind, (loc, G) in enumerate(((_LOWER, _G_LOWER), (_UPPER, _G_UPPER))):
            tri_ids = kind * nc + np.arange(nc)
            pair = [4 * i + j for i in loc for j in loc]
            GtG = (G.T @ G).ravel()
            m_rows.append(cell_slots[:, pair].ravel())
            m_cols.append(np.repeat(tri_ids, 9))
            m_vals.append(np.tile(GtG, nc))
            verts = cverts[:, loc]
            for d in (0, 1):          # column d of the (coef R) block: derivative ∂/∂u, ∂/∂v
                g_rows.append(verts.ravel())
                g_cols.append(np.repeat(d * n_tri + tri_ids, 3))
                g_vals.append(np.tile(G[d] / (N - 1), nc))
        self._M = sp.csr_matrix((np.concatenate(m_vals), (np.concatenate(m_rows), np.concatenate(m_cols))),
                                shape=(n_pattern, n_tri))
        self._G = sp.csr_matrix((np.concatenate(g_vals), (np.concatenate(g_rows), np.concatenate(g_cols))),
                                shape=(N * N, 2 * n_tri))

    def local_step(self, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Weights w (T,) and target rotations R (T, 2, 2) of the grid v (N², 2 flat), lower triangles
        first (the order of :func:`.grid_geometry.grid_triangles`)."""
        J = triangle_jacobians(v.reshape(self.N, self.N, 2))
        s1, s2 = singular_values(J)
        det = J[:, 0, 0] * J[:, 1, 1] - J[:, 0, 1] * J[:, 1, 0]
        s2 = np.where(det > 0, s2, 0.0)           # a flipped triangle: the barrier's cap
        w = symmetric_weight(s1, s2)
        # the closest rotation: angle of (J00 + J11, J10 − J01); past ±max_rotation, the limit
        c, s = J[:, 0, 0] + J[:, 1, 1], J[:, 1, 0] - J[:, 0, 1]
        norm = np.hypot(c, s)
        degenerate = norm < 1e-300
        c = np.where(degenerate, 1.0, c / np.where(degenerate, 1.0, norm))
        s = np.where(degenerate, 0.0, s / np.where(degenerate, 1.0, norm))
        cmax = np.cos(self.max_rotation)
        beyond = c < cmax
        c = np.where(beyond, cmax, c)
        s = np.where(beyond, np.copysign(np.sin(self.max_rotation), s), s)
        R = np.empty_like(J)
        R[:, 0, 0] = c
        R[:, 0, 1] = -s
        R[:, 1, 0] = s
        R[:, 1, 1] = c
        return w, R

    def matrix_data(self, coef: np.ndarray) -> np.ndarray:
        """Pattern data of Σ_t coef_t G_tᵀ G_t (coef_t = β w_t a_t / h², per triangle, lower first;
        G_t in grid steps)."""
        return self._M @ coef

    def rhs(self, coef: np.ndarray, R: np.ndarray) -> np.ndarray:
        """(N², 2): Σ_t coef_t h G_tᵀ r_t per axis (r_t row 0 of R_t for x, row 1 for y)."""
        # block rows: [∂/∂u targets; ∂/∂v targets] × axes (x, y)
        Z = np.concatenate([coef[:, None] * R[:, :, 0], coef[:, None] * R[:, :, 1]])
        return self._G @ Z

    def energy(self, v: np.ndarray, coef: np.ndarray, R: np.ndarray) -> float:
        """Σ_t coef_t h² ‖J_t − R_t‖² at the grid v."""
        J = triangle_jacobians(v.reshape(self.N, self.N, 2))
        return float((coef / (self.N - 1) ** 2 * ((J - R) ** 2).sum(axis=(1, 2))).sum())
