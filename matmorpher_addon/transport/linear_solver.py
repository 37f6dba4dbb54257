# SPDX-License-Identifier: GPL-3.0-or-later
"""The transport's linear solver: two SPD systems sharing one matrix, by multigrid-preconditioned CG. Uses no bpy.

Each outer iteration of the transport (:mod:`.solve`) solves
(S + B_x) x = b_x and (S + B_y) y = b_y, where S (data, Laplacian and distortion terms)
is shared by the two axes and B_x, B_y are the boundary penalties, constant over a
solve. :class:`LinearSolver` runs conjugate gradients on both columns at once
(:func:`_block_pcg`, each column its own α and β), preconditioned by a Galerkin
V-cycle on the grid (:class:`_BlockMultigrid`: bilinear prolongation, Chebyshev–Jacobi
smoothing with a Gershgorin bound of the spectrum, SuperLU on the coarsest grid),
warm-started from the previous iteration; ``solver="direct"`` factorises with SuperLU
instead (slow; for tests and comparisons).
"""

from __future__ import annotations

import functools

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .. import notices
from .system import grid_operators

__all__ = ["LinearSolver"]


def _interp_1d(nf: int, nc: int) -> sp.csr_matrix:
    """Linear interpolation from nc to nf equally spaced samples of [0, 1]."""
    t = np.linspace(0.0, 1.0, nf) * (nc - 1)
    i0 = np.minimum(np.floor(t).astype(np.int64), nc - 2)
    f = t - i0
    r = np.arange(nf)
    return sp.csr_matrix((np.concatenate([1 - f, f]), (np.concatenate([r, r]), np.concatenate([i0, i0 + 1]))),
                         shape=(nf, nc))


class _BlockMultigrid:
    """Galerkin V-cycle for the pair H_x = S + B_x, H_y = S + B_y, applied to both columns at once.

    S (data + Laplacian) is shared by the two axes; B_x, B_y (boundary penalties)
    are constant over the solve, so their coarse versions are computed once.
    Smoothing: Chebyshev polynomial of the Jacobi-scaled operator on
    [λ_max/30, λ_max]; coarsest grid: SuperLU.
    """

    COARSEST = 10
    """grids with more vertices per side than this get a coarser level: 128 → 64 → 32 → 16 → 8, whose
    SuperLU factorisation (64 unknowns) costs next to nothing."""

    def __init__(self, prolongations: list[sp.csr_matrix], Bx: sp.csr_matrix, By: sp.csr_matrix,
                 degree: int = 3, static: tuple | None = None):
        self.degree = degree
        if static is None:
            static = self.static_parts(prolongations, Bx, By)
        self.prolongations, self.restrictions, self.B, self.Bdiag = static

    @staticmethod
    def static_parts(prolongations, Bx, By) -> tuple:
        """Prolongations, restrictions and the coarse boundary penalties (fixed per grid)."""
        restrictions = [Pm.T.tocsr() for Pm in prolongations]
        B = [(Bx.tocsr(), By.tocsr())]
        for Pm in prolongations:
            bx, by = B[-1]
            B.append(((Pm.T @ (bx @ Pm)).tocsr(), (Pm.T @ (by @ Pm)).tocsr()))
        Bdiag = []
        for bx, by in B:
            diagonal = all((abs(M - sp.diags(M.diagonal())) > 0).nnz == 0 for M in (bx, by))
            Bdiag.append(np.stack([bx.diagonal(), by.diagonal()], axis=1) if diagonal else None)
        return prolongations, restrictions, B, Bdiag

    def setup(self, S: sp.csr_matrix) -> None:
        self.levels = []
        A = S
        for lev, Pm in enumerate(self.prolongations):
            self.levels.append(self._smoother(A, lev))
            A = (self.restrictions[lev] @ (A @ Pm)).tocsr()
        lev = len(self.prolongations)
        bx, by = self.B[lev]
        self.coarse = [spla.splu((A + B).tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                 options=dict(SymmetricMode=True)) for B in (bx, by)]

    def matvec(self, A, lev, X):
        """(S + B_x) X[:, 0] and (S + B_y) X[:, 1]; arrays are (n, 2): S is read once for both axes."""
        out = A @ X
        bd = self.Bdiag[lev]
        if bd is not None:      # diagonal boundary penalties (pins on the fine grid)
            out += bd * X
            return out
        bx, by = self.B[lev]
        out[:, 0] += bx @ X[:, 0]
        out[:, 1] += by @ X[:, 1]
        return out

    def _smoother(self, A, lev):
        bx, by = self.B[lev]
        diag = A.diagonal()
        dinv = 1.0 / np.stack([diag + bx.diagonal(), diag + by.diagonal()], axis=1)
        # Gershgorin bound of the Jacobi-scaled spectrum: safe (never below λ_max) and nearly
        # tight for the bi-Laplacian, whose top mode is the checkerboard.
        absA = abs(A)
        ones = np.ones(A.shape[0])
        rows = absA @ ones
        lmax = np.stack([(rows + abs(bx) @ ones) * dinv[:, 0], (rows + abs(by) @ ones) * dinv[:, 1]],
                        axis=1).max(axis=0)[None, :]
        return A, dinv, lmax

    def _cheb(self, lev, b, x):
        A, dinv, lmax = self.levels[lev]
        lo, hi = lmax / 30.0, lmax
        theta, delta = 0.5 * (hi + lo), 0.5 * (hi - lo)
        sigma = theta / delta
        rho = 1.0 / sigma
        r = dinv * (b - self.matvec(A, lev, x)) if x is not None else dinv * b
        d = r / theta
        x = d if x is None else x + d
        for _ in range(self.degree - 1):
            r = r - dinv * self.matvec(A, lev, d)
            rho_new = 1.0 / (2.0 * sigma - rho)
            d = (rho_new * rho) * d + (2.0 * rho_new / delta) * r
            x = x + d
            rho = rho_new
        return x

    def vcycle(self, b: np.ndarray, lev: int = 0) -> np.ndarray:
        if lev == len(self.levels):
            return np.stack([self.coarse[0].solve(np.ascontiguousarray(b[:, 0])),
                             self.coarse[1].solve(np.ascontiguousarray(b[:, 1]))], axis=1)
        A = self.levels[lev][0]
        Pm, PmT = self.prolongations[lev], self.restrictions[lev]
        x = self._cheb(lev, b, None)
        r = b - self.matvec(A, lev, x)
        rc = PmT @ r
        ec = self.vcycle(rc, lev + 1)
        x = x + Pm @ ec
        return self._cheb(lev, b, x)


def _prolongations(N: int) -> list[sp.csr_matrix]:
    out = []
    n = N
    while n > _BlockMultigrid.COARSEST:
        nc = (n + 1) // 2
        P1 = _interp_1d(n, nc)
        out.append(sp.kron(P1, P1, format="csr"))
        n = nc
    return out


def _block_pcg(matvec, precond, B, X0, tol, maxiter=300, reduction=0.0) -> tuple[np.ndarray, int]:
    """Conjugate gradients on two independent SPD systems, one per column of (n, 2) arrays (own α, β each).

    Stops when ‖r‖ ≤ tol·‖b‖, or when ‖r‖ ≤ reduction·‖r₀‖ (a warm start's residual reduced).
    """
    X = X0.copy()
    R = B - matvec(X)
    bn = np.linalg.norm(B, axis=0, keepdims=True)
    bn[bn == 0] = 1.0
    if reduction > 0:
        r0 = np.linalg.norm(R, axis=0, keepdims=True)
        bn = np.maximum(bn, reduction * r0 / tol)
        bn[bn == 0] = 1.0
    if (np.linalg.norm(R, axis=0, keepdims=True) <= tol * bn).all():
        return X, 0
    Z = precond(R)
    Pd = Z.copy()
    rz = np.einsum("ij,ij->j", R, Z)[None, :]
    for it in range(1, maxiter + 1):
        HP = matvec(Pd)
        pHp = np.einsum("ij,ij->j", Pd, HP)[None, :]
        alpha = np.where(pHp > 0, rz / np.where(pHp > 0, pHp, 1.0), 0.0)
        X += alpha * Pd
        R -= alpha * HP
        res = np.linalg.norm(R, axis=0, keepdims=True) / bn
        if (res <= tol).all():
            return X, it
        Z = precond(R)
        rz_new = np.einsum("ij,ij->j", R, Z)[None, :]
        beta = np.where(rz > 0, rz_new / np.where(rz > 0, rz, 1.0), 0.0)
        Pd = Z + beta * Pd
        rz = rz_new
    notices.warn(f"transport solve: conjugate gradients stopped after {maxiter} iterations "
                  f"(relative residual {res.max():.2e})")
    return X, maxiter


@functools.lru_cache(maxsize=4)
def _multigrid_static(N: int, boundary: str, mu: float) -> tuple:
    ops = grid_operators(N, boundary, mu)
    return _BlockMultigrid.static_parts(_prolongations(N), ops["Bx"], ops["By"])


class LinearSolver:
    """Solves (S + B_x) x = b_x and (S + B_y) y = b_y, warm-started; keeps iteration counts.

    Parameters
    ----------
    N : int
        Vertices per side of the grid (N² unknowns per axis).
    settings : TransportSettings
        Its ``solver``, ``tol``, ``boundary`` and ``mu``.
    Bx, By : (N², N²) sparse matrices
        The boundary penalties of each axis, constant over the solve.
    cached_grid : bool
        Bx, By are those of ``grid_operators(N, boundary, μ)``, so the multigrid's fixed parts
        may come from the per-grid cache too.
    """

    def __init__(self, N: int, settings, Bx: sp.csr_matrix, By: sp.csr_matrix,
                 cached_grid: bool = False):
        self.N = N
        self.kind = settings.solver if N > _BlockMultigrid.COARSEST else "direct"
        self.tol = settings.tol
        self.Bx, self.By = Bx, By
        if self.kind == "multigrid":
            static = _multigrid_static(N, settings.boundary, float(settings.mu)) if cached_grid else None
            self.mg = _BlockMultigrid(_prolongations(N) if static is None else static[0], Bx, By, static=static)
        self.iterations: list[int] = []

    def solve(self, S, bx, by, x0, y0, reduction=0.0, refresh=True) -> tuple[np.ndarray, np.ndarray]:
        """Both systems with the shared matrix ``S``, from the warm start (x0, y0).

        Parameters
        ----------
        S : (N², N²) sparse matrix
            The data, Laplacian and distortion part shared by the axes.
        bx, by, x0, y0 : (N²,) ndarrays
            Right-hand sides and warm starts, UV.
        reduction : float
            Stop once the warm start's residual is reduced by this factor (0: go to ``tol``).
        refresh : bool
            False keeps the previous multigrid hierarchy as preconditioner (still SPD).

        Returns
        -------
        ((N²,) ndarray, (N²,) ndarray)
            x and y of the vertices.
        """
        tol = self.tol
        if self.kind == "direct":
            out = [spla.splu((S + B).tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                             options=dict(SymmetricMode=True)).solve(b) for B, b in ((self.Bx, bx), (self.By, by))]
            return out[0], out[1]
        if refresh or not getattr(self.mg, "levels", None):
            self.mg.setup(S)
        X, it = _block_pcg(lambda X: self.mg.matvec(S, 0, X), self.mg.vcycle,
                           np.stack([bx, by], axis=1), np.stack([x0, y0], axis=1), tol, reduction=reduction)
        self.iterations.append(it)
        return X[:, 0], X[:, 1]


