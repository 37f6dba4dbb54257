# SPDX-License-Identifier: GPL-3.0-or-later
"""The transport solve (paper §4.2): the outer iterations, the two directions, the report. Uses no bpy.

The iterations, the weightings' rules and the coarse-to-fine schedule: ``docs/design/formulas.md``
("Transport grid").
"""

from __future__ import annotations

import functools
import logging
import time
from dataclasses import replace

import numpy as np
from scipy.spatial import cKDTree

from .. import notices
from ..errors import MatMorpherError
from .fold_free import path_safe_step
from .grid_geometry import (distortion_report, identity_grid, log_distortion_rms, singular_values,
                            triangle_jacobians)
from .grid_geometry import evaluate_grid
from ..progress import check, sub_range
from .corners import cell_min_jacobian, constrained_relax, fold_report, vertex_mask_from_cells
from .distortion import DistortionTerm
from .inversion import invert_grid
from .linear_solver import LinearSolver
from .neighbours import CACHE_EXTRA, NeighbourCache, nearest_points
from .settings import Progress, TransportResult, TransportSettings, check_settings, distortion_bounds
from .system import grid_operators, Problem
from .weighting import weighting

log = logging.getLogger(__name__)

__all__ = ["solve_transport", "transport_between", "symmetric_registration", "morph_quality"]


def morph_quality(registration_ratio: float, target: np.ndarray) -> float:
    """Registration relative to the identity, times 1 + the RMS log distortion of the grid's triangles
    (√ mean((log det J)² + (log σ₁/σ₂)²)): a well-aligned transport that does not crush or shear.

    Parameters
    ----------
    registration_ratio : float
        Symmetric registration of the grid divided by the identity map's (1: no alignment gained).
    target : (N, N, 2) array_like
        The grid.

    Returns
    -------
    float
        The score *Auto* direction minimises (lower is better; the identity scores 1).
    """
    return _quality(registration_ratio, log_distortion_rms(*singular_values(triangle_jacobians(target))))


def _quality(registration_ratio: float, log_distortion: float) -> float:
    return float(registration_ratio) * (1.0 + log_distortion)


def _finish_report(result: "TransportResult") -> None:
    """Fill the path minimum, the distortion report and the quality score from the grid."""
    result.distortion = distortion_report(result.target)
    result.path_min_jacobian = result.distortion.path_min_jacobian
    ratio = result.registration / result.registration_identity if result.registration_identity > 0 else 1.0
    result.quality = _quality(ratio, result.distortion.log_distortion)   # the report's triangles, once


def symmetric_registration(fp: np.ndarray, Q: np.ndarray, tree_q: cKDTree | None = None,
                           d1: np.ndarray | None = None) -> float:
    """Symmetric mean distance: (mean_i min_j ‖f(p_i)-q_j‖ + mean_j min_i ‖q_j-f(p_i)‖) / 2.

    Parameters
    ----------
    fp : (n, 2) ndarray
        The moved points f(p_i), UV.
    Q : (m, 2) ndarray
        The target points, UV.
    tree_q : cKDTree, optional
        A kd-tree of Q, when one is at hand.
    d1 : (n,) ndarray, optional
        The distances f(p_i) → Q when already known.

    Returns
    -------
    float
        In UV units; 0 when either set is empty.
    """
    if len(fp) == 0 or len(Q) == 0:
        return 0.0
    if d1 is None:
        tree_q = tree_q if tree_q is not None else cKDTree(Q)
        d1, _ = tree_q.query(fp, k=1, workers=-1)
    d2, _ = nearest_points(fp, Q)
    return 0.5 * (float(d1.mean()) + float(d2.mean()))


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
    check(progress, fraction, message, job="transport solve")


def _tick(timings: dict, name: str, since: float) -> float:
    now = time.perf_counter()
    timings[name] = timings.get(name, 0.0) + now - since
    return now


def _distinct(X: np.ndarray) -> bool:
    return len(X) > 0 and bool((np.ptp(X, axis=0) > 1e-12).any())


class _GridStage:
    """What the outer iterations keep per grid size: the fixed system, its linear solver, the
    distortion term (only for a weighting that ``projects``: the normalised one) and the local
    Laplacian weights (raised by the fold repair)."""

    def __init__(self, P: np.ndarray, settings: TransportSettings, N: int, projects: bool):
        s = settings
        if N != int(s.grid_size):
            # λ's Laplacian is in grid steps: λ h² ∫|Δv|² stays the same energy on the coarser grid
            # with λ (h_fine / h)²; the distortion and data terms do not depend on the grid.
            s = replace(s, grid_size=N, lam=s.lam * ((N - 1) / (int(s.grid_size) - 1)) ** 2)
        self.N = N
        self.prob = Problem(P, s)
        self.solver = LinearSolver(N, s, self.prob.Bx, self.prob.By, cached_grid=True)
        self.a = np.ones(self.prob.L.shape[0])
        # Laplacian rows are per vertex (periodic) or per interior vertex (fixed): vertex mask -> rows
        if s.boundary == "fixed":
            ll, kk = np.meshgrid(np.arange(N), np.arange(N), indexing="ij")
            self.row_vertex = np.nonzero(((ll > 0) & (ll < N - 1) & (kk > 0) & (kk < N - 1)).ravel())[0]
        else:
            self.row_vertex = np.arange(N * N)
        self.lapvec = self.prob.lap_vector(self.a)
        self.frozen = np.zeros((N * N, 2), bool)
        for axis in (0, 1):
            self.frozen[self.prob.pins[axis][0], axis] = True
            for a_ids, b_ids in self.prob.couples[axis]:
                self.frozen[a_ids, axis] = self.frozen[b_ids, axis] = True
        self.distortion = None
        if projects and s.energy == "distortion":
            self.distortion = _distortion_term(N, s.boundary, float(s.mu), float(s.max_rotation))


@functools.lru_cache(maxsize=4)
def _distortion_term(N: int, boundary: str, mu: float, max_rotation: float) -> DistortionTerm:
    """The distortion term's operators depend on the grid alone: built once per process."""
    ops = grid_operators(N, boundary, mu)
    return DistortionTerm(N, ops["_cell_slots"], len(ops["pattern"].data), max_rotation)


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
    wt = weighting(s)   # what the weighting changes in the iterations (normalised or the authors')
    # Coarse-to-fine in the grid: the first T − fine_grid_iterations iterations run on a coarser grid
    # (they only bring the points near their targets, as the coarse point subsample below does),
    # the last ones on the full grid, started from the coarse grid's map.
    n_coarse = int(s.coarse_grid_size)
    fine_grid = int(s.fine_grid_iterations)
    coarse_grid_upto = (T - fine_grid if (wt.coarse_to_fine and 16 <= n_coarse < N and T > fine_grid) else 0)
    stage = _GridStage(P, s, n_coarse if coarse_grid_upto else N, wt.projects)
    tree = cKDTree(Q)
    Qx, Qy = np.ascontiguousarray(Q[:, 0]), np.ascontiguousarray(Q[:, 1])
    Q2 = Qx * Qx + Qy * Qy
    reg_fwd0 = reg_rev0 = None
    ir = None
    clock = _tick(timings, "setup", clock)
    cache = NeighbourCache(k, len(P), extra=CACHE_EXTRA)
    v_cur = identity_grid(stage.N).reshape(-1, 2)
    v_sol = v_cur.copy()
    energies: list[float] = []
    repairs = 0
    dist_coef = dist_rot = None
    bnd = distortion_bounds(s)
    # Coarse-to-fine in points: only the last solve (δ = 1) sets the result, the earlier ones
    # bring the points near their targets; they run on every coarse_stride-th point of P and Q
    # (contour points are ordered along curves: an even subsample), weights scaled to match.
    stride = int(s.coarse_stride)
    coarse_upto = 0 if (not wt.coarse_to_fine or stride <= 1) else max(0, T - int(s.fine_iterations))
    sub_p = np.arange(0, len(P), stride) if (coarse_upto and len(P) >= s.coarse_min_points) else None
    sub_q = np.arange(0, len(Q), stride) if (coarse_upto and len(Q) >= s.coarse_min_points) else None
    if sub_p is None and sub_q is None:
        coarse_upto = 0
    rev_scale = min(1.0, len(P) / len(Q))
    ir_level, ir_start = None, 1
    for t in range(1, T + 1):
        _report(progress, frac0 + (frac1 - frac0) * (t - 1) / T, f"transport iteration {t}/{T}")
        delta = wt.delta(t, T)
        coarse = t <= coarse_upto
        rows = sub_p if coarse else None
        if t == coarse_upto + 1 and sub_p is not None:
            cache.seed((np.arange(len(P)) // stride) * stride)
        qrows = sub_q if coarse else None
        if coarse_grid_upto and t == coarse_grid_upto + 1:
            # to the full grid: the coarse map at the fine vertices, projected from the identity
            # (always safe) onto the path bounds, as every step is
            fine = _GridStage(P, s, N, wt.projects)
            rest = identity_grid(N)
            v_cur, _ = path_safe_step(rest.reshape(-1, 2), fine.prob.enforce(
                evaluate_grid(v_cur.reshape(stage.N, stage.N, 2), rest).reshape(-1, 2)), N, s.fold_margin, bnd)
            v_sol = fine.prob.enforce(evaluate_grid(v_sol.reshape(stage.N, stage.N, 2), rest).reshape(-1, 2))
            earlier_iterations = stage.solver.iterations
            stage = fine
            stage.solver.iterations[:0] = earlier_iterations
        prob, solver, distortion, a, lapvec = stage.prob, stage.solver, stage.distortion, stage.a, stage.lapvec
        n_grid = stage.N
        lev = prob.level(rows)
        scale_p = 1.0 if rows is None else len(P) / len(rows)
        scale_q = 1.0 if qrows is None else len(Q) / len(qrows)
        if distortion is not None and s.reference_points:
            # the data term's strength per point, not per material: β keeps its meaning
            scale_p *= s.reference_points / len(P)
            scale_q *= s.reference_points / len(P)
        fp = lev.A @ v_cur
        if wt.unchanged(fp):   # the same system as the last iteration: its solution again
            energies.append(energies[-1])
            v_cur = v_cur + delta * (v_sol - v_cur)
            continue
        clock = time.perf_counter()
        d, j = cache.forward(tree, fp, Q, rows)
        clock = _tick(timings, "knn", clock)
        W, C, const_raw = wt.data_term(d, j, Qx, Qy, Q2, scale_p)
        if t == 1:
            reg_fwd0 = float(d[:, 0].mean(dtype=np.float64))
        if wt.reverse_pairs and s.reverse_weight > 0:
            # Reverse correspondences: every q_j pulls its nearest moved point.
            clock = _tick(timings, "weights", clock)
            Qr = Q if qrows is None else Q[qrows]
            level_key = (rows is None, qrows is None)
            if ir is None or ir_level != level_key or (t - ir_start) % s.reverse_every == 0 or t == T:
                dr, ir = nearest_points(fp, Qr)
                if ir_level != level_key:
                    ir_level, ir_start = level_key, t
            else:   # reuse the pairs, with distances at the current positions
                dr = np.sqrt((fp[ir, 0] - Qr[:, 0]) ** 2 + (fp[ir, 1] - Qr[:, 1]) ** 2)
            clock = _tick(timings, "reverse_knn", clock)
            if t == 1:
                reg_rev0 = float(dr.mean())
            wr = (s.reverse_weight * rev_scale) * wt.weights(dr[:, None], scale_q)[:, 0]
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
        rounds = wt.repair_rounds(t, T)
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
            reduction, refresh = wt.solve_options(t, T, coarse, rnd, coarse_upto)
            x, y = solver.solve(S, bx, by, v_sol[:, 0], v_sol[:, 1], reduction=reduction, refresh=refresh)
            v_sol = np.stack([x, y], axis=1)
            if wt.projects:
                v_sol = prob.enforce(v_sol)
            new_cur = v_cur + delta * (v_sol - v_cur)
            clock = _tick(timings, "solve", clock)
            if rnd == rounds:
                break
            cell_min = cell_min_jacobian(new_cur.reshape(n_grid, n_grid, 2))
            bad = cell_min <= s.fold_margin
            if not bad.any() or rnd == rounds:
                break
            vm = vertex_mask_from_cells(bad, n_grid, s.repair_radius).ravel()
            a[vm[stage.row_vertex]] *= s.fold_repair_factor
            lapvec = stage.lapvec = prob.lap_vector(a)
            repairs += 1
        clock = _tick(timings, "folds", clock)
        e_t = prob.energy(v_sol, W, C, const, a, lev)
        if distortion is not None:
            e_t += distortion.energy(v_sol, dist_coef, dist_rot)
        energies.append(e_t)
        if wt.projects:
            advected = new_cur
            new_cur, converged = path_safe_step(v_cur, advected, n_grid, s.fold_margin, bnd)
            if not converged:
                notices.warn("transport: fold-free projection did not converge; kept the previous grid")
            clock = _tick(timings, "folds", clock)
            if (new_cur is not advected and s.relax_sweeps and distortion is None
                    and t > T - s.relax_iterations):
                # The projection stopped vertices short of the advected solution: let them get
                # closer to it, in the system's own metric, around the conflicts (the relaxation
                # keeps the α = 1 corners; the path projection then keeps the whole path).
                relaxed = constrained_relax(new_cur, advected, (S + prob.Bx, S + prob.By), stage.frozen, n_grid,
                                            s.fold_margin, int(s.relax_sweeps), float(s.relax_omega))
                new_cur, _ = path_safe_step(new_cur, relaxed, n_grid, s.fold_margin, bnd)
                clock = _tick(timings, "relax", clock)
        clock = _tick(timings, "folds", clock)
        v_cur = new_cur
    clock = time.perf_counter()
    target = v_cur.reshape(N, N, 2)
    min_jac, folds, _ = fold_report(target)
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


def solve_transport(P, Q, settings: TransportSettings | None = None, progress: Progress = None) -> TransportResult:
    """Transport grid from contour points P of A to contour points Q of B (paper §4.2).

    Parameters
    ----------
    P, Q : (n, 2), (m, 2) array_like
        Contour points of A and of B in UV, [0, 1]².
    settings : TransportSettings, optional
        Defaults when None.
    progress : ``progress(fraction, message) -> bool | None``, optional
        Called with fractions in [0, 1]; returning False cancels.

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
    check_settings(s)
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
                                 distortion_bounds(s) if s.weighting == "normalized" else None)
        jmin, nf, _ = fold_report(inv)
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
    """Contours of the materials a and b (``contours.material_contours``), then :func:`solve_transport`.

    Parameters
    ----------
    a, b : Material
        The source and target materials.
    settings : TransportSettings, optional
        Defaults when None.
    channels : "auto" or sequence of str
        Contour channels (``contours.parse_channel_choice``); "auto" picks them per material.
    progress : ``progress(fraction, message) -> bool | None``, optional
        Contours take the first 40%, the solve the rest; returning False cancels.

    Returns
    -------
    TransportResult
    """
    from ..contours.extraction import material_contours

    ca = material_contours(a, channels, progress=sub_range(progress, 0.0, 0.2))
    cb = material_contours(b, channels, progress=sub_range(progress, 0.2, 0.4))
    return solve_transport(ca.points, cb.points, settings, progress=sub_range(progress, 0.4, 1.0))
