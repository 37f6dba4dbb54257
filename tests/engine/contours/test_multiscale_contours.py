# SPDX-License-Identifier: GPL-3.0-or-later
"""Multi-scale contours, ``channels="auto"`` and the contour report (issue 13), on procedural images with
known edges (``procedural_edges``) and synthetic known answers."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy import ndimage
from scipy.spatial import cKDTree
from scipy.special import ndtr

from matmorpher.matmorpher_addon.contours.report import report_lines
from matmorpher.matmorpher_addon.contours.extraction import material_contours, parse_channel_choice, resample_polyline
from matmorpher.matmorpher_addon.errors import MatMorpherError
from matmorpher.matmorpher_addon.contours.curve_arrays import segment_mean, segment_quadratic
from matmorpher.matmorpher_addon.contours.extension import extend_ends, split_at_bends
from matmorpher.matmorpher_addon.contours.multiscale import multiscale_contours
from matmorpher.matmorpher_addon.contours.relocation import FineGradient, refine_on_fine
from matmorpher.matmorpher_addon.contours.scale_pyramid import coarse_image, median3, scale_images, to_fine_grid
from procedural_edges import (
    edge_scores, grain, painted_lines, road_material, terrace_material, terraces)
from matmorpher.matmorpher_addon.contours.smooth import detect_smooth_contours_ex


def _scores(res, e, tol=1.0):
    return edge_scores([resample_polyline(c, 0.5) for c in res.curves], e.edges, e.image.shape, tol=tol)


@pytest.mark.parametrize("noise, recall, precision", [(20.0, 0.93, 0.95), (35.0, 0.92, 0.93), (50.0, 0.89, 0.9)])
def test_painted_lines_recall_and_precision(noise, recall, precision):
    """Lines of contrast 102 under grain of σ 20 levels: the eye sees every edge at once; under σ 35 and 50
    still clearly (the benchmark's 3 seeds: 0.97/0.98, 0.95/0.95, 0.90/0.92 recall/precision within 1 px of
    the bands' outline). This seed under σ 50 reads 0.896 / 0.912; with the prolongations' sign stop tested
    over each f/2 px step instead of 2f px, and one relocation pass of them instead of two, it read
    0.882 / 0.911 (recall below the bound)."""
    e = painted_lines(512, noise=noise, seed=1)
    multi = _scores(multiscale_contours(e.image, wrap=True), e)
    assert multi.recall >= recall and multi.precision >= precision, multi
    if noise == 20.0:  # where the single scale loses the edges, the coarse scales find them
        single = _scores(multiscale_contours(e.image, wrap=True, scales=(1,)), e)
        assert single.recall < 0.8 and multi.recall > single.recall + 0.15, (multi, single)
    if noise == 50.0:
        assert _scores(multiscale_contours(e.image, wrap=True), e, tol=2.0).precision >= 0.95


@pytest.mark.parametrize("noise", [10.0, 20.0])
def test_terrace_recall_and_precision(noise):
    """Terraces of step 60 under grain σ 10 and 20: a person sees every riser (under σ 20 the plain 4 × 4
    average of the previous version found 0.39 of them; the median-then-average coarse images 0.95)."""
    e = terraces(512, noise=noise, seed=2, step=60.0)
    s = _scores(multiscale_contours(e.image, wrap=True), e)
    assert s.recall >= 0.9 and s.precision >= 0.9, s


def test_pure_noise_gives_at_most_one_false_curve_on_average():
    """The scales share ε = 1: grain and white noise (rounded, Q = 1; unrounded, Q = 0), 5 seeds each.
    The coarse images go through medians, so their pixels are not exactly independent under the noise
    model: each coarse scale is also run alone at the whole ε = 1 (20 times its share), and must still stay
    within the method's bound."""
    counts, alone = [], []
    for seed in range(5):
        g = np.round(128.0 + grain((256, 256), 30.0, seed))
        w = np.random.default_rng(seed).normal(128.0, 30.0, (256, 256))
        for img, q in ((g, 1.0), (w, 0.0)):
            counts.append(len(multiscale_contours(img, Q=q, wrap=True).curves))
            images, _ = scale_images(img, (1, 2, 4), wrap=True)
            alone.append(sum(len(detect_smooth_contours_ex(images[f], Q=q, wrap=True, eps=1.0).curves)
                             for f in (2, 4)))
    assert np.mean(counts) <= 1.0, counts
    assert np.mean(alone) <= 1.0, alone


@pytest.mark.parametrize("compiled", [True, False])
def test_median3_is_the_exact_median(compiled, monkeypatch):
    """Both paths (the compiled kernel and the NumPy network) against SciPy's median filter."""
    from matmorpher.matmorpher_addon import jit

    if compiled and not jit.available():
        pytest.skip("Numba not available")
    monkeypatch.setattr(jit, "_DISABLED", None if compiled else "switched off by the test")
    rng = np.random.default_rng(0)
    a = np.round(rng.normal(100, 30, (37, 50)))  # ties included
    assert np.array_equal(median3(a, wrap=True), ndimage.median_filter(a, 3, mode="wrap"))
    assert np.array_equal(median3(a, wrap=False), ndimage.median_filter(a, 3, mode="reflect"))
    b = rng.random((3, 1))  # thinner than the window: borders on every side
    assert np.array_equal(median3(b, wrap=False), ndimage.median_filter(b, 3, mode="reflect"))
    images, med = scale_images(a[:36, :48], (1, 2, 4))
    assert images[2].shape == (18, 24) and images[4].shape == (9, 12)
    assert np.allclose(images[2], coarse_image(med, 2))


def test_quadratic_smoothing_keeps_arcs_in_place_and_curves_apart():
    """The relocation's smoothing: exact on a quadratic run (an arc's local shape), where a moving average
    pulls an arc inwards; two curves side by side never mix."""
    t = np.arange(40.0)
    quad = np.stack([t, 0.02 * (t - 17.0) ** 2], 1)
    line = np.stack([t, 50.0 + 0 * t], 1)
    v = np.concatenate([quad, line])
    sizes = np.array([40, 40])
    starts = np.repeat(np.cumsum(sizes) - sizes, sizes)
    ends = starts + np.repeat(sizes, sizes)
    out = segment_quadratic(v, starts, ends, 8)
    assert np.allclose(out, v, atol=1e-8)
    box = segment_mean(v, starts, ends, 8)
    assert np.abs(box[10:30, 1] - v[10:30, 1]).max() > 0.3  # the box filter lifts the parabola's bottom
    arc = np.stack([60 * np.cos(t / 60), 60 * np.sin(t / 60)], 1)  # radius 60 px, 1 px apart
    st = np.zeros(40, np.int64)
    en = np.full(40, 40)
    r = np.hypot(*segment_quadratic(arc, st, en, 8).T)
    assert np.abs(r - 60).max() < 0.01


def test_factor_one_is_the_detector_with_most_of_the_budget():
    e = painted_lines(256, noise=10.0, seed=3)
    ref = detect_smooth_contours_ex(e.image, Q=2.0, wrap=True, eps=0.9)
    res = multiscale_contours(e.image, Q=2.0, wrap=True)
    fine = [c for c, f in zip(res.curves, res.scale_of_curve) if f == 1]
    assert len(fine) == len(ref.curves) and all(np.array_equal(a, b) for a, b in zip(fine, ref.curves))
    assert [s.eps for s in res.scales] == pytest.approx([0.9, 0.05, 0.05])
    # single scale is the unchanged method (ε = 1)
    one = multiscale_contours(e.image, Q=2.0, wrap=True, scales=(1,))
    plain = detect_smooth_contours_ex(e.image, Q=2.0, wrap=True)
    assert len(one.curves) == len(plain.curves)


def test_eps_lowers_the_threshold_monotonically():
    e = terraces(256, noise=10.0, seed=4, step=60.0)
    n = [detect_smooth_contours_ex(e.image, wrap=True, eps=x).stats.points for x in (1.0, 0.1, 1e-6)]
    assert n[0] >= n[1] >= n[2] and n[0] > n[2]
    with pytest.raises(ValueError):
        detect_smooth_contours_ex(e.image, eps=0.0)


def test_coarse_curves_map_back_to_the_fine_grid():
    """A soft disk (radius 40.3 at (100.4, 97.7)) found at 1/4 only: mapped back, on the circle within 0.3 px."""
    n = 192
    y, x = np.mgrid[0:n, 0:n].astype(np.float64)
    r = np.hypot(x - 100.4, y - 97.7)
    img = 60.0 + 120.0 * ndimage.gaussian_filter((r < 40.3).astype(float), 1.0)
    g = coarse_image(img, 4)
    curves = detect_smooth_contours_ex(g, Q=1.0).curves
    assert curves
    p = np.concatenate([to_fine_grid(c, img.shape, g.shape) for c in curves])
    err = np.hypot(p[:, 0] - 100.4, p[:, 1] - 97.7) - 40.3
    assert np.sqrt(np.mean(err ** 2)) < 0.6  # the coarse position, before the relocation on the fine image
    res = multiscale_contours(img, Q=1.0, wrap=False, scales=(1, 4))
    # found at factor 1 already: the coarse duplicate is dropped, nothing is added
    assert set(res.scale_of_curve) == {1}
    res4 = multiscale_contours(coarse_image(img, 1), Q=1.0, wrap=False, scales=(1, 4))
    assert res4.scales[1].detected_curves >= 1 and res4.scales[1].curves == 0


def test_coarse_curves_are_relocated_on_the_fine_edge():
    """Grain hides the edges at factor 1; the 1/4 curves, relocated, lie within 1 px of the true edges."""
    e = painted_lines(512, noise=35.0, seed=1)
    res = multiscale_contours(e.image, wrap=True)
    coarse = [c for c, f in zip(res.curves, res.scale_of_curve) if f == 4]
    assert coarse
    s = edge_scores(coarse, e.edges, e.image.shape, tol=1.0)
    assert s.precision >= 0.9, s


def test_auto_chooses_the_structured_channel_and_reports_it():
    road, _ = road_material(256, noise=10.0, seed=0)
    r = material_contours(road, "auto", max_size=256)
    assert r.channels == ("albedo",) and r.choice.chosen == ("albedo",)
    assert r.choice.scores["albedo"] > 0.3
    rock, _ = terrace_material(256, noise=5.0, seed=0)
    r2 = material_contours(rock, max_size=256)
    # the terraces are in the height and in the normal (its slopes); albedo and roughness are grain
    assert "height" in r2.channels or "normal" in r2.channels, r2.choice
    assert not {"albedo", "roughness"} & set(r2.channels)
    text = "\n".join(report_lines(r2, words={"q": lambda v: f"--q {v:g}"}))
    assert f"channels (auto): {r2.channels[0]}" in text and "1/1:" in text and "1/4:" in text
    # explicit choices stay: the road's height (grain) gives nothing, and the report says what to try
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        h = material_contours(road, ("height",), max_size=256)
    lines = report_lines(h, words={"q": lambda v: f"--q {v:g}", "channels": lambda v: "--channels " + ",".join(v)})
    assert h.choice is None and lines[-1].startswith("warning: only 0 contour points")
    assert "--q 1" in lines[-1] and "--channels auto" in lines[-1]


def test_channel_choice_parsing():
    assert parse_channel_choice("auto") == "auto" and parse_channel_choice(["AUTO"]) == "auto"
    assert parse_channel_choice("height,albedo") == ("height", "albedo")
    with pytest.raises(MatMorpherError, match="alone"):
        parse_channel_choice("auto,height")


def test_cli_contours_auto_report(tmp_path, capsys):
    from matmorpher.matmorpher_addon.cli import main
    from matmorpher.matmorpher_addon.io.images import write_image

    road, _ = road_material(256, noise=10.0, seed=0)
    folder = tmp_path / "road"
    folder.mkdir()
    write_image(folder / "albedo.png", road.albedo, "png16")
    write_image(folder / "height.png", np.repeat(road.height[..., None], 3, axis=2), "png16")
    assert main(["contours", str(folder), "--max-size", "256"]) == 0
    out = capsys.readouterr().out
    assert "channels (auto): albedo" in out and "1/2:" in out
    assert main(["contours", str(folder), "--scales", "2,4"]) == 2
    assert "--scales" in capsys.readouterr().err


def test_contour_memo_reuses_a_result_for_the_same_maps_and_settings():
    """Show Contours then Compute Transport on unchanged sources detect once (the sidebar's memo)."""
    from matmorpher.matmorpher_addon.contours.memo import ContourMemo

    road, _ = road_material(128, noise=10.0, seed=0)
    memo = ContourMemo(size=2)
    calls = []
    a = memo.get(road, "albedo", max_size=128, Q=2.0, progress=lambda f, m: calls.append(m))
    b = memo.get(road.with_maps(albedo=road.albedo.copy()), "albedo", max_size=128, Q=2.0)
    assert b is a and memo.hits == 1
    assert memo.get(road, "albedo", max_size=128, Q=1.0) is not a  # another setting
    changed = road.albedo.copy()
    changed[0, 0, 0] += 0.01
    assert memo.get(road.with_maps(albedo=changed), "albedo", max_size=128, Q=2.0) is not a  # another map
    assert memo.hits == 1


def test_painted_lines_truth_is_the_outline_of_the_bands():
    """Where two bands cross, the paint is flat: the borders' points inside the other band are no edge.
    Their count follows from the geometry (per crossing: a vertical border runs 12·√2 px inside the 45°
    band, a 45° border 12 px (in y) inside a vertical one; points every 1/4 px in y), and the noise-free
    image has no gradient there."""
    e = painted_lines(512, noise=0.0, seed=0)
    expected = 3 * 2 * (12 * np.sqrt(2) * 4) + 3 * 2 * (12 * 4)
    assert abs(len(e.hidden) - expected) <= 12, len(e.hidden)
    assert len(e.edges) + len(e.hidden) == 8 * 2048
    gy, gx = np.gradient(e.image)
    mag = np.hypot(gx, gy)
    at = lambda p: mag[np.round(p[:, 1]).astype(int) % 512, np.round(p[:, 0]).astype(int) % 512]
    deep = e.hidden[cKDTree(e.edges).query(e.hidden)[0] > 5]  # away from the outline's corners
    assert len(deep) > 200 and at(deep).max() < 0.05 * np.median(at(e.edges)), (len(deep), at(deep).max())


def test_recall_near_the_crossings_of_the_bands():
    """Within 20 px of the crossings the coarse scale rounds the 45° corners and stops its curves short
    (before the bend cut and the validated prolongations: 0.72 of the outline found within 1 px there on this
    image, 0.94 elsewhere; with straight prolongations of ≤ 4f px 0.81; tracked ones to 24f px 0.86)."""
    e = painted_lines(512, noise=35.0, seed=1)
    near = cKDTree(e.hidden).query(e.edges)[0] < 20
    res = multiscale_contours(e.image, wrap=True)
    pts = [resample_polyline(c, 0.5) for c in res.curves]
    s = edge_scores(pts, e.edges[near], e.image.shape)
    assert s.recall >= 0.8, s


def test_split_at_bends_cuts_corners_not_arcs():
    """A 45° corner rounded with radius 8 px (what scale 1/4 makes of it) is cut out; an arc of radius 40 px
    and a straight line are left whole."""
    f = 4
    leg = np.arange(0.0, 40.0)
    phi = np.arange(1.0, 19.0) / 8.0  # 1 px steps along a 135° bend of radius 8
    bend = np.stack([40 + 8 * np.sin(phi), 8 - 8 * np.cos(phi)], 1)
    d = np.array([np.cos(3 * np.pi / 4), np.sin(3 * np.pi / 4)])
    corner = np.concatenate([np.stack([leg, 0 * leg], 1), bend,
                             bend[-1] + np.arange(1.0, 41.0)[:, None] * d[None]])
    arc = 40 * np.stack([np.cos(leg / 40), np.sin(leg / 40)], 1) + 200
    line = np.stack([leg, leg * 0 + 300], 1)
    P = np.concatenate([corner, arc, line])
    sizes = np.array([len(corner), len(arc), len(line)])
    Q, s = split_at_bends(P, sizes, f)
    assert list(s[-2:]) == [len(arc), len(line)] and np.array_equal(Q[-len(arc) - len(line):], P[len(corner):])
    assert len(s) == 4 and s[0] + s[1] < len(corner) - 8 and min(s[:2]) >= 30  # the two sides, bend cut out


def _step_corner(noise, seed):
    """A bright rectangle's corner: bright for x < 40.3 and y < 80 (σ 1 px soft), grain σ ``noise``."""
    n = 128
    y, x = np.mgrid[0:n, 0:n].astype(np.float64)
    from scipy.special import ndtr

    img = 60.0 + 100.0 * ndtr((40.3 - x) / 1.0) * ndtr((80.0 - y) / 1.0) + grain((n, n), noise, seed)
    return img


def test_prolongation_follows_the_edge_to_its_corner():
    """A curve relocated on x = 40.3 from y = 25 to 55 (its bright side on its right, as the detector orients
    curves) is prolonged at its tail to the corner at y = 80 (where the contrast ends) and at its head to the
    image's border (the map does not tile), on the edge; a curve across flat grain is not."""
    f = 4
    img = _step_corner(10.0, 0)
    med = median3(img, wrap=False)
    grad = FineGradient(img, False, median=med)
    y = np.arange(25.0, 56.0)
    curve = np.stack([40.3 + 0 * y, y], 1)
    flat = np.stack([100.0 + 0 * y, y], 1)  # x = 100: grain only
    P, s = extend_ends(np.concatenate([curve, flat]), np.array([len(y), len(y)]), grad, f, eps=0.05,
                       spacing=1.0)
    c, g = P[:s[0]], P[s[0]:]
    assert 77 <= c[-1, 1] <= 84 and -0.5 <= c[0, 1] <= 4, (c[0], c[-1])
    assert np.abs(c[:, 0] - 40.3).max() < 0.5
    assert s[1] == len(y) and np.array_equal(g, flat)


def test_prolongation_passes_a_grain_blob_on_the_border():
    """A curve on x = 40.3 from y = 20 to 50 along a long straight edge (to y = 190) whose contrast is reversed
    over 3 rows at y = 100–102 (what a grain blob does to a border under heavy grain): the prolongation goes on
    past the blob, to about its longest reach (24f px past the end), on the edge. With the contrast's sign
    tested over each length step (f/2 px) instead of the scale's derivative footprint (2f px) it stopped at
    y ≈ 98 on every seed."""
    f = 4
    n = 256
    y, x = np.mgrid[0:n, 0:n].astype(np.float64)
    bright = ndtr((40.3 - x) / 1.0) * ndtr((190.0 - y) / 1.0)
    blob = (y >= 100) & (y < 103) & (np.abs(x - 40.3) < 5)
    bright = np.where(blob, 1.0 - bright, bright)
    yy = np.arange(20.0, 51.0)
    curve = np.stack([40.3 + 0 * yy, yy], 1)
    for seed in range(3):
        img = 60.0 + 100.0 * bright + grain((n, n), 10.0, seed)
        grad = FineGradient(img, False, median=median3(img, wrap=False))
        P, s = extend_ends(curve, np.array([len(yy)]), grad, f, eps=0.05, spacing=1.0)
        assert P[-1, 1] >= 130, (seed, P[-1])
        assert np.abs(P[:, 0] - 40.3).max() < 0.6, seed


def test_prolongations_on_pure_noise_stay_within_their_budget():
    """Fake curves at random on grain: the prolongations accepted at ε = 1 stay ≤ 1 on average (the null law
    comes from random paths of the same image)."""
    f = 4
    counts = []
    for seed in range(4):
        img = 128.0 + grain((256, 256), 30.0, seed)
        grad = FineGradient(img, True, median=median3(img))
        rng = np.random.default_rng(seed)
        curves = []
        for _ in range(60):
            p0 = rng.uniform(0, 256, 2)
            a = rng.uniform(0, 2 * np.pi)
            t = np.arange(40.0)[:, None]
            curves.append(p0 + t * np.array([np.cos(a), np.sin(a)]))
        P, s = extend_ends(np.concatenate(curves), np.full(60, 40), grad, f, eps=1.0, spacing=1.0)
        counts.append(int(np.sum(s != 40)))
    assert np.mean(counts) <= 1.0, counts


def test_seam_points_close_the_gap_at_the_tile_border():
    """A tileable vertical band, detected wrapping: with ``seam_points`` each piece ends on the tile's border
    (y = −0.5 or y → 63.5), without it up to one point spacing short of it."""
    n = 64
    x = np.arange(n, dtype=np.float64)
    from scipy.special import ndtr

    img = np.repeat((60.0 + 100.0 * ndtr((6.0 - np.abs(x - 30.3)) / 1.0))[None, :], n, axis=0)
    img = img + 0.01 * np.random.default_rng(0).standard_normal((n, n))
    plain = detect_smooth_contours_ex(img, Q=0.0, wrap=True).curves
    seam = detect_smooth_contours_ex(img, Q=0.0, wrap=True, seam_points=True).curves
    assert len(seam) == len(plain) >= 2
    for a, b in zip(plain, seam):
        assert np.array_equal(b[1:-1], a) or np.array_equal(b[1:], a) or np.array_equal(b[:-1], a)
        ys = np.sort([b[0, 1], b[-1, 1]])
        assert ys[0] == pytest.approx(-0.5, abs=1e-6) and ys[1] == pytest.approx(63.5, abs=1e-6)


def test_relocation_fit_leans_on_the_strong_stretch_where_the_edge_fades():
    """The relocation's local fits weight each located maximum by its height squared (inverse variance): where
    an edge's contrast drops (a grain blob eating into a border), the maxima found there are mostly grain and
    the fit follows the strong stretches around. Known answer: a straight edge at x = 48.3 whose contrast falls
    from 100 to 5 over 32 rows, grain σ 20; the curve starts 1 px off. Unweighted, the faded stretch ends up
    0.45 px off on 2 of 8 seeds (mean RMS 0.25); weighted, at most 0.2 px (mean RMS 0.13)."""
    H, W, x0 = 192, 96, 48.3
    y, x = np.mgrid[0:H, 0:W].astype(float)
    contrast = np.where(np.abs(y - 96) < 16, 5.0, 100.0)
    ys = np.arange(H - 5.0, 3.0, -1.0)  # upwards: the bright side (x > x0) is on the curve's right
    P = np.stack([np.full(ys.size, x0 + 1.0), ys], 1)
    rms, worst = [], []
    for seed in range(8):
        img = 80 + contrast * ndtr(x - x0) + grain((H, W), 20.0, seed=seed)
        grad = FineGradient(img, False, median=median3(img, wrap=False))
        Q = refine_on_fine(P, np.array([P.shape[0]]), grad, 4, reach=3.0, spacing=1.0, sigma=1.0, step=0.25,
                           long_half=16.0)
        err = (Q[:, 0] - x0)[np.abs(Q[:, 1] - 96) < 16]
        rms.append(np.sqrt(np.mean(err ** 2)))
        worst.append(np.abs(err).max())
    assert np.mean(rms) <= 0.18, rms
    assert max(worst) <= 0.3, worst


def test_relocation_does_not_bias_a_circles_radius():
    """Curved edges: the coarse scales' relocation (matched filter, weighted local quadratic fits, bend cut,
    prolongations) keeps a circle's radius. Two bright disks (R = 30 and 60 px, soft edge, contrast 102)
    under grain σ 35, 4 seeds: the coarse curves' points near each circle lie on average within 0.2 px of
    its radius (measured: −0.06 / −0.08 px over 6 seeds; per image the mean wanders by ±0.3 px with the
    grain), 90 % of them within 1 px."""
    n = 256
    y, x = np.mgrid[0:n, 0:n].astype(float)
    disks = ((70.3, 80.6, 30.0), (175.2, 170.1, 60.0))
    dev = {R: [] for _, _, R in disks}
    for seed in range(4):
        img = np.full((n, n), 0.30 * 255)
        for cx, cy, R in disks:
            img += 0.40 * 255 * ndtr(R - np.hypot(x - cx, y - cy))
        res = multiscale_contours(img + grain((n, n), 35.0, seed=seed), wrap=True)
        coarse = [c for c, f in zip(res.curves, res.scale_of_curve) if f > 1]
        assert coarse
        P = np.concatenate(coarse)
        for cx, cy, R in disks:
            r = np.hypot(P[:, 0] - cx, P[:, 1] - cy)
            dev[R].append(r[np.abs(r - R) < 3] - R)
    for R, d in dev.items():
        d = np.concatenate(d)
        assert d.size >= 4 * 0.7 * 2 * np.pi * R, (R, d.size)  # the coarse curves go most of the way round
        assert abs(d.mean()) <= 0.2, (R, d.mean())
        assert np.mean(np.abs(d) <= 1) >= 0.9, (R, np.mean(np.abs(d) <= 1))
