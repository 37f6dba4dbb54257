# SPDX-License-Identifier: GPL-3.0-or-later
"""The smooth contour detector's compiled twins (contours/smooth/*_jit.py) against its NumPy code: the
same constants, the same edge points, ends, verdicts and curves, and the fallback to NumPy."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from matmorpher.matmorpher_addon import jit as mjit
from matmorpher.matmorpher_addon.contours.smooth import (
    chaining, chaining_jit, constants, detect, edges, edges_jit, fits, fits_jit, nfa, regions, regions_jit, walk,
    walk_jit)
from matmorpher.matmorpher_addon.contours.smooth import detect_smooth_contours, detect_smooth_contours_ex, minimal_length
from matmorpher.matmorpher_addon.contours.smooth.base import SmoothContourStats
from matmorpher.matmorpher_addon.contours.smooth.constants import BINS
from procedural_edges import disk_image, square_inside, supersampled, tileable_texture

needs_jit = pytest.mark.skipif(not mjit.available(), reason="numba not installed: only the NumPy path exists")


def _same_curves(a, b):
    return len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))


TWINS = (edges_jit, chaining_jit, fits_jit, regions_jit, walk_jit)
NUMPY_SIDE = (edges, chaining, fits, regions, nfa, walk, detect)


def test_kernels_use_the_package_constants():
    """The kernels take their constants from ``smooth/constants.py`` (the same objects the NumPy
    code uses) and define none of them again."""
    import ast
    from pathlib import Path

    for side, required in ((TWINS, {"SIGMA", "TAU", "W_MAX", "WINITZKI_A", "SEARCH_SAMPLES", "SEED_ROUNDS", "BINS",
                                    "SCAN_MIN_SLOPE", "CLASS_E1"}),
                           (NUMPY_SIDE, {"SIGMA", "KAPPA", "W_MAX", "TAU", "WRAP_MARGIN", "SEARCH_SAMPLES", "BINS",
                                         "OPERATOR_MASK"})):
        shared = set()
        for module in side:
            for name in constants.__all__:
                if hasattr(module, name):
                    assert getattr(module, name) is getattr(constants, name), (module.__name__, name)
                    shared.add(name)
        assert required <= shared, required - shared
    modules = sorted(Path(constants.__file__).parent.glob("*_jit.py"))      # the compiled twins
    assert {m.stem for m in modules} == {t.__name__.rsplit(".", 1)[1] for t in TWINS}
    for module in modules:
        tree = ast.parse(module.read_text(encoding="utf-8"))
        assigned = {t.id for node in tree.body if isinstance(node, (ast.Assign, ast.AnnAssign))
                    for t in (node.targets if isinstance(node, ast.Assign) else [node.target])
                    if isinstance(t, ast.Name)}
        assigned |= {e.id for node in tree.body if isinstance(node, ast.Assign) for t in node.targets
                     if isinstance(t, ast.Tuple) for e in t.elts if isinstance(e, ast.Name)}
        assert not assigned & set(constants.__all__), f"constants copied into {module.name}"
    assert np.array_equal(regions_jit.OP_CLASSES.astype(bool), constants.OPERATOR_MASK.astype(bool))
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
    D, px, py, ix, iy, gx, gy = edges.edge_points(img)
    stats = SmoothContourStats()
    nxt, prv = chaining._chain(img.shape, px, py, ix, iy, gx, gy, stats)
    seq, sizes, _, _ = chaining._ordered_chains(nxt, prv, iy * Xn + ix, l_min + 1)
    X, Y = px[seq], py[seq]
    starts = np.cumsum(sizes) - sizes
    ends = np.repeat(starts + sizes - 1, sizes)
    K = fits._longest_fits(X, Y, starts, ends, l_min)
    assert np.array_equal(K, fits_jit.longest_fits(X, Y, ends, l_min))
    gi = np.nonzero(K >= 0)[0]
    gi = np.repeat(gi, 3)
    gk = np.maximum(K[gi] - np.tile([0, 2, 5], gi.size // 3), gi + l_min)
    tester = regions.RegionTester(D, X, Y, q, float(Xn * Yn), stats)
    want = tester.evaluate(gi, gk)
    got = regions_jit.test_pieces(X, Y, gi, gk, tester.Dext, tester.bins, tester.vmin, tester.scale, Yn, Xn,
                         float(Xn * Yn), np.zeros(4, np.int64))
    assert gi.size > 300 and want.any()
    assert np.array_equal(want, got)


@needs_jit
@pytest.mark.parametrize("shape", [(1100, 1100), (37, 53), (5, 5), (6, 11)])
def test_compiled_prefilter_is_scipys_bit_for_bit(shape):
    """The pre-filter of §2.1: SciPy's correlate1d along rows then columns with reflected borders,
    the same doubles (images smaller than the kernel reflect more than once)."""
    img = np.random.default_rng(3).random(shape) * 255.0
    k = edges._gaussian_kernel()
    want = ndimage.correlate1d(ndimage.correlate1d(img, k, axis=1, mode="reflect"), k, axis=0, mode="reflect")
    assert np.array_equal(edges_jit.prefilter(img, k), want)


@needs_jit
def test_compiled_value_tables_match_the_numpy_ones():
    """The tester's D / D + κQ table and its pre-test bins, built in one compiled pass, equal the NumPy
    ones, values on the bin edges included; and both count the edges ≤ each value (searchsorted)."""
    img, q = _synthetic_cases()["waves"]
    D = edges.edge_points(img)[0]
    D = D.copy()
    D.ravel()[::97] = np.round(D.ravel()[::97])  # ties with the quantile edges are likely among whole values
    args = (D, np.zeros(0), np.zeros(0), q, float(D.size), SmoothContourStats())
    numpy_side, compiled_side = regions.RegionTester(*args), regions.RegionTester(*args, compiled=True)
    assert np.array_equal(numpy_side.Dext, compiled_side.Dext)
    assert np.array_equal(numpy_side.bins, compiled_side.bins)
    flat = D.ravel()
    stride = max(1, flat.size // 100_000)
    sample = np.concatenate([flat[::stride], flat[::stride] + numpy_side.shift])
    bin_edges = np.unique(np.quantile(sample, np.linspace(0.0, 1.0, BINS + 1)[1:-1]))
    assert np.array_equal(compiled_side.bins, np.searchsorted(bin_edges, compiled_side.Dext, side="right"))
    assert compiled_side.bins.max() == bin_edges.size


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

    monkeypatch.setattr(walk_jit, "validate", broken)
    monkeypatch.setattr(mjit, "_DISABLED", None)
    with caplog.at_level("WARNING"):
        res = detect_smooth_contours_ex(img, Q=1.0)
    assert not res.stats.compiled and not mjit.available()
    assert "simulated LLVM failure" in caplog.text
    assert _same_curves(res.curves, want)
    monkeypatch.setattr(mjit, "_DISABLED", None)
    assert mjit.available()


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
    a = edges.edge_points(img)
    b = edges.edge_points(img, compiled=True)
    assert a[1].size > 1000
    for u, v in zip(a, b):
        assert u.dtype == v.dtype and np.array_equal(u, v)
