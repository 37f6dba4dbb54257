# SPDX-License-Identifier: GPL-3.0-or-later
"""Transport grid (paper §4.2): dense reference, known deformations, outliers, boundary, folds, bad input."""

from __future__ import annotations

import subprocess
import sys
import warnings

import numpy as np
import pytest

from matmorpher.matmorpher_addon import jit
import scipy.sparse as sp
from scipy.spatial import cKDTree

from matmorpher.matmorpher_addon import transport as tg
from matmorpher.matmorpher_addon.transport.grid_geometry import distortion_report
from matmorpher.matmorpher_addon.transport import neighbours_jit, weighting_jit
from matmorpher.matmorpher_addon.transport.corners import cell_min_jacobian, constrained_relax
from matmorpher.matmorpher_addon.transport.neighbours import NeighbourCache
from matmorpher.matmorpher_addon.transport.system import grid_operators
from matmorpher.matmorpher_addon.transport.weighting import pair_weights
from matmorpher.matmorpher_addon.errors import Cancelled, MatMorpherError


# ----------------------------------------------------------------------------- helpers


def line_network(spacing=1 / 8, step=1 / 512):
    """Points on horizontal and vertical lines: a synthetic contour set in UV."""
    t = np.arange(0, 1, step) + step / 2
    c = np.arange(spacing / 2, 1, spacing)
    a = np.stack(np.meshgrid(c, t), -1).reshape(-1, 2)
    return np.concatenate([a, a[:, ::-1]])


def smooth_warp(p, amp):
    """A smooth periodic deformation that keeps the square's edges sliding."""
    x, y = p[:, 0], p[:, 1]
    return np.stack([x + amp * np.sin(2 * np.pi * x) * np.cos(2 * np.pi * y),
                     y + amp * np.sin(2 * np.pi * y) * np.cos(2 * np.pi * x)], 1)


def mean_nearest(X, Y):
    return float(cKDTree(Y).query(X)[0].mean())


def dense_bilinear(P, N):
    A = np.zeros((len(P), N * N))
    for i, (u, v) in enumerate(P):
        gx, gy = u * (N - 1), v * (N - 1)
        k0, l0 = min(int(gx), N - 2), min(int(gy), N - 2)
        fx, fy = gx - k0, gy - l0
        for dl, dk, w in ((0, 0, (1 - fx) * (1 - fy)), (0, 1, fx * (1 - fy)),
                          (1, 0, (1 - fx) * fy), (1, 1, fx * fy)):
            A[i, (l0 + dl) * N + k0 + dk] += w
    return A


def dense_periodic_laplacian(N):
    """Rows Δ at every vertex with the wrap x_{-1} = x_{N-2} - 1, x_N = x_1 + 1 (same for y along l)."""
    n = N * N
    L = np.zeros((n, n))
    ox, oy = np.zeros(n), np.zeros(n)
    for l in range(N):
        for k in range(N):
            r = l * N + k
            L[r, r] -= 4
            for dk, dl in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                kk, ll = k + dk, l + dl
                if kk == N:
                    kk, ox[r] = 1, ox[r] + 1
                elif kk == -1:
                    kk, ox[r] = N - 2, ox[r] - 1
                if ll == N:
                    ll, oy[r] = 1, oy[r] + 1
                elif ll == -1:
                    ll, oy[r] = N - 2, oy[r] - 1
                L[r, ll * N + kk] += 1
    return L, ox, oy


# ----------------------------------------------------------------------------- dense reference


def dense_distortion_rows(N: int, beta: float, axis: int):
    """Rows sqrt(β a_t) (∇x − r) of the distortion energy at the identity (w = 1, R = I), per triangle
    of the bake's split (00, 01, 11) and (00, 11, 10), written from the rest geometry."""
    rows, rhs = [], []
    area = 0.5 / (N - 1) ** 2
    for l in range(N - 1):
        for k in range(N - 1):
            v00, v01, v10, v11 = l * N + k, l * N + k + 1, (l + 1) * N + k, (l + 1) * N + k + 1
            for a, b_, c, e1, e2 in ((v00, v01, v11, (1, 0), (1, 1)), (v00, v11, v10, (1, 1), (0, 1))):
                E = np.array([e1, e2], float).T / (N - 1)      # rest edges as columns
                Einv = np.linalg.inv(E)
                for d in (0, 1):                             # ∂x/∂u, ∂x/∂v = (x_b − x_a, x_c − x_a) · Einv[:, d]
                    row = np.zeros(N * N)
                    row[b_] += Einv[0, d]
                    row[c] += Einv[1, d]
                    row[a] -= Einv[0, d] + Einv[1, d]
                    rows.append(np.sqrt(beta * area) * row)
                    rhs.append(np.sqrt(beta * area) * (1.0 if d == axis else 0.0))
    return rows, rhs


@pytest.mark.parametrize("weighting,energy", [("authors", "laplacian"), ("normalized", "laplacian"),
                                              ("normalized", "distortion")])
def test_small_grid_matches_dense_least_squares(weighting, energy):
    """N = 8, one iteration (weights fixed at the identity): sparse solve == dense lstsq of the energy."""
    N, lam, mu, k, s, eps, kern = 8, 200.0, 4000.0, 3, 0.1, 1e-3, 0.001
    beta = 700.0
    rng = np.random.default_rng(3)
    P = rng.random((60, 2)) * 0.8 + 0.1
    Q = np.clip(P + rng.normal(0, 0.02, P.shape), 0, 1)
    settings = tg.TransportSettings(grid_size=N, lam=lam, mu=mu, k=k, s=s, eps=eps, kernel=kern,
                                    iterations=1, weighting=weighting, reverse_weight=0.0, solver="direct",
                                    energy=energy, stiffness=beta, reference_points=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = tg.solve_transport(P, Q, settings)
    # independent weights from the documented formulas
    d, j = cKDTree(Q).query(P, k=k)
    if weighting == "authors":
        w = (np.exp(-d ** 2 / kern) * (d ** 2 + eps) ** ((s - 2) / 2)) ** 2
    else:
        raw = np.exp(-d ** 2 / kern) * np.maximum(eps, d) ** (s - 2)
        d1 = d[:, 0]
        conf = np.minimum(1.0, (np.maximum(eps, d1) / settings.confidence_scale) ** (s - 2)) * np.exp(-d1 ** 2 / kern)
        w = settings.data_weight * conf[:, None] * raw / raw.sum(1, keepdims=True)
    A = dense_bilinear(P, N)
    L, ox, oy = dense_periodic_laplacian(N)
    idx = np.arange(N * N).reshape(N, N)
    systems, sol = [], []
    for axis, off in ((0, ox), (1, oy)):
        rows, rhs = [], []
        for i in range(len(P)):
            for c in range(k):
                rows.append(np.sqrt(w[i, c]) * A[i])
                rhs.append(np.sqrt(w[i, c]) * Q[j[i, c], axis])
        rows += list(np.sqrt(lam) * L)
        rhs += list(-np.sqrt(lam) * off)
        if energy == "distortion" and weighting == "normalized":
            r_, b_ = dense_distortion_rows(N, beta, axis)
            rows += r_
            rhs += b_
        pins = (np.r_[idx[:, 0], idx[:, -1]] if axis == 0 else np.r_[idx[0, :], idx[-1, :]])
        vals = np.r_[np.zeros(N), np.ones(N)]
        for p_, v_ in zip(pins, vals):
            e = np.zeros(N * N)
            e[p_] = np.sqrt(mu)
            rows.append(e)
            rhs.append(np.sqrt(mu) * v_)
        M, b = np.array(rows), np.array(rhs)
        x = np.linalg.lstsq(M, b, rcond=None)[0]
        if weighting == "normalized":
            x[pins] = vals     # the default weighting makes the penalised edge constraints exact
        systems.append((M, b))
        sol.append(x)
    dense = np.stack(sol, axis=1).reshape(N, N, 2)
    energy = sum(float(((M @ x - b) ** 2).sum()) for (M, b), x in zip(systems, sol))
    if weighting == "normalized":
        # the default weighting projects the step onto fold-free grids; a gentle case is untouched
        assert res.folds == 0
    np.testing.assert_allclose(res.target, dense, atol=1e-7)
    np.testing.assert_allclose(res.energy[0], energy, rtol=1e-6)


def test_multigrid_matches_direct_solver():
    P = line_network(1 / 4, 1 / 256)
    Q = smooth_warp(P, 0.01)
    # every solve to a tight tol: the two solvers then agree to 1e-5 whatever the data weight
    kw = dict(grid_size=40, iterations=2, intermediate_reduction=0.0, tol=1e-8)
    a = tg.solve_transport(P, Q, tg.TransportSettings(solver="direct", **kw))
    b = tg.solve_transport(P, Q, tg.TransportSettings(solver="multigrid", **kw))
    assert np.abs(a.target - b.target).max() < 1e-5


# ----------------------------------------------------------------------------- known deformation


@pytest.fixture(scope="module")
def warped():
    P = line_network()
    Q = smooth_warp(P, 0.006)   # about 3 texels at 512 px, 0.2 grid cells at N = 32
    res = tg.solve_transport(P, Q, tg.TransportSettings(grid_size=32))
    return P, Q, res


def test_known_deformation_is_recovered(warped):
    P, Q, res = warped
    fp = tg.evaluate_grid(res.target, P)
    before, after = mean_nearest(P, Q), mean_nearest(fp, Q)
    assert after <= 0.3 * before, (before, after)
    # f ≈ g at the points (pointwise, tangential sliding along the lines allowed for)
    err0 = np.linalg.norm(P - Q, axis=1).mean()
    err = np.linalg.norm(fp - Q, axis=1).mean()
    assert err <= 0.5 * err0, (err0, err)
    assert res.folds == 0 and res.min_jacobian > 0
    assert res.registration < 0.3 * res.registration_identity
    assert len(res.energy) == 10 and res.points_used == (len(P), len(Q))


def test_outliers_keep_inlier_registration(warped):
    P, Q, clean = warped
    rng = np.random.default_rng(7)
    noisy = np.concatenate([Q, rng.random((int(0.3 * len(Q)), 2))])
    res = tg.solve_transport(P, noisy, tg.TransportSettings(grid_size=32))
    d_clean = mean_nearest(tg.evaluate_grid(clean.target, P), Q)
    d_noisy = mean_nearest(tg.evaluate_grid(res.target, P), Q)
    assert d_noisy <= 1.5 * d_clean, (d_clean, d_noisy)
    assert res.folds == 0


def test_default_boundary_slides_on_the_edges(warped):
    t = warped[2].target
    assert np.abs(t[:, 0, 0]).max() < 1e-3 and np.abs(t[:, -1, 0] - 1).max() < 1e-3
    assert np.abs(t[0, :, 1]).max() < 1e-3 and np.abs(t[-1, :, 1] - 1).max() < 1e-3
    assert np.abs(t[[0, 0, -1, -1], [0, -1, 0, -1]] - [[0, 0], [1, 0], [0, 1], [1, 1]]).max() < 1e-3


@pytest.mark.parametrize("boundary", ["fixed", "tileable"])
def test_other_boundaries(boundary):
    P = line_network(1 / 4, 1 / 256)
    Q = smooth_warp(P, 0.01)
    res = tg.solve_transport(P, Q, tg.TransportSettings(grid_size=24, boundary=boundary, iterations=4))
    t = res.target
    assert res.folds == 0
    if boundary == "fixed":
        ident = tg.identity_grid(24)
        edge = np.zeros((24, 24), bool)
        edge[0, :] = edge[-1, :] = edge[:, 0] = edge[:, -1] = True
        assert np.abs(t[edge] - ident[edge]).max() < 1e-3
    else:
        assert np.abs(t[:, 0, 1] - t[:, -1, 1]).max() < 1e-3    # y equal on left/right
        assert np.abs(t[0, :, 0] - t[-1, :, 0]).max() < 1e-3    # x equal on bottom/top


def test_directions_b2a_and_auto():
    P = line_network(1 / 4, 1 / 256)
    Q = smooth_warp(P, 0.01)
    base = dict(grid_size=24, iterations=5)
    a2b = tg.solve_transport(P, Q, tg.TransportSettings(**base))
    b2a = tg.solve_transport(P, Q, tg.TransportSettings(direction="b2a", **base))
    auto = tg.solve_transport(P, Q, tg.TransportSettings(direction="auto", **base))
    assert b2a.direction == "b2a" and b2a.folds == 0
    assert b2a.registration < 0.5 * b2a.registration_identity
    assert auto.direction in ("a2b", "b2a") and auto.folds == 0
    assert auto.deformation_energy <= max(a2b.deformation_energy, b2a.deformation_energy) + 1e-12


def test_invert_grid_round_trip():
    N = 20
    u = tg.identity_grid(N).reshape(-1, 2)
    g = smooth_warp(u, 0.02).reshape(N, N, 2)
    inv, resid = tg.invert_grid(g)
    assert resid < 1e-9
    back = tg.evaluate_grid(g, inv.reshape(-1, 2))
    np.testing.assert_allclose(back, u, atol=1e-9)


def test_invert_grid_strong_compression_stays_fold_free():
    N = 33
    u = tg.identity_grid(N)
    c = 0.95   # derivative 1 - c cos(2πx): compresses 20x around x = 0 and 1, stretches around 0.5

    def warp(t):
        return t - c * np.sin(2 * np.pi * t) / (2 * np.pi)
    g = np.stack([warp(u[..., 0]), warp(u[..., 1])], axis=-1)
    assert tg.grid_jacobians(g).min() > 0
    inv, resid = tg.invert_grid(g)
    assert resid < 1e-3
    assert (tg.grid_jacobians(inv) > 0).all()
    # compare with the exact 1-D inverse at the vertices
    t = np.linspace(0, 1, 20001)
    exact = np.interp(u[..., 0], warp(t), t)
    assert np.abs(inv[..., 0] - exact).max() < 0.02


# ----------------------------------------------------------------------------- folds on real and unrelated textures


def _contour_modules():
    from matmorpher.matmorpher_addon.contours import extraction as contours
    from matmorpher.matmorpher_addon.io import materials as material_io

    return contours, material_io


@pytest.mark.parametrize("a, b, channel", [
    ("paving_stones_130", "metal_plates_006", "height"),
    ("facade_005", "wood_floor_040", "albedo"),    # unrelated photographic textures
])
def test_no_fold_over_on_shared_materials(shared_set, a, b, channel, capsys):
    contours, material_io = _contour_modules()
    pts = []
    for name in (a, b):
        m = material_io.load_material(shared_set(name))
        pts.append(contours.material_contours(m, (channel,), max_size=512).points)
    res = tg.solve_transport(pts[0], pts[1], tg.TransportSettings())
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = tg.solve_transport(pts[0], pts[1], tg.TransportSettings(weighting="authors"))
    jac = tg.grid_jacobians(res.target)
    assert (jac > 0).all() and res.folds == 0 and res.min_jacobian > 0
    # fold-free along the whole α path with the margin, and no crushed or sheared cells
    settings = tg.TransportSettings()
    assert res.path_min_jacobian >= settings.fold_margin - 1e-9
    assert distortion_report(res.target).path_min_jacobian == pytest.approx(res.path_min_jacobian)
    assert res.distortion.area_in_range >= 0.97 and res.distortion.anisotropy_p99 <= 8.0
    assert res.registration < 0.6 * res.registration_identity
    with capsys.disabled():
        print(f"\n  {a} -> {b} ({channel}, 512 px): {len(pts[0])} + {len(pts[1])} points, registration "
              f"{res.registration:.5f} (identity {res.registration_identity:.5f}, authors' weights "
              f"{ref.registration:.5f} with {ref.folds} folded cells); {res.distortion.summary()}")


def test_no_fold_over_on_random_unrelated_point_sets():
    rng = np.random.default_rng(11)
    # random curves (circles and segments) on each side: nothing corresponds
    def curves(seed):
        r = np.random.default_rng(seed)
        pts = []
        for _ in range(40):
            c, rad = r.random(2), r.uniform(0.02, 0.15)
            t = np.linspace(0, 2 * np.pi, int(rad * 2000))
            pts.append(np.stack([c[0] + rad * np.cos(t), c[1] + rad * np.sin(t)], 1))
        return np.clip(np.concatenate(pts), 0, 1)
    P, Q = curves(1), curves(2)
    res = tg.solve_transport(P, Q, tg.TransportSettings(grid_size=48))
    assert res.folds == 0 and (tg.grid_jacobians(res.target) > 0).all()
    assert res.registration < res.registration_identity
    del rng


def test_sparse_target_registers_at_least_as_well_as_the_authors_with_the_laplacian_energy():
    """Q much sparser than P (half of P's lines, warped): the authors' weights fold to collapse P
    onto Q; ours stays fold-free and registers at least as well, thanks to the fold-free
    relaxation (the projection alone stops short of the authors)."""
    P = line_network(1 / 8, 1 / 256)
    Q = smooth_warp(line_network(1 / 4, 1 / 256), 0.01)
    base = dict(grid_size=32)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = tg.solve_transport(P, Q, tg.TransportSettings(weighting="authors", **base))
    # the relaxation belongs to the Laplacian energy (the distortion energy needs none); the
    # earlier defaults: no distortion bounds, a margin of 0.002 (still kept along the whole α path)
    legacy = dict(energy="laplacian", area_bound=0, anisotropy_bound=0, fold_margin=0.002, **base)
    res = tg.solve_transport(P, Q, tg.TransportSettings(**legacy))
    plain = tg.solve_transport(P, Q, tg.TransportSettings(relax_sweeps=0, **legacy))
    assert ref.folds > 0
    assert res.folds == 0 and (tg.grid_jacobians(res.target) > 0).all()
    assert res.registration <= ref.registration, (res.registration, ref.registration)
    assert res.registration < plain.registration


def test_dense_to_sparse_known_warp_the_bounded_grid_is_nearer_the_truth_than_the_authors():
    """A dense source and a sparse target that is a third of its lines under a known smooth warp (issue
    11's dense -> sparse pairs, with a known answer). The true warp maps the matched lines exactly and
    leaves the other two thirds between the target's lines: its symmetric registration is over 3x the
    authors' (folding) grid's, which reaches its figure by crushing the unmatched lines onto the target.
    The bounded default stays fold-free within the bounds and puts the matched lines nearer their true
    places than the authors' grid does, while registering about 2x the authors' (what the real dense ->
    sparse pairs show)."""
    amp = 0.012
    P = line_network(1 / 18, 1 / 300)
    matched = line_network(1 / 6, 1 / 300)          # every third line of P (the same points)
    assert mean_nearest(matched, P) < 1e-12
    Q = smooth_warp(matched, amp)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = tg.solve_transport(P, Q, tg.TransportSettings(grid_size=64, weighting="authors"))
    res = tg.solve_transport(P, Q, tg.TransportSettings(grid_size=64))

    def error(target):   # distance of the matched lines' points to where the known warp puts them
        return float(np.linalg.norm(tg.evaluate_grid(target, matched) - Q, axis=1).mean())

    truth = tg.symmetric_registration(smooth_warp(P, amp), Q)
    assert truth > 3.0 * ref.registration                      # the figure rewards crushing, not the truth
    d = res.distortion
    assert d.path_folds == 0 and d.area_in_range == 1.0 and d.anisotropy_p99 <= 8.0
    assert error(res.target) <= 0.95 * error(ref.target), (error(res.target), error(ref.target))
    assert error(res.target) <= 0.6 * error(tg.identity_grid(64))
    assert res.registration < 0.7 * truth                      # it too pulls unmatched lines, within the bounds


def _relax_case(N=17, seed=2):
    rng = np.random.default_rng(seed)
    ident = tg.identity_grid(N).reshape(-1, 2)
    target = ident + rng.normal(0, 0.6 / (N - 1), ident.shape)       # folds on many cells
    target = np.clip(target, 0, 1)
    ops = grid_operators(N, "periodic", 4000.0)
    S = (ops["L"].T @ ops["L"]).tocsr() * 200.0 + sp.identity(N * N, format="csr") * 50.0
    H = (S + ops["Bx"], S + ops["By"])
    frozen = np.zeros((N * N, 2), bool)
    for axis in (0, 1):
        frozen[ops["pins"][axis][0], axis] = True
    target[frozen] = ident[frozen]
    return ident, target, H, frozen


@pytest.mark.parametrize("omega", [1.0, 1.8])
def test_compiled_relaxation_equals_numpy(monkeypatch, omega):
    if not jit.available():
        pytest.skip("numba not installed: only the NumPy path exists")
    N = 17
    ident, target, H, frozen = _relax_case(N)
    out = {}
    for use in (True, False):
        monkeypatch.setattr(jit, "_DISABLED", None if use else "switched off by the test")
        v = ident.copy()
        for _ in range(3):
            v = constrained_relax(v, target, H, frozen, N, 0.002, sweeps=3, omega=omega)
        out[use] = v
    np.testing.assert_allclose(out[True], out[False], rtol=0, atol=1e-12)


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("omega", [1.0, 1.8])
def test_constrained_relax_stays_fold_free_and_lowers_the_energy(monkeypatch, omega, compiled):
    """From a fold-free grid towards a folding target: every sweep keeps the corner Jacobians
    above the margin, the held boundary coordinates stay put, and ‖v − target‖²_H falls."""
    monkeypatch.setattr(jit, "_DISABLED", None if compiled else "switched off by the test")
    N = 17
    ident, target, H, frozen = _relax_case(N)
    assert (cell_min_jacobian(target.reshape(N, N, 2)) <= 0).any()

    def energy(v):
        d = v - target
        return float(d[:, 0] @ (H[0] @ d[:, 0]) + d[:, 1] @ (H[1] @ d[:, 1]))

    v, margin = ident.copy(), 0.002
    for _ in range(4):
        out = constrained_relax(v, target, H, frozen, N, margin, sweeps=3, omega=omega)
        assert cell_min_jacobian(out.reshape(N, N, 2)).min() >= margin
        assert energy(out) < energy(v)
        np.testing.assert_array_equal(out[frozen], ident[frozen])
        v = out


# ----------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("kw, word", [
    (dict(grid_size=1), "grid size"), (dict(grid_size=0), "grid size"),
    (dict(lam=0.0), "λ"), (dict(lam=-1.0), "λ"),
    (dict(k=0), "k nearest neighbours ="), (dict(s=0.0), "s ="), (dict(s=2.5), "s ="),
    (dict(iterations=0), "iterations"), (dict(boundary="open"), "boundary"),
    (dict(direction="up"), "direction"), (dict(weighting="x"), "weighting"),
    (dict(relax_sweeps=-1), "relax_sweeps"), (dict(relax_iterations=0), "relax_iterations"),
    (dict(relax_omega=2.0), "relax_omega"),
])
def test_bad_settings_name_the_setting(kw, word):
    P = line_network(1 / 4, 1 / 64)
    with pytest.raises(MatMorpherError, match=word):
        tg.solve_transport(P, P, tg.TransportSettings(**kw))


def test_bad_point_sets():
    P = line_network(1 / 4, 1 / 64)
    with pytest.raises(MatMorpherError, match="both point sets are empty"):
        tg.solve_transport(np.zeros((0, 2)), [], tg.TransportSettings(grid_size=8))
    with pytest.raises(MatMorpherError, match="coincide"):
        tg.solve_transport(np.full((50, 2), 0.3), P, tg.TransportSettings(grid_size=8))
    with pytest.raises(MatMorpherError, match="coincide"):
        tg.solve_transport(P, np.full((5, 2), 0.7), tg.TransportSettings(grid_size=8))
    with pytest.raises(MatMorpherError, match=r"\[0, 1\]"):
        tg.solve_transport(P + 1.5, P, tg.TransportSettings(grid_size=8))
    with pytest.raises(MatMorpherError, match="NaN"):
        tg.solve_transport(np.array([[np.nan, 0.2], [0.1, 0.1]]), P, tg.TransportSettings(grid_size=8))


@pytest.mark.parametrize("side", ["a", "b"])
def test_one_empty_side_gives_identity_and_a_warning(side):
    P = line_network(1 / 4, 1 / 64)
    args = (np.zeros((0, 2)), P) if side == "a" else (P, np.zeros((0, 2)))
    with pytest.warns(UserWarning, match="no contour points"):
        res = tg.solve_transport(*args, tg.TransportSettings(grid_size=16))
    np.testing.assert_array_equal(res.target, tg.identity_grid(16))
    assert res.folds == 0 and res.warnings


def test_progress_can_cancel():
    P = line_network(1 / 4, 1 / 128)
    seen = []

    def progress(f, msg):
        seen.append(f)
        return len(seen) < 3
    with pytest.raises(Cancelled):
        tg.solve_transport(P, smooth_warp(P, 0.01), tg.TransportSettings(grid_size=16), progress=progress)
    assert all(0.0 <= f <= 1.0 for f in seen)


def test_identity_grid_convention():
    g = tg.identity_grid(5)
    assert g.shape == (5, 5, 2)
    assert tuple(g[0, 4]) == (1.0, 0.0) and tuple(g[4, 0]) == (0.0, 1.0)   # target[l, k] = (k, l)/(N-1)
    assert (tg.grid_jacobians(g) == pytest.approx(1.0))


# ----------------------------------------------------------------------------- command line


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "matmorpher.matmorpher_addon.cli", *args],
                          capture_output=True, text=True, cwd=cwd)


def test_cli_point_files(tmp_path):
    P = line_network(1 / 4, 1 / 128)
    Q = smooth_warp(P, 0.01)
    np.savetxt(tmp_path / "p.txt", P)
    np.savetxt(tmp_path / "q.txt", Q)
    out = tmp_path / "grid.npz"
    r = _cli("transport", "--points-a", str(tmp_path / "p.txt"), "--points-b", str(tmp_path / "q.txt"),
             "--grid-size", "24", "--iterations", "4", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "on the α path" in r.stdout and len(r.stdout.strip().splitlines()) == 1
    with np.load(out) as z:
        assert z["target"].shape == (24, 24, 2)
        assert int(z["folds"]) == 0 and float(z["min_jacobian"]) > 0
        assert float(z["path_min_jacobian"]) >= tg.TransportSettings().fold_margin
        assert str(z["regularity_energy"]) == "distortion" and float(z["stiffness"]) == 1000.0
        assert str(z["direction"]) == "a2b" and tuple(z["points_used"]) == (len(P), len(Q))
        assert z["energy"].shape == (4,) and float(z["registration"]) < float(z["registration_identity"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.npz", "p.txt", "q.txt"]


def test_cli_bad_point_file_names_file_and_line(tmp_path):
    (tmp_path / "p.txt").write_text("0.1 0.2\n# comment\n0.3 zz\n")
    (tmp_path / "q.txt").write_text("0.1 0.2\n0.5 0.5\n")
    r = _cli("transport", "--points-a", str(tmp_path / "p.txt"), "--points-b", str(tmp_path / "q.txt"),
             "--out", str(tmp_path / "g.npz"))
    assert r.returncode == 2
    assert "p.txt" in r.stderr and "line 3" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "g.npz").exists()
    (tmp_path / "p.txt").write_text("0.1 1.2\n")
    r = _cli("transport", "--points-a", str(tmp_path / "p.txt"), "--points-b", str(tmp_path / "q.txt"),
             "--out", str(tmp_path / "g.npz"))
    assert r.returncode == 2 and "line 1" in r.stderr and "[0,1]" in r.stderr


def test_cli_bad_setting(tmp_path):
    np.savetxt(tmp_path / "p.txt", line_network(1 / 4, 1 / 64))
    r = _cli("transport", "--points-a", str(tmp_path / "p.txt"), "--points-b", str(tmp_path / "p.txt"),
             "--lambda", "0", "--out", str(tmp_path / "g.npz"))
    assert r.returncode == 2 and "lambda" in r.stderr and not (tmp_path / "g.npz").exists()


def test_transport_between_materials():
    contours, _ = _contour_modules()
    from matmorpher.matmorpher_addon.material import flat_material

    def disks(shift):
        m = flat_material(128, 128)
        yy, xx = np.mgrid[0:128, 0:128]
        h = np.zeros((128, 128), np.float32)
        for cx, cy in ((32, 32), (96, 40), (40, 96), (92, 92)):
            h[(xx - cx - shift) ** 2 + (yy - cy) ** 2 < 14 ** 2] = 1.0
        m.height = h
        return m

    seen = []
    res = tg.transport_between(disks(0), disks(4), tg.TransportSettings(grid_size=32),
                               progress=lambda f, msg: seen.append(f))
    assert res.folds == 0 and res.points_used[0] > 100 and res.points_used[1] > 100
    assert res.registration < 0.4 * res.registration_identity
    assert seen and max(seen) == pytest.approx(1.0) and all(0 <= f <= 1 for f in seen)
    # the disks moved right by 4 texels: f moves their centres right
    fc = tg.evaluate_grid(res.target, np.array([[32.5 / 128, 1 - 32.5 / 128]]))
    assert 1.5 / 128 < fc[0, 0] - 32.5 / 128 < 6 / 128


def test_neighbour_cache_is_exact_on_subsets_and_seeded_points():
    """The kNN cache (point subsets, seeding from a neighbour, moving points) equals a fresh kd-tree query."""
    rng = np.random.default_rng(11)
    Q = rng.random((3000, 2))
    P = rng.random((900, 2))
    tree = cKDTree(Q)
    cache = NeighbourCache(5, len(P))
    sub = np.arange(0, len(P), 3)
    X = P.copy()
    for it in range(6):
        X = np.clip(X + rng.normal(0, 0.004, X.shape), 0, 1)
        rows = sub if it < 3 else None
        if it == 3:
            cache.seed((np.arange(len(P)) // 3) * 3)
        Xr = X if rows is None else X[rows]
        d, j = cache.forward(tree, Xr, Q, rows)
        d_ref, j_ref = tree.query(Xr, k=5)
        # the neighbours are exact; their distances are the float32 ones that chose them
        np.testing.assert_array_equal(np.sort(j, axis=1), np.sort(j_ref, axis=1))
        np.testing.assert_allclose(np.sort(d, axis=1), d_ref, rtol=0, atol=1e-6)
    np.testing.assert_allclose(cache.nearest(tree, X), tree.query(X, k=1)[0], rtol=0, atol=1e-6)


def test_coarse_to_fine_keeps_the_registration(warped):
    """Coarse iterations on a point subsample register about as well as all points throughout."""
    P, Q = warped[:2]
    base = dict(grid_size=32, coarse_min_points=0)
    full = tg.solve_transport(P, Q, tg.TransportSettings(coarse_stride=1, **base))
    coarse = tg.solve_transport(P, Q, tg.TransportSettings(**base))   # default coarse_stride, fine_iterations
    assert coarse.folds == 0 and full.folds == 0
    assert coarse.registration < 1.15 * full.registration
    assert coarse.registration < 0.3 * coarse.registration_identity


def test_coarse_grid_iterations_recover_the_known_deformation(warped):
    """The first iterations on a grid of half the vertices, then the full grid: the known warp is
    recovered as well as on the full grid throughout, and the result keeps every path bound."""
    P, Q = warped[:2]
    base = dict(grid_size=64, coarse_min_points=0, fine_grid_iterations=2)
    full = tg.solve_transport(P, Q, tg.TransportSettings(coarse_grid_size=0, **base))
    two = tg.solve_transport(P, Q, tg.TransportSettings(coarse_grid_size=32, **base))
    assert len(two.solver_iterations) == len(full.solver_iterations) == 10
    err0 = np.linalg.norm(P - Q, axis=1).mean()
    for res in (full, two):
        assert res.target.shape == (64, 64, 2)
        assert res.distortion.path_min_jacobian >= 0.05 - 1e-9 and res.distortion.area_in_range == 1.0
        assert np.linalg.norm(tg.evaluate_grid(res.target, P) - Q, axis=1).mean() <= 0.5 * err0
    assert two.registration < 1.15 * full.registration
    assert two.registration < 0.3 * two.registration_identity


def test_cell_min_jacobian_matches_the_corner_jacobians():
    """The fast per-cell minimum equals the minimum of grid_jacobians' four corners (folded cells included)."""
    rng = np.random.default_rng(5)
    g = tg.identity_grid(33) + rng.normal(0, 0.02, (33, 33, 2))
    ref = tg.grid_jacobians(g).min(axis=-1)
    assert (ref <= 0).any() and (ref > 0).any()
    np.testing.assert_allclose(cell_min_jacobian(g), ref, rtol=1e-12, atol=1e-12)


# ----------------------------------------------------------------------------- compiled kernels


needs_jit = pytest.mark.skipif(not jit.available(), reason="numba not installed: only the NumPy path exists")


@needs_jit
def test_compiled_candidate_refresh_equals_numpy(monkeypatch):
    """The compiled kNN cache refresh gives the very same neighbours and distances as the NumPy code."""
    rng = np.random.default_rng(12)
    Q = rng.random((4000, 2))
    P = rng.random((1500, 2))
    tree = cKDTree(Q)
    runs = {}
    for use in (True, False):
        monkeypatch.setattr(jit, "_DISABLED", None if use else "switched off by the test")
        cache = NeighbourCache(7, len(P))
        X = P.copy()
        out = []
        for it in range(5):
            X = np.clip(X + np.random.default_rng(it).normal(0, 0.003, X.shape), 0, 1)
            out.append(cache.forward(tree, X, Q))
        runs[use] = (out, cache.requeried)
    for (d1, j1), (d2, j2) in zip(runs[True][0], runs[False][0]):
        np.testing.assert_array_equal(j1, j2)
        np.testing.assert_array_equal(d1, d2)
    assert runs[True][1] == runs[False][1]


@needs_jit
def test_compiled_data_term_matches_the_numpy_weights():
    rng = np.random.default_rng(13)
    Q = rng.random((2000, 2))
    d = np.sort(rng.uniform(0, 0.03, (800, 10)), axis=1)
    d[:5] = 0.0  # points exactly on a target
    j = rng.integers(0, len(Q), d.shape).astype(np.int32)
    s = tg.TransportSettings()
    Qx, Qy = np.ascontiguousarray(Q[:, 0]), np.ascontiguousarray(Q[:, 1])
    W, Cx, Cy, const = weighting_jit.data_term(d, j, Qx, Qy, Qx * Qx + Qy * Qy, s.kernel, s.s, s.eps, s.confidence_scale,
                                    2.0 * s.data_weight)
    w = pair_weights(d, s, 2.0)
    np.testing.assert_allclose(W, w.sum(1), rtol=2e-6)
    np.testing.assert_allclose(Cx, (w * Qx[j]).sum(1) / w.sum(1), rtol=2e-6)
    np.testing.assert_allclose(Cy, (w * Qy[j]).sum(1) / w.sum(1), rtol=2e-6)
    assert const == pytest.approx(float((w * (Qx * Qx + Qy * Qy)[j]).sum()), rel=2e-6)


@needs_jit
def test_compiled_and_numpy_solves_agree(monkeypatch, warped):
    """Both paths register alike, without folds (their grids differ only by the solve's own noise)."""
    P, Q = warped[:2]
    s = tg.TransportSettings(grid_size=32, coarse_min_points=0)
    a = tg.solve_transport(P, Q, s)
    monkeypatch.setattr(jit, "_DISABLED", "switched off by the test")
    b = tg.solve_transport(P, Q, s)
    assert a.folds == 0 and b.folds == 0
    assert a.registration == pytest.approx(b.registration, rel=0.05)
    assert np.abs(a.target - b.target).max() < 0.01


@needs_jit
def test_a_failing_transport_kernel_falls_back_to_numpy(monkeypatch, caplog, warped):
    from matmorpher.matmorpher_addon import jit as mjit

    P, Q = warped[:2]
    s = tg.TransportSettings(grid_size=32, coarse_min_points=0)
    monkeypatch.setattr(jit, "_DISABLED", "switched off by the test")
    want = tg.solve_transport(P, Q, s)
    monkeypatch.setattr(jit, "_DISABLED", None)

    def broken(*args):
        raise RuntimeError("simulated LLVM failure")

    monkeypatch.setattr(weighting_jit, "data_term", broken)
    monkeypatch.setattr(neighbours_jit, "refresh_candidates", broken)
    monkeypatch.setattr(mjit, "_DISABLED", None)
    with caplog.at_level("WARNING"):
        got = tg.solve_transport(P, Q, s)
    assert "simulated LLVM failure" in caplog.text and not mjit.available()
    np.testing.assert_array_equal(got.target, want.target)
    monkeypatch.setattr(mjit, "_DISABLED", None)


def test_weighting_strategies_say_what_differs():
    """The solve asks the weighting's strategy: the authors' integer step, unchanged-system reuse and no
    projection; the normalised weighting's fractional steps, reverse pairs and projection."""
    from matmorpher.matmorpher_addon.transport.weighting import Authors, Normalized, weighting

    auth = weighting(tg.TransportSettings(weighting="authors"))
    norm = weighting(tg.TransportSettings())
    assert isinstance(auth, Authors) and isinstance(norm, Normalized)
    assert [auth.delta(t, 10) for t in (1, 9, 10)] == [0, 0, 1]
    assert [norm.delta(t, 10) for t in (1, 10)] == [0.1, 1.0]
    fp = np.random.default_rng(0).random((50, 2))
    assert not auth.unchanged(fp) and auth.unchanged(fp.copy()) and not auth.unchanged(fp + 1e-9)
    assert not norm.unchanged(fp) and not norm.unchanged(fp)
    assert (auth.projects, auth.reverse_pairs, auth.coarse_to_fine) == (False, False, False)
    assert (norm.projects, norm.reverse_pairs, norm.coarse_to_fine) == (True, True, True)
    assert auth.solve_options(3, 10, True, 0, 8) == (0.0, True)
    assert norm.solve_options(10, 10, False, 0, 8) == (0.0, True)
    d = np.sort(np.random.default_rng(1).random((40, 5)) * 0.02, axis=1)
    j = np.random.default_rng(2).integers(0, 30, (40, 5))
    Qx, Qy = np.random.default_rng(3).random((2, 30))
    W, C, const = Normalized.data_term(norm, d, j, Qx, Qy, Qx ** 2 + Qy ** 2, 1.0)   # compiled when available
    W0, C0, const0 = super(Normalized, norm).data_term(d, j, Qx, Qy, Qx ** 2 + Qy ** 2, 1.0)  # NumPy
    np.testing.assert_allclose(W, W0, rtol=1e-5)
    np.testing.assert_allclose(C, C0, rtol=1e-5, atol=1e-12)


def test_nearest_points_equal_the_kd_tree(monkeypatch):
    """The compiled grid search gives the kd-tree's exact nearest points: clustered, outside the square,
    duplicated, a single point, more queries than points; and the NumPy path (the kd-tree) the same."""
    from matmorpher.matmorpher_addon.transport.neighbours import nearest_points

    rng = np.random.default_rng(4)
    P = line_network()
    cases = [(P + rng.normal(0, 0.003, P.shape), rng.random((5000, 2))),
             (np.clip(P * 1.2 - 0.1, -0.15, 1.15), rng.random((3000, 2))),   # some points outside [0, 1]²
             (np.repeat(P[:50], 3, axis=0), P[::7]),
             (P[:1], rng.random((100, 2))),
             (rng.random((20, 2)) * 0.05 + 0.9, rng.random((9000, 2)))]      # one corner holds all points
    for use in (True, False):
        monkeypatch.setattr(jit, "_DISABLED", None if use else "switched off by the test")
        for X, q in cases:
            d, i = nearest_points(X, q)
            d0, i0 = cKDTree(X).query(q, k=1)
            np.testing.assert_allclose(d, d0, rtol=0, atol=1e-15)
            assert np.allclose(np.hypot(*(X[i] - q).T), d0, rtol=0, atol=1e-15)


@needs_jit
def test_compiled_normal_matrix_equals_the_sparse_products(monkeypatch):
    """Σ_i W_i A_iᵀA_i + the Laplacian part, scattered point by point into the pattern, equals the
    NumPy path's (cells·16 × points) product and scatter, on every point and on a subset."""
    from matmorpher.matmorpher_addon.transport.system import Problem

    rng = np.random.default_rng(5)
    P = np.concatenate([rng.random((3000, 2)), [[0.0, 0.0], [1.0, 1.0], [1.0, 0.0]]])   # corners: last cells
    prob = Problem(P, tg.TransportSettings(grid_size=24))
    lap = prob.lap_vector(rng.random(prob.L.shape[0]))
    for rows in (None, np.arange(0, len(P), 3)):
        lev = prob.level(rows)
        W = rng.random(len(P) if rows is None else len(rows))
        monkeypatch.setattr(jit, "_DISABLED", None)
        got = prob.matrix(W, lap, lev)
        monkeypatch.setattr(jit, "_DISABLED", "switched off by the test")
        want = prob.matrix(W, lap, lev)
        np.testing.assert_array_equal(got.indices, want.indices)
        np.testing.assert_allclose(got.data, want.data, rtol=1e-13, atol=1e-13 * np.abs(want.data).max())
        dense = (lev.A.T @ sp.diags(W) @ lev.A).toarray()
        np.testing.assert_allclose(got.toarray() - sp.csr_matrix((lap, want.indices, want.indptr)).toarray(),
                                   dense, atol=1e-12)


@needs_jit
def test_ring_search_stops_at_the_nearest_unscanned_cell():
    """``knn_in_cells`` stops once no unscanned cell can hold a nearer point (the nearest side of the
    scanned square of cells, not r cell widths): the kd-tree's k nearest on points and queries that
    sit on and just beside the cell boundaries, far outside the square, and in a sparse corner."""
    from matmorpher.matmorpher_addon.transport.neighbours import _CellGrid

    rng = np.random.default_rng(9)
    g = 40
    lattice = np.stack(np.meshgrid(np.arange(g + 1) / g, np.arange(g + 1) / g), -1).reshape(-1, 2)
    points = np.concatenate([lattice[rng.random(len(lattice)) < 0.35], rng.random((600, 2)) * 0.3 + 0.7,
                             [[1.3, 0.5], [-0.2, 0.1]]])
    near_edges = np.concatenate([lattice + rng.choice([-1e-9, 1e-9, 0.0], lattice.shape),
                                 rng.random((3000, 2)), rng.random((200, 2)) * 1.6 - 0.3])
    tree = cKDTree(points)
    for k in (1, 8):
        grid = _CellGrid.build(points)
        d, j = grid.knn(np.clip(near_edges, -0.3, 1.3), np.arange(len(near_edges)), k)
        d0, _ = tree.query(np.clip(near_edges, -0.3, 1.3), k=k)
        np.testing.assert_allclose(d, d0.reshape(d.shape), rtol=0, atol=1e-15)


def test_neighbour_cache_queries_equal_with_and_without_kernels(monkeypatch):
    """The cache's fresh queries (the compiled grid search, or the kd-tree) give the very same neighbours
    and distances, on a moving point set that needs requeries every step."""
    rng = np.random.default_rng(21)
    Q = rng.random((6000, 2))
    positions = [rng.random((2500, 2))]
    for _ in range(3):
        positions.append(np.clip(positions[-1] + rng.normal(0, 0.01, positions[-1].shape), 0, 1))
    tree = cKDTree(Q)
    runs = {}
    for use in (True, False):
        monkeypatch.setattr(jit, "_DISABLED", None if use else "switched off by the test")
        cache = NeighbourCache(7, len(positions[0]))
        runs[use] = ([cache.forward(tree, X, Q) for X in positions], list(cache.requeried))
    for (d1, j1), (d0, j0) in zip(runs[True][0], runs[False][0]):
        np.testing.assert_array_equal(j1, j0)
        np.testing.assert_array_equal(d1, d0)
    assert runs[True][1] == runs[False][1] and sum(runs[True][1][1:]) > 0
