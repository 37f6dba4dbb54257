# SPDX-License-Identifier: GPL-3.0-or-later
"""The scan conversion of the inverse warp (morph/rasterizer.py): its compiled twin draws the NumPy
code's texels bit for bit, with the same counts, in bands of rows too, and falls back to it."""

from __future__ import annotations

import numpy as np
import pytest

from matmorpher.matmorpher_addon import jit
from matmorpher.matmorpher_addon.morph import inverse_warp as iw
from matmorpher.matmorpher_addon.morph import rasterizer
from matmorpher.matmorpher_addon.morph import rasterizer_jit as ij
from warp_grids import random_periodic_grid, rest_grid, smooth_grid


needs_jit = pytest.mark.skipif(not jit.available(), reason="numba not installed: only the NumPy path exists")


def overlapping_grid(n=33, cu=0.5):
    """Locally injective (no triangle of negative area) but globally overlapping: the unit square
    bent into an annulus sector of 1.4 turns around (cu, 0.5), the part covered twice on the
    left of the centre (with cu = 0.1 that part lies outside the texture and its copy shifted by +1
    falls on texels the grid leaves uncovered)."""
    r = rest_grid(n)
    theta = 1.4 * np.pi - 2.8 * np.pi * r[..., 0]
    rad = 0.18 + 0.2 * r[..., 1]
    return np.stack([cu + rad * np.cos(theta), 0.5 + rad * np.sin(theta)], -1)


def both_paths(monkeypatch, target, alpha, shape, **kw):
    """(compiled, NumPy) results; the compiled one also drawn in 3 bands of rows on the threads
    (large images are), which must give the same result."""
    out = {}
    for use in (False, True):
        monkeypatch.setattr(jit, "_DISABLED", None if use else "switched off by the test")
        out[use] = iw.rasterize_inverse(target, alpha, shape, **kw)
    assert out[True].compiled and not out[False].compiled
    bands = []
    kernel = ij.draw

    def spy(*args):
        bands.append(args[-2:])
        return kernel(*args)

    with monkeypatch.context() as m:
        m.setattr(rasterizer, "_band_count", lambda h, w: 3)
        m.setattr(ij, "draw", spy)
        banded = iw.rasterize_inverse(target, alpha, shape, **kw)
    h = shape[0]
    assert {(0, h // 3), (h // 3, 2 * h // 3), (2 * h // 3, h)} <= set(bands)
    assert_same(banded, out[True])
    return out[True], out[False]


def assert_same(a, b):
    """Bit-identical arrays and the same diagnostics."""
    np.testing.assert_array_equal(a.p1.view(np.uint32), b.p1.view(np.uint32))
    if b.p2 is None:
        assert a.p2 is None
    else:
        np.testing.assert_array_equal(a.p2.view(np.uint32), b.p2.view(np.uint32))
    for k in ("triangles", "emitted", "overlaps", "from_copies", "filled", "welded", "min_area_px"):
        assert getattr(a, k) == getattr(b, k), k


def ramp_map(h, w):
    x = (np.arange(w) + 0.5) / w
    y = (np.arange(h) + 0.5) / h
    return np.clip(0.5 + 0.6 * np.sin(2 * np.pi * x)[None, :] * np.cos(2 * np.pi * y)[:, None],
                   0.0, 1.0).astype(np.float32)


SHAPES = [(64, 64), (97, 203), (300, 61)]


@needs_jit
@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("wrap", [True, False])
@pytest.mark.parametrize("forward", [False, True])
@pytest.mark.parametrize("case", ["identity", "smooth", "compressed", "alpha_map", "shrunk", "sliding"])
def test_compiled_raster_equals_numpy(monkeypatch, case, forward, wrap, shape):
    """The compiled scan conversion gives the NumPy code's arrays bit for bit, with the same counts."""
    h, w = shape
    alpha = 1.0
    if case == "identity":
        t = rest_grid(9)
        alpha = 0.8
    elif case == "smooth":
        t = smooth_grid(33, 0.04)
        alpha = 0.6
    elif case == "compressed":
        t = random_periodic_grid(48, 0.95, seed=3)  # near folds: slivers a fraction of a texel wide
        assert iw.folded_triangles(t) == 0
    elif case == "alpha_map":
        t = smooth_grid(33, 0.05)
        alpha = ramp_map(50, 70)
    elif case == "shrunk":
        t = rest_grid(17)
        t[..., 0] = 0.1 + 0.8 * t[..., 0]  # not welded: copies (wrap) or nearest fill (no wrap)
    else:  # sliding borders that do not tile: copies overlap each other at the corners
        t = smooth_grid(25, 0.03)
        rng = np.random.default_rng(5)
        t[0, :, 1] += rng.uniform(-0.01, 0.01, 25)
        t[:, -1, 0] += rng.uniform(-0.01, 0.01, 25)
    a, b = both_paths(monkeypatch, t, alpha, shape, wrap=wrap, forward=forward)
    assert_same(a, b)


@needs_jit
@pytest.mark.parametrize("wrap", [True, False])
@pytest.mark.parametrize("chunk", [97, 1 << 21])
def test_compiled_raster_equals_numpy_where_spans_overlap(monkeypatch, wrap, chunk):
    """A grid covering texels twice: the same span wins in both paths (raster order), also across
    the NumPy code's write chunks (a small chunk makes many boundaries fall inside rows)."""
    t = overlapping_grid()
    assert iw.folded_triangles(t) == 0
    monkeypatch.setattr(rasterizer, "_CHUNK_TEXELS", chunk)
    a, b = both_paths(monkeypatch, t, 1.0, (120, 136), wrap=wrap, forward=True)
    assert b.overlaps > 500
    assert_same(a, b)


@needs_jit
@pytest.mark.parametrize("chunk", [13, 64, 1000, 1 << 21])
def test_compiled_raster_equals_numpy_for_uncovered_copies_across_chunks(monkeypatch, chunk):
    """Copies drawn only where uncovered (grid not welded), with chunk boundaries among their spans:
    a copy overlapping the grid, and (the bent grid) a copy overlapping itself on uncovered texels,
    where the NumPy code keeps a chunk's last write but never overwrites an earlier chunk's."""
    monkeypatch.setattr(rasterizer, "_CHUNK_TEXELS", chunk)
    t = 0.03 + 1.01 * smooth_grid(25, 0.04)  # shifted and stretched
    a, b = both_paths(monkeypatch, t, 1.0, (90, 110), wrap=True, forward=True)
    assert b.from_copies > 0 and not b.welded
    assert_same(a, b)
    t = overlapping_grid(cu=0.1)
    assert iw.folded_triangles(t) == 0
    a, b = both_paths(monkeypatch, t, 1.0, (120, 136), wrap=True, forward=True)
    assert b.from_copies > 1000 and b.overlaps > 0
    assert_same(a, b)


@needs_jit
def test_compiled_raster_equals_numpy_on_the_benchmark_grid(monkeypatch):
    """The morph benchmark's 128² grid at α = 0.5 (welded, copies in the same pass)."""
    n = 128
    s = np.linspace(0.0, 1.0, n)
    u, v = np.meshgrid(s, s)
    t = np.stack([u + 0.02 * np.sin(2 * np.pi * v) * np.sin(np.pi * u) ** 2,
                  v + 0.02 * np.sin(2 * np.pi * u) * np.sin(np.pi * v) ** 2], -1)
    a, b = both_paths(monkeypatch, t, 0.5, (512, 384), forward=True)
    assert b.welded and b.emitted + b.from_copies == 512 * 384
    assert_same(a, b)


@needs_jit
def test_a_failing_raster_kernel_falls_back_to_numpy(monkeypatch, caplog):
    from matmorpher.matmorpher_addon import jit as mjit

    t = smooth_grid(33, 0.04)
    monkeypatch.setattr(jit, "_DISABLED", "switched off by the test")
    want = iw.rasterize_inverse(t, 0.7, (80, 96), forward=True)
    monkeypatch.setattr(jit, "_DISABLED", None)
    calls = []

    def broken(*args):
        calls.append(1)
        args[5][:] = 7.0  # a kernel that fails half-way: the NumPy redraw starts from scratch
        raise RuntimeError("simulated LLVM failure")

    monkeypatch.setattr(ij, "draw", broken)
    monkeypatch.setattr(mjit, "_DISABLED", None)
    with caplog.at_level("WARNING"):
        got = iw.rasterize_inverse(t, 0.7, (80, 96), forward=True)
    assert calls and "simulated LLVM failure" in caplog.text and not mjit.available()
    assert not got.compiled
    assert_same(got, want)
    monkeypatch.setattr(mjit, "_DISABLED", None)


@needs_jit
@pytest.mark.parametrize("shape", [(1, 1), (1, 7), (5, 1), (2, 3)])
@pytest.mark.parametrize("wrap", [True, False])
def test_compiled_raster_equals_numpy_on_tiny_images(monkeypatch, shape, wrap):
    a, b = both_paths(monkeypatch, smooth_grid(17, 0.04), 0.9, shape, wrap=wrap, forward=True)
    assert_same(a, b)
