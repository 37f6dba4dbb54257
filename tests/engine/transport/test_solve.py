# SPDX-License-Identifier: GPL-3.0-or-later
"""The transport solve (paper §4.2, ``transport/solve.py``): the dense reference, known deformations,
outliers, boundaries, directions, folds on real and unrelated point sets, bad input, cancelling, the
compiled and NumPy paths."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.spatial import cKDTree

from matmorpher.matmorpher_addon import jit
from matmorpher.matmorpher_addon import transport as tg
from matmorpher.matmorpher_addon.errors import Cancelled, MatMorpherError
from matmorpher.matmorpher_addon.transport import neighbours_jit, weighting_jit
from matmorpher.matmorpher_addon.transport.grid_geometry import distortion_report
from transport_cases import line_network, mean_nearest, smooth_warp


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


def _contour_modules():
    from matmorpher.matmorpher_addon.contours import extraction as contours
    from matmorpher.matmorpher_addon.io import materials as io_materials

    return contours, io_materials


@pytest.mark.parametrize("a, b, channel", [
    ("paving_stones_130", "metal_plates_006", "height"),
    ("facade_005", "wood_floor_040", "albedo"),    # unrelated photographic textures
])
def test_no_fold_over_on_shared_materials(shared_set, a, b, channel, capsys):
    contours, io_materials = _contour_modules()
    pts = []
    for name in (a, b):
        m = io_materials.load_material(shared_set(name))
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
    """A dense source and a sparse target that is a third of its lines under a known smooth warp (a dense
    -> sparse pair with a known answer). The true warp maps the matched lines exactly and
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


needs_jit = pytest.mark.skipif(not jit.available(), reason="numba not installed: only the NumPy path exists")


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
