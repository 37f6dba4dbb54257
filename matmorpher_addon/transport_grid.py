# SPDX-License-Identifier: GPL-3.0-or-later
r"""Transport grid: the elastic sparse ICP solve of paper §4.2 (docs/design/formulas.md, transport grid). Uses no bpy.

The forward map :math:`f:[0,1]^2\to[0,1]^2` from material A to material B is the
piecewise-bilinear interpolation of an :math:`N\times N` grid of vertices
:math:`v_{kl}` (rest position :math:`(k/(N-1), l/(N-1))` in UV). Given contour
points :math:`P=\{p_i\}` of A and :math:`Q=\{q_j\}` of B, every outer iteration
:math:`t = 1..T` minimises the quadratic energy

.. math::

    E_t(\mathbf v) = \sum_i \sum_{j \in kNN(f_{t-1}(p_i))} w_{ij}\,
        \lVert A_i \mathbf v - q_j \rVert^2
      + \lambda \sum_{k,l} a_{kl}\,\lVert \Delta v_{kl} \rVert^2
      + \mu\, E_\partial(\mathbf v),

    w_{ij} = \omega_{ij}\, e^{-d_{ij}^2/\kappa}\, \max(\varepsilon, d_{ij})^{s-2},
    \qquad d_{ij} = \lVert f_{t-1}(p_i) - q_j \rVert,

where :math:`A_i` holds the bilinear coordinates of :math:`p_i` in the *rest* grid,
:math:`\Delta v_{kl} = v_{k+1,l}+v_{k-1,l}+v_{k,l+1}+v_{k,l-1}-4v_{kl}` is the
4-point Laplacian, and (periodic boundary, the default) off-grid indices wrap with
the ±1 offset of the periodic continuation (:math:`x_{-1,l} = x_{N-2,l}-1`,
:math:`x_{N,l} = x_{1,l}+1`, same for :math:`y` along :math:`l`), and

.. math::

    E_\partial = \sum_l x_{0,l}^2 + (x_{N-1,l}-1)^2 + \sum_k y_{k,0}^2 + (y_{k,N-1}-1)^2

holds the edges sliding (corners fixed). ``boundary="tileable"`` adds
:math:`(y_{0,l}-y_{N-1,l})^2 + (x_{k,0}-x_{k,N-1})^2`; ``boundary="fixed"`` is
eq. (3) of the paper with every boundary vertex held at rest and the Laplacian on
interior vertices only. After the solve the working grid advects by
:math:`\delta = t/T` towards the solution, :math:`f_t = f_{t-1} + \delta(\hat f_t - f_{t-1})`,
and the k nearest neighbours are recomputed. x and y decouple: two
:math:`N^2`-unknown systems that share everything but the boundary rows.

Weightings (:attr:`TransportSettings.weighting`):

``"authors"``
    The authors' program, reproduced faithfully: each fit row is *multiplied* by
    :math:`r_{ij} = e^{-d^2/\kappa}(d^2+\varepsilon)^{(s-2)/2}`, so
    :math:`\omega_{ij}` makes :math:`w_{ij} = r_{ij}^2`, :math:`a_{kl}=1`, and the
    advection step is computed with an integer division (so the grid never
    advects before the last iteration). It folds on real pairs: near matched
    points :math:`r^2 \approx 5\cdot10^5` swamps :math:`\lambda`.
``"normalized"`` (default)
    Fold-free by construction, and registering better than the authors' weights:

    1. *Normalised per-point weights.* Per point, the L^s weights
       :math:`e^{-d^2/\kappa}\max(\varepsilon,d)^{s-2}` are normalised over its k
       neighbours, so each point pulls towards the L^s-weighted mean of its
       neighbours with weight :math:`\beta\, c_i`: :math:`\beta` =
       :attr:`TransportSettings.data_weight` and a confidence
       :math:`c_i = \min(1, (\max(\varepsilon,d_{i1})/\sigma)^{s-2})\,e^{-d_{i1}^2/\kappa}`
       from the nearest distance :math:`d_{i1}` that keeps the L^s robustness to
       outliers without the :math:`5\cdot10^5` dynamic range of the authors' factor.
    2. *Reverse correspondences.* Every :math:`q_j` also pulls the moved point
       nearest to it (weight :attr:`TransportSettings.reverse_weight` times
       :math:`\min(1, |P|/|Q|)`, same normalised form; recomputed every
       :attr:`TransportSettings.reverse_every` iterations), so structures of B that no point of A chose are covered
       instead of the points of A collapsing onto a few targets.
    3. *Fold-free projection between iterations.* The advected grid
       :math:`f_{t-1} + \delta(\hat f_t - f_{t-1})` is projected: every cell that
       would fold gets the largest fraction of its step that keeps its four corner
       Jacobians above :attr:`TransportSettings.fold_margin` (the smallest root of
       one quadratic per corner), each vertex takes the smallest fraction of its
       cells, until no cell folds. Starting from the identity, every iterate — and
       so the result — is fold-free; cells far from conflicts keep their full step.
    4. *Fold-free relaxation.* The projection alone stops whole neighbourhoods short
       where the solution folds (facade → mossy_bricks: the last four steps kept 5–22%
       of their length; sparse-target pairs stalled 10–62% above the authors'). In the
       last :attr:`TransportSettings.relax_iterations` iterations the projected grid
       then gets :attr:`TransportSettings.relax_sweeps` sweeps of a constrained,
       over-relaxed (:attr:`TransportSettings.relax_omega`) Gauss–Seidel on
       :math:`\lVert v - \tilde v_t\rVert_H^2` (:math:`\tilde v_t` the advected
       solution, H the system's own matrix): one vertex colour (k mod 2, l mod 2) at a
       time, each vertex moves towards its minimiser with the others held, as far as
       the 12 corner Jacobians that depend on it stay above the margin — affine in that
       vertex, so the bound is exact and the grid never folds — and slides along the
       constraint it reached for the rest of its step (without the slide the gain
       halves). Compressed regions thus reach their targets around a conflict instead
       of freezing, which also lets a stronger data term pay (``data_weight`` 3000;
       with the projection alone 1000 was best, stronger pulls only stopped it shorter).

    Measured on the 15 pairs of the six shared 1K materials (height contours, 11k–120k
    points, N = 128, T = 10, ``tests/benchmarks/bench_transport.py --all-pairs``): 0
    folds on every pair (min Jacobian = the margin), symmetric registration 0.50–0.94×
    the authors' (median 0.72), whose grids fold on 21–65% of their cells. Without the
    relaxation (``relax_sweeps=0``, ``data_weight=1000``): median 0.86 and 1.10–1.62× the
    authors' on the five sparse-target pairs (→ mossy_bricks, → chainmail). The
    relaxation costs about 0.1 s of the 46k + 49k benchmark (+12% CPU, measured A/B on
    the loaded 2-core machine).

    Optionally (``repair_rounds > 0``) the last iteration is first re-solved with
    λ raised around would-be folds (the product notes' "raise λ and re-solve", locally; off by
    default: on facade → mossy_bricks 2 rounds registered 13% worse than the projection
    alone, 2.7× worse when repairing every iteration). Any
    fold left is reported in the result (``folds``, ``min_jacobian``) and warned
    about, never passed on silently.

The two systems (x and y share the data and Laplacian part S; only the
boundary rows differ) are solved together by conjugate gradients preconditioned
with a Galerkin multigrid V-cycle on the grid (bilinear prolongation, Chebyshev–
Jacobi smoothing with a Gershgorin bound, SuperLU on the 16×16 coarsest grid),
warm-started from the previous iteration; intermediate iterations only reduce
the warm start's residual tenfold (their kNN change anyway), the last one goes
to ``tol``. The Laplacian/boundary part is assembled once; each iteration only
scatters the new data weights into the fixed sparsity pattern. ``solver="direct"``
uses SciPy's SuperLU instead (slow; for tests and comparisons). The k nearest
neighbours come from one ``cKDTree`` of Q (built once) with a cache that reuses each
point's k+6 candidates while an exact test proves them sufficient. Where Numba is
installed, refreshing those candidates and the normalised data term run as compiled
kernels (``transport_jit``: the same neighbours, float64 weights): 0.84 s instead of
~1.04 s on the 46k + 49k benchmark (same registration, 0 folds).

Coarse-to-fine in points (normalised weighting): only the last solve (δ = 1) sets
the result, the earlier ones only bring f(P) near its targets. The first
T − ``fine_iterations`` iterations therefore use every ``coarse_stride``-th point of
P and of Q (contour points are ordered along their curves, so this is an even
subsample), with the data and reverse weights scaled by the subsampling factor so
that the balance with λ is kept; sets below ``coarse_min_points`` are not
subsampled. When the full set starts, each new point borrows the kNN candidates
of its curve neighbour (still exact); the coarse solves stop at a residual reduction
of ``coarse_reduction``. The bilinear rows of the points at rest never
change: A, Aᵀ and the per-cell sums of w_a·w_b are sparse matrices built once per
point level, so Σ_i W_i A_iᵀA_i is one sparse product and one fixed scatter per
iteration.

References
----------
Gauthier, Thiery, Boubekeur: *MatMorpher: A Morphing Operator for SVBRDFs*,
EGSR 2021, §4.2, eqs. (1)–(4).
"""

from __future__ import annotations

import functools
import logging
import time
import types
import warnings
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from . import jit as _jit
from . import notices
from . import transport_jit as _tkernels
from .errors import Cancelled, MatMorpherError
from .fold_free import path_safe_step
from .grid_geometry import (DistortionReport, distortion_report, identity_grid, singular_values,
                            triangle_jacobians)
from .transport_distortion import DistortionTerm
from .transport_solver import _LinearSolver
from .inverse_warp import evaluate_grid  # one bilinear f(uv) for the whole engine

__all__ = [
    "TransportSettings", "TransportResult", "solve_transport", "identity_grid",
    "transport_between", "grid_jacobians", "evaluate_grid", "invert_grid",
    "symmetric_registration",
]

log = logging.getLogger(__name__)

Progress = Optional[Callable[[float, str], Optional[bool]]]

BOUNDARIES = ("periodic", "tileable", "fixed")
DIRECTIONS = ("a2b", "b2a", "auto")
WEIGHTINGS = ("normalized", "authors")
SOLVERS = ("multigrid", "direct")
ENERGIES = ("distortion", "laplacian")


@dataclass
class TransportSettings:
    """Settings of the transport solve (defaults: the authors' published ones, docs/design/formulas.md)."""

    grid_size: int = 128
    """N, vertices per side of the grid."""
    lam: float = 200.0
    """λ, weight of the Laplacian regularity term."""
    mu: float = 4000.0
    """μ, penalty weight of the boundary terms."""
    k: int = 10
    """nearest neighbours in Q of each moved point."""
    s: float = 0.1
    """exponent of the L^s fit norm, in (0, 2]; s < 1 is robust to outliers."""
    eps: float = 1e-3
    """ε, floor of the distance in the L^s reweighting (UV units)."""
    iterations: int = 10
    """T, outer iterations (kNN recomputed and grid advected by t/T after each)."""
    boundary: str = "periodic"
    """"periodic" (harmonic wrap + sliding edges), "tileable" (+ tile coupling) or "fixed"."""
    kernel: float = 0.001
    """κ of the Gaussian localisation kernel exp(-d²/κ) (UV units squared)."""
    direction: str = "a2b"
    """"a2b", "b2a" (solved B→A, returned inverted as A→B) or "auto" (lower deformation energy)."""
    weighting: str = "normalized"
    """"normalized" (fold-free, the default) or "authors" (faithful reproduction, folds)."""
    data_weight: float = 3000.0
    """global strength of the normalised fit term (per point, relative to λ); "normalized" only.
    (1000 without the fold-free relaxation: stronger pulls only made the projection stop shorter.)"""
    confidence_scale: float = 0.01
    """σ of the per-point confidence (UV units): points nearer than σ to Q get full weight."""
    reverse_weight: float = 1.0
    """weight of the reverse correspondences (each q_j pulls its nearest moved point); "normalized" only."""
    reverse_every: int = 2
    """recompute the reverse pairs every this many iterations (always in the first and the last)."""
    energy: str = "distortion"
    """regularity energy: "distortion" (symmetric-Dirichlet barrier on every triangle plus λ's
    Laplacian, the default) or "laplacian" (the paper's Laplacian alone); "normalized" only."""
    stiffness: float = 1000.0
    """β, weight of the distortion energy (energy="distortion")."""
    stiffness_start: float = 10.0
    """the distortion weight of the first iteration is stiffness × this, decaying geometrically to
    stiffness in the last (stiff first, softer at the end)."""
    reference_points: int = 50000
    """energy="distortion": the data and reverse weights are scaled by reference_points / |P|, so
    that β and λ mean the same for sparse and dense contour sets (0: off)."""
    area_bound: float = 3.6
    """hard bound of the area ratio: det J ∈ [1/area_bound, area_bound] on every triangle (0: none)."""
    anisotropy_bound: float = 7.5
    """hard bound of the anisotropy σ₁/σ₂ of every triangle's J (0: none)."""
    max_rotation: float = 45.0
    """largest local rotation (degrees) the distortion energy takes for free."""
    fold_margin: float = 0.05
    """smallest det((1−α) I + α J) any triangle may reach for any α in [0, 1] (identity = 1): the
    grid is fold-free along the whole morph path with this margin; "normalized" only."""
    relax_sweeps: int = 3
    """fold-free Gauss–Seidel sweeps on the energy after the projection (0: off); energy="laplacian"
    only (with the distortion energy it changed registration by < 1% on five pairs)."""
    relax_iterations: int = 3
    """the last this-many outer iterations get the fold-free relaxation."""
    relax_omega: float = 1.8
    """over-relaxation factor of the relaxation's Gauss–Seidel steps (1: plain Gauss–Seidel)."""
    repair_rounds: int = 0
    """extra re-solves of the last iteration that raise λ around cells that would fold (0: projection only)."""
    repair_radius: int = 2
    """dilation (in cells) of a folded neighbourhood whose Laplacian weight is raised."""
    fold_repair_factor: float = 4.0
    """factor applied to the local Laplacian weight of a folded neighbourhood per repair round."""
    repair_each_iteration: bool = False
    """repair in every outer iteration (True) or only in the last one."""
    solver: str = "multigrid"
    """"multigrid" (PCG with a multigrid preconditioner) or "direct" (SuperLU)."""
    tol: float = 1e-6
    """relative residual at which the iterative solver stops (last iteration and repairs)."""
    intermediate_reduction: float = 0.1
    """intermediate outer iterations stop once the warm start's residual is reduced by this factor."""
    coarse_stride: int = 3
    """coarse-to-fine in points: the first iterations use every this-many-th point of P and of Q (1: off)."""
    fine_iterations: int = 2
    """the last this-many outer iterations use all points (the earlier ones the coarse subsample)."""
    coarse_min_points: int = 20000
    """a point set is subsampled in the coarse iterations only when it has at least this many points."""
    coarse_reduction: float = 0.3
    """residual reduction of the coarse iterations' solves (they only guide the kNN of the fine ones)."""


@dataclass
class TransportResult:
    """The forward map f at the grid vertices and the solve's report."""

    target: np.ndarray
    """(N, N, 2) float64, target[l, k] = f(v_kl), v_kl = (k/(N-1), l/(N-1)) in UV."""
    energy: list[float] = field(default_factory=list)
    """energy E_t of each outer iteration at its solution."""
    points_used: tuple[int, int] = (0, 0)
    """(n, m): points of P and Q used."""
    time_s: float = 0.0
    min_jacobian: float = 1.0
    """smallest corner Jacobian determinant of any grid cell (identity = 1); > 0 means no fold."""
    folds: int = 0
    """number of grid cells with a corner Jacobian ≤ 0."""
    direction: str = "a2b"
    """direction actually solved and kept ("a2b" or "b2a")."""
    deformation_energy: float = 0.0
    """Σ‖Δv‖² of the solved grid (periodic Laplacian), the criterion of direction="auto"."""
    registration: float = 0.0
    """symmetric mean distance between f(P) and Q (UV units): mean of f(P)→Q and Q→f(P)."""
    registration_identity: float = 0.0
    """the same distance before the solve (f = identity)."""
    repairs: int = 0
    """re-solves spent on fold repair."""
    solver_iterations: list[int] = field(default_factory=list)
    """conjugate-gradient iterations per linear solve (multigrid solver)."""
    knn_requeried: list[int] = field(default_factory=list)
    """points whose k nearest neighbours needed a new kd-tree query, per iteration (the rest were cached)."""
    timings: dict[str, float] = field(default_factory=dict)
    """wall seconds per phase (setup, knn, reverse_knn, weights, assemble, solve, folds, relax, report)."""
    warnings: list[str] = field(default_factory=list)
    path_min_jacobian: float = 1.0
    """smallest det((1−α) I + α J) over every α ∈ [0, 1] and every triangle of both splits of every
    cell (identity = 1): > 0 means no frame of the morph folds; the solver keeps it ≥ fold_margin."""
    distortion: DistortionReport | None = None
    """area ratios, anisotropy and the α-path minimum per triangle (:mod:`.grid_geometry`)."""
    quality: float = 0.0
    """what direction="auto" minimises: registration / registration_identity × (1 + RMS of the log
    area ratio and log anisotropy over the triangles); lower is better."""


def morph_quality(registration_ratio: float, target: np.ndarray) -> float:
    """Registration relative to the identity, times 1 + the RMS log distortion of the grid's triangles
    (√ mean((log det J)² + (log σ₁/σ₂)²)): a well-aligned transport that does not crush or shear."""
    J = triangle_jacobians(target)
    s1, s2 = singular_values(J)
    det = s1 * s2
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.log(np.maximum(det, 1e-12)) ** 2 + np.log(np.maximum(s1, 1e-12) / np.maximum(s2, 1e-12)) ** 2
    return float(registration_ratio) * (1.0 + float(np.sqrt(d.mean())))


def _finish_report(result: "TransportResult") -> None:
    """Fill the path minimum, the distortion report and the quality score from the grid."""
    result.distortion = distortion_report(result.target)
    result.path_min_jacobian = result.distortion.path_min_jacobian
    ratio = result.registration / result.registration_identity if result.registration_identity > 0 else 1.0
    result.quality = morph_quality(ratio, result.target)


# ----------------------------------------------------------------------------- grid helpers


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


def grid_jacobians(target: np.ndarray) -> np.ndarray:
    """Corner Jacobian determinants of every cell, shape (N-1, N-1, 4), identity = 1.

    A bilinear cell is one-to-one iff its four corner determinants are positive,
    i.e. iff all four triangles of its two triangulations keep a positive signed area.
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


def _cell_min_jacobian(target: np.ndarray) -> np.ndarray:
    """``grid_jacobians(target).min(axis=-1)`` (N-1, N-1) from shared edge vectors, without the stack."""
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


def _fold_report(target: np.ndarray) -> tuple[float, int, np.ndarray]:
    jac = grid_jacobians(target)
    cell_min = jac.min(axis=-1)
    return float(cell_min.min()), int((cell_min <= 0).sum()), cell_min <= 0


def symmetric_registration(fp: np.ndarray, Q: np.ndarray, tree_q: cKDTree | None = None,
                           d1: np.ndarray | None = None) -> float:
    """Symmetric mean distance: (mean_i min_j ‖f(p_i)-q_j‖ + mean_j min_i ‖q_j-f(p_i)‖) / 2.

    ``d1``: the distances f(p_i) → Q when already known."""
    if len(fp) == 0 or len(Q) == 0:
        return 0.0
    if d1 is None:
        tree_q = tree_q if tree_q is not None else cKDTree(Q)
        d1, _ = tree_q.query(fp, k=1, workers=-1)
    d2, _ = cKDTree(fp, balanced_tree=False, compact_nodes=False).query(Q, k=1, workers=-1)
    return 0.5 * (float(d1.mean()) + float(d2.mean()))


# ----------------------------------------------------------------------------- operators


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
def _grid_operators(N: int, boundary: str, mu: float) -> dict:
    """The fixed operators of an (N, boundary, μ) grid: Laplacian stencil, boundary penalties and
    the sparsity pattern of the normal matrix with its scatter slots (read-only, shared by solves)."""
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


class _Problem:
    """Everything about one (N, boundary, λ, μ, points P) that stays fixed over the iterations."""

    def __init__(self, P: np.ndarray, settings: TransportSettings):
        N = int(settings.grid_size)
        self.N, self.n = N, N * N
        self.settings = settings
        # Everything that depends on the grid alone (N, boundary, μ) is built once per process.
        self.__dict__.update(_grid_operators(N, settings.boundary, float(settings.mu)))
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
    """Fixed sparse operators of a subset of P: bilinear rows A (points × vertices), Aᵀ, and the
    per-cell sums of the 16 products w_a w_b (cells·16 × points), so Σ_i W_i A_iᵀA_i is two sparse
    products and one scatter per iteration (the bilinear coordinates at rest never change)."""

    def __init__(self, prob: "_Problem", rows: np.ndarray | None):
        N, n = prob.N, prob.n
        idx, w = (prob.idx, prob.w) if rows is None else (prob.idx[rows], prob.w[rows])
        m = len(idx)
        self.rows = rows
        self.A = sp.csr_matrix((w.ravel(), idx.ravel(), np.arange(0, 4 * m + 1, 4)), shape=(m, n))
        self.AT = self.A.T.tocsr()
        cell = (idx[:, 0] // N) * (N - 1) + idx[:, 0] % N
        ww = (w[:, :, None] * w[:, None, :]).reshape(m, 16)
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
        self.cellsum = sp.csr_matrix((data, indices, indptr), shape=(nc * 16, m))
        self._slots = prob._cell_slots.ravel()
        self._nslots = len(prob.pattern.data)

    def scatter_data(self, cellw: np.ndarray) -> np.ndarray:
        return np.bincount(self._slots, weights=cellw, minlength=self._nslots)


# ----------------------------------------------------------------------------- the solve


class _NeighbourCache:
    """Exact k nearest neighbours of moving query points, reusing earlier kd-tree answers.

    Each query point keeps the ``kc > k`` nearest targets of the position it was
    last queried at (centre x0, radius r = distance to the kc-th). At a new
    position x, with shift σ = ‖x - x0‖ and d_k the k-th smallest distance among
    the kept candidates, every target within d_k of x lies within d_k + σ ≤ r of
    x0, i.e. among the candidates: the answer is exact. Points failing the test
    (or never queried) are queried again. Queries may be for any subset ``rows``
    of the n points (coarse-to-fine iterations); distances are computed in float32
    (returned as float64).
    """

    def __init__(self, k: int, n: int, extra: int = 6):
        self.k = k
        self.n = n
        self.extra = extra
        self.cand = None
        self.requeried: list[int] = []

    def forward(self, tree: cKDTree, X: np.ndarray, targets: np.ndarray,
                rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        k = self.k
        kc = min(k + self.extra, tree.n)
        if self.cand is None:
            self.tx = targets[:, 0].astype(np.float32)
            self.ty = targets[:, 1].astype(np.float32)
            self.cand = np.zeros((self.n, kc), dtype=np.int32)
            self.radius = np.full(self.n, -1.0, dtype=np.float32)   # never queried: always fails
            self.x0 = np.zeros((self.n, 2), dtype=np.float32)
        rows = np.arange(self.n) if rows is None else rows
        X32 = X.astype(np.float32)
        radius = self.radius[rows]
        fresh = radius < 0
        if fresh.all():
            bad = np.arange(len(rows))
            d2 = np.empty((len(rows), kc), dtype=np.float32)
            cand = np.empty((len(rows), kc), dtype=np.int32)
        else:
            cand, d2, bad = self._refresh(X32, rows, radius, fresh, k, tree.n)
        if len(bad):
            d, j = tree.query(X[bad], k=kc, workers=-1 if len(bad) >= _THREADED_QUERY else 1)
            if kc == 1:
                d, j = d[:, None], j[:, None]
            cand[bad] = j
            d2[bad] = d * d
            rb = rows[bad]
            self.x0[rb] = X32[bad]
            self.radius[rb] = d[:, -1]
        self.cand[rows] = cand
        self.requeried.append(len(bad))
        j = cand[:, :k]
        # the float32 distances that chose the neighbours (the weights are float32 anyway):
        # no second gather of the targets
        d = np.sqrt(d2[:, :k], dtype=np.float64)
        return d, j

    def _refresh(self, X32, rows, radius, fresh, k, n_targets):
        """The cached candidates of ``rows`` at the points X32, sorted by (distance², index), their
        float32 distances², and the rows whose k nearest may lie outside the candidates."""
        cand = self.cand[rows]
        if _use_kernels():
            # the same arithmetic and order as the NumPy code below, in one compiled loop per point
            d2 = np.empty(cand.shape, np.float32)
            badm = np.empty(len(rows), np.bool_)
            if _try_kernel(_tkernels.refresh_candidates, self.tx, self.ty, cand, X32, self.x0[rows], radius, k,
                           n_targets, d2, badm):
                return cand, d2, np.nonzero(badm)[0]
            cand = self.cand[rows]
        kc = cand.shape[1]
        shift = np.sqrt(((X32 - self.x0[rows]) ** 2).sum(1))
        d2 = (self.tx[cand] - X32[:, :1]) ** 2 + (self.ty[cand] - X32[:, 1:]) ** 2
        # sort each row by distance, carrying the candidate along: non-negative float32 bits
        # order like the floats, so one sort of (d² bits << 32 | index) sorts both
        key = (d2.view(np.uint32).astype(np.uint64) << np.uint64(32)) | cand.view(np.uint32)
        key.sort(axis=1)
        d2 = (key >> np.uint64(32)).astype(np.uint32).view(np.float32)
        cand = (key & np.uint64(0xFFFFFFFF)).astype(np.uint32).view(np.int32)
        bad = np.nonzero(fresh | ((np.sqrt(d2[:, k - 1]) + shift > radius * (1 - 1e-5))
                                  & (kc < n_targets)))[0]
        return cand, d2, bad

    def seed(self, donor: np.ndarray) -> None:
        """Points never queried borrow the candidates, centre and radius of ``donor[i]`` (a
        queried point nearby, e.g. its neighbour along the curve): still exact, since the test
        only needs the candidates to be the kc nearest of *some* centre x0 with radius r."""
        if self.cand is None:
            return
        new = np.nonzero(self.radius < 0)[0]
        src = donor[new]
        ok = self.radius[src] >= 0
        new, src = new[ok], src[ok]
        self.cand[new] = self.cand[src]
        self.x0[new] = self.x0[src]
        self.radius[new] = self.radius[src]

    def nearest(self, tree: cKDTree, X: np.ndarray) -> np.ndarray:
        """Exact distance of every point X (all n) to its nearest target, from the candidates."""
        X32 = X.astype(np.float32)
        d2 = ((self.tx[self.cand] - X32[:, :1]) ** 2 + (self.ty[self.cand] - X32[:, 1:]) ** 2).min(axis=1)
        d = np.sqrt(d2).astype(np.float64)
        shift = np.sqrt(((X32 - self.x0) ** 2).sum(1))
        bad = np.nonzero((d + shift > self.radius * (1 - 1e-5)) & (self.cand.shape[1] < tree.n))[0]
        if len(bad):
            d[bad] = tree.query(X[bad], k=1, workers=-1)[0]
        return d


_CACHE_EXTRA = 6
def _use_kernels() -> bool:
    """The one kernel policy (``jit.available``): compiled where Numba works, else the NumPy code."""
    return _jit.available()


def _try_kernel(fn, *args):
    """``fn(*args)`` (True where it returns nothing), or False after a kernel failure, which is
    logged and switches the kernels off for this process: the caller then runs its NumPy code."""
    try:
        out = _jit.call(fn, *args)
    except _jit.KernelFailure as exc:
        _jit.fall_back(log, "transport", exc)
        return False
    return True if out is None else out



_THREADED_QUERY = 4000
"""kd-tree queries of fewer points run on one thread (starting the worker threads costs more)."""


def _check_settings(settings: TransportSettings) -> None:
    s = settings
    try:
        N = int(s.grid_size)
    except (TypeError, ValueError):
        raise MatMorpherError(f"grid size {s.grid_size!r}: must be an integer ≥ 2") from None
    if N != s.grid_size or N < 2:
        raise MatMorpherError(f"grid size N = {s.grid_size}: must be an integer ≥ 2 (default 128)")
    checks = [
        (np.isfinite(s.lam) and s.lam > 0, f"lambda (λ) = {s.lam}: must be > 0 (default 200)"),
        (np.isfinite(s.mu) and s.mu > 0, f"mu (μ) = {s.mu}: must be > 0 (default 4000)"),
        (int(s.k) == s.k and s.k >= 1, f"k = {s.k}: the number of nearest neighbours must be an integer ≥ 1 (default 10)"),
        (np.isfinite(s.s) and 0 < s.s <= 2, f"s = {s.s}: the L^s exponent must be in (0, 2] (default 0.1)"),
        (np.isfinite(s.eps) and s.eps > 0, f"eps (ε) = {s.eps}: must be > 0 (default 1e-3)"),
        (int(s.iterations) == s.iterations and s.iterations >= 1,
         f"iterations T = {s.iterations}: must be an integer ≥ 1 (default 10)"),
        (np.isfinite(s.kernel) and s.kernel > 0, f"kernel κ = {s.kernel}: must be > 0 (default 0.001)"),
        (s.boundary in BOUNDARIES, f"boundary {s.boundary!r}: use one of {', '.join(BOUNDARIES)}"),
        (s.direction in DIRECTIONS, f"direction {s.direction!r}: use one of {', '.join(DIRECTIONS)}"),
        (s.weighting in WEIGHTINGS, f"weighting {s.weighting!r}: use one of {', '.join(WEIGHTINGS)}"),
        (s.solver in SOLVERS, f"solver {s.solver!r}: use one of {', '.join(SOLVERS)}"),
        (np.isfinite(s.data_weight) and s.data_weight > 0, f"data_weight = {s.data_weight}: must be > 0"),
        (np.isfinite(s.confidence_scale) and s.confidence_scale > 0,
         f"confidence_scale = {s.confidence_scale}: must be > 0"),
        (np.isfinite(s.fold_margin) and 0 <= s.fold_margin < 1,
         f"fold_margin = {s.fold_margin}: must be in [0, 1)"),
        (s.energy in ENERGIES, f"energy {s.energy!r}: use one of {', '.join(ENERGIES)}"),
        (np.isfinite(s.stiffness) and s.stiffness > 0, f"stiffness = {s.stiffness}: must be > 0 (default 1000)"),
        (int(s.reference_points) == s.reference_points and s.reference_points >= 0,
         f"reference_points = {s.reference_points}: must be an integer ≥ 0 (0: off)"),
        (np.isfinite(s.area_bound) and (s.area_bound == 0 or s.area_bound > 1),
         f"area_bound = {s.area_bound}: must be > 1 (0: no bound)"),
        (np.isfinite(s.anisotropy_bound) and (s.anisotropy_bound == 0 or s.anisotropy_bound > 1),
         f"anisotropy_bound = {s.anisotropy_bound}: must be > 1 (0: no bound)"),
        (np.isfinite(s.stiffness_start) and s.stiffness_start >= 1,
         f"stiffness_start = {s.stiffness_start}: must be ≥ 1 (1: no continuation)"),
        (np.isfinite(s.max_rotation) and 0 <= s.max_rotation <= 180,
         f"max_rotation = {s.max_rotation}: must be in [0, 180] degrees"),
        (int(s.relax_sweeps) == s.relax_sweeps and s.relax_sweeps >= 0,
         f"relax_sweeps = {s.relax_sweeps}: must be an integer ≥ 0 (0: no fold-free relaxation)"),
        (int(s.relax_iterations) == s.relax_iterations and s.relax_iterations >= 1,
         f"relax_iterations = {s.relax_iterations}: must be an integer ≥ 1"),
        (np.isfinite(s.relax_omega) and 0 < s.relax_omega < 2,
         f"relax_omega = {s.relax_omega}: must be in (0, 2) (1: plain Gauss–Seidel)"),
        (int(s.repair_rounds) == s.repair_rounds and s.repair_rounds >= 0,
         f"repair_rounds = {s.repair_rounds}: must be an integer ≥ 0"),
        (np.isfinite(s.fold_repair_factor) and s.fold_repair_factor > 1,
         f"fold_repair_factor = {s.fold_repair_factor}: must be > 1"),
        (np.isfinite(s.tol) and 0 < s.tol < 1, f"tol = {s.tol}: must be in (0, 1)"),
        (np.isfinite(s.intermediate_reduction) and 0 <= s.intermediate_reduction < 1,
         f"intermediate_reduction = {s.intermediate_reduction}: must be in [0, 1)"),
        (int(s.reverse_every) == s.reverse_every and s.reverse_every >= 1,
         f"reverse_every = {s.reverse_every}: must be an integer ≥ 1"),
        (np.isfinite(s.reverse_weight) and s.reverse_weight >= 0, f"reverse_weight = {s.reverse_weight}: must be ≥ 0"),
        (int(s.coarse_stride) == s.coarse_stride and s.coarse_stride >= 1,
         f"coarse_stride = {s.coarse_stride}: must be an integer ≥ 1 (1: no coarse iterations)"),
        (int(s.fine_iterations) == s.fine_iterations and s.fine_iterations >= 1,
         f"fine_iterations = {s.fine_iterations}: must be an integer ≥ 1"),
        (np.isfinite(s.coarse_reduction) and 0 <= s.coarse_reduction < 1,
         f"coarse_reduction = {s.coarse_reduction}: must be in [0, 1)"),
        (int(s.coarse_min_points) == s.coarse_min_points and s.coarse_min_points >= 0,
         f"coarse_min_points = {s.coarse_min_points}: must be an integer ≥ 0"),
    ]
    for ok, message in checks:
        if not ok:
            raise MatMorpherError(message)


def _as_points(X, name: str) -> np.ndarray:
    X = np.asarray(X, dtype=np.float64)
    if X.size == 0:
        return np.zeros((0, 2))
    if X.ndim != 2 or X.shape[1] != 2:
        raise MatMorpherError(f"point set {name}: expected an (n, 2) array of UV points, got shape {X.shape}")
    if not np.isfinite(X).all():
        raise MatMorpherError(f"point set {name}: contains NaN or infinite coordinates")
    if X.min() < -1e-9 or X.max() > 1 + 1e-9:
        raise MatMorpherError(f"point set {name}: coordinates must lie in [0, 1]² (UV); "
                              f"found range [{X.min():.4g}, {X.max():.4g}]")
    return np.clip(X, 0.0, 1.0)


def _report(progress: Progress, fraction: float, message: str) -> None:
    if progress is not None and progress(float(fraction), message) is False:
        raise Cancelled(f"transport solve cancelled ({message})")


def _weights(d: np.ndarray, settings: TransportSettings, scale: float = 1.0) -> np.ndarray:
    """Per-neighbour weights w_ij (n, k) of the data term, by weighting scheme (times ``scale``;
    float32 for the normalised weighting)."""
    s = settings
    d2 = (d * d).astype(np.float32)   # weights need no double precision; float32 exp/log are twice as fast
    if s.weighting == "authors":
        # r = exp(-d²/κ) (d² + ε)^((s-2)/2), squared: one exp for both factors.
        return np.exp(-2.0 * d2.astype(np.float64) / s.kernel + (s.s - 2.0) * np.log(d2.astype(np.float64) + s.eps))
    # exp(-d²/κ) max(ε, d)^(s-2), normalised over the k neighbours of each point.
    w = np.exp(-d2 / s.kernel + 0.5 * (s.s - 2.0) * np.log(np.maximum(s.eps * s.eps, d2)))
    tot = w.sum(axis=1, keepdims=True)
    tot[tot == 0] = 1.0
    d1 = d[:, :1] if d.shape[1] == 1 else d.min(axis=1, keepdims=True)
    conf = np.minimum(1.0, (np.maximum(s.eps, d1) / s.confidence_scale) ** (s.s - 2.0)) * np.exp(-(d1 ** 2) / s.kernel)
    return (w * ((s.data_weight * scale) * conf / tot)).astype(np.float64)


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


def _vertex_mask_from_cells(cells: np.ndarray, N: int, radius: int) -> np.ndarray:
    v = np.zeros((N, N), bool)
    v[:-1, :-1] |= cells
    v[1:, :-1] |= cells
    v[:-1, 1:] |= cells
    v[1:, 1:] |= cells
    return _dilate(v, radius)


def _safe_fraction(v_old: np.ndarray, step: np.ndarray, N: int, margin: float,
                   cells: np.ndarray) -> np.ndarray:
    """For the cells (l, k) listed in ``cells`` (m, 2), the largest s in [0, 1] keeping all
    four corner Jacobians of v_old + s·step ≥ margin (smallest positive root per corner)."""
    h2 = (1.0 / (N - 1)) ** 2
    l, k = cells[:, 0], cells[:, 1]
    base = l * N + k
    corners = np.stack([base, base + 1, base + N + 1, base + N], axis=1)        # counter-clockwise
    V, D = v_old[corners], step[corners]                                          # (m, 4, 2)
    nxt, prv = np.roll(V, -1, axis=1), np.roll(V, 1, axis=1)
    dn, dp = np.roll(D, -1, axis=1), np.roll(D, 1, axis=1)
    e1, e2 = nxt - V, prv - V            # edges to the next and previous corner
    d1, d2 = dn - D, dp - D

    def cross(a, b):
        return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]

    c0 = cross(e1, e2) / h2 - margin
    c1 = (cross(e1, d2) + cross(d1, e2)) / h2
    c2 = cross(d1, d2) / h2
    with np.errstate(divide="ignore", invalid="ignore"):
        disc = c1 * c1 - 4 * c2 * c0
        sq = np.sqrt(np.maximum(disc, 0.0))
        quad = np.abs(c2) > 1e-15
        r1 = np.where(quad, (-c1 - sq) / (2 * c2), np.where(c1 < 0, -c0 / c1, np.inf))
        r2 = np.where(quad, (-c1 + sq) / (2 * c2), np.inf)
        ok = ~quad | (disc >= 0)
        r1 = np.where(ok & (r1 > 0), r1, np.inf)
        r2 = np.where(ok & (r2 > 0), r2, np.inf)
    root = np.where(c0 <= 0, 0.0, np.minimum(r1, r2))
    return np.clip(root.min(axis=-1), 0.0, 1.0)


def _fold_free_step(v_old: np.ndarray, v_new: np.ndarray, N: int, margin: float) -> np.ndarray:
    """Fold-free projection of a step: vertices of cells that would fold take a shorter step.

    ``v_old`` must be fold-free (corner Jacobians > margin). Each folding cell
    gets the largest fraction of its step that keeps its corner Jacobians above
    ``margin`` (the smallest root of a quadratic per corner, times 0.9); each vertex
    takes the smallest fraction of its cells, repeated until no cell folds.
    """
    if _use_kernels():
        out = np.empty_like(v_new)
        try:
            rounds = _jit.call(_tkernels.fold_free_step, v_old, v_new, N, float(margin), out)
        except _jit.KernelFailure as exc:
            _jit.fall_back(log, "transport", exc)
        else:
            if rounds >= 0:
                return v_new if rounds == 0 else out
            notices.warn("transport: fold-free projection did not converge; falling back to the previous grid")
            return v_old
    step = v_new - v_old
    tau = np.ones(N * N)
    out = v_new
    for _ in range(60):
        cell_min = _cell_min_jacobian(out.reshape(N, N, 2))
        bad = np.argwhere(cell_min <= margin)
        if len(bad) == 0:
            return out
        frac = 0.9 * _safe_fraction(v_old, tau[:, None] * step, N, margin, bad)
        base = bad[:, 0] * N + bad[:, 1]
        for corner in (base, base + 1, base + N, base + N + 1):
            np.minimum.at(tau, corner, frac * tau[corner])
        tau[tau < 1e-4] = 0.0
        out = v_old + tau[:, None] * step
    notices.warn("transport: fold-free projection did not converge; falling back to the previous grid")
    return v_old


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


def _constrained_relax(v: np.ndarray, target: np.ndarray, H: tuple, frozen: np.ndarray, N: int,
                       margin: float, sweeps: int, omega: float = 1.0) -> np.ndarray:
    """Fold-free Gauss–Seidel on ‖v − target‖²_H (H = (S + B_x, S + B_y)), from a fold-free v.

    One vertex colour (l mod 2, k mod 2) at a time: vertices of one colour share no cell,
    so with the others held every corner Jacobian is affine in the one moving vertex of its
    cell. Each vertex of the colour moves towards the minimiser of the energy in it, as far
    as its (up to 12) dependent corner Jacobians stay ≥ 1.1·margin — an exact bound, so
    every iterate stays fold-free — then slides along the constraint that stopped it for the
    rest of its step. ``frozen`` (n, 2) marks the coordinates held by the boundary."""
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
    if _use_kernels():
        # the same steps, one compiled loop per colour (the 12 constraints per vertex in registers)
        dxy = np.empty((max(hi - lo for lo, hi in bounds), 2))
        ic, in_, ip = (np.ascontiguousarray(a, np.int64) for a in (i_c, i_n, i_p))
        ll, kk = np.divmod(np.arange(N * N), N)
        pad_of = (ll + 1) * (N + 2) + kk + 1
        args = [(nbr, dead, hx.indptr, hx.indices, hx.data, hy.indptr, hy.indices, hy.data, g0c,
                 step, free.astype(np.float64)) for nbr, dead, hx, hy, g0c, step, free in colours]
        done = True
        for _ in range(sweeps):
            for a in args:
                if not _try_kernel(_tkernels.relax_colour, Xf, Yf, pad_of, *a, ic, in_, ip, floor, tiny, dxy):
                    done = False
                    break
            if not done:
                break
        if done:
            return np.stack([X[1:-1, 1:-1].ravel(), Y[1:-1, 1:-1].ravel()], axis=1)
        # a kernel failure: start again from v in NumPy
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


def _distortion_bounds(s: TransportSettings) -> tuple[float, float, float] | None:
    """(area₀, area₁, K) for :func:`.fold_free.path_safe_step`, or None without bounds."""
    if not s.area_bound and not s.anisotropy_bound:
        return None
    area = float(s.area_bound) if s.area_bound else np.inf
    return (1.0 / area, area, float(s.anisotropy_bound) if s.anisotropy_bound else np.inf)


def _tick(timings: dict, name: str, since: float) -> float:
    now = time.perf_counter()
    timings[name] = timings.get(name, 0.0) + now - since
    return now


def _solve_one(P: np.ndarray, Q: np.ndarray, settings: TransportSettings, progress: Progress,
               frac0: float, frac1: float) -> TransportResult:
    """One direction: P (source) onto Q (target)."""
    t0 = time.perf_counter()
    s = settings
    N = int(s.grid_size)
    k = int(min(s.k, len(Q)))
    T = int(s.iterations)
    timings: dict[str, float] = {}
    clock = time.perf_counter()
    prob = _Problem(P, s)
    solver = _LinearSolver(N, s, prob.Bx, prob.By, cached_grid=True)
    tree = cKDTree(Q)
    Qx, Qy = np.ascontiguousarray(Q[:, 0]), np.ascontiguousarray(Q[:, 1])
    Q2 = Qx * Qx + Qy * Qy
    reg_fwd0 = reg_rev0 = None
    ir = None
    clock = _tick(timings, "setup", clock)
    cache = _NeighbourCache(k, len(P), extra=_CACHE_EXTRA)
    n_lap_rows = prob.L.shape[0]
    a = np.ones(n_lap_rows)
    # Laplacian rows are per vertex (periodic) or per interior vertex (fixed): map vertex mask -> rows.
    if s.boundary == "fixed":
        ll, kk = np.meshgrid(np.arange(N), np.arange(N), indexing="ij")
        interior = ((ll > 0) & (ll < N - 1) & (kk > 0) & (kk < N - 1)).ravel()
        row_vertex = np.nonzero(interior)[0]
    else:
        row_vertex = np.arange(N * N)
    lapvec = prob.lap_vector(a)
    v_cur = identity_grid(N).reshape(-1, 2)
    v_sol = v_cur.copy()
    frozen = np.zeros((N * N, 2), bool)
    for axis in (0, 1):
        frozen[prob.pins[axis][0], axis] = True
        for a_ids, b_ids in prob.couples[axis]:
            frozen[a_ids, axis] = frozen[b_ids, axis] = True
    energies: list[float] = []
    repairs = 0
    last_key = None
    authors = s.weighting == "authors"
    distortion = None
    if not authors and s.energy == "distortion":
        distortion = DistortionTerm(N, prob._cell_slots, len(prob.pattern.data), s.max_rotation)
    dist_coef = dist_rot = None
    bnd = _distortion_bounds(s)
    # Coarse-to-fine in points: only the last solve (δ = 1) sets the result, the earlier ones
    # bring the points near their targets; they run on every coarse_stride-th point of P and Q
    # (contour points are ordered along curves: an even subsample), weights scaled to match.
    stride = int(s.coarse_stride)
    coarse_upto = 0 if (authors or stride <= 1) else max(0, T - int(s.fine_iterations))
    sub_p = np.arange(0, len(P), stride) if (coarse_upto and len(P) >= s.coarse_min_points) else None
    sub_q = np.arange(0, len(Q), stride) if (coarse_upto and len(Q) >= s.coarse_min_points) else None
    if sub_p is None and sub_q is None:
        coarse_upto = 0
    rev_scale = min(1.0, len(P) / len(Q))
    ir_level, ir_start = None, 1
    for t in range(1, T + 1):
        _report(progress, frac0 + (frac1 - frac0) * (t - 1) / T, f"transport iteration {t}/{T}")
        delta = (t // T) if authors else t / T
        coarse = t <= coarse_upto
        rows = sub_p if coarse else None
        if t == coarse_upto + 1 and sub_p is not None:
            cache.seed((np.arange(len(P)) // stride) * stride)
        qrows = sub_q if coarse else None
        lev = prob.level(rows)
        scale_p = 1.0 if rows is None else len(P) / len(rows)
        scale_q = 1.0 if qrows is None else len(Q) / len(qrows)
        if distortion is not None and s.reference_points:
            # the data term's strength per point, not per material: β keeps its meaning
            scale_p *= s.reference_points / len(P)
            scale_q *= s.reference_points / len(P)
        fp = lev.A @ v_cur
        key = fp.tobytes() if authors else None
        if authors and key == last_key:
            # The authors' integer step leaves the grid at rest: the same system again.
            energies.append(energies[-1])
            v_cur = v_cur + delta * (v_sol - v_cur)
            continue
        last_key = key
        clock = time.perf_counter()
        d, j = cache.forward(tree, fp, Q, rows)
        clock = _tick(timings, "knn", clock)
        term = None
        if not authors and _use_kernels():
            term = _try_kernel(_tkernels.data_term, d, j, Qx, Qy, Q2, float(s.kernel), float(s.s), float(s.eps),
                               float(s.confidence_scale), float(s.data_weight * scale_p))
        if term:
            W, Cx_, Cy_, const_raw = term
            C = np.stack([Cx_, Cy_], axis=1)
        else:
            wij = _weights(d, s, scale_p)
            W = wij.sum(axis=1, dtype=np.float64)
            Wsafe = np.where(W > 0, W, 1.0)
            C = np.stack([(wij * Qx[j]).sum(1), (wij * Qy[j]).sum(1)], axis=1) / Wsafe[:, None]
            const_raw = float((wij * Q2[j]).sum())
        if t == 1:
            reg_fwd0 = float(d[:, 0].mean(dtype=np.float64))
        if not authors and s.reverse_weight > 0:
            # Reverse correspondences: every q_j pulls its nearest moved point.
            clock = _tick(timings, "weights", clock)
            Qr = Q if qrows is None else Q[qrows]
            level_key = (rows is None, qrows is None)
            if ir is None or ir_level != level_key or (t - ir_start) % s.reverse_every == 0 or t == T:
                dr, ir = cKDTree(fp, balanced_tree=False, compact_nodes=False).query(Qr, k=1, workers=-1)
                if ir_level != level_key:
                    ir_level, ir_start = level_key, t
            else:   # reuse the pairs, with distances at the current positions
                dr = np.sqrt((fp[ir, 0] - Qr[:, 0]) ** 2 + (fp[ir, 1] - Qr[:, 1]) ** 2)
            clock = _tick(timings, "reverse_knn", clock)
            if t == 1:
                reg_rev0 = float(dr.mean())
            wr = (s.reverse_weight * rev_scale) * _weights(dr[:, None], s, scale_q)[:, 0]
            nr = len(fp)
            Wr = np.bincount(ir, weights=wr, minlength=nr)
            Cr = np.stack([np.bincount(ir, weights=wr * Qr[:, 0], minlength=nr),
                           np.bincount(ir, weights=wr * Qr[:, 1], minlength=nr)], axis=1)
            const_raw += float((wr * (Qr ** 2).sum(1)).sum())
            Wt = W + Wr
            C = (W[:, None] * C + Cr) / np.where(Wt > 0, Wt, 1.0)[:, None]
            W = Wt
        const = const_raw - float((W * (C ** 2).sum(1)).sum())
        clock = _tick(timings, "weights", clock)
        rounds = 0 if authors or (t < T and not s.repair_each_iteration) else int(s.repair_rounds)
        if distortion is not None:
            # local step: barrier weights and rotations of the current grid (stiff first)
            beta = s.stiffness * s.stiffness_start ** ((T - t) / max(1, T - 1))
            # (of the current, projected grid: it is within the bounds, so the weights stay moderate
            # — from the unprojected solution they reached ~2000 and the solves took 4× the iterations —
            # and it registered better on four pairs)
            w_t, dist_rot = distortion.local_step(v_cur)
            dist_coef = 0.5 * beta * w_t
            dist_mat = distortion.matrix_data(dist_coef)
            dist_rhs = distortion.rhs(dist_coef, dist_rot)
        for rnd in range(rounds + 1):
            S = prob.matrix(W, lapvec, lev)
            bx, by = prob.rhs(W, C, a, lev)
            if distortion is not None:
                S.data += dist_mat
                bx, by = bx + dist_rhs[:, 0], by + dist_rhs[:, 1]
            clock = _tick(timings, "assemble", clock)
            x, y = solver.solve(S, bx, by, v_sol[:, 0], v_sol[:, 1],
                                reduction=0.0 if (t == T or authors) else
                                (max(s.intermediate_reduction, s.coarse_reduction) if coarse
                                 else s.intermediate_reduction),
                                refresh=(t == T or authors or t % 3 == 1 or rnd > 0 or t == coarse_upto + 1))
            v_sol = np.stack([x, y], axis=1)
            if not authors:
                v_sol = prob.enforce(v_sol)
            new_cur = v_cur + delta * (v_sol - v_cur)
            clock = _tick(timings, "solve", clock)
            if authors or rnd == rounds:
                break
            cell_min = _cell_min_jacobian(new_cur.reshape(N, N, 2))
            bad = cell_min <= s.fold_margin
            if not bad.any() or rnd == rounds:
                break
            vm = _vertex_mask_from_cells(bad, N, s.repair_radius).ravel()
            a[vm[row_vertex]] *= s.fold_repair_factor
            lapvec = prob.lap_vector(a)
            repairs += 1
        clock = _tick(timings, "folds", clock)
        e_t = prob.energy(v_sol, W, C, const, a, lev)
        if distortion is not None:
            e_t += distortion.energy(v_sol, dist_coef, dist_rot)
        energies.append(e_t)
        if not authors:
            advected = new_cur
            new_cur, converged = path_safe_step(v_cur, advected, N, s.fold_margin, bnd)
            if not converged:
                notices.warn("transport: fold-free projection did not converge; kept the previous grid")
            clock = _tick(timings, "folds", clock)
            if (new_cur is not advected and s.relax_sweeps and distortion is None
                    and t > T - s.relax_iterations):
                # The projection stopped vertices short of the advected solution: let them get
                # closer to it, in the system's own metric, around the conflicts (the relaxation
                # keeps the α = 1 corners; the path projection then keeps the whole path).
                relaxed = _constrained_relax(new_cur, advected, (S + prob.Bx, S + prob.By), frozen, N,
                                             s.fold_margin, int(s.relax_sweeps), float(s.relax_omega))
                new_cur, _ = path_safe_step(new_cur, relaxed, N, s.fold_margin, bnd)
                clock = _tick(timings, "relax", clock)
        clock = _tick(timings, "folds", clock)
        v_cur = new_cur
    clock = time.perf_counter()
    target = v_cur.reshape(N, N, 2)
    min_jac, folds, _ = _fold_report(target)
    lx = prob.L @ v_cur[:, 0] + prob.ox
    ly = prob.L @ v_cur[:, 1] + prob.oy
    result = TransportResult(
        target=target, energy=energies, points_used=(len(P), len(Q)), min_jacobian=min_jac, folds=folds,
        direction="a2b", deformation_energy=float((lx ** 2).sum() + (ly ** 2).sum()),
        repairs=repairs, solver_iterations=solver.iterations)
    fp = prob.level(None).A @ v_cur
    d1 = cache.nearest(tree, fp) if (cache.cand is not None and not (cache.radius < 0).any()) else None
    result.registration = symmetric_registration(fp, Q, tree, d1)
    if reg_fwd0 is not None and reg_rev0 is not None:
        result.registration_identity = 0.5 * (reg_fwd0 + reg_rev0)   # exact: iteration 1 queried at rest
    else:
        result.registration_identity = symmetric_registration(P, Q, tree)
    _tick(timings, "report", clock)
    result.timings = timings
    result.knn_requeried = cache.requeried
    result.time_s = time.perf_counter() - t0
    return result


# ----------------------------------------------------------------------------- inversion and entry points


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
    resampling at the rest vertices is not exactly. Returns ``(inverse (N, N, 2),
    max |g(u) - y|)`` with g evaluated piecewise-linearly on the same triangles.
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


def _distinct(X: np.ndarray) -> bool:
    return len(X) > 0 and bool((np.ptp(X, axis=0) > 1e-12).any())


def solve_transport(P, Q, settings: TransportSettings | None = None, progress: Progress = None) -> TransportResult:
    """Transport grid from contour points P of A to contour points Q of B (paper §4.2).

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) array_like
        Contour points in UV, [0, 1]².
    settings : TransportSettings
    progress : ``progress(fraction, message) -> bool | None``; returning False cancels.

    Returns
    -------
    TransportResult
        ``target`` (N, N, 2) with target[l, k] = f(v_kl), v_kl = (k/(N-1), l/(N-1)).

    Raises
    ------
    MatMorpherError
        Bad settings (naming the setting), both point sets empty, or a point set whose
        points all coincide.
    Cancelled
        When ``progress`` returns False.

    Examples
    --------
    >>> t = np.linspace(0.1, 0.9, 200)
    >>> P = np.stack([t, 0.5 + 0 * t], 1); Q = P + [0, 0.01]
    >>> r = solve_transport(P, Q, TransportSettings(grid_size=16, iterations=3))
    >>> r.folds
    0
    """
    t0 = time.perf_counter()
    s = settings if settings is not None else TransportSettings()
    _check_settings(s)
    P = _as_points(P, "P (source, material A)")
    Q = _as_points(Q, "Q (target, material B)")
    N = int(s.grid_size)
    if len(P) == 0 and len(Q) == 0:
        raise MatMorpherError("transport: both point sets are empty (no contours in A nor in B); "
                              "enable other contour channels (e.g. albedo, normal) or use other materials")
    for X, name in ((P, "P (material A)"), (Q, "Q (material B)")):
        if len(X) and not _distinct(X):
            raise MatMorpherError(f"transport: all {len(X)} points of {name} coincide at "
                                  f"({X[0, 0]:.4g}, {X[0, 1]:.4g}); a transport needs contours, not a single point")
    if len(P) == 0 or len(Q) == 0:
        side = "A" if len(P) == 0 else "B"
        msg = (f"transport: material {side} has no contour points; the transport grid is the identity "
               f"(the morph becomes a plain blend)")
        notices.warn(msg, stacklevel=2)
        tgt = identity_grid(N)
        return TransportResult(target=tgt, points_used=(len(P), len(Q)), time_s=time.perf_counter() - t0,
                               min_jacobian=1.0, folds=0, direction="a2b", warnings=[msg])
    _report(progress, 0.0, "transport: start")
    if s.direction == "a2b":
        result = _solve_one(P, Q, s, progress, 0.0, 1.0)
    else:
        half = s.direction == "auto"
        ab = _solve_one(P, Q, s, progress, 0.0, 0.5) if half else None
        ba = _solve_one(Q, P, s, progress, 0.5 if half else 0.0, 1.0)
        inv, resid = invert_grid(ba.target, s.fold_margin if s.weighting == "normalized" else 0.0,
                                 _distortion_bounds(s) if s.weighting == "normalized" else None)
        jmin, nf, _ = _fold_report(inv)
        ba_as_ab = TransportResult(
            target=inv, energy=ba.energy, points_used=(len(P), len(Q)), min_jacobian=jmin, folds=nf,
            direction="b2a", deformation_energy=ba.deformation_energy, repairs=ba.repairs,
            solver_iterations=ba.solver_iterations, timings=ba.timings)
        ba_as_ab.registration = symmetric_registration(evaluate_grid(inv, P), Q)
        ba_as_ab.registration_identity = ba.registration_identity
        if resid > 1e-3:
            ba_as_ab.warnings.append(f"inverting the B→A grid left a residual of {resid:.2e} (UV)")
        _finish_report(ba_as_ab)
        if ab is None:
            result = ba_as_ab
        else:
            # the morph's quality decides: alignment and distortion (a fold never wins)
            _finish_report(ab)
            usable = ba_as_ab.path_min_jacobian > 0 or ab.path_min_jacobian <= 0
            result = ba_as_ab if (usable and ba_as_ab.quality < ab.quality) else ab
            log.info("transport auto: quality a2b %.4g, b2a %.4g -> %s", ab.quality, ba_as_ab.quality,
                     result.direction)
    if result.distortion is None:
        _finish_report(result)
    if result.folds:
        result.warnings.append(
            f"transport grid still folds on {result.folds} cells (min Jacobian {result.min_jacobian:.3g}); "
            f"raise lambda or use weighting='normalized'")
    elif result.path_min_jacobian <= 0:
        result.warnings.append(
            f"transport grid folds between the endpoints (from α = {result.distortion.path_min_alpha:.2f}); "
            f"use weighting='normalized'")
    for w in result.warnings:
        notices.warn(w, stacklevel=2)
    _report(progress, 1.0, "transport: done")
    result.time_s = time.perf_counter() - t0
    log.info("transport %s: %d + %d points, N=%d, %.2f s, folds %d, min Jacobian %.3g, registration %.3g",
             result.direction, len(P), len(Q), N, result.time_s, result.folds, result.min_jacobian,
             result.registration)
    return result


def transport_between(a, b, settings: TransportSettings | None = None, channels="auto",
                      progress: Progress = None) -> TransportResult:
    """Contours of the materials a and b (``contours.material_contours``), then :func:`solve_transport`."""
    from .contours import material_contours

    def sub(lo, hi):
        if progress is None:
            return None
        return lambda f, msg: progress(lo + (hi - lo) * f, msg)

    ca = material_contours(a, channels, progress=sub(0.0, 0.2))
    cb = material_contours(b, channels, progress=sub(0.2, 0.4))
    return solve_transport(ca.points, cb.points, settings, progress=sub(0.4, 1.0))
