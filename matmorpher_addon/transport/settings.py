# SPDX-License-Identifier: GPL-3.0-or-later
"""The transport's settings and result records, and the check of the settings. Uses no bpy."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ..errors import MatMorpherError
from .grid_geometry import DistortionReport
from ..progress import Progress as _Callback

__all__ = ["TransportSettings", "TransportResult", "Progress", "check_settings", "distortion_bounds",
           "BOUNDARIES", "DIRECTIONS", "WEIGHTINGS", "SOLVERS", "ENERGIES"]

Progress = Optional[_Callback]
"""The solve's ``progress`` argument: a :data:`..progress.Progress` callback or None."""


BOUNDARIES = ("periodic", "tileable", "fixed")


DIRECTIONS = ("a2b", "b2a", "auto")


WEIGHTINGS = ("normalized", "authors")


SOLVERS = ("multigrid", "direct")


ENERGIES = ("distortion", "laplacian")


@dataclass
class TransportSettings:
    """Settings of the transport solve (Gauthier et al. 2021, §4.2): the authors' published values where
    the paper gives them. ``docs/design/formulas.md`` ("Transport grid") gives each field's part."""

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
    """"a2b", "b2a" (solved B→A, returned inverted as A→B) or "auto" (both; the lower
    :attr:`TransportResult.quality` wins)."""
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
    only (the distortion energy does without)."""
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
    tol: float = 3e-6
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
    coarse_grid_size: int = 64
    """coarse-to-fine in the grid: the first T − fine_grid_iterations iterations run on a grid with this
    many vertices per side, the last ones on the full grid from the coarse map (0, or ≥ grid_size: off)."""
    fine_grid_iterations: int = 3
    """the last this-many outer iterations run on the full grid (with coarse_grid_size)."""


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
    """Σ‖Δv‖² of the solved grid (its Laplacian, in grid steps)."""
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


def check_settings(settings: TransportSettings) -> None:
    """Refuse an unusable setting in one line.

    The settings a user can reach (a flag of ``matmorpher transport`` / ``morph``, a field of the
    Transport panel) are named by their ``errors`` key, so each interface words them (``--lambda``,
    *λ Regularity*); the others are the Python API's field names.

    Parameters
    ----------
    settings : TransportSettings

    Raises
    ------
    MatMorpherError
        The first unusable setting, named, with its range and default.
    """
    s = settings
    try:
        N = int(s.grid_size)
    except (TypeError, ValueError):
        raise MatMorpherError(f"{{grid_size}} {s.grid_size!r}: must be an integer ≥ 2 (default 128)") from None
    if N != s.grid_size or N < 2:
        raise MatMorpherError(f"{{grid_size}} = {s.grid_size}: must be an integer ≥ 2 (default 128)")
    checks = [
        (np.isfinite(s.lam) and s.lam > 0, f"{{lambda}} = {s.lam}: must be > 0 (default 200)"),
        (np.isfinite(s.mu) and s.mu > 0, f"mu (μ) = {s.mu}: must be > 0 (default 4000)"),
        (int(s.k) == s.k and s.k >= 1, f"{{k}} = {s.k}: must be an integer ≥ 1 (default 10)"),
        (np.isfinite(s.s) and 0 < s.s <= 2, f"{{s}} = {s.s}: the L^s exponent must be in (0, 2] (default 0.1)"),
        (np.isfinite(s.eps) and s.eps > 0, f"eps (ε) = {s.eps}: must be > 0 (default 1e-3)"),
        (int(s.iterations) == s.iterations and s.iterations >= 1,
         f"{{iterations}} = {s.iterations}: must be an integer ≥ 1 (default 10)"),
        (np.isfinite(s.kernel) and s.kernel > 0, f"kernel κ = {s.kernel}: must be > 0 (default 0.001)"),
        (s.boundary in BOUNDARIES, f"{{boundary}} {s.boundary!r}: use one of {', '.join(BOUNDARIES)}"),
        (s.direction in DIRECTIONS, f"{{direction}} {s.direction!r}: use one of {', '.join(DIRECTIONS)}"),
        (s.weighting in WEIGHTINGS, f"{{weighting}} {s.weighting!r}: use one of {', '.join(WEIGHTINGS)}"),
        (s.solver in SOLVERS, f"solver {s.solver!r}: use one of {', '.join(SOLVERS)}"),
        (np.isfinite(s.data_weight) and s.data_weight > 0, f"data_weight = {s.data_weight}: must be > 0"),
        (np.isfinite(s.confidence_scale) and s.confidence_scale > 0,
         f"confidence_scale = {s.confidence_scale}: must be > 0"),
        (np.isfinite(s.fold_margin) and 0 <= s.fold_margin < 1,
         f"fold_margin = {s.fold_margin}: must be in [0, 1)"),
        (s.energy in ENERGIES, f"{{energy}} {s.energy!r}: use one of {', '.join(ENERGIES)}"),
        (np.isfinite(s.stiffness) and s.stiffness > 0, f"{{stiffness}} = {s.stiffness}: must be > 0 (default 1000)"),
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
        (int(s.fine_grid_iterations) == s.fine_grid_iterations and s.fine_grid_iterations >= 1,
         f"fine_grid_iterations = {s.fine_grid_iterations}: must be an integer ≥ 1"),
        (int(s.coarse_grid_size) == s.coarse_grid_size and (s.coarse_grid_size == 0 or s.coarse_grid_size >= 16),
         f"coarse_grid_size = {s.coarse_grid_size}: must be 0 (off) or an integer ≥ 16"),
        (int(s.coarse_min_points) == s.coarse_min_points and s.coarse_min_points >= 0,
         f"coarse_min_points = {s.coarse_min_points}: must be an integer ≥ 0"),
    ]
    for ok, message in checks:
        if not ok:
            raise MatMorpherError(message)


def distortion_bounds(s: TransportSettings) -> tuple[float, float, float] | None:
    """The distortion bounds of the settings, for :func:`.fold_free.path_safe_step`.

    Parameters
    ----------
    s : TransportSettings

    Returns
    -------
    (area₀, area₁, K) or None
        det J ∈ [area₀, area₁] = [1/area_bound, area_bound] and σ₁/σ₂ ≤ K = anisotropy_bound (inf for
        a bound set to 0); None when both are 0.
    """
    if not s.area_bound and not s.anisotropy_bound:
        return None
    area = float(s.area_bound) if s.area_bound else np.inf
    return (1.0 / area, area, float(s.anisotropy_bound) if s.anisotropy_bound else np.inf)
