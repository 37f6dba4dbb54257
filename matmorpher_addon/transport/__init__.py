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

Weightings (:attr:`TransportSettings.weighting`; each a strategy of the outer iterations in
:mod:`.weighting`, which :mod:`.solve` asks instead of branching on the name):

``"authors"``
    The authors' program, reproduced faithfully: each fit row is *multiplied* by
    :math:`r_{ij} = e^{-d^2/\kappa}(d^2+\varepsilon)^{(s-2)/2}`, so
    :math:`\omega_{ij}` makes :math:`w_{ij} = r_{ij}^2`, :math:`a_{kl}=1`, and the
    advection step is computed with an integer division (so the grid never
    advects before the last iteration). It folds on real pairs: near matched
    points :math:`r^2 \approx 5\cdot10^5` swamps :math:`\lambda`.
``"normalized"`` (default)
    Fold-free along the whole morph path by construction:

    1. *Normalised per-point weights.* Per point, the L^s weights
       :math:`e^{-d^2/\kappa}\max(\varepsilon,d)^{s-2}` are normalised over its k
       neighbours, so each point pulls towards the L^s-weighted mean of its
       neighbours with weight :math:`\beta_d\, c_i`: :math:`\beta_d` =
       :attr:`TransportSettings.data_weight` and a confidence
       :math:`c_i = \min(1, (\max(\varepsilon,d_{i1})/\sigma)^{s-2})\,e^{-d_{i1}^2/\kappa}`
       from the nearest distance :math:`d_{i1}` that keeps the L^s robustness to
       outliers without the :math:`5\cdot10^5` dynamic range of the authors' factor.
    2. *Reverse correspondences.* Every :math:`q_j` also pulls the moved point
       nearest to it (weight :attr:`TransportSettings.reverse_weight` times
       :math:`\min(1, |P|/|Q|)`, same normalised form; recomputed every
       :attr:`TransportSettings.reverse_every` iterations), so structures of B that no point of A chose are covered
       instead of the points of A collapsing onto a few targets.
    3. *The distortion energy* (``energy="distortion"``, the default; :mod:`.distortion`):
       :math:`\beta \sum_t a_t w_t \lVert J_t - R_t\rVert^2` on the bake's triangles, a
       local–global proxy of a symmetric Dirichlet barrier taken from the current grid
       before each solve, β = :attr:`TransportSettings.stiffness` (10× stiffer in the first
       iteration, :attr:`TransportSettings.stiffness_start`), the data term weighed per
       point (× :attr:`TransportSettings.reference_points` / |P|). ``energy="laplacian"``
       keeps the Laplacian alone.
    4. *Steps bounded along the α path* (:mod:`matmorpher_addon.transport.fold_free`): the advected
       grid :math:`f_{t-1} + \delta(\hat f_t - f_{t-1})` moves each vertex only as far as
       every triangle of both diagonals of every cell keeps
       :math:`\det((1-\alpha)I + \alpha J) \ge` :attr:`TransportSettings.fold_margin` for all
       α ∈ [0, 1] and, with the bounds set, det J within
       [1/:attr:`~TransportSettings.area_bound`, :attr:`~TransportSettings.area_bound`] and
       σ₁/σ₂ ≤ :attr:`TransportSettings.anisotropy_bound`. Starting from the identity,
       every iterate — and so the result — is safe; cells far from conflicts keep their
       whole step.
    5. *Fold-free relaxation* (``energy="laplacian"`` only: with the distortion energy it
       changed registration by < 1%). The bounded step alone stops whole neighbourhoods
       short where the Laplacian solution folds, so in the last
       :attr:`TransportSettings.relax_iterations` iterations the grid gets
       :attr:`TransportSettings.relax_sweeps` sweeps of a constrained, over-relaxed
       (:attr:`TransportSettings.relax_omega`) Gauss–Seidel on
       :math:`\lVert v - \tilde v_t\rVert_H^2` (:math:`\tilde v_t` the advected solution,
       H the system's own matrix): one vertex colour (k mod 2, l mod 2) at a time, each
       vertex moves towards its minimiser with the others held, as far as the 12 corner
       Jacobians that depend on it stay above the margin — affine in that vertex, so the
       bound is exact — and slides along the constraint it reached for the rest of its
       step; the step bound of 4 then applies to the relaxed grid.

    Measured on the 15 pairs of the six shared 1K materials in both directions (height
    contours, 11k–120k points, N = 128, T = 10, ``tests/benchmarks/bench_transport.py
    --all-pairs``): no grid folds at any α (smallest path Jacobian 0.272), 100% of the
    triangles within ¼–4× their area, anisotropy p99 ≤ 6.6; registration ≤ 0.6× the
    identity map's on 23 of 30 and ≤ 1.5× the authors' on 20 of 30 (their grids fold on
    21–65% of their cells; on dense-to-sparse pairs they register by crushing cells).

    Optionally (``repair_rounds > 0``) the last iteration is first re-solved with
    λ raised around would-be folds (locally; off by default: on facade → mossy_bricks
    2 rounds registered 13% worse than the projection alone, 2.7× worse when repairing
    every iteration). Any fold left is reported in the result (``folds``,
    ``min_jacobian``, ``path_min_jacobian``) and warned about, never passed on silently.

The two systems (x and y share the data and Laplacian part S; only the
boundary rows differ) are solved together by conjugate gradients preconditioned
with a Galerkin multigrid V-cycle on the grid (bilinear prolongation, Chebyshev–
Jacobi smoothing with a Gershgorin bound, SuperLU on the 16×16 coarsest grid),
warm-started from the previous iteration; intermediate iterations only reduce
the warm start's residual tenfold (their kNN change anyway), the last one goes
to ``tol``. The Laplacian/boundary part is assembled once; each iteration only
scatters the new data weights into the fixed sparsity pattern. ``solver="direct"``
uses SciPy's SuperLU instead (slow; for tests and comparisons). The k nearest
neighbours come from a cache that reuses each point's k+6 candidates while an exact
test proves them sufficient; the points that fail it are queried again by a compiled
ring search over Q bucketed once into a grid of cells (the kd-tree's very answers,
~2.5× faster; ``cKDTree`` without Numba), and the reverse pairs' nearest moved points
by the same search over the moved points (no kd-tree rebuilt every iteration). Where Numba is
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

Coarse-to-fine in the grid (normalised weighting): the first T −
``fine_grid_iterations`` (3) iterations run on a grid of ``coarse_grid_size`` (64)
vertices per side instead of N = 128 — a quarter of the unknowns for the assembly,
the multigrid solve, the local step and the fold-free projection. λ's Laplacian is
in grid steps, so the coarse grid uses λ·(h_N / h_64)² for the same continuous
energy; the distortion and data terms are per unit area and per point. At the switch
the coarse map is evaluated (bilinearly) at the fine vertices and the step from the
identity to it is projected onto the path bounds like every other step, so the fine
iterations start from a safe grid. On the 46k + 49k benchmark (A/B in one process)
the solve's CPU time fell by about 30% with the same bounds and a slightly better
registration (0.415 against 0.425 of the identity's); on six other pairs the
registration stayed within 1% of the full grid's.

References
----------
Gauthier, Thiery, Boubekeur: *MatMorpher: A Morphing Operator for SVBRDFs*,
EGSR 2021, §4.2, eqs. (1)–(4).
"""

from __future__ import annotations

# (the private names below are re-exported for the tests and the shared options table)

from .grid_geometry import identity_grid
from .grid_geometry import evaluate_grid
from .corners import _cell_min_jacobian, _constrained_relax, _fold_report, grid_jacobians
from .inversion import invert_grid
from .neighbours import _NeighbourCache
from .settings import (BOUNDARIES, DIRECTIONS, ENERGIES, SOLVERS, WEIGHTINGS, Progress, TransportResult,
                       TransportSettings, _check_settings)
from .solve import morph_quality, solve_transport, symmetric_registration, transport_between
from .system import _grid_operators
from .weighting import pair_weights as _weights

__all__ = [
    "TransportSettings", "TransportResult", "solve_transport", "identity_grid",
    "transport_between", "grid_jacobians", "evaluate_grid", "invert_grid",
    "symmetric_registration", "morph_quality",
]
