# SPDX-License-Identifier: GPL-3.0-or-later
"""Multi-scale contours, ``channels="auto"`` and the contour report (issue 13), on procedural images with
known edges (``procedural_edges``) and synthetic known answers."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy import ndimage

from matmorpher.matmorpher_addon.contour_report import report_lines
from matmorpher.matmorpher_addon.contours import material_contours, parse_channel_choice, resample_polyline
from matmorpher.matmorpher_addon.errors import MatMorpherError
from matmorpher.matmorpher_addon.multiscale_contours import (
    coarse_image, multiscale_contours, to_fine_grid)
from matmorpher.matmorpher_addon.procedural_edges import (
    edge_scores, grain, painted_lines, road_material, terrace_material, terraces)
from matmorpher.matmorpher_addon.smooth_contours import detect_smooth_contours_ex


def _scores(res, e, tol=1.0):
    return edge_scores([resample_polyline(c, 0.5) for c in res.curves], e.edges, e.image.shape, tol=tol)


@pytest.mark.parametrize("noise", [20.0])
def test_painted_lines_recall_and_precision(noise):
    """Lines of contrast 102 under grain of σ 20 levels: the eye sees every edge at once (the benchmark
    covers σ 5–50)."""
    e = painted_lines(512, noise=noise, seed=1)
    multi = _scores(multiscale_contours(e.image, wrap=True), e)
    single = _scores(multiscale_contours(e.image, wrap=True, scales=(1,)), e)
    assert multi.recall >= 0.9 and multi.precision >= 0.9, (multi, single)
    if noise == 20.0:  # where the single scale loses the edges, the coarse scales find them
        assert single.recall < 0.8 and multi.recall > single.recall + 0.15


@pytest.mark.parametrize("noise", [10.0])
def test_terrace_recall_and_precision(noise):
    e = terraces(512, noise=noise, seed=2, step=60.0)
    s = _scores(multiscale_contours(e.image, wrap=True), e)
    assert s.recall >= 0.9 and s.precision >= 0.9, s


def test_pure_noise_gives_at_most_one_false_curve_on_average():
    """The scales share ε = 1: grain and white noise (rounded, Q = 1; unrounded, Q = 0), 5 seeds each."""
    counts = []
    for seed in range(5):
        g = 128.0 + grain((256, 256), 30.0, seed)
        counts.append(len(multiscale_contours(np.round(g), Q=1.0, wrap=True).curves))
        w = np.random.default_rng(seed).normal(128.0, 30.0, (256, 256))
        counts.append(len(multiscale_contours(w, Q=0.0, wrap=True).curves))
    assert np.mean(counts) <= 1.0, counts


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
    assert s.precision >= 0.8, s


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
    from matmorpher.matmorpher_addon.image_io import write_image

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
