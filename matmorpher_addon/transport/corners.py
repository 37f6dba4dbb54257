# SPDX-License-Identifier: GPL-3.0-or-later
"""The bilinear cells' corner Jacobians at α = 1: the fold report, the repair mask and the fold-free
relaxation of the Laplacian energy (``energy="laplacian"``). Uses no bpy.

Every step itself is bounded along the whole α path by :mod:`.fold_free`; the method is in
``docs/design/formulas.md`` ("Transport grid", the normalised weighting's step 5).
"""

from __future__ import annotations

import functools
import logging

import numpy as np
import scipy.sparse as sp

from .. import jit
from . import corners_jit

log = logging.getLogger(__name__)

__all__ = ["grid_jacobians", "cell_min_jacobian", "fold_report", "vertex_mask_from_cells", "constrained_relax"]


def grid_jacobians(target: np.ndarray) -> np.ndarray:
    """Corner Jacobian determinants of every cell (identity = 1).

    A bilinear cell is one-to-one iff its four corner determinants are positive,
    i.e. iff all four triangles of its two triangulations keep a positive signed area.

    Parameters
    ----------
    target : (N, N, 2) ndarray
        The grid, ``target[l, k] = f(v_kl)`` in UV.

    Returns
    -------
    (N-1, N-1, 4) ndarray
        Per cell (l, k), the determinants at its corners (l, k), (l, k+1), (l+1, k+1), (l+1, k),
        in units of the rest cell's area (identity = 1; ≤ 0: the cell folds).
    """
    v = np.asarray(target, dtype=np.float64)
    N = v.shape[0]
    h2 = (1.0 / (N - 1)) ** 2
    v00, v01 = v[:-1, :-1], v[:-1, 1:]   # [l, k], [l, k+1]
    v10, v11 = v[1:, :-1], v[1:, 1:]     # [l+1, k], [l+1, k+1]

    def cross(a, b):
        return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]

    d = np.stack([
        cross(v01 - v00, v10 - v00),
        cross(v11 - v01, v00 - v01),
        cross(v10 - v11, v01 - v11),
        cross(v00 - v10, v11 - v10),
    ], axis=-1)
    return d / h2


def cell_min_jacobian(target: np.ndarray) -> np.ndarray:
    """The smallest corner Jacobian of every cell: ``grid_jacobians(target).min(axis=-1)``, from shared
    edge vectors without the (N−1, N−1, 4) stack.

    Parameters
    ----------
    target : (N, N, 2) ndarray
        The grid, in UV.

    Returns
    -------
    (N-1, N-1) ndarray
        Per cell, the smallest corner determinant (identity = 1; ≤ 0: the cell folds).
    """
    v = np.asarray(target, dtype=np.float64)
    N = v.shape[0]
    x, y = v[..., 0], v[..., 1]
    hx, hy = x[:, 1:] - x[:, :-1], y[:, 1:] - y[:, :-1]      # edges along k, (N, N-1)
    vx, vy = x[1:, :] - x[:-1, :], y[1:, :] - y[:-1, :]      # edges along l, (N-1, N)
    hbx, hby, htx, hty = hx[:-1], hy[:-1], hx[1:], hy[1:]
    vlx, vly, vrx, vry = vx[:, :-1], vy[:, :-1], vx[:, 1:], vy[:, 1:]
    m = hbx * vly - hby * vlx                                  # corner (l, k)
    np.minimum(m, hbx * vry - hby * vrx, out=m)                # corner (l, k+1)
    np.minimum(m, htx * vry - hty * vrx, out=m)                # corner (l+1, k+1)
    np.minimum(m, htx * vly - hty * vlx, out=m)                # corner (l+1, k)
    return m * (N - 1) ** 2


def fold_report(target: np.ndarray) -> tuple[float, int, np.ndarray]:
    """The grid's folds at α = 1, from its corner Jacobians.

    Parameters
    ----------
    target : (N, N, 2) ndarray
        The grid, in UV.

    Returns
    -------
    min_jacobian : float
        The smallest corner determinant of any cell (identity = 1).
    folds : int
        The number of cells with a corner determinant ≤ 0.
    folded : (N-1, N-1) bool ndarray
        Those cells.
    """
    jac = grid_jacobians(target)
    cell_min = jac.min(axis=-1)
    return float(cell_min.min()), int((cell_min <= 0).sum()), cell_min <= 0


def _dilate(mask: np.ndarray, r: int) -> np.ndarray:
    out = mask.copy()
    for _ in range(r):
        m = out.copy()
        m[1:] |= out[:-1]
        m[:-1] |= out[1:]
        m[:, 1:] |= out[:, :-1]
        m[:, :-1] |= out[:, 1:]
        out = m
    return out


def vertex_mask_from_cells(cells: np.ndarray, N: int, radius: int) -> np.ndarray:
    """The vertices of the marked cells, dilated by ``radius`` vertices (4-neighbourhood): where the fold
    repair raises the Laplacian weight.

    Parameters
    ----------
    cells : (N-1, N-1) bool ndarray
        The marked cells.
    N : int
        Vertices per side.
    radius : int
        Dilation, in grid steps.

    Returns
    -------
    (N, N) bool ndarray
    """
    v = np.zeros((N, N), bool)
    v[:-1, :-1] |= cells
    v[1:, :-1] |= cells
    v[:-1, 1:] |= cells
    v[1:, 1:] |= cells
    return _dilate(v, radius)


# corners of a cell counter-clockwise, as (dl, dk) offsets from its (l, k) vertex
_CCW = ((0, 0), (0, 1), (1, 1), (1, 0))


@functools.lru_cache(maxsize=1)
def _relax_stencil() -> tuple:
    """The 12 corner Jacobians that depend on a vertex, 3 in each of its 4 cells, on its 3×3
    neighbourhood (offsets numbered (ol + 1)·3 + ok + 1): the corner, next and previous
    vertices of each (counter-clockwise), and the cell (index in _CCW) it lies in. Rows 0–3:
    the vertex is the corner; rows 4–7: it is the previous vertex; rows 8–11: the next."""
    rows = {0: [], 1: [], 2: []}
    for m, (dl, dk) in enumerate(_CCW):           # the vertex is corner m of the cell at −(dl, dk)
        num = [(ol - dl + 1) * 3 + (ok - dk + 1) for ol, ok in _CCW]
        for role, c in ((0, m), (1, (m + 1) % 4), (2, (m - 1) % 4)):
            rows[role].append((num[c], num[(c + 1) % 4], num[(c - 1) % 4], m))
    table = np.array(rows[0] + rows[1] + rows[2])
    return table[:, 0], table[:, 1], table[:, 2], table[:, 3]


@functools.lru_cache(maxsize=4)
def _relax_colours(N: int) -> tuple:
    """The vertices in colour order (l mod 2, k mod 2), each colour's range in that order, and per
    colour the flat indices (9, nv) of the 3×3 neighbourhoods in the padded (N+2)² grid with the
    (12, nv) slack offsets of the stencil's constraints (+inf where the cell is off the grid)."""
    _, _, _, i_cell = _relax_stencil()
    order, bounds, stencils = [], [], []
    for cl in (0, 1):
        for ck in (0, 1):
            ll, kk = np.meshgrid(np.arange(cl, N, 2), np.arange(ck, N, 2), indexing="ij")
            start = sum(len(o) for o in order)
            order.append((ll * N + kk).ravel())
            bounds.append((start, start + ll.size))
            nbr = np.stack([((ll + 1 + ol) * (N + 2) + kk + 1 + ok).ravel()
                            for ol in (-1, 0, 1) for ok in (-1, 0, 1)])
            cell_ok = np.stack([((ll - dl >= 0) & (ll - dl <= N - 2) & (kk - dk >= 0) & (kk - dk <= N - 2)).ravel()
                                for dl, dk in _CCW])
            dead = np.where(cell_ok[i_cell], 1e-300, np.inf)
            for a in (nbr, dead):
                a.setflags(write=False)
            stencils.append((nbr, dead))
    order = np.concatenate(order)
    order.setflags(write=False)
    return order, tuple(bounds), tuple(stencils)


def constrained_relax(v: np.ndarray, target: np.ndarray, H: tuple, frozen: np.ndarray, N: int,
                      margin: float, sweeps: int, omega: float = 1.0) -> np.ndarray:
    """Fold-free Gauss–Seidel on ‖v − target‖²_H (H = (S + B_x, S + B_y)), from a fold-free v.

    One vertex colour (l mod 2, k mod 2) at a time: vertices of one colour share no cell,
    so with the others held every corner Jacobian is affine in the one moving vertex of its
    cell. Each vertex of the colour moves towards the minimiser of the energy in it, as far
    as its (up to 12) dependent corner Jacobians stay ≥ 1.1·margin — an exact bound, so
    every iterate stays fold-free — then slides along the constraint that stopped it for the
    rest of its step.

    Parameters
    ----------
    v : (N², 2) ndarray
        The fold-free start, flat (row-major), in UV.
    target : (N², 2) ndarray
        The grid to get near (the advected solution), in UV.
    H : (sparse matrix, sparse matrix)
        The metric per axis, (N², N²) each: the system's own matrices S + B_x, S + B_y.
    frozen : (N², 2) bool ndarray
        The coordinates held by the boundary.
    N : int
        Vertices per side.
    margin : float
        The smallest corner determinant allowed, in units of the rest cell's area.
    sweeps : int
        Gauss–Seidel sweeps (each over the four colours).
    omega : float
        Over-relaxation factor, in (0, 2) (1: plain Gauss–Seidel).

    Returns
    -------
    (N², 2) ndarray
        The relaxed grid, flat; every corner determinant ≥ ``margin``.
    """
    Hx, Hy = H
    g0 = np.stack([Hx @ target[:, 0], Hy @ target[:, 1]], axis=1)
    diag = np.stack([Hx.diagonal(), Hy.diagonal()], axis=1)
    # 10% above the margin, so that the next fold-free projection starts strictly above its own
    floor = 1.1 * margin / (N - 1) ** 2
    tiny = 1e-300
    # padded grid: the border's missing cells read zeros and are masked out
    X = np.pad(v[:, 0].reshape(N, N), 1)
    Y = np.pad(v[:, 1].reshape(N, N), 1)
    Xf, Yf = X.reshape(-1), Y.reshape(-1)
    order, bounds, stencils = _relax_colours(N)
    i_c, i_n, i_p, _ = _relax_stencil()
    Hxo, Hyo = Hx[order].tocsr(), Hy[order].tocsr()     # rows in colour order: each colour a row range

    def rows(M, lo, hi):
        """rows lo:hi of the CSR matrix M, as a view of its arrays (no copy)"""
        a, b = M.indptr[lo], M.indptr[hi]
        return sp.csr_matrix((M.data[a:b], M.indices[a:b], M.indptr[lo:hi + 1] - a), shape=(hi - lo, M.shape[1]))

    colours = []
    for (lo, hi), (nbr, dead) in zip(bounds, stencils):
        vid = order[lo:hi]
        step = omega * (~frozen[vid]) / diag[vid]
        colours.append((nbr, dead, rows(Hxo, lo, hi), rows(Hyo, lo, hi), g0[vid], step, ~frozen[vid]))
    if jit.available():
        # the same steps, one compiled loop per colour (the 12 constraints per vertex in registers)
        dxy = np.empty((max(hi - lo for lo, hi in bounds), 2))
        ic, in_, ip = (np.ascontiguousarray(a, np.int64) for a in (i_c, i_n, i_p))
        ll, kk = np.divmod(np.arange(N * N), N)
        pad_of = (ll + 1) * (N + 2) + kk + 1
        args = [(nbr, dead, hx.indptr, hx.indices, hx.data, hy.indptr, hy.indices, hy.data, g0c,
                 step, free.astype(np.float64)) for nbr, dead, hx, hy, g0c, step, free in colours]
        try:
            for _ in range(sweeps):
                for a in args:
                    jit.call(corners_jit.relax_colour, Xf, Yf, pad_of, *a, ic, in_, ip, floor, tiny, dxy)
            return np.stack([X[1:-1, 1:-1].ravel(), Y[1:-1, 1:-1].ravel()], axis=1)
        except jit.KernelFailure as exc:
            jit.fall_back(log, "transport", exc)
        # start again from v in NumPy
        X[1:-1, 1:-1] = v[:, 0].reshape(N, N)
        Y[1:-1, 1:-1] = v[:, 1].reshape(N, N)
    for _ in range(sweeps):
        for nbr, dead, hx, hy, g0c, step, free in colours:
            xs = X[1:-1, 1:-1].reshape(-1)
            ys = Y[1:-1, 1:-1].reshape(-1)
            # Gauss–Seidel step of the moving vertices (x and y decouple in H)
            dx = (g0c[:, 0] - hx @ xs) * step[:, 0]
            dy = (g0c[:, 1] - hy @ ys) * step[:, 1]
            # The 12 constraints J ≥ floor; J is affine in the moving vertex, −∂J/∂v = (bx, by).
            # (Double precision: edges of strongly compressed cells are ~1e-5 long.)
            gx, gy = Xf[nbr], Yf[nbr]                              # 3×3 neighbourhoods
            cx, cy = gx[i_c], gy[i_c]
            e1x, e1y = gx[i_n] - cx, gy[i_n] - cy                 # edge to the next vertex
            e2x, e2y = gx[i_p] - cx, gy[i_p] - cy                 # edge to the previous vertex
            slack = np.maximum(e1x * e2y - e1y * e2x - floor, 0.0) + dead
            bx, by = np.empty_like(e1x), np.empty_like(e1x)
            np.subtract(e2y[:4], e1y[:4], out=bx[:4])             # the vertex is the corner
            np.subtract(e1x[:4], e2x[:4], out=by[:4])
            bx[4:8], by[4:8] = e1y[4:8], -e1x[4:8]                # it is the previous vertex
            bx[8:], by[8:] = -e2y[8:], e2x[8:]                    # it is the next vertex

            # the largest fraction f1 ≤ 1 of the step that keeps every constraint (r: the part
            # of its slack that the whole step would use up)
            bd = bx * dx + by * dy
            r = np.maximum(bd, 0.0) / slack
            rmax = r.max(axis=0)
            f1 = 1.0 / np.maximum(rmax, 1.0)
            # slide: the rest of the step, projected on the line of the constraint(s) reached
            hit = ((r >= rmax) & (rmax > 1.0)).astype(np.float64)
            nx, ny = np.einsum("ij,ij->j", bx, hit), np.einsum("ij,ij->j", by, hit)
            rx, ry = (1.0 - f1) * dx, (1.0 - f1) * dy
            nn = nx * nx + ny * ny
            proj = (rx * nx + ry * ny) / np.where(nn > 0, nn, 1.0)
            rx, ry = (rx - proj * nx) * free[:, 0], (ry - proj * ny) * free[:, 1]
            slack = np.maximum(slack - bd * f1, tiny)             # what the first move left
            f2 = 0.98 / np.maximum((np.maximum(bx * rx + by * ry, 0.0) / slack).max(axis=0), 1.0)
            Xf[nbr[4]] += f1 * dx + f2 * rx
            Yf[nbr[4]] += f1 * dy + f2 * ry
    return np.stack([X[1:-1, 1:-1].ravel(), Y[1:-1, 1:-1].ravel()], axis=1)
