# SPDX-License-Identifier: GPL-3.0-or-later
"""Fold-free along the whole morph path, bounded distortion: grid_geometry, fold_free, the distortion term."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from matmorpher.matmorpher_addon.transport import fold_free as ff
from matmorpher.matmorpher_addon import jit
from matmorpher.matmorpher_addon import transport as tg
from matmorpher.matmorpher_addon.cli import main
from matmorpher.matmorpher_addon.errors import MatMorpherError
from matmorpher.matmorpher_addon.transport.grid_geometry import (
    distortion_report, grid_triangles, identity_grid, path_folds, path_min_determinant, singular_values,
    triangle_jacobians)
from matmorpher.matmorpher_addon.transport.distortion import DistortionTerm, symmetric_weight
from matmorpher.matmorpher_addon.transport.system import grid_operators


def rotation(theta: float) -> np.ndarray:
    return np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])


def swirl(N: int, angle: float, squash: float, radius2: float = 0.2) -> np.ndarray:
    """A grid that turns the neighbourhood of the centre by up to ``angle`` and squashes it along one
    axis by ``squash``: fold-free at α = 1 for these parameters, but det((1−α)I + αJ) < 0 in between."""
    g = identity_grid(N).reshape(-1, 2)
    c = np.array([0.5, 0.5])
    d = g - c
    fall = np.exp(-(d ** 2).sum(1) / radius2)
    ang = angle * fall
    sq = 1.0 - (1.0 - squash) * fall
    d = np.stack([d[:, 0], d[:, 1] * sq], 1)
    out = c + np.stack([np.cos(ang) * d[:, 0] - np.sin(ang) * d[:, 1],
                        np.sin(ang) * d[:, 0] + np.cos(ang) * d[:, 1]], 1)
    return out.reshape(N, N, 2)


# ----------------------------------------------------------------------------- geometry


def test_triangle_jacobians_of_an_affine_map_are_exact():
    A = np.array([[1.2, 0.3], [-0.1, 0.8]])
    g = (identity_grid(7) - 0.5) @ A.T + 0.5
    np.testing.assert_allclose(triangle_jacobians(g), np.broadcast_to(A, (2 * 36, 2, 2)), atol=1e-12)
    s1, s2 = singular_values(triangle_jacobians(g)[:1])
    np.testing.assert_allclose([s1[0], s2[0]], np.linalg.svd(A, compute_uv=False), atol=1e-12)


def test_path_minimum_matches_dense_sampling():
    rng = np.random.default_rng(4)
    J = np.eye(2) + rng.normal(0, 0.9, (400, 2, 2))
    pmin, parg = path_min_determinant(J)
    al = np.linspace(0, 1, 4001)
    M = (1 - al)[:, None, None, None] * np.eye(2) + al[:, None, None, None] * J[None]
    dets = np.linalg.det(M)                                            # (α, T)
    np.testing.assert_allclose(pmin, dets.min(axis=0), atol=1e-5)
    np.testing.assert_allclose(np.linalg.det((1 - parg)[:, None, None] * np.eye(2) + parg[:, None, None] * J),
                               pmin, atol=1e-12)


def test_path_folds_names_the_first_alpha():
    N = 9
    R = rotation(np.deg2rad(170)) @ np.diag([1.0, 0.5])
    g = (identity_grid(N) - 0.5) @ R.T + 0.5
    assert (tg.grid_jacobians(g) > 0).all()                      # fold-free at α = 1 ...
    count, alpha = path_folds(g)
    assert count == 4 * (N - 1) ** 2                             # ... but every triangle turns over on the way
    al = np.linspace(0, 1, 200001)
    dets = np.linalg.det((1 - al)[:, None, None] * np.eye(2) + al[:, None, None] * R)
    assert alpha == pytest.approx(al[np.argmax(dets <= 0)], abs=1e-4)
    assert path_folds(identity_grid(N)) == (0, float("inf"))


# ----------------------------------------------------------------------------- the projection


@pytest.mark.parametrize("bounds", [None, (1 / 3.6, 3.6, 7.5)])
def test_projection_makes_a_folding_path_safe(bounds):
    N = 33
    target = swirl(N, angle=2.8, squash=0.45)
    assert (tg.grid_jacobians(target) > 0).all() and path_folds(target)[0] > 0
    rest = identity_grid(N).reshape(-1, 2)
    out, ok = ff.path_safe_step(rest, target.reshape(-1, 2), N, 0.05, bounds)
    assert ok
    assert ff.path_min_per_triangle(out, N).min() >= 0.05
    if bounds is not None:
        tri = grid_triangles(N, both_diagonals=True)
        from matmorpher.matmorpher_addon.transport.grid_geometry import jacobians_of, rest_edge_inverses
        assert ff.within_bounds(jacobians_of(out, tri, rest_edge_inverses(N, tri)), bounds).all()
    # every vertex moves along its own step, by a fraction in [0, 1]
    step = target.reshape(-1, 2) - rest
    frac = ((out - rest) * step).sum(1) / np.maximum((step ** 2).sum(1), 1e-300)
    np.testing.assert_allclose(out - rest, frac[:, None] * step, atol=1e-12)
    assert frac.min() >= 0 and frac.max() <= 1 and frac.max() > 0


@pytest.mark.parametrize("bounds", [None, (0.3, 3.5, 7.0)])
def test_compiled_projection_equals_numpy(monkeypatch, bounds):
    if not jit.available():
        pytest.skip("numba not installed: only the NumPy path exists")
    N = 33
    rng = np.random.default_rng(2)
    new = swirl(N, 2.8, 0.5).reshape(-1, 2) + 0.002 * rng.standard_normal((N * N, 2))
    rest = identity_grid(N).reshape(-1, 2)
    compiled, ok1 = ff.path_safe_step(rest, new, N, 0.05, bounds)
    monkeypatch.setattr(jit, "_DISABLED", "test")
    numpy_, ok2 = ff.path_safe_step(rest, new, N, 0.05, bounds)
    assert ok1 and ok2
    np.testing.assert_array_equal(compiled, numpy_)


# ----------------------------------------------------------------------------- the distortion term


def test_symmetric_weight_is_one_at_rest_and_a_symmetric_barrier():
    assert symmetric_weight(np.array([1.0]), np.array([1.0]))[0] == pytest.approx(1.0)
    s = np.array([0.9, 0.7, 0.5, 0.3])
    w = symmetric_weight(np.ones(4), s)
    assert (np.diff(w) > 0).all()                                 # grows as a triangle collapses
    # compressing A's texture by σ costs what stretching it by 1/σ does (that compresses B's)
    np.testing.assert_allclose(symmetric_weight(1 / s, np.ones(4)), w)


def test_distortion_term_is_the_quadratic_of_its_energy():
    """xᵀ S x − 2 bᵀ x + c from matrix_data and rhs equals Σ coef h² ‖J − R‖² at random grids."""
    N = 6
    ops = grid_operators(N, "periodic", 4000.0)
    term = DistortionTerm(N, ops["_cell_slots"], len(ops["pattern"].data))
    rng = np.random.default_rng(0)
    for _ in range(3):
        v = identity_grid(N).reshape(-1, 2) + 0.03 * rng.standard_normal((N * N, 2))
        w, R = term.local_step(v + 0.01 * rng.standard_normal(v.shape))
        coef = rng.random(len(w)) * w
        S = ops["pattern"].copy()
        S.data = term.matrix_data(coef)
        b = term.rhs(coef, R)
        const = float((coef / (N - 1) ** 2 * (R ** 2).sum(axis=(1, 2))).sum())
        quad = sum(v[:, a] @ (S @ v[:, a]) - 2 * b[:, a] @ v[:, a] for a in (0, 1)) + const
        assert quad == pytest.approx(term.energy(v, coef, R), rel=1e-10)


def test_local_step_clamps_the_rotation():
    N = 5
    ops = grid_operators(N, "periodic", 4000.0)
    term = DistortionTerm(N, ops["_cell_slots"], len(ops["pattern"].data), max_rotation_deg=30.0)
    g = (identity_grid(N) - 0.5) @ rotation(np.deg2rad(60)).T + 0.5
    w, R = term.local_step(g.reshape(-1, 2))
    np.testing.assert_allclose(R, np.broadcast_to(rotation(np.deg2rad(30)), R.shape), atol=1e-12)
    np.testing.assert_allclose(w, 1.0)


# ----------------------------------------------------------------------------- the solve


def swirl_points(angle: float, squash: float) -> tuple[np.ndarray, np.ndarray]:
    """Curves of A, and B = the same curves moved by the swirl (turned and squashed in the middle)."""
    t = np.linspace(0, 1, 1200, endpoint=False)
    lines = [np.stack([t, np.full_like(t, y)], 1) for y in np.linspace(0.1, 0.9, 9)]
    lines += [np.stack([np.full_like(t, x), t], 1) for x in np.linspace(0.1, 0.9, 9)]
    P = np.concatenate(lines)
    N = 129
    g = swirl(N, angle, squash)
    Q = np.clip(tg.evaluate_grid(g, P), 0.0, 1.0)
    return P, Q


def test_rotation_plus_squash_is_fold_free_on_the_whole_path():
    """B is A turned by up to 160° and squashed in the middle: a grid that reproduces it is fold-free
    at α = 1 but folds between the endpoints (the earlier solver's acceptance test was α = 1 only);
    the solver's grid holds the margin at every α and keeps its triangles within the bounds."""
    P, Q = swirl_points(2.8, 0.45)
    g = swirl(129, 2.8, 0.45)
    assert path_folds(g)[0] > 0 and (tg.grid_jacobians(g) > 0).all()
    s = tg.TransportSettings(grid_size=48)
    with warnings.catch_warnings():
        warnings.simplefilter("error")            # no fold warning
        res = tg.solve_transport(P, Q, s)
    rep = distortion_report(res.target)
    assert res.path_min_jacobian == pytest.approx(rep.path_min_jacobian)
    assert rep.path_min_jacobian >= s.fold_margin - 1e-9 and rep.path_folds == 0
    assert rep.area_in_range == 1.0 and rep.anisotropy_p99 <= s.anisotropy_bound + 1e-6
    assert res.registration < 0.7 * res.registration_identity
    # the frames in between bake: the rasteriser finds no fold at any α
    from matmorpher.matmorpher_addon.morph.inverse_warp import rasterize_inverse
    for alpha in (0.25, 0.5, 0.75, 1.0):
        rasterize_inverse(res.target, alpha, (64, 64))


def test_auto_direction_keeps_the_better_quality():
    P, Q = swirl_points(1.2, 0.6)
    base = dict(grid_size=32, iterations=6)
    a2b = tg.solve_transport(P, Q, tg.TransportSettings(direction="a2b", **base))
    b2a = tg.solve_transport(P, Q, tg.TransportSettings(direction="b2a", **base))
    auto = tg.solve_transport(P, Q, tg.TransportSettings(direction="auto", **base))
    best = min((a2b, b2a), key=lambda r: r.quality)
    assert auto.direction == best.direction
    assert auto.quality == pytest.approx(best.quality)
    for r in (a2b, b2a, auto):
        assert r.path_min_jacobian > 0
        ratio = r.registration / r.registration_identity
        assert r.quality == pytest.approx(tg.morph_quality(ratio, r.target))


def test_bake_refuses_a_grid_that_folds_on_the_path_naming_alpha(tmp_path):
    from matmorpher.matmorpher_addon.bake import sequence as bake
    from matmorpher.matmorpher_addon.io.procedural import demo_pair

    a, b = demo_pair(32)
    g = swirl(17, 2.8, 0.45)
    count, alpha = path_folds(g)
    assert count > 0
    with pytest.raises(MatMorpherError, match=f"α = {alpha:.2f}"):
        bake.bake(a, b, g, [0.0, 0.5, 1.0], tmp_path / "out")
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
    # frames before the fold bake
    bake.bake(a, b, g, [0.5 * alpha], tmp_path / "early")


def test_cli_grid_that_folds_on_the_path_gets_one_line(tmp_path, capsys):
    from matmorpher.matmorpher_addon.cli.commands.demo import save_demo_material
    from matmorpher.matmorpher_addon.io.procedural import demo_pair

    a, b = demo_pair(32)
    save_demo_material(tmp_path / "A", a)
    save_demo_material(tmp_path / "B", b)
    g = swirl(17, 2.8, 0.45)
    np.savez(tmp_path / "swirl.npz", target=g)
    rc = main(["morph", str(tmp_path / "A"), str(tmp_path / "B"), "--grid", str(tmp_path / "swirl.npz"),
               "--frames", "3", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert rc == 2 and len(lines) == 1, err
    assert f"α = {path_folds(g)[1]:.2f}" in lines[0] and "matmorpher transport" in lines[0]


def test_rest_edge_inverses_are_the_inverses_of_the_rest_edges():
    from matmorpher.matmorpher_addon.transport.grid_geometry import cell_triangulation, rest_edge_inverses

    N = 6
    tri = grid_triangles(N, both_diagonals=True)
    l, k = np.divmod(tri, N)
    r = np.stack([k, l], axis=-1) / (N - 1)
    E = np.stack([r[:, 1] - r[:, 0], r[:, 2] - r[:, 0]], axis=-1)
    np.testing.assert_allclose(rest_edge_inverses(N, tri), np.linalg.inv(E), atol=1e-12)
    cached_tri, cached_inv = cell_triangulation(N)
    np.testing.assert_array_equal(cached_tri, tri)
    assert not cached_inv.flags.writeable


def test_vertex_values_image_puts_v_up_in_row_zero():
    from matmorpher.matmorpher_addon.transport.grid_geometry import vertex_values_image

    g = identity_grid(5)
    v_img = vertex_values_image(g[..., 1].ravel())  # the value at each vertex is its own v
    u_img = vertex_values_image(g[..., 0])
    assert v_img.dtype == np.float32 and v_img.shape == (5, 5) and v_img.flags.c_contiguous
    np.testing.assert_allclose(v_img, np.repeat(np.linspace(1.0, 0.0, 5)[:, None], 5, axis=1))  # row 0 is v = 1
    np.testing.assert_allclose(u_img, np.repeat(np.linspace(0.0, 1.0, 5)[None], 5, axis=0))
    with pytest.raises(MatMorpherError, match="the α weights: 10 values"):
        vertex_values_image(np.zeros(10), "the α weights")
