# SPDX-License-Identifier: GPL-3.0-or-later
"""The transport's linear systems (paper §4.2 eqs. (1)–(4)): bilinear rows, Laplacian, boundary terms,
the normal matrix's fixed sparsity pattern and the data term's part of it. Uses no bpy.

:func:`grid_operators` holds what depends on the grid alone; :class:`Problem` adds the points P.
The energy: ``docs/design/formulas.md`` ("Transport grid").
"""

from __future__ import annotations

import functools
import types

import logging

import numpy as np
import scipy.sparse as sp

from .. import jit
from . import system_jit
from .settings import TransportSettings

log = logging.getLogger(__name__)

__all__ = ["grid_operators", "Problem"]


def _bilinear(points: np.ndarray, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Vertex indices (n, 4) and bilinear weights (n, 4) of points in the rest grid."""
    g = np.clip(np.asarray(points, dtype=np.float64), 0.0, 1.0) * (N - 1)
    c = np.minimum(np.floor(g).astype(np.int64), N - 2)
    f = g - c
    k0, l0 = c[:, 0], c[:, 1]
    fx, fy = f[:, 0], f[:, 1]
    base = l0 * N + k0
    idx = np.stack([base, base + 1, base + N, base + N + 1], axis=1)
    w = np.stack([(1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy], axis=1)
    return idx, w


def _laplacian(N: int, boundary: str, stencil: bool = False):
    """4-point Laplacian rows (one per vertex it applies to) and their constant offsets.

    Returns ``(L, ox, oy)`` with Δx = L·x + ox and Δy = L·y + oy. With a periodic
    boundary every vertex gets a row and off-grid neighbours wrap to index
    1 / N-2 with the ±1 offset of the periodic continuation of the identity; with
    ``"fixed"`` only interior vertices get a row.
    """
    ll, kk = np.meshgrid(np.arange(N), np.arange(N), indexing="ij")
    ll, kk = ll.ravel(), kk.ravel()
    if boundary == "fixed":
        keep = (ll > 0) & (ll < N - 1) & (kk > 0) & (kk < N - 1)
        ll, kk = ll[keep], kk[keep]
    rows = np.arange(len(ll))
    ox = np.zeros(len(ll))
    oy = np.zeros(len(ll))
    r_list, c_list, v_list = [rows], [ll * N + kk], [np.full(len(ll), -4.0)]
    for dk, dl in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        k2, l2 = kk + dk, ll + dl
        if dk:
            over, under = k2 > N - 1, k2 < 0
            k2 = np.where(over, 1, np.where(under, N - 2, k2))
            ox += over * 1.0 - under * 1.0
        else:
            over, under = l2 > N - 1, l2 < 0
            l2 = np.where(over, 1, np.where(under, N - 2, l2))
            oy += over * 1.0 - under * 1.0
        r_list.append(rows)
        c_list.append(l2 * N + k2)
        v_list.append(np.ones(len(ll)))
    L = sp.csr_matrix((np.concatenate(v_list), (np.concatenate(r_list), np.concatenate(c_list))),
                      shape=(len(ll), N * N))
    if stencil:
        return L, ox, oy, np.stack(c_list, axis=1), np.stack(v_list, axis=1)
    return L, ox, oy


def _boundary_terms(N: int, boundary: str) -> tuple[list[tuple[sp.csr_matrix, np.ndarray]], ...]:
    """Penalty rows per axis: lists of (B, b) with the term ‖B·u - b‖² (before μ)."""
    idx = np.arange(N * N).reshape(N, N)   # [l, k]
    n = N * N

    def pin(ids, values):
        ids = np.asarray(ids).ravel()
        B = sp.csr_matrix((np.ones(len(ids)), (np.arange(len(ids)), ids)), shape=(len(ids), n))
        return B, np.asarray(values, dtype=np.float64).ravel()

    def couple(a_ids, b_ids):
        a_ids, b_ids = np.asarray(a_ids).ravel(), np.asarray(b_ids).ravel()
        r = np.arange(len(a_ids))
        B = sp.csr_matrix((np.concatenate([np.ones(len(r)), -np.ones(len(r))]),
                           (np.concatenate([r, r]), np.concatenate([a_ids, b_ids]))), shape=(len(r), n))
        return B, np.zeros(len(r))

    t = np.linspace(0.0, 1.0, N)
    if boundary == "fixed":
        border = np.zeros((N, N), bool)
        border[0, :] = border[-1, :] = border[:, 0] = border[:, -1] = True
        xs = np.broadcast_to(t[None, :], (N, N))[border]
        ys = np.broadcast_to(t[:, None], (N, N))[border]
        return [pin(idx[border], xs)], [pin(idx[border], ys)]
    bx = [pin(np.concatenate([idx[:, 0], idx[:, -1]]), np.concatenate([np.zeros(N), np.ones(N)]))]
    by = [pin(np.concatenate([idx[0, :], idx[-1, :]]), np.concatenate([np.zeros(N), np.ones(N)]))]
    if boundary == "tileable":
        bx.append(couple(idx[0, :], idx[-1, :]))     # x equal on bottom/top rows
        by.append(couple(idx[:, 0], idx[:, -1]))     # y equal on left/right columns
    return bx, by


def _boundary_constraints(N: int, boundary: str):
    """The boundary terms as exact constraints: per axis (pinned ids, values) and coupled id pairs."""
    idx = np.arange(N * N).reshape(N, N)
    t = np.linspace(0.0, 1.0, N)
    if boundary == "fixed":
        border = np.zeros((N, N), bool)
        border[0, :] = border[-1, :] = border[:, 0] = border[:, -1] = True
        ids = idx[border]
        xs = np.broadcast_to(t[None, :], (N, N))[border]
        ys = np.broadcast_to(t[:, None], (N, N))[border]
        return ((ids, xs), (ids, ys)), ([], [])
    px = (np.concatenate([idx[:, 0], idx[:, -1]]), np.concatenate([np.zeros(N), np.ones(N)]))
    py = (np.concatenate([idx[0, :], idx[-1, :]]), np.concatenate([np.zeros(N), np.ones(N)]))
    if boundary == "tileable":
        # interior of the coupled edges only: the corners are pinned
        return (px, py), ([(idx[0, 1:-1], idx[-1, 1:-1])], [(idx[1:-1, 0], idx[1:-1, -1])])
    return (px, py), ([], [])


@functools.lru_cache(maxsize=4)
def grid_operators(N: int, boundary: str, mu: float) -> dict:
    """The fixed operators of an (N, boundary, μ) grid: Laplacian stencil, boundary penalties and
    the sparsity pattern of the normal matrix with its scatter slots (read-only, shared by solves).

    Parameters
    ----------
    N : int
        Vertices per side.
    boundary : {"periodic", "tileable", "fixed"}
    mu : float
        μ, the boundary penalty's weight.

    Returns
    -------
    dict
        ``L`` (rows × N² sparse Laplacian, in grid steps) with its offsets ``ox``, ``oy``; ``Bx``, ``By``
        (N², N²) and ``bx``, ``by`` (N²,) the boundary penalties; ``pins`` and ``couples`` the boundary
        as exact constraints; ``pattern`` (N², N²) the normal matrix's sparsity; and the scatter
        slots. Arrays are read-only.
    """
    self = types.SimpleNamespace()
    self.n = n = N * N
    self.L, self.ox, self.oy, self.L_cols, self.L_vals = _laplacian(N, boundary, stencil=True)
    bx, by = _boundary_terms(N, boundary)
    self.Bx = sum((mu * (B.T @ B) for B, _ in bx), sp.csr_matrix((self.n, self.n)))
    self.By = sum((mu * (B.T @ B) for B, _ in by), sp.csr_matrix((self.n, self.n)))
    self.bx = sum((mu * (B.T @ b) for B, b in bx), np.zeros(self.n))
    self.by = sum((mu * (B.T @ b) for B, b in by), np.zeros(self.n))
    self.bconst_x = sum(mu * float(b @ b) for _, b in bx)
    self.bconst_y = sum(mu * float(b @ b) for _, b in by)
    self.bterms = (bx, by)
    self.pins, self.couples = _boundary_constraints(N, boundary)
    # Data part of the normal matrix: sum_i W_i A_i^T A_i, scattered into a fixed pattern
    # holding every cell's 16 vertex pairs.
    nc = (N - 1) * (N - 1)
    cl, ck = np.divmod(np.arange(nc), N - 1)
    cb = cl * N + ck
    cverts = np.stack([cb, cb + 1, cb + N, cb + N + 1], axis=1)
    ii = np.repeat(cverts, 4, axis=1).ravel()
    jj = np.tile(cverts, (1, 4)).ravel()
    # Laplacian part: sum_r a_r L_r^T L_r, also scattered (5 stencil entries per row,
    # duplicates allowed: on tiny periodic grids two wrapped neighbours coincide).
    cols, vals = self.L_cols, self.L_vals
    li = np.repeat(cols, 5, axis=1).ravel()
    lj = np.tile(cols, (1, 5)).ravel()
    self._lv = (vals[:, :, None] * vals[:, None, :]).reshape(-1, 25)
    n = self.n
    keys = np.unique(np.concatenate([ii * n + jj, li * n + lj]))
    rows_k, cols_k = keys // n, keys % n
    indptr = np.zeros(n + 1, dtype=np.int64)
    np.add.at(indptr, rows_k + 1, 1)
    self.pattern = sp.csr_matrix((np.zeros(len(keys)), cols_k.astype(np.int32), np.cumsum(indptr)),
                                 shape=(n, n))
    self._cell_slots = np.searchsorted(keys, ii * n + jj).reshape(nc, 16)
    self._slot_lap = np.searchsorted(keys, li * n + lj).reshape(-1, 25)
    self.lap_rhs_x = -(self.L.T @ self.ox)   # times lambda * a
    self.lap_rhs_y = -(self.L.T @ self.oy)
    out = dict(vars(self))
    del out["n"]
    for value in out.values():
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
    return out


class Problem:
    """Everything about one (N, boundary, λ, μ, points P) that stays fixed over the iterations."""

    def __init__(self, P: np.ndarray, settings: TransportSettings):
        N = int(settings.grid_size)
        self.N, self.n = N, N * N
        self.settings = settings
        # Everything that depends on the grid alone (N, boundary, μ) is built once per process.
        self.__dict__.update(grid_operators(N, settings.boundary, float(settings.mu)))
        self.idx, self.w = _bilinear(P, N)
        self.P = P
        self._levels: dict = {}

    def enforce(self, v: np.ndarray) -> np.ndarray:
        """Make the penalised boundary constraints exact (pins set, coupled pairs averaged)."""
        v = v.copy()
        for axis in (0, 1):
            ids, vals = self.pins[axis]
            v[ids, axis] = vals
            for a_ids, b_ids in self.couples[axis]:
                m = 0.5 * (v[a_ids, axis] + v[b_ids, axis])
                v[a_ids, axis] = m
                v[b_ids, axis] = m
        return v

    def lap_vector(self, a: np.ndarray) -> np.ndarray:
        """Pattern data of λ Σ_r a_r L_rᵀ L_r."""
        lam = self.settings.lam
        vals = (lam * a)[:, None] * self._lv
        return np.bincount(self._slot_lap.ravel(), weights=vals.ravel(), minlength=len(self.pattern.data))

    def level(self, rows: np.ndarray | None) -> "_Level":
        """The fixed per-point data of the points ``rows`` of P (all when None), computed once."""
        key = None if rows is None else len(rows)
        if key not in self._levels:
            self._levels[key] = _Level(self, rows)
        return self._levels[key]

    def matrix(self, W: np.ndarray, lapvec: np.ndarray, lev: "_Level | None" = None) -> sp.csr_matrix:
        """S = Σ_i W_i A_iᵀA_i + λ Σ_r a_r L_rᵀL_r, the part of the normal matrix shared by x and y."""
        lev = lev if lev is not None else self.level(None)
        S = self.pattern.copy()
        if jit.available():
            data = lapvec.copy()
            try:
                jit.call(system_jit.scatter_point_products, lev.cell, lev.ww, np.ascontiguousarray(W, np.float64),
                         self._cell_slots, data)
                S.data = data
                return S
            except jit.KernelFailure as exc:
                jit.fall_back(log, "transport", exc)
        # Σ_i W_i A_iᵀA_i as one sparse product: cells × 16 local pairs, then a fixed scatter.
        cellw = lev.cellsum @ W
        S.data = lev.scatter_data(cellw) + lapvec
        return S

    def rhs(self, W: np.ndarray, C: np.ndarray, a: np.ndarray, lev: "_Level | None" = None) -> tuple[np.ndarray, np.ndarray]:
        lev = lev if lev is not None else self.level(None)
        lam = self.settings.lam
        d = lev.AT @ (W[:, None] * C)
        lr = self.L.T @ (-(lam * a)[:, None] * np.stack([self.ox, self.oy], axis=1))
        return d[:, 0] + lr[:, 0] + self.bx, d[:, 1] + lr[:, 1] + self.by

    def energy(self, v: np.ndarray, W: np.ndarray, C: np.ndarray, const: float, a: np.ndarray,
               lev: "_Level | None" = None) -> float:
        """E_t at v (n, 2) with the data term reduced to per-point centroids (plus its constant)."""
        lev = lev if lev is not None else self.level(None)
        fp = lev.A @ v
        e = float((W * ((fp - C) ** 2).sum(1)).sum()) + const
        lx = self.L @ v[:, 0] + self.ox
        ly = self.L @ v[:, 1] + self.oy
        e += self.settings.lam * float((a * (lx ** 2 + ly ** 2)).sum())
        for axis, terms in enumerate(self.bterms):
            for B, b in terms:
                r = B @ v[:, axis] - b
                e += self.settings.mu * float(r @ r)
        return e


class _Level:
    """Fixed sparse operators of a subset of P: bilinear rows A (points × vertices), Aᵀ, each point's
    grid cell and its 16 products w_a w_b (the bilinear coordinates at rest never change), so
    Σ_i W_i A_iᵀA_i is one compiled scatter per iteration; without the kernels, the per-cell sums
    of those products (cells·16 × points, built on first use) make it two sparse products and a scatter."""

    def __init__(self, prob: "Problem", rows: np.ndarray | None):
        N, n = prob.N, prob.n
        idx, w = (prob.idx, prob.w) if rows is None else (prob.idx[rows], prob.w[rows])
        m = len(idx)
        self.rows = rows
        self.A = sp.csr_matrix((w.ravel(), idx.ravel(), np.arange(0, 4 * m + 1, 4)), shape=(m, n))
        self.AT = self.A.T.tocsr()
        self.cell = np.ascontiguousarray((idx[:, 0] // N) * (N - 1) + idx[:, 0] % N)
        self.ww = np.ascontiguousarray((w[:, :, None] * w[:, None, :]).reshape(m, 16))
        self._N = N
        self._slots = prob._cell_slots.ravel()
        self._nslots = len(prob.pattern.data)
        self._cellsum = None

    @property
    def cellsum(self) -> sp.csr_matrix:
        """(cells·16 × points): row cell·16 + a sums w_a w_b of the points of that cell."""
        if self._cellsum is None:
            self._cellsum = self._build_cellsum()
        return self._cellsum

    def _build_cellsum(self) -> sp.csr_matrix:
        N, cell, ww = self._N, self.cell, self.ww
        m = len(cell)
        nc = (N - 1) * (N - 1)
        # CSR built directly (row cell·16 + a holds the points of that cell, in order): no COO sort
        order = np.argsort(cell, kind="stable")
        cs = cell[order]
        count = np.bincount(cell, minlength=nc)
        start = np.cumsum(count) - count
        lanes = np.arange(16)
        pos = ((16 * start[cs] + np.arange(m) - start[cs])[:, None] + lanes[None, :] * count[cs][:, None]).ravel()
        data = np.empty(16 * m)
        data[pos] = ww[order].ravel()
        indices = np.empty(16 * m, dtype=np.int32)
        indices[pos] = np.repeat(order, 16)
        indptr = np.append((16 * start[:, None] + lanes[None, :] * count[:, None]).ravel(), 16 * m)
        return sp.csr_matrix((data, indices, indptr), shape=(nc * 16, m))

    def scatter_data(self, cellw: np.ndarray) -> np.ndarray:
        return np.bincount(self._slots, weights=cellw, minlength=self._nslots)
