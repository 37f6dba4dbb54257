# SPDX-License-Identifier: GPL-3.0-or-later
"""Inverse warp f_S^{-1}: rasterised displaced grid and fixed-point iteration (paper §5.3)."""

from __future__ import annotations

import numpy as np
import pytest

from matmorpher.matmorpher_addon.coords import texel_centres_uv
from matmorpher.matmorpher_addon.errors import MatMorpherError
from matmorpher.matmorpher_addon.morph import inverse_warp as iw
from matmorpher.matmorpher_addon.transport.grid_geometry import evaluate_grid
from warp_grids import random_periodic_grid, rest_grid, smooth_grid


def piecewise_linear_forward(target_disp, p):
    """f_S on the triangulated grid (the map the rasteriser inverts exactly)."""
    n = target_disp.shape[0]
    s = np.clip(p[..., 0], 0, 1) * (n - 1)
    t = np.clip(p[..., 1], 0, 1) * (n - 1)
    k = np.minimum(s.astype(int), n - 2)
    l = np.minimum(t.astype(int), n - 2)
    a, b = s - k, t - l
    v00, v10 = target_disp[l, k], target_disp[l, k + 1]
    v11, v01 = target_disp[l + 1, k + 1], target_disp[l + 1, k]
    lower = (a >= b)[..., None]  # triangle (v00, v10, v11) where a >= b, else (v00, v11, v01)
    aa, bb = a[..., None], b[..., None]
    low = v00 + aa * (v10 - v00) + bb * (v11 - v10)
    up = v00 + bb * (v01 - v00) + aa * (v11 - v01)
    return np.where(lower, low, up)


def wrapped_texel_error(fq, q, h, w):
    e = fq - q
    e -= np.round(e)  # periodic: a point one tile away is the same point
    return np.hypot(e[..., 0] * w, e[..., 1] * h)


def test_identity_returns_texel_centres():
    h, w = 37, 53
    p1 = iw.rasterized_inverse(rest_grid(9), 0.8, (h, w))
    assert p1.shape == (h, w, 2) and p1.dtype == np.float32
    assert np.abs(p1 - texel_centres_uv(h, w)).max() < 1e-6


def test_evaluate_grid_is_bilinear_and_clamped():
    rng = np.random.default_rng(1)
    t = rest_grid(4) + rng.normal(0, 0.01, (4, 4, 2))
    # At vertices it returns the vertex value (target[l, k] = f(k/(N-1), l/(N-1))).
    assert np.allclose(evaluate_grid(t, np.array([1 / 3, 2 / 3])), t[2, 1])
    # Halfway between two vertices along u: their mean.
    assert np.allclose(evaluate_grid(t, np.array([0.5, 0.0])), (t[0, 1] + t[0, 2]) / 2)
    assert np.allclose(evaluate_grid(t, np.array([1.7, -3.0])), t[0, 3])


@pytest.mark.parametrize("alpha", [1.0, 0.6])
def test_forward_of_inverse_is_identity(alpha):
    """f_S(f_S^{-1}(q)) = q: within 1e-3 texel on the triangulated grid, 0.05 texel bilinear."""
    h, w = 256, 192
    t = smooth_grid(64, 0.04)
    res = iw.rasterize_inverse(t, alpha, (h, w))
    p1 = res.p1.astype(np.float64)
    q = texel_centres_uv(h, w)
    fs = iw.displaced_grid(t, alpha)
    exact = wrapped_texel_error(piecewise_linear_forward(fs, p1), q, h, w)
    assert exact.max() < 1e-3, exact.max()
    rest = p1
    bilinear = rest + alpha * (evaluate_grid(t, rest) - rest)
    e = wrapped_texel_error(bilinear, q, h, w)
    assert e.max() < 0.05, e.max()


def test_every_texel_covered_exactly_once_with_wrap():
    h, w = 200, 160
    res = iw.rasterize_inverse(smooth_grid(33, 0.05), 1.0, (h, w))
    assert res.welded
    assert res.from_copies > 0            # the deformation moved the border, copies filled it
    assert res.emitted + res.from_copies == h * w
    assert res.overlaps == 0 and res.filled == 0


def test_shared_edges_through_texel_centres_counted_once():
    # N - 1 divides W and H: grid lines pass exactly through rows/columns of texel centres
    # after this shift (vertex x = k*8 - 0.5 + 0.5 = integer).
    n, h, w = 9, 64, 64
    t = rest_grid(n) + np.array([0.5 / w, -0.5 / h])
    res = iw.rasterize_inverse(t, 1.0, (h, w), wrap=True)
    assert res.emitted + res.from_copies == h * w and res.overlaps == 0 and res.filled == 0


def test_without_wrap_border_is_clamped():
    h, w = 64, 64
    t = rest_grid(17)
    t[..., 0] = 0.1 + 0.8 * t[..., 0]  # the grid shrinks: a border band is outside it
    res = iw.rasterize_inverse(t, 1.0, (h, w), wrap=False)
    assert res.filled > 0 and res.overlaps == 0
    p1 = res.p1
    assert p1.min() >= 0.0 and p1.max() <= 1.0
    # The band outside (u < 0.1 of the output) is clamped: it repeats the first covered column,
    # which shows A's border (u within a texel of 0 of the shrunk grid: 1/(0.8 * 64)).
    assert np.array_equal(p1[:, :5], np.repeat(p1[:, 6:7], 5, axis=1))
    assert p1[:, :5, 0].max() < 1.5 / (0.8 * w) and p1[:, -5:, 0].min() > 1 - 1.5 / (0.8 * w)


def test_alpha_map_moves_only_where_it_is_one():
    h, w = 128, 128
    t = smooth_grid(33, 0.03)
    x = (np.arange(w) + 0.5) / w
    ramp = np.clip((x - 0.5) * 4.0, 0.0, 1.0)  # α = 0 on the left half, a ramp to 1 on the right
    amap = np.tile(ramp, (h, 1)).astype(np.float32)
    res = iw.rasterize_inverse(t, amap, (h, w), wrap=False)
    q = texel_centres_uv(h, w)
    p1 = res.p1.astype(np.float64)
    err = wrapped_texel_error(p1, q, h, w)
    assert err[:, 8:56].max() < 1e-3          # α = 0 there: p1 = q
    assert err[:, 80:120].max() > 1.0         # α > 0 there: moved
    # Exact inverse of the triangulated f_S (α sampled at the vertices, as the paper's GPU does).
    fs = iw.displaced_grid(t, amap, wrap=False)
    assert wrapped_texel_error(piecewise_linear_forward(fs, p1), q, h, w)[10:-10, 10:-10].max() < 1e-3
    # And close to the continuous f_S(p) = p + α(p)(f(p) - p) since this α varies slowly.
    fwd = p1 + iw.sample_alpha(amap, p1, wrap=False)[..., None] * (evaluate_grid(t, p1) - p1)
    assert wrapped_texel_error(fwd, q, h, w)[10:-10, 10:-10].max() < 0.1


def test_alpha_map_of_other_size_is_sampled():
    t = smooth_grid(17, 0.03)
    a_small = np.full((16, 16), 0.5, np.float32)
    assert np.allclose(iw.rasterized_inverse(t, a_small, (64, 64)), iw.rasterized_inverse(t, 0.5, (64, 64)),
                       atol=1e-6)


def test_alpha_outside_range_warns_and_clamps():
    t = smooth_grid(9, 0.03)
    with pytest.warns(UserWarning, match="outside"):
        p = iw.rasterized_inverse(t, 1.5, (32, 32))
    assert np.allclose(p, iw.rasterized_inverse(t, 1.0, (32, 32)))


def test_folded_grid_is_a_clear_error():
    t = rest_grid(9)
    t[4, 4] = [0.9, 0.9]  # one vertex pulled across its neighbours
    with pytest.raises(MatMorpherError, match="folds over"):
        iw.rasterized_inverse(t, 1.0, (32, 32))
    # At α = 0 nothing moves: no fold.
    iw.rasterized_inverse(t, 0.0, (32, 32))


@pytest.mark.parametrize("bad", [np.zeros((4, 5, 2)), np.zeros((4, 4)), np.full((3, 3, 2), np.nan),
                                 np.full((3, 3, 2), 40.0), np.zeros((1, 1, 2))])
def test_bad_grid_is_a_clear_error(bad):
    with pytest.raises(MatMorpherError, match="grid"):
        iw.rasterized_inverse(bad, 1.0, (8, 8))


def test_bad_alpha_map_is_a_clear_error():
    t = rest_grid(5)
    with pytest.raises(MatMorpherError, match="alpha map"):
        iw.rasterized_inverse(t, np.full((8, 8), np.nan), (8, 8))


def test_fixed_point_matches_on_small_displacement():
    h = w = 128
    t = smooth_grid(33, 0.01)
    raster = iw.rasterized_inverse(t, 1.0, (h, w))
    fp = iw.fixed_point_inverse(t, 1.0, (h, w))
    assert wrapped_texel_error(fp.astype(np.float64), raster.astype(np.float64), h, w).max() < 0.05


def test_fixed_point_error_measured():
    """Fixed-point vs rasterised inverse on realistic periodic grids (N = 128, α = 1).

    The grids are random smooth periodic deformations scaled to a maximum
    displacement gradient |∇d| (the contraction factor of the iteration); the
    transport solver's grids on the shared materials stay below about 0.5. Figures
    (errors in texels of a 4096² texture) are written in the inverse_warp docstring;
    the assertions keep them from silently getting worse.
    """
    h = w = 256
    rows = []
    for grad in (0.25, 0.5, 0.9):
        t = random_periodic_grid(128, grad)
        amp = np.abs(t - rest_grid(128)).max()
        raster = iw.rasterized_inverse(t, 1.0, (h, w)).astype(np.float64)
        fp = iw.fixed_point_inverse(t, 1.0, (h, w), iterations=16).astype(np.float64)
        e = wrapped_texel_error(fp, raster, 1, 1) * 4096
        rows.append((grad, amp, e.mean(), np.percentile(e, 99), e.max()))
    print("\n|grad d| | max displacement | mean | p99 | max   (texels at 4K)")
    for r in rows:
        print("%.2f | %.3f | %.3f | %.3f | %.3f" % r)
    assert rows[0][2] < 0.05 and rows[0][4] < 0.5
    assert rows[1][2] < 0.2 and rows[1][4] < 2.0
    assert rows[2][4] > rows[1][4]  # near |∇d| = 1 the iteration converges slowly or not at all


def test_forward_attribute_is_triangulated_f_of_p1():
    h, w = 96, 80
    t = smooth_grid(33, 0.04)
    res = iw.rasterize_inverse(t, 0.7, (h, w), forward=True)
    p1 = res.p1.astype(np.float64)
    assert np.allclose(res.p1, iw.rasterized_inverse(t, 0.7, (h, w)), atol=1e-7)
    expected = piecewise_linear_forward(t, p1)
    assert np.abs(res.p2 - expected).max() * max(h, w) < 1e-3
    # At α = 1, p2 = f(f^{-1}(q)) = q up to float32 rounding.
    r1 = iw.rasterize_inverse(t, 1.0, (h, w), forward=True)
    assert wrapped_texel_error(r1.p2.astype(np.float64), texel_centres_uv(h, w), h, w).max() < 1e-3


def test_the_triangulated_interpolant_is_the_one_the_rasteriser_inverts():
    """grid_geometry.evaluate_grid_triangulated at p₁ gives the rasteriser's own p₂ = f(p₁) (so
    α = 1 returns B exactly on either path of frame_points), and differs from the bilinear f."""
    from matmorpher.matmorpher_addon.transport.grid_geometry import evaluate_grid_triangulated

    t = smooth_grid(9, 0.05)
    res = iw.rasterize_inverse(t, 0.6, (40, 56), forward=True)
    tri = evaluate_grid_triangulated(t, res.p1)
    assert tri.dtype == np.float32 and tri.shape == (40, 56, 2)
    assert np.abs(tri - res.p2).max() < 1e-5
    assert np.abs(tri - piecewise_linear_forward(t, res.p1.astype(np.float64))).max() < 1e-5
    assert np.abs(evaluate_grid(t, res.p1) - tri).max() > 1e-4
