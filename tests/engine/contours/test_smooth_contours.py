# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests of the smooth contour detector (docs/design/smooth_contours.md §5; issue 4)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage, special

from matmorpher.matmorpher_addon.contours import smooth as sc
from matmorpher.matmorpher_addon.contours.smooth import (
    SIGMA, W_MAX, KAPPA, detect_smooth_contours, detect_smooth_contours_ex, minimal_length)


# ------------------------------------------------------------------ synthetic images

def supersampled(inside, n: int, ss: int = 8) -> np.ndarray:
    """Coverage of the set ``inside(x, y)`` per pixel (x = column, y = row, centres at integers)."""
    t = (np.arange(n * ss) + 0.5) / ss - 0.5
    xx, yy = np.meshgrid(t, t)
    return inside(xx, yy).astype(np.float64).reshape(n, ss, n, ss).mean(axis=(1, 3))


def disk_image(n, cx, cy, r, lo=50.0, hi=150.0, blur=1.0, ss=8, round_=True):
    img = lo + (hi - lo) * supersampled(lambda x, y: (x - cx) ** 2 + (y - cy) ** 2 < r * r, n, ss)
    img = ndimage.gaussian_filter(img, blur) if blur else img
    return np.round(img) if round_ else img


def square_inside(cx, cy, half, angle):
    c, s = math.cos(angle), math.sin(angle)

    def inside(x, y):
        u = (x - cx) * c + (y - cy) * s
        v = -(x - cx) * s + (y - cy) * c
        return (np.abs(u) < half) & (np.abs(v) < half)
    return inside


def square_distance(pts, cx, cy, half, angle):
    c, s = math.cos(angle), math.sin(angle)
    u = (pts[:, 0] - cx) * c + (pts[:, 1] - cy) * s
    v = -(pts[:, 0] - cx) * s + (pts[:, 1] - cy) * c
    # distance to the boundary of the square |u|,|v| <= half
    du, dv = np.abs(u) - half, np.abs(v) - half
    outside = np.hypot(np.maximum(du, 0), np.maximum(dv, 0))
    inside = np.minimum(-du, -dv)
    return np.where((du > 0) | (dv > 0), outside, inside)


def tileable_texture(n=128, seed=3):
    """A periodic image with blobs crossing the borders (sum of periodic Gaussians, thresholded, blurred)."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:n, 0:n].astype(np.float64)
    f = np.zeros((n, n))
    for _ in range(12):
        cx, cy = rng.uniform(0, n, 2)
        r = rng.uniform(6, 16)
        dx = (xx - cx + n / 2) % n - n / 2
        dy = (yy - cy + n / 2) % n - n / 2
        f += np.exp(-(dx * dx + dy * dy) / (2 * r * r))
    img = np.where(f > 0.5, 170.0, 70.0)
    img = ndimage.gaussian_filter(img, 1.2, mode="wrap")
    return np.round(img + rng.normal(0, 2.0, img.shape))


# ------------------------------------------------------------------ constants

def test_minimal_length_matches_reference_table():
    sizes = [(64, 64), (128, 128), (256, 256), (512, 512), (640, 480), (1024, 1024), (1920, 1080), (4000, 3000)]
    assert [minimal_length(*s) for s in sizes] == [10, 11, 12, 13, 13, 14, 15, 16]


def test_winitzki_tail_close_to_exact():
    z = np.array([-2.0, 0.0, 1.0, 3.0, 6.0])
    exact = np.log10(0.5 * special.erfc(z / math.sqrt(2)))
    approx = sc._log10_p_upper(z)
    assert np.allclose(approx, exact, atol=0.02 * np.abs(exact) + 1e-3)
    # as in the reference, 1 - erf computed in double underflows to 0 for large z: log10 NFA := -307
    assert sc._log10_p_upper(np.array([9.0]))[0] == -307.0


# ------------------------------------------------------------------ accuracy

def test_blurred_disk_reference_case():
    """smooth_contours.md §5.1: one closed curve, radial RMS < 0.1 px (reference: 146 points, RMS 0.049)."""
    img = disk_image(96, 47.3, 48.6, 25.7)
    curves = detect_smooth_contours(img, Q=1.0)
    assert len(curves) == 1
    c = curves[0]
    assert np.array_equal(c[0], c[-1]), "a closed curve repeats its first point"
    err = np.hypot(c[:, 0] - 47.3, c[:, 1] - 48.6) - 25.7
    assert np.sqrt(np.mean(err ** 2)) < 0.1
    assert abs(c.shape[0] - 146) <= 3
    # bright disk: positive shoelace sum with y down (brighter side on the right)
    area = 0.5 * np.sum(c[:-1, 0] * c[1:, 1] - c[1:, 0] * c[:-1, 1])
    assert area > 0
    assert abs(area - math.pi * 25.7 ** 2) < 0.02 * math.pi * 25.7 ** 2


def test_subpixel_accuracy_512_disk_and_rotated_square():
    n = 512
    disk = disk_image(n, 255.3, 260.7, 150.4, lo=60, hi=180, ss=4)
    res = detect_smooth_contours(disk)
    pts = np.concatenate(res)
    assert pts.shape[0] > 800
    d = np.abs(np.hypot(pts[:, 0] - 255.3, pts[:, 1] - 260.7) - 150.4)
    assert np.median(d) <= 0.1

    ang = math.radians(20.0)
    sq = 60 + 120 * supersampled(square_inside(250.6, 257.2, 130.0, ang), n, 4)
    sq = np.round(ndimage.gaussian_filter(sq, 1.0))
    res = detect_smooth_contours(sq)
    pts = np.concatenate(res)
    assert pts.shape[0] > 800
    d = np.abs(square_distance(pts, 250.6, 257.2, 130.0, ang))
    assert np.median(d) <= 0.1
    assert np.mean(d < 1.0) > 0.97  # no stray curves


# ------------------------------------------------------------------ a-contrario guarantee

@pytest.mark.parametrize("rounded", [True, False])
def test_pure_noise_gives_at_most_one_false_curve_on_average(rounded):
    counts = []
    for seed in range(10 if rounded else 5):
        rng = np.random.default_rng(seed)
        img = rng.normal(128.0, 30.0, (128, 128))
        if rounded:
            img = np.round(img)
        counts.append(len(detect_smooth_contours(img, Q=1.0 if rounded else 0.0)))
    assert np.mean(counts) <= 1.0, counts


def test_contrast_below_q_is_not_detected_and_above_is():
    def step(contrast, angle_deg):
        a = math.radians(angle_deg)
        img = 100 + contrast * supersampled(
            lambda x, y: (x - 31.7) * math.cos(a) + (y - 32.2) * math.sin(a) > 0, 64, 8)
        return img

    for ang in (0, 17, 45):
        assert detect_smooth_contours(step(1.5, ang), Q=1.0) == []
    assert len(detect_smooth_contours(step(4.0, 0), Q=1.0)) >= 1


def test_constant_and_tiny_images_give_nothing():
    assert detect_smooth_contours(np.full((64, 64), 7.0)) == []
    assert detect_smooth_contours(np.zeros((3, 3))) == []
    with pytest.raises(ValueError):
        detect_smooth_contours(np.zeros((4, 4, 3)))


# ------------------------------------------------------------------ structure and invariance

def _structure_checks(img, curves, l_min):
    Y, X = img.shape
    G = ndimage.gaussian_filter(img.astype(float), 1.0)
    right_brighter = []
    for c in curves:
        assert c.ndim == 2 and c.shape[1] == 2 and c.dtype == np.float64
        assert c.shape[0] >= l_min + 1
        on_int = np.isclose(c, np.round(c), atol=1e-9).any(axis=1)
        assert on_int.all(), "every point has an integer coordinate"
        step = np.hypot(*np.diff(c, axis=0).T)
        assert step.max() < math.sqrt(13.0)
        assert (c[:, 0] >= 1.5).all() and (c[:, 0] <= X - 2.5).all()
        assert (c[:, 1] >= 1.5).all() and (c[:, 1] <= Y - 2.5).all()
        d = np.diff(c, axis=0)
        mid = 0.5 * (c[1:] + c[:-1])
        nr = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.maximum(step, 1e-12)[:, None]
        a = ndimage.map_coordinates(G, [mid[:, 1] + 1.5 * nr[:, 1], mid[:, 0] + 1.5 * nr[:, 0]], order=1)
        b = ndimage.map_coordinates(G, [mid[:, 1] - 1.5 * nr[:, 1], mid[:, 0] - 1.5 * nr[:, 0]], order=1)
        right_brighter.append(a > b)
    assert np.mean(np.concatenate(right_brighter)) > 0.95


def test_structural_properties_on_shapes_with_noise():
    rng = np.random.default_rng(1)
    n = 160
    img = disk_image(n, 60.2, 70.9, 35.0, lo=80, hi=160, round_=False, ss=4)
    img += 90 * supersampled(square_inside(115.0, 100.0, 25.0, 0.4), n, 4)
    img = np.round(img + rng.normal(0, 3.0, img.shape))
    res = detect_smooth_contours_ex(img, Q=2.0)
    assert len(res.curves) >= 2
    assert res.stats.edge_points > 0 and res.stats.pieces_accepted > 0
    _structure_checks(img, res.curves, res.stats.l_min)


def test_offset_invariance_and_power_of_two_scaling():
    img = tileable_texture(96)
    a = detect_smooth_contours(img, Q=2.0)
    b = detect_smooth_contours(img + 50.0, Q=2.0)
    c = detect_smooth_contours(2.0 * img, Q=4.0)
    assert len(a) == len(b) == len(c) and len(a) > 0
    for p, q, r in zip(a, b, c):
        assert p.shape == q.shape == r.shape
        assert np.allclose(p, q, atol=1e-9)
        assert np.array_equal(p, r)


def _match_fraction(a, b, size, tol=0.02):
    from scipy.spatial import cKDTree

    tree = cKDTree(np.mod(b + 0.5, size), boxsize=size)
    d, _ = tree.query(np.mod(a + 0.5, size))
    return np.mean(d < tol)


def test_wrap_half_shift_gives_the_same_contours_shifted():
    n = 128
    img = tileable_texture(n)
    a = np.concatenate(detect_smooth_contours(img, wrap=True))
    b = np.concatenate(detect_smooth_contours(np.roll(img, (n // 2, n // 2), axis=(0, 1)), wrap=True))
    assert a.shape[0] > 300
    b_back = b - n // 2
    assert _match_fraction(a, b_back, n) > 0.97
    assert _match_fraction(b_back, a, n) > 0.97
    # the points lie in the image and reach its borders (curves cross them, no border gap)
    assert a.min() >= -0.5 and a.max() < n - 0.5
    assert (a[:, 0] < 2).any() and (a[:, 0] > n - 3).any()
    # without wrapping, the borders give no points closer than 1.5 px
    c = np.concatenate(detect_smooth_contours(img, wrap=False))
    assert c.min() >= 1.5 and c.max() <= n - 2.5


# ------------------------------------------------------------------ the batched Mann–Whitney test

def _brute_force_piece(D, X, Y, i, k, q):
    """Independent evaluation of one piece: regions from §2.9, U by counting pairs."""
    j = i + (k - i) // 2
    pi, pj, pk = np.array([X[i], Y[i]]), np.array([X[j], Y[j]]), np.array([X[k], Y[k]])
    u = (pk - pi) / np.linalg.norm(pk - pi)
    nu = np.array([-u[1], u[0]])
    H, W = D.shape
    x0, x1 = max(int(math.floor(X[i:k + 1].min())) - 3, 0), min(int(math.floor(X[i:k + 1].max())) + 2, W - 1)
    y0, y1 = max(int(math.floor(Y[i:k + 1].min())) - 3, 0), min(int(math.floor(Y[i:k + 1].max())) + 2, H - 1)
    samples = []  # (value, region1?, delta)
    if abs(nu @ (pj - pi)) < SIGMA:
        L = np.linalg.norm(pk - pi)
        mid = 0.5 * (pi + pk)
        for yy in range(y0, y1 + 1):
            for xx in range(x0, x1 + 1):
                qv = np.array([xx, yy], float)
                lam, mu = nu @ (qv - pi), u @ (qv - mid)
                if abs(mu) <= L / 2 and abs(lam) <= W_MAX and lam != 0:
                    samples.append((D[yy, xx], lam < 0, abs(lam)))
        is_line = True
    else:
        A = np.array([[2 * (pj - pi)[0], 2 * (pj - pi)[1]], [2 * (pk - pi)[0], 2 * (pk - pi)[1]]])
        rhs = np.array([pj @ pj - pi @ pi, pk @ pk - pi @ pi])
        c = np.linalg.solve(A, rhs)
        R = np.linalg.norm(pi - c)
        ang = lambda p: math.atan2(p[1] - c[1], p[0] - c[0])  # noqa: E731
        ai, aj, ak = ang(pi), ang(pj), ang(pk)
        s = 1 if (aj - ai) % (2 * math.pi) < (ak - ai) % (2 * math.pi) else -1
        a0 = ai if s == 1 else ak
        delta = ((ak - ai) if s == 1 else (ai - ak)) % (2 * math.pi)
        L = R * delta
        for yy in range(y0, y1 + 1):
            for xx in range(x0, x1 + 1):
                qv = np.array([xx, yy], float)
                rho = np.linalg.norm(qv - c) - R
                if (ang(qv) - a0) % (2 * math.pi) <= delta and abs(rho) <= W_MAX and rho != 0:
                    samples.append((D[yy, xx], s * rho > 0, abs(rho)))
        is_line = False
    out = []
    for w, g in ((math.sqrt(2), 0), (math.sqrt(2), 1), (2, 0), (2, 1), (W_MAX, 0), (W_MAX, 1)):
        r1 = np.array([v + KAPPA * q for v, one, d in samples if one and g / 2 < d <= w])
        r2 = np.array([v for v, one, d in samples if not one and g / 2 < d <= w])
        U = float(np.sum(r2[:, None] > r1[None, :]) + 0.5 * np.sum(r2[:, None] == r1[None, :])) \
            if r1.size and r2.size else 0.0
        out.append((U, r1.size, r2.size))
    return out, L, is_line


@pytest.mark.parametrize("shape,ties", [("line", False), ("arc_ccw", False), ("arc_cw", False),
                                        ("line", True), ("arc_ccw", True), ("steep", False), ("steep", True),
                                        ("flat", False), ("upward", False)])
def test_batched_mann_whitney_matches_brute_force(shape, ties):
    rng = np.random.default_rng(7)
    H = W = 80
    D = rng.normal(0, 3, (H, W))
    q = 0.0 if ties else 2.0
    t = np.linspace(0, 1, 40)
    if shape == "line":  # scanned by rows
        X, Y = 15 + 45 * t, 20 + 30.0 * t + 0.2 * np.sin(9 * t)
    elif shape == "steep":  # scanned by columns
        X, Y = 20 + 25.0 * t + 0.2 * np.sin(9 * t), 12 + 55 * t
    elif shape == "flat":  # chords along an integer row: λ constant on each row, the curve's row dropped
        X, Y = 10 + 55 * t, np.full(t.size, 30.0)
    elif shape == "upward":  # decreasing λ along the scan lines, the other region on the right
        X, Y = 62 - 50 * t, 20 + 14.0 * t + 0.2 * np.sin(7 * t)
    else:
        th = (0.3 + 1.6 * t) * (1 if shape == "arc_ccw" else -1)
        X, Y = 40.37 + 22.13 * np.cos(th), 39.81 + 22.13 * np.sin(th)  # generic: no pixel exactly on a class boundary
    # put a contrast across the curve so U is far from trivial
    yy, xx = np.mgrid[0:H, 0:W]
    D += 2.0 * np.sin(0.3 * xx + 0.2 * yy)
    if ties:  # integer values and no shift: many ties across the two regions
        D = np.round(D)
    stats = sc.SmoothContourStats()
    tester = sc._RegionTester(D, X, Y, q, float(H * W), stats)
    gi = np.array([0, 3, 5, 0])
    gk = np.array([39, 30, 25, 20])
    acc, det = tester.evaluate(gi, gk, details=True)
    for p in range(gi.size):
        ops, L, is_line = _brute_force_piece(D, X, Y, gi[p], gk[p], q)
        assert bool(det["line"][p]) == is_line
        assert det["L"][p] == pytest.approx(L, rel=1e-9)
        for o, (U, n1, n2) in enumerate(ops):
            assert det["n1"][p, o] == n1 and det["n2"][p, o] == n2
            assert det["U"][p, o] == pytest.approx(U, abs=1e-6)


def test_chaining_links_are_consistent():
    img = tileable_texture(96)
    D, px, py, ix, iy, gx, gy = sc._edge_points(img)
    stats = sc.SmoothContourStats()
    nxt, prv = sc._chain(img.shape, px, py, ix, iy, gx, gy, stats)
    has = np.nonzero(nxt >= 0)[0]
    assert np.array_equal(prv[nxt[has]], has)
    assert stats.links > 0
    # links join points at most two pixels apart (5x5 window), or bridge one removed corner
    d = np.maximum(np.abs(ix[nxt[has]] - ix[has]), np.abs(iy[nxt[has]] - iy[has]))
    assert d.max() <= 3


def test_greedy_pass_matches_scalar_simulation():
    """The cluster-parallel greedy pass gives the same links as the plain scalar loop over all events."""
    img = np.round(np.random.default_rng(5).normal(128, 30, (64, 64)))
    D, px, py, ix, iy, gx, gy = sc._edge_points(img)
    s1 = sc.SmoothContourStats()
    a = sc._chain(img.shape, px, py, ix, iy, gx, gy, s1)
    old = sc._greedy_contested.__defaults__
    try:
        sc._greedy_contested.__defaults__ = (0,)  # every cluster through the scalar loop
        s2 = sc.SmoothContourStats()
        b = sc._chain(img.shape, px, py, ix, iy, gx, gy, s2)
    finally:
        sc._greedy_contested.__defaults__ = old
    assert s1.contested_events > 100
    assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])


# ------------------------------------------------------------------ compiled kernels vs the NumPy path

from matmorpher.matmorpher_addon import jit as mjit  # noqa: E402
from matmorpher.matmorpher_addon.contours.smooth import kernels_jit as sj  # noqa: E402

needs_jit = pytest.mark.skipif(not sj.available(), reason="numba not installed: only the NumPy path exists")


def _same_curves(a, b):
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))


def test_kernels_use_the_package_constants():
    """The kernels take their constants from ``smooth_contours.constants`` (the same objects the NumPy
    code uses) and define none of them again."""
    import ast
    from pathlib import Path

    from matmorpher.matmorpher_addon.contours.smooth import constants

    shared = [n for n in constants.__all__ if hasattr(sj, n)]
    assert {"SIGMA", "TAU", "W_MAX", "WINITZKI_A", "SEARCH_SAMPLES", "SEED_ROUNDS", "BINS",
            "SCAN_MIN_SLOPE", "CLASS_E1"} <= set(shared)
    for name in shared:
        assert getattr(sj, name) is getattr(constants, name), name
    for name in ("SIGMA", "KAPPA", "W_MAX", "TAU", "WRAP_MARGIN", "SEARCH_SAMPLES", "BINS", "OPERATOR_MASK"):
        assert getattr(sc, name) is getattr(constants, name), name
    modules = sorted(Path(sj.__file__).parent.glob("*_jit.py"))      # the compiled twins
    assert len(modules) >= 5
    for module in modules:
        tree = ast.parse(module.read_text(encoding="utf-8"))
        assigned = {t.id for node in tree.body if isinstance(node, (ast.Assign, ast.AnnAssign))
                    for t in (node.targets if isinstance(node, ast.Assign) else [node.target])
                    if isinstance(t, ast.Name)}
        assigned |= {e.id for node in tree.body if isinstance(node, ast.Assign) for t in node.targets
                     if isinstance(t, ast.Tuple) for e in t.elts if isinstance(e, ast.Name)}
        assert not assigned & set(constants.__all__), f"constants copied into {module.name}"
    assert np.array_equal(sj._OP_CLASSES.astype(bool), constants.OPERATOR_MASK.astype(bool))
    assert (constants.CLASS_E0, constants.CLASS_E1, constants.CLASS_E2) == constants.CLASS_EDGES


def _synthetic_cases():
    rng = np.random.default_rng(11)
    disk = disk_image(160, 77.3, 80.6, 45.2)
    sq = np.round(60 + 100 * supersampled(square_inside(90.2, 85.7, 40.0, 0.37), 180))
    sq = np.round(ndimage.gaussian_filter(sq, 1.0) + rng.normal(0, 3.0, sq.shape))
    noise = np.round(rng.normal(128, 30, (96, 96)))
    waves = 128 + 60 * np.sin(np.add.outer(np.arange(200) * 0.11, np.arange(200) * 0.07) ** 1.3)
    waves = np.round(waves + rng.normal(0, 4.0, waves.shape))
    return {"disk": (disk, 1.0), "square": (sq, 2.0), "noise": (noise, 1.0), "waves": (waves, 2.0),
            "texture": (tileable_texture(160), 2.0)}


@needs_jit
@pytest.mark.parametrize("case", ["disk", "square", "noise", "waves", "texture"])
def test_compiled_kernels_give_the_numpy_curves(case):
    img, q = _synthetic_cases()[case]
    fast = detect_smooth_contours_ex(img, Q=q)
    slow = detect_smooth_contours_ex(img, Q=q, compiled=False)
    assert fast.stats.compiled and not slow.stats.compiled
    assert _same_curves(fast.curves, slow.curves)
    assert fast.stats.pieces_tested == slow.stats.pieces_tested
    assert fast.stats.pieces_accepted == slow.stats.pieces_accepted
    assert (fast.stats.chains, fast.stats.chained_points, fast.stats.corner_removals) == \
           (slow.stats.chains, slow.stats.chained_points, slow.stats.corner_removals)


@needs_jit
def test_compiled_kernels_give_the_numpy_curves_wrapped():
    img = tileable_texture(128, seed=8)
    a = detect_smooth_contours_ex(img, Q=2.0, wrap=True)
    b = detect_smooth_contours_ex(img, Q=2.0, wrap=True, compiled=False)
    assert a.stats.points > 100 and _same_curves(a.curves, b.curves)


@needs_jit
def test_compiled_piece_verdicts_match_the_batched_tester():
    """Every fitting piece of a textured image: the compiled verdict equals the NumPy tester's."""
    img, q = _synthetic_cases()["waves"]
    Yn, Xn = img.shape
    l_min = minimal_length(Xn, Yn)
    D, px, py, ix, iy, gx, gy = sc._edge_points(img)
    stats = sc.SmoothContourStats()
    nxt, prv = sc._chain(img.shape, px, py, ix, iy, gx, gy, stats)
    seq, sizes, _, _ = sc._ordered_chains(nxt, prv, iy * Xn + ix, l_min + 1)
    X, Y = px[seq], py[seq]
    starts = np.cumsum(sizes) - sizes
    ends = np.repeat(starts + sizes - 1, sizes)
    K = sc._longest_fits(X, Y, starts, ends, l_min)
    assert np.array_equal(K, sj.longest_fits(X, Y, ends, l_min))
    gi = np.nonzero(K >= 0)[0]
    gi = np.repeat(gi, 3)
    gk = np.maximum(K[gi] - np.tile([0, 2, 5], gi.size // 3), gi + l_min)
    tester = sc._RegionTester(D, X, Y, q, float(Xn * Yn), stats)
    want = tester.evaluate(gi, gk)
    got = sj.test_pieces(X, Y, gi, gk, tester.Dext, tester.bins, tester.vmin, tester.scale, Yn, Xn,
                         float(Xn * Yn), np.zeros(4, np.int64))
    assert gi.size > 300 and want.any()
    assert np.array_equal(want, got)


@needs_jit
@pytest.mark.parametrize("spec", ["paving_stones_130/albedo", "wood_floor_040/height"])
def test_compiled_kernels_give_the_numpy_curves_on_real_maps(shared_set, spec):
    """Full-size real maps (the benchmark's images): identical curves from both paths."""
    import warnings

    from matmorpher.matmorpher_addon.contours.extraction import channel_image
    from matmorpher.matmorpher_addon.io.materials import load_material

    set_name, channel = spec.split("/")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        material = load_material(shared_set(set_name))
    g, _ = channel_image(material, channel)
    g = np.asarray(g, np.float64)
    if channel == "height":
        g = (g - g.min()) * 255.0 / max(float(g.max() - g.min()), 1e-12)
    fast = detect_smooth_contours_ex(g, Q=2.0)
    slow = detect_smooth_contours_ex(g, Q=2.0, compiled=False)
    assert fast.stats.points > 10_000
    assert _same_curves(fast.curves, slow.curves)


@needs_jit
def test_a_failing_kernel_falls_back_to_numpy(monkeypatch, caplog):
    img = disk_image(96, 47.3, 48.6, 25.7)
    want = detect_smooth_contours(img, Q=1.0)

    def broken(*args):
        raise RuntimeError("simulated LLVM failure")

    monkeypatch.setattr(sj, "validate", broken)
    monkeypatch.setattr(mjit, "_DISABLED", None)
    with caplog.at_level("WARNING"):
        res = detect_smooth_contours_ex(img, Q=1.0)
    assert not res.stats.compiled and not sj.available()
    assert "simulated LLVM failure" in caplog.text
    assert _same_curves(res.curves, want)
    monkeypatch.setattr(mjit, "_DISABLED", None)
    assert sj.available()


def test_kernels_can_be_switched_off_by_environment():
    import subprocess
    import sys

    code = ("from matmorpher.matmorpher_addon import jit as k; "
            "from matmorpher.matmorpher_addon.contours.smooth import detect_smooth_contours_ex as d; "
            "import numpy as np; r = d(np.zeros((32, 32))); print(k.available(), r.stats.compiled)")
    env = dict(__import__("os").environ, MATMORPHER_NO_JIT="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["False", "False"]


@needs_jit
def test_compiled_edge_points_equal_numpy():
    img, _ = _synthetic_cases()["texture"]
    a = sc._edge_points(img)
    b = sc._edge_points(img, compiled=True)
    assert a[1].size > 1000
    for u, v in zip(a, b):
        assert u.dtype == v.dtype and np.array_equal(u, v)
