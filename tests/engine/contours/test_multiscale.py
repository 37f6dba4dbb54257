# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests of the multi-scale detector (contours/multiscale.py) on procedural images with known edges
(``procedural_edges``): recall and precision, the shared ε, the merge, and the ground truth itself."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from scipy import ndimage
from scipy.spatial import cKDTree
from scipy.special import ndtr

from matmorpher.matmorpher_addon.contours import multiscale
from matmorpher.matmorpher_addon.contours.extraction import resample_polyline
from matmorpher.matmorpher_addon.contours.multiscale import multiscale_contours
from matmorpher.matmorpher_addon.errors import Cancelled
from matmorpher.matmorpher_addon.parallel import worker_pool
from matmorpher.matmorpher_addon.contours.scale_pyramid import coarse_image, scale_images, to_fine_grid
from matmorpher.matmorpher_addon.contours.smooth import detect_smooth_contours_ex
from procedural_edges import edge_scores, grain, painted_lines, terraces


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


def _scale_threads():
    return [t for t in threading.enumerate() if t.name.startswith("matmorpher-scales")]


def test_coarse_scales_detected_beside_the_fine_one_give_the_same_curves(monkeypatch):
    """With two threads the coarse scales run on a thread of their own while the fine one is detected; the
    curves, their scales and the reports' counts are those of the plain loop (one thread), to the bit."""
    e = painted_lines(384, noise=35.0, seed=2)
    runs = {}
    for threads in (1, 2):
        monkeypatch.setattr(multiscale, "default_threads", lambda n=threads: n)
        runs[threads] = multiscale_contours(e.image, Q=2.0, wrap=True)
    one, two = runs[1], runs[2]
    assert len(two.curves) == len(one.curves) and any(f > 1 for f in two.scale_of_curve)
    assert two.scale_of_curve == one.scale_of_curve
    assert all(np.array_equal(a, b) for a, b in zip(one.curves, two.curves))
    assert [(s.factor, s.detected_curves, s.curves, s.points) for s in two.scales] == \
        [(s.factor, s.detected_curves, s.curves, s.points) for s in one.scales]
    assert not _scale_threads()


@pytest.mark.parametrize("stop_after", [1, 3])
def test_a_cancel_stops_the_coarse_scales_thread_too(monkeypatch, stop_after):
    """A cancel during the fine detection (or at its end) raises Cancelled, and the coarse scales' thread
    is stopped and gone when the call returns."""
    monkeypatch.setattr(multiscale, "default_threads", lambda: 2)
    calls = []

    def progress(fraction, message=""):
        calls.append(fraction)
        return len(calls) < stop_after

    img = painted_lines(256, noise=20.0, seed=1).image
    with pytest.raises(Cancelled):
        multiscale_contours(img, Q=2.0, wrap=True, progress=progress)
    assert not _scale_threads()


def test_a_failure_on_the_coarse_scales_thread_reaches_the_caller(monkeypatch):
    """An error raised on the coarse scales' thread is raised by the call itself (not lost with the thread)."""
    monkeypatch.setattr(multiscale, "default_threads", lambda: 2)

    def broken(*args, **kwargs):
        raise MemoryError("no room for the coarse images")

    monkeypatch.setattr(multiscale, "scale_images", broken)
    with pytest.raises(MemoryError, match="coarse images"):
        multiscale_contours(painted_lines(128, noise=20.0, seed=1).image, Q=2.0, wrap=True)
    assert not _scale_threads()


def test_on_an_engine_worker_thread_the_scales_run_one_after_the_other(monkeypatch):
    """On one of the engine's worker threads (the cores are busy already) no second thread is started."""
    monkeypatch.setattr(multiscale, "default_threads", lambda: 2)
    started = []
    real = multiscale.worker_pool
    monkeypatch.setattr(multiscale, "worker_pool", lambda *a: started.append(a) or real(*a))
    img = painted_lines(192, noise=20.0, seed=1).image
    with worker_pool(1, "test-worker") as pool:
        res = pool.submit(multiscale_contours, img, Q=2.0, wrap=True).result()
    assert res.curves and not started
