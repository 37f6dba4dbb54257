# SPDX-License-Identifier: GPL-3.0-or-later
"""Sobel coarse normals, the height factor and RNM details (paper §5.2, docs/design/formulas.md)."""

from __future__ import annotations

import numpy as np
import pytest

from matmorpher.matmorpher_addon.morph import normal_details as nd
from matmorpher.matmorpher_addon.morph.numpy_ops import NumpyOps, as_vector, from_vector
from matmorpher.shaders import morph_programs as mp


def random_normals(rng, n, zmin=0.05):
    v = rng.normal(size=(n, 3))
    v[:, 2] = np.abs(v[:, 2]) + zmin
    return (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)


def sine_height(h, w, amp=0.5):
    """A tileable height field and its analytic per-texel derivatives (x = col, y up)."""
    r, c = np.mgrid[0:h, 0:w].astype(np.float64)
    kx, ky = 2 * np.pi * 3 / w, 2 * np.pi * 2 / h
    # y up: y = H - 1 - r, so d/dy = -d/dr
    hgt = 0.5 + amp * 0.5 * np.sin(kx * c) * np.cos(ky * r)
    dx = amp * 0.5 * kx * np.cos(kx * c) * np.cos(ky * r)
    dy = amp * 0.5 * ky * np.sin(kx * c) * np.sin(ky * r)  # -d/dr of cos(ky r) sin(...)
    return hgt.astype(np.float32), dx, dy, (kx, ky)


def test_sobel_signs_y_up():
    h = w = 32
    r, c = np.mgrid[0:h, 0:w].astype(np.float32)
    sx, sy = nd.sobel_gradients(c / w, wrap=False)  # rises to the right
    assert sx[16, 16] == pytest.approx(8 / w) and sy[16, 16] == pytest.approx(0)
    sx, sy = nd.sobel_gradients(1 - r / h, wrap=False)  # rises upwards (towards row 0)
    assert sy[16, 16] == pytest.approx(8 / h) and sx[16, 16] == pytest.approx(0)
    n = nd.coarse_normal(1 - r / h, 1.0, wrap=False)
    assert n[16, 16, 1] < 0  # OpenGL: a surface rising towards +y faces −y


def test_sobel_wraps_around_and_matches_analytic_gradient():
    hgt, dx, dy, (kx, ky) = sine_height(64, 96)
    sx, sy = nd.sobel_gradients(hgt, wrap=True)
    # Sobel of a sinusoid: 8·d/dx times sin(k)/k (central difference) times (2 + 2cos k)/4 (smoothing)
    gx = 8 * dx * np.sin(kx) / kx * (2 + 2 * np.cos(ky)) / 4
    gy = 8 * dy * np.sin(ky) / ky * (2 + 2 * np.cos(kx)) / 4
    np.testing.assert_allclose(sx, gx, atol=1e-5)
    np.testing.assert_allclose(sy, gy, atol=1e-5)  # borders included: wrap-around
    sxc, _ = nd.sobel_gradients(hgt, wrap=False)
    assert np.abs(sxc[:, 0] - gx[:, 0]).max() > 1e-3  # clamped borders differ


def test_coarse_normal_is_normalised_formula():
    hgt, _, _, _ = sine_height(40, 50)
    sx, sy = nd.sobel_gradients(hgt)
    n = nd.coarse_normal(hgt, 0.3)
    ref = np.stack([-sx, -sy, np.full_like(sx, 0.3)], -1)
    ref /= np.linalg.norm(ref, axis=-1, keepdims=True)
    np.testing.assert_allclose(n, ref, atol=1e-6)


def test_rnm_round_trip_and_identities():
    rng = np.random.default_rng(0)
    b = random_normals(rng, 200000)
    n = random_normals(rng, 200000)
    d = nd.get_details(b, n)
    assert nd.angle_deg(nd.add_details(b, d), n).max() < 0.1
    z = np.tile(np.float32([0, 0, 1]), (len(b), 1))
    assert nd.angle_deg(nd.add_details(b, z), b).max() < 1e-3  # R_b z = b
    assert nd.angle_deg(nd.get_details(b, b), z).max() < 1e-3  # R_b⁻¹ b = z
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-5)
    # the rotation is shortest-arc: it preserves angles between details
    d2 = random_normals(rng, 200000)
    a1 = nd.angle_deg(n, d2)
    a2 = nd.angle_deg(nd.add_details(b, n), nd.add_details(b, d2))
    assert np.abs(a1 - a2).max() < 0.01


def test_rnm_program_matches_numpy():
    rng = np.random.default_rng(1)
    b = random_normals(rng, 5000)
    n = random_normals(rng, 5000)
    ops = NumpyOps({})
    bp, np_ = as_vector(b[None]), as_vector(n[None])  # planar (3, 1, N) values

    def prog(f):
        return from_vector(f(ops, bp, np_))[0]

    assert nd.angle_deg(prog(mp.get_details), nd.get_details(b, n)).max() < 1e-3
    assert nd.angle_deg(prog(mp.add_details), nd.add_details(b, n)).max() < 1e-3


def test_compute_details_equals_get_details_of_coarse_normal():
    rng = np.random.default_rng(2)
    hgt, _, _, _ = sine_height(70, 90)
    n = random_normals(rng, 70 * 90).reshape(70, 90, 3)
    r = nd.compute_details(hgt, n, factor=0.2)
    ref = nd.get_details(nd.coarse_normal(hgt, 0.2), n)
    assert nd.angle_deg(r.detail, ref).max() < 1e-3


@pytest.mark.parametrize("factor", [0.05, 0.4, 3.0])
def test_height_factor_recovered_within_2_percent(factor):
    """Normals baked from a height map with a known factor (plus fine detail): h found to 2%."""
    rng = np.random.default_rng(3)
    h = w = 1024  # downsampled ×2 for the search (max_size 512)
    r, c = np.mgrid[0:h, 0:w].astype(np.float64)
    hgt = np.zeros((h, w))
    for _ in range(6):
        kx, ky = rng.integers(1, 6, 2)
        hgt += rng.random() * np.sin(2 * np.pi * (kx * c / w + ky * r / h) + rng.random() * 6)
    hgt = ((hgt - hgt.min()) / np.ptp(hgt)).astype(np.float32)
    normal = nd.coarse_normal(hgt, factor)
    # add small random detail bumps as artists do (RNM on top of the coarse normal)
    det = np.zeros((h, w, 3), np.float32)
    det[..., :2] = rng.normal(scale=0.02, size=(h, w, 2))
    det[..., 2] = 1
    det /= np.linalg.norm(det, axis=-1, keepdims=True)
    normal = nd.add_details(normal, det)
    res = nd.height_factor(hgt, normal)
    assert res.downsample == 2
    assert res.factor == pytest.approx(factor, rel=0.02)
    assert not res.at_bound and res.evaluations < 60


def test_height_factor_objective_is_minimised():
    """The search's answer beats its neighbours on the full-resolution objective."""
    rng = np.random.default_rng(4)
    hgt, _, _, _ = sine_height(256, 256)
    normal = nd.add_details(nd.coarse_normal(hgt, 0.7), random_normals(rng, 256 * 256, zmin=3).reshape(256, 256, 3))
    res = nd.height_factor(hgt, normal)

    def objective(hf):
        return nd.angle_deg(nd.coarse_normal(hgt, hf), normal).mean()

    best = objective(res.factor)
    assert best <= objective(res.factor * 1.05) and best <= objective(res.factor / 1.05)


def test_flat_height_has_factor_one():
    hgt = np.full((32, 32), 0.5, np.float32)
    n = np.zeros((32, 32, 3), np.float32)
    n[..., 2] = 1
    res = nd.height_factor(hgt, n)
    assert res.factor == 1.0 and not res.warnings
    r = nd.compute_details(hgt, n)
    np.testing.assert_allclose(r.detail, n, atol=1e-6)


def test_real_material_factor_and_round_trip(shared_set):
    from matmorpher.matmorpher_addon.io import materials as io_materials

    m = io_materials.load_material(shared_set("paving_stones_130"))
    r = nd.compute_details(m.height, m.normal)
    assert 0.2 < r.factor.factor < 20 and not r.factor.at_bound
    assert r.factor.mean_angle_deg < 10
    back = nd.add_details(nd.coarse_normal(m.height, r.factor.factor), r.detail)
    assert nd.angle_deg(back, m.normal).max() < 0.1


def test_height_factor_leaves_its_inputs_alone_and_repeats():
    """A map small enough to need no downsampling (k = 1) used to be renormalised in place."""
    rng = np.random.default_rng(11)
    height = rng.random((64, 64)).astype(np.float32)
    normal = nd.coarse_normal(height, 0.7)
    normal += rng.normal(0.0, 0.01, normal.shape).astype(np.float32)  # not quite unit
    before = normal.copy(), height.copy()
    f1 = nd.height_factor(height, normal).factor
    f2 = nd.height_factor(height, normal).factor
    np.testing.assert_array_equal(normal, before[0])
    np.testing.assert_array_equal(height, before[1])
    assert f1 == f2
