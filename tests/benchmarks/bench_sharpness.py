# SPDX-License-Identifier: GPL-3.0-or-later
"""Benchmark: are the in-between frames as crisp and as true in colour as the endpoints?

Run: ``python tests/benchmarks/bench_sharpness.py [--size 1024] [--pairs all] [--filters] [--ideal [--ridge K]]
[--png DIR] [--cache DIR]``

For three shared CC0 pairs at ``--size`` with their *default* transport grid
(``transport.transport_between`` with default settings — computed through the
public API, so it follows any change of the solver's defaults; cached in ``--cache``
keyed by the pair, the size, the settings and the solver's source) it prints, at
α = 0.1, 0.25, 0.5, 0.75, 0.9:

- ``std``: the albedo luma's standard deviation over (1 − α)·std(A) + α·std(B);
- ``g_alb``, ``g_h``: the mean gradient magnitude (central differences, wrapped) of the
  albedo luma and of the height over the same α-interpolation of the inputs';

for ``full`` mode on the identity grid (the reference: texel-centre fetches, filter
irrelevant), on the default grid with the bilinear and the default (sharp) filter,
and ``linear``; then each default-grid figure over the identity-grid one (target ≥ 0.97),
the endpoints (α = 0 → A, α = 1 → B, max |Δ| ×255, target ≤ 1) and, per colour space,
the false-colour fraction: texels whose chroma (Cb, Cr) lies more than 0.01 (and 0.02)
outside the convex hull of the two inputs' chromas (target ≤ 0.1% for the default),
with the albedo's chroma std over the α-interpolated one (colour contrast kept). The
colour part adds the procedural grey road with white markings (``procedural.road_markings``)
→ wood_floor_040, the case the issue reported.

``--filters`` first prints the filter comparison the default was chosen with: each
filter resampling one albedo luma (paving_stones_130) at a ½-texel shift and along a
smooth warp (std and gradient kept, 1 = perfect), its error against the band-limited
(Fourier) shift, the gradient it keeps of facade_005's 2-texel-wide height lines and of
wood_floor_040's height grain (where even the band-limited shift keeps less than 0.97), its
overshoot at a hard edge and on a 3-texel white line, and its cost per million
9-channel samples.
``--ideal`` adds an ideal (band-limited) fetch as a reference, for measurement only (:class:`IdealFetch`:
the map's spectrum zero-padded 4×, then a cubic B-spline; checked against the direct DFT, whose max
error it prints): first a table of what a pure sub-texel translation by random phases keeps of each
map's mean gradient (the identity-grid reference reads texel centres, a morph every phase), then per
pair the ideal fetch unclamped and clamped to the taps' footprint, the default filter without its
ridge allowance (the previous default) and the ridge clamp redone in NumPy with ``--ridge K``
(:class:`RidgeFetch`, a cross-check of the compiled one at K = 0.25), with a per-α table of every
figure over the identity grid's, its worst and its largest (above 1: contrast added).
``--png DIR`` writes 256² crops of α = 0.25, 0.5, 0.75 (full sharp | full bilinear | linear), and with
``--ideal`` height crops at the default filter's worst α (identity grid | ideal | ideal + footprint
clamp | default filter without the ridge allowance | default), with 4× enlargements.
"""

from __future__ import annotations

import argparse
import hashlib
import inspect
import os
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
SHARED = Path(os.environ.get("MATMORPHER_MATERIALS", ROOT.parent / "shared" / "materials"))
PAIRS = [("paving_stones_130", "metal_plates_006"), ("wood_floor_040", "paving_stones_130"),
         ("mossy_bricks_075b", "facade_005")]
ALPHAS = (0.1, 0.25, 0.5, 0.75, 0.9)
LUMA = np.array([0.299, 0.587, 0.114], np.float32)
TARGET_KEEP = 0.97
TARGET_FALSE = 0.001


def luma(albedo):
    return albedo @ LUMA


def grad_mean(x):
    gx = np.roll(x, -1, 1) - np.roll(x, 1, 1)
    gy = np.roll(x, -1, 0) - np.roll(x, 1, 0)
    return float(np.mean(np.hypot(gx, gy)))


def figures(m):
    """(luma std, albedo-luma gradient, height gradient, chroma std) of a material."""
    from matmorpher.matmorpher_addon.morph.histogram_blend import rgb_to_ycbcr

    y = luma(m.albedo)
    chroma = rgb_to_ycbcr(m.albedo)[..., 1:]
    return np.array([y.std(), grad_mean(y), grad_mean(m.height), float(chroma.std(axis=(0, 1)).mean())])


def load(name, size):
    from matmorpher.matmorpher_addon.io.materials import load_material, resample_material
    from matmorpher.matmorpher_addon.io.procedural import road_markings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if name == "road_markings":
            return road_markings(size)
        return resample_material(load_material(SHARED / name), (size, size))


def default_grid(a, b, key, cache: Path):
    """The default transport grid of (a, b) through the public API, cached under a key of the
    pair, the size, the default settings and the solver's source (a changed default recomputes)."""
    from matmorpher.matmorpher_addon.contours import extraction as contours
    from matmorpher.matmorpher_addon import transport as transport_package
    from matmorpher.matmorpher_addon.transport import TransportSettings, transport_between

    src = inspect.getsource(transport_package) + inspect.getsource(contours)
    h = hashlib.sha1(f"{key}|{a.shape}|{TransportSettings()!r}|{src}".encode()).hexdigest()[:16]
    path = cache / f"grid_{key}_{h}.npy"
    if path.exists():
        return np.load(path), 0.0
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        target = np.asarray(transport_between(a, b).target, np.float64)
    cache.mkdir(parents=True, exist_ok=True)
    np.save(path, target)
    return target, time.perf_counter() - t0


def chroma_outside(m, a, b, margins=(0.01, 0.02)):
    """Fractions of the texels of ``m`` whose (Cb, Cr) is more than each margin outside the convex
    hull of the chromas of a and b (all texels of both)."""
    from scipy.spatial import ConvexHull

    from matmorpher.matmorpher_addon.morph.histogram_blend import rgb_to_ycbcr

    def chroma(x):
        return rgb_to_ycbcr(x.reshape(-1, 3))[:, 1:].astype(np.float64)

    pts = np.concatenate([chroma(a.albedo), chroma(b.albedo)])
    hull = ConvexHull(pts[ConvexHull(pts).vertices])
    eq = hull.equations  # n·x + d ≤ 0 inside, |n| = 1: the max is the distance outside
    dist = (chroma(m.albedo) @ eq[:, :2].T + eq[:, 2]).max(axis=1)
    return [float(np.mean(dist > mg)) for mg in margins]


# ----------------------------------------------------------------------------- filter choice

def ideal_shift(img, ox, oy):
    """``img`` (periodic) shifted by (ox, oy) texels with the band-limited (Fourier) interpolation: the
    reference no 4- or 6-tap filter can beat, independent of every filter here."""
    H, W = img.shape
    ky, kx = np.fft.fftfreq(H)[:, None], np.fft.fftfreq(W)[None, :]
    return np.real(np.fft.ifft2(np.fft.fft2(img) * np.exp(2j * np.pi * (kx * ox + ky * oy))))


def filter_table(ridge_k=None):
    from matmorpher.matmorpher_addon.morph import resample

    img = luma(load("paving_stones_130", 1024).albedo).astype(np.float32)
    lines = np.asarray(load("facade_005", 1024).height, np.float32)  # a grid of 2-texel-wide lines
    grain = np.asarray(load("wood_floor_040", 1024).height, np.float32)  # grain near the Nyquist frequency
    H, W = img.shape
    data = img.reshape(-1, 1)
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    dx = 3.3 * np.sin(2 * np.pi * (2 * xx / W + yy / H))
    dy = 2.7 * np.sin(2 * np.pi * (3 * yy / H - xx / W))
    ref = img.std(), grad_mean(img)
    ideal = ideal_shift(img.astype(np.float64), 0.5, 0.5)

    def at(d, ox, oy, name, dering, fetch=None):
        u = (xx + ox + 0.5) / W
        v = 1.0 - (yy + oy + 0.5) / H
        return (fetch or resample.sample)(d, (H, W), u, v, filter=name, dering=dering)[0].reshape(H, W)

    edge = (xx * np.cos(0.3) + yy * np.sin(0.3) > 500).astype(np.float32).reshape(-1, 1)
    line = (np.abs(xx * np.cos(0.3) + yy * np.sin(0.3) - 500) < 1.5).astype(np.float32).reshape(-1, 1)
    bank = np.random.default_rng(0).random((2048 * 2048, 9)).astype(np.float32)
    uu = ((np.arange(2048)[None, :] + 0.3 + 2 * np.sin(np.arange(512)[:, None] / 50)) / 2048).ravel()
    vv = np.repeat(1.0 - (np.arange(512) + 0.7) / 2048, 2048)
    print("filter choice: paving_stones_130 albedo luma 1K resampled (1 = nothing lost); rms: error against the "
          "band-limited (Fourier) ½-texel shift over the std (lower is truer); lines: facade_005's height (2-texel "
          "lines) and grain: wood_floor_040's height (grain near the Nyquist frequency), gradient kept at a "
          "½-texel shift; edge/line: overshoot beyond the step; cost: CPU s per 1M "
          "9-channel samples (dering bounds computed beforehand, as the bakes keep them)")
    print(f"{'filter':<24}{'½-texel std':>12}{'grad':>7}{'rms':>7}{'warp std':>10}{'grad':>7}{'lines':>7}{'grain':>7}"
          f"{'edge':>7}{'line':>7}{'cost':>7}")
    for name in resample.FILTERS:
        for dering in ((False,) if name == "bilinear" else (False, True)):
            half = at(data, 0.5, 0.5, name, dering)
            warp = at(data, dx, dy, name, dering)
            kept = [grad_mean(at(h.reshape(-1, 1), 0.5, 0.5, name, dering)) / grad_mean(h) for h in (lines, grain)]
            rms = float(np.sqrt(np.mean((half - ideal) ** 2)) / img.std())
            over = [max(float(o.max()) - 1.0, -float(o.min()))
                    for o in (at(edge, 0.37, 0.21, name, dering), at(line, 0.37, 0.21, name, dering))]
            if name == "bilinear":
                from matmorpher.matmorpher_addon.morph.numpy_ops import NumpyOps

                ops = NumpyOps({"A.x": bank[:, 0:3].reshape(2048, 2048, 3), "A.y": bank[:, 3:6].reshape(2048, 2048, 3),
                                "A.z": bank[:, 6:9].reshape(2048, 2048, 3)})
                uv = np.stack([uu, vv, 0 * uu]).astype(np.float32).reshape(3, 512, 2048)

                def run():
                    ops.begin_tile((512, 2048))
                    ops._gather(ops._where["A.x"], uv, True)
            else:
                bounds = resample.fetch_bounds(bank, (2048, 2048), filter=name) if dering else None

                def run():
                    resample.sample(bank, (2048, 2048), uu, vv, filter=name, dering=dering, bounds=bounds)
            run()
            c0 = time.process_time()
            run()
            cost = time.process_time() - c0
            label = name + (" + dering" if dering else "")
            print(f"{label:<24}{half.std() / ref[0]:12.4f}{grad_mean(half) / ref[1]:7.4f}{rms:7.4f}"
                  f"{warp.std() / ref[0]:10.4f}{grad_mean(warp) / ref[1]:7.4f}{kept[0]:7.3f}{kept[1]:7.3f}"
                  f"{over[0]:7.3f}{over[1]:7.3f}"
                  f"{cost:7.3f}")
    print(f"{'(band-limited shift)':<24}{ideal.std() / ref[0]:12.4f}{grad_mean(ideal) / ref[1]:7.4f}{0:7.4f}"
          f"{'':>17}" + "".join(f"{grad_mean(ideal_shift(h.astype(np.float64), 0.5, 0.5)) / grad_mean(h):7.3f}"
                                 for h in (lines, grain)))
    if ridge_k is not None:  # the reference fetches of --ideal (no cost column: NumPy stand-ins)
        for label, make in (("sharp, no ridge allow.", lambda: RidgeFetch(0.0)),
                            ("ideal fetch", lambda: IdealFetch(False)), ("ideal + clamp", lambda: IdealFetch(True)),
                            (f"ridge clamp {ridge_k:g}", lambda: RidgeFetch(ridge_k))):
            def f(d, ox, oy):
                out = at(d, ox, oy, "bicubic_sharp", True, make())
                _IDEAL.clear()
                _PLAIN.clear()
                return out

            half, warp = f(data, 0.5, 0.5), f(data, dx, dy)
            kept = [grad_mean(f(h.reshape(-1, 1), 0.5, 0.5)) / grad_mean(h) for h in (lines, grain)]
            rms = float(np.sqrt(np.mean((half - ideal) ** 2)) / img.std())
            over = [max(float(o.max()) - 1.0, -float(o.min())) for o in (f(edge, 0.37, 0.21), f(line, 0.37, 0.21))]
            print(f"{label:<24}{half.std() / ref[0]:12.4f}{grad_mean(half) / ref[1]:7.4f}{rms:7.4f}"
                  f"{warp.std() / ref[0]:10.4f}{grad_mean(warp) / ref[1]:7.4f}{kept[0]:7.3f}{kept[1]:7.3f}"
                  f"{over[0]:7.3f}{over[1]:7.3f}{'—':>7}")
    print()


# ----------------------------------------------------------------------------- the ideal (band-limited) fetch
# A reference for measurement only: what a perfect resampler of a tileable map returns between
# texels. The periodic band-limited interpolant of an image is exact trigonometric interpolation
# (its DFT evaluated at any position); evaluated directly it costs O(H·W) per sample, so the image
# is upsampled IDEAL_UP× by zero-padding its spectrum (exact at the new grid points) and the
# upsampled image interpolated with a cubic B-spline (prefiltered in the same spectrum). The band
# then fills only 1/IDEAL_UP of the spline's Nyquist range, where it errs by < 1e-3 of a
# band-edge component; ideal_check measures it against the direct DFT.

IDEAL_UP = 4
_IDEAL: dict = {}
"""(address, shape) of a bank -> its (H·up, W·up, C) B-spline coefficients (cleared per pair)"""
_IDEAL_LOCK = threading.RLock()  # re-entered: RidgeFetch.bounds calls _plain_bounds


def _pad_full(F, n, m):
    """A full spectrum axis 0 of length n on a grid of m ≥ n bins: zeros above the band, and for even
    n the Nyquist bin split evenly between ±n/2 (the real interpolant cos(πx), not e^{iπx})."""
    out = np.zeros((m,) + F.shape[1:], F.dtype)
    h = (n + 1) // 2  # bins 0 … h − 1: non-negative and below Nyquist
    out[:h] = F[:h]
    if n % 2 == 0:
        out[n // 2] = F[n // 2] / 2
        out[m - n // 2] = F[n // 2] / 2
        out[m - n // 2 + 1:] = F[n // 2 + 1:]
    else:
        out[m - (n - h):] = F[h:]
    return out


def _pad_half(F, n, m):
    """The same for the last axis of an rfft (bins 0 … n//2): irfft counts bin n/2 twice once it is inside
    the band of the larger grid, hence the halving."""
    out = np.zeros(F.shape[:-1] + (m // 2 + 1,), F.dtype)
    out[..., :F.shape[-1]] = F
    if n % 2 == 0:
        out[..., n // 2] /= 2
    return out


def bandlimited_coefficients(img, up=IDEAL_UP):
    """Cubic B-spline coefficients (float32, (H·up, W·up)) of the periodic image ``img`` band-limitedly
    upsampled ``up``×: sample (j, i) of the upsampled image lies at texel (j/up, i/up)."""
    from scipy import fft as sfft

    H, W = img.shape
    Hu, Wu = H * up, W * up
    F = _pad_half(_pad_full(sfft.rfft2(np.asarray(img, np.float64)), H, Hu), W, Wu)
    # the cubic B-spline's values at −1, 0, 1 are 1/6, 4/6, 1/6: dividing by their spectrum makes
    # the spline pass through the upsampled samples (the prefilter, done here exactly and periodically)
    by = (4.0 + 2.0 * np.cos(2 * np.pi * np.fft.fftfreq(Hu))) / 6.0
    bx = (4.0 + 2.0 * np.cos(2 * np.pi * np.fft.rfftfreq(Wu))) / 6.0
    F *= (up * up) / (by[:, None] * bx[None, :])
    return sfft.irfft2(F, s=(Hu, Wu)).astype(np.float32)


def _bspline_numpy(coef, X, Y):
    from scipy import ndimage

    out = np.empty((coef.shape[2], X.size), np.float64)
    for c in range(coef.shape[2]):
        out[c] = ndimage.map_coordinates(np.ascontiguousarray(coef[..., c]), [Y, X], order=3, prefilter=False,
                                         mode="grid-wrap")
    return out


_BSPLINE = []


def _bspline(coef, X, Y):
    """The cubic B-spline with coefficients ``coef`` ((Hu, Wu, C), periodic) at (X, Y) in its grid's units:
    (C, n) float64 (compiled with Numba where it is installed, else SciPy's map_coordinates, 10× slower)."""
    if not _BSPLINE:
        try:
            import numba

            @numba.njit(parallel=True, cache=False)
            def run(coef, X, Y, out):
                Hu, Wu, C = coef.shape
                for s in numba.prange(X.shape[0]):
                    fx, fy = np.floor(X[s]), np.floor(Y[s])
                    tx, ty = X[s] - fx, Y[s] - fy
                    wx = ((1 - tx) ** 3 / 6, (3 * tx ** 3 - 6 * tx ** 2 + 4) / 6,
                          (-3 * tx ** 3 + 3 * tx ** 2 + 3 * tx + 1) / 6, tx ** 3 / 6)
                    wy = ((1 - ty) ** 3 / 6, (3 * ty ** 3 - 6 * ty ** 2 + 4) / 6,
                          (-3 * ty ** 3 + 3 * ty ** 2 + 3 * ty + 1) / 6, ty ** 3 / 6)
                    for j in range(4):
                        r = (int(fy) - 1 + j) % Hu
                        for i in range(4):
                            col = (int(fx) - 1 + i) % Wu
                            w = wy[j] * wx[i]
                            for c in range(C):
                                out[c, s] += w * coef[r, col, c]

            def compiled(coef, X, Y):
                out = np.zeros((coef.shape[2], X.size), np.float64)
                run(coef, X, Y, out)
                return out

            _BSPLINE.append(compiled)
        except ImportError:
            _BSPLINE.append(_bspline_numpy)
    return _BSPLINE[0](coef, np.ascontiguousarray(X, np.float64), np.ascontiguousarray(Y, np.float64))


def _ideal_coefficients(data, shape):
    from matmorpher.matmorpher_addon.morph import resample

    key = (resample.data_address(data), data.shape, tuple(shape))
    with _IDEAL_LOCK:
        hit = _IDEAL.get(key)
        if hit is None:
            H, W = shape
            img = np.asarray(data).reshape(H, W, -1)
            hit = np.empty((H * IDEAL_UP, W * IDEAL_UP, img.shape[2]), np.float32)
            for c in range(img.shape[2]):
                hit[..., c] = bandlimited_coefficients(img[..., c])
            _IDEAL[key] = hit
    return hit


_PLAIN: dict = {}


def _plain_bounds(data, shape, filter):
    """(lo, hi) of the taps' footprint per floor texel, without the ridge allowance (cleared with _IDEAL)."""
    from matmorpher.matmorpher_addon.morph import resample

    key = (resample.data_address(data), data.shape, tuple(shape), filter)
    with _IDEAL_LOCK:
        hit = _PLAIN.get(key)
        if hit is None:
            hit = _PLAIN[key] = resample.fetch_bounds(np.asarray(data, np.float32), shape, filter=filter,
                                                      ridge=0.0).decode()
    return hit


class IdealFetch:
    """A stand-in for ``resample.sample`` (same arguments) that fetches a tileable bank band-limitedly;
    ``clamp``: then clamps each channel to the range of the taps' footprint, the ``bounds`` the backend
    passes (those of the frame's filter: run it with a 4×4 one so that the clamp is today's)."""

    def __init__(self, clamp: bool):
        self.clamp = clamp

    def __call__(self, data, shape, u, v, *, wrap=True, filter="bicubic_sharp", dering=True, bounds=None):
        from matmorpher.matmorpher_addon.morph import resample

        if not wrap:
            raise ValueError("the band-limited reference fetch is for tileable (Repeat) maps only")
        H, W = int(shape[0]), int(shape[1])
        coef = _ideal_coefficients(data, (H, W))
        x = np.asarray(u, np.float64).ravel() * W - 0.5
        y = (1.0 - np.asarray(v, np.float64).ravel()) * H - 0.5
        out = _bspline(coef, x * IDEAL_UP, y * IDEAL_UP)
        if self.clamp and dering:  # the plain footprint range (no ridge allowance), computed here
            lo, hi = _plain_bounds(data, (H, W), filter)
            t = (np.floor(y).astype(np.int64) % H) * W + np.floor(x).astype(np.int64) % W
            out = np.clip(out, lo[t].T, hi[t].T)
        return out.astype(np.float32)


class RidgeFetch:
    """An experiment, a stand-in for ``resample.sample``: the frame's filter unclamped, then clamped to the
    taps' footprint range widened by ``k`` times the height of a ridge (valley) the sample lies on: per
    axis, where the two core texels of both core rows (those around the sample) lie above (below) the two
    outer texels of their row, by their smallest excess. A step edge has no ridge, so its overshoot is
    still clamped (no halos); a 2-texel line's band-limited peak between its texels (+27% of its height for
    the ideal fetch, +25% for Keys a = −1) is kept up to k. Bounds per floor texel, computed in NumPy here."""

    def __init__(self, k: float):
        from matmorpher.matmorpher_addon.morph import resample

        self.k = k
        self._bounds: dict = {}
        self._sample = resample.sample  # the real one: frame() puts this object in its place

    def bounds(self, data, shape, filter, bounds):
        from matmorpher.matmorpher_addon.morph import resample

        key = (resample.data_address(data), data.shape, tuple(shape))
        with _IDEAL_LOCK:
            hit = self._bounds.get(key)
            if hit is None:
                H, W = shape
                lo, hi = _plain_bounds(data, (H, W), filter)
                img = np.asarray(data, np.float32).reshape(H, W, -1)
                up_r, dn_r = np.zeros_like(img), np.zeros_like(img)
                for axis in (1, 0):  # axis 1: a line along y (core columns x₀, x₀+1); axis 0: along x
                    near, far = np.roll(img, -1, axis), np.roll(img, -2, axis)
                    before = np.roll(img, 1, axis)
                    ridge = np.minimum(img, near) - np.maximum(before, far)
                    valley = np.minimum(before, far) - np.maximum(img, near)
                    other = 0 if axis == 1 else 1  # both core rows (columns) must show it
                    up_r = np.maximum(up_r, np.minimum(ridge, np.roll(ridge, -1, other)))
                    dn_r = np.maximum(dn_r, np.minimum(valley, np.roll(valley, -1, other)))
                C = img.shape[2]
                hit = (lo - self.k * dn_r.reshape(-1, C),
                       hi + self.k * up_r.reshape(-1, C))
                self._bounds[key] = hit
        return hit

    def __call__(self, data, shape, u, v, *, wrap=True, filter="bicubic_sharp", dering=True, bounds=None):
        from matmorpher.matmorpher_addon.morph import resample

        if not wrap:
            raise ValueError("the ridge-clamp experiment is for tileable (Repeat) maps only")
        out = self._sample(data, shape, u, v, wrap=True, filter=filter, dering=False)
        if not dering:
            return out
        H, W = int(shape[0]), int(shape[1])
        lo, hi = self.bounds(data, (H, W), filter, bounds)
        x = np.asarray(u, np.float64).ravel() * W - 0.5
        y = (1.0 - np.asarray(v, np.float64).ravel()) * H - 0.5
        t = (np.floor(y).astype(np.int64) % H) * W + np.floor(x).astype(np.int64) % W
        return np.clip(out, lo[t].T, hi[t].T).astype(np.float32)


def ideal_check(data, shape, n=300, seed=0):
    """Per channel, the max error of the ideal fetch against the direct DFT evaluation at n random
    positions over the channel's std (0 for a constant channel), and the max absolute error."""
    H, W = shape
    img = np.asarray(data, np.float64).reshape(H, W, -1)
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0, W, n), rng.uniform(0, H, n)

    def basis(k_count, pos):
        k = np.fft.fftfreq(k_count) * k_count  # signed integer frequencies; −n/2 is the Nyquist bin
        e = np.exp(2j * np.pi * k[:, None] * pos[None, :] / k_count)
        if k_count % 2 == 0:
            e[k_count // 2] = np.cos(np.pi * pos)  # the symmetric (real) Nyquist component
        return e

    ex, ey = basis(W, x), basis(H, y)
    got = IdealFetch(clamp=False)(np.asarray(data, np.float32), shape, (x + 0.5) / W, 1.0 - (y + 0.5) / H)
    rel, absolute = np.zeros(img.shape[2]), np.zeros(img.shape[2])
    for c in range(img.shape[2]):
        F = np.fft.fft2(img[..., c])
        direct = np.real(np.sum((F @ ex) * ey, axis=0)) / (H * W)
        absolute[c] = float(np.abs(got[c] - direct).max())
        std = float(img[..., c].std())
        rel[c] = absolute[c] / std if std > 0 else 0.0
    return rel, absolute


def grad_rms(x):
    gx = np.roll(x, -1, 1) - np.roll(x, 1, 1)
    gy = np.roll(x, -1, 0) - np.roll(x, 1, 0)
    return float(np.sqrt(np.mean(gx * gx + gy * gy)))


def phase_table(names, size, ridge_k, n_phase=12, seed=1):
    """What a pure sub-texel translation by random phases keeps of each map's mean gradient (mean and
    worst over the phases), fetched ideally, ideally with the footprint clamp, with the default filter
    and bilinearly; and the ideal one's RMS gradient (the gradient *energy*). The identity-grid reference
    of the morph figures reads the texel centres, a morph reads every phase: this is the figure the
    phases alone leave, before any warp."""
    from matmorpher.matmorpher_addon.morph import resample

    phases = np.random.default_rng(seed).uniform(0.0, 1.0, (n_phase, 2))
    print(f"sub-texel translation by {n_phase} random phases at {size}²: mean gradient kept, mean (worst) over the "
          f"phases; 'rms': the ideal fetch's RMS gradient kept (gradient energy)")
    print(f"  {'map':<32}{'ideal':>16}{'ideal + clamp':>16}{resample.DEFAULT_FILTER:>16}{'bilinear':>16}"
          f"{f'ridge clamp {ridge_k:g}':>18}{'ideal rms':>14}")
    for name in names:
        m = load(name, size)
        for label, img in (("height", m.height), ("albedo luma", luma(m.albedo))):
            img = np.ascontiguousarray(img, np.float32)
            H, W = img.shape
            data = img.reshape(-1, 1)
            bounds = resample.fetch_bounds(data, (H, W), filter=resample.DEFAULT_FILTER)
            yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
            g0, r0 = grad_mean(img), grad_rms(img)
            fetches = (lambda u, v: IdealFetch(False)(data, (H, W), u, v),
                       lambda u, v: IdealFetch(True)(data, (H, W), u, v, bounds=bounds),
                       lambda u, v: resample.sample(data, (H, W), u, v, bounds=bounds),
                       lambda u, v: resample.sample(data, (H, W), u, v, filter="bilinear"),
                       lambda u, v, r=RidgeFetch(ridge_k): r(data, (H, W), u, v, bounds=bounds))
            kept = np.empty((n_phase, 6))
            for i, (ox, oy) in enumerate(phases):
                u, v = (xx + ox + 0.5) / W, 1.0 - (yy + oy + 0.5) / H
                for j, f in enumerate(fetches):
                    out = f(u, v)[0].reshape(H, W)
                    kept[i, j] = grad_mean(out) / g0
                    if j == 0:
                        kept[i, 5] = grad_rms(out) / r0
            _IDEAL.clear()
            _PLAIN.clear()
            print(f"  {name + ' ' + label:<32}" + "".join(f"{kept[:, j].mean():9.3f} ({kept[:, j].min():.3f})"
                                                         for j in range(6)))
    print()


# ----------------------------------------------------------------------------- the morph figures

FOLDED: set = set()


def frame(a, b, target, alpha, pre, dering=True, fetch=None, **kw):
    """One morph frame; ``dering=False`` (the reference row only) fetches without the clamp; ``fetch``
    (an :class:`IdealFetch`) replaces ``resample.sample`` for the frame (the backend calls it for the
    sharp filters, so the frame's filter must be one). Where the raster inverse refuses a displaced grid
    that folds (f_S = id + α(f − id) can fold although f does not), the fixed-point inverse is used and
    the α is marked ``*``."""
    from matmorpher.matmorpher_addon.morph import frame as morph
    from matmorpher.matmorpher_addon.morph import resample
    from matmorpher.matmorpher_addon.errors import MatMorpherError

    original = resample.sample
    if fetch is not None:
        resample.sample = fetch
    elif not dering:
        resample.sample = lambda *x, **k: original(*x, **{**k, "dering": False})
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                return morph.morph_frame(a, b, target, alpha, morph.MorphSettings(**kw), *pre)
            except MatMorpherError as exc:
                if "folds" not in str(exc):
                    raise
                FOLDED.add(alpha)
                kw["inverse"] = "fixed_point"
                return morph.morph_frame(a, b, target, alpha, morph.MorphSettings(**kw), *pre)
    finally:
        resample.sample = original


def run_pair(name_a, name_b, size, cache, png_dir, failures, ideal=False, ridge_k=0.25):
    FOLDED.clear()
    from matmorpher.matmorpher_addon.morph import frame as morph
    from matmorpher.matmorpher_addon.morph import resample
    from matmorpher.matmorpher_addon.transport import identity_grid

    a, b = load(name_a, size), load(name_b, size)
    target, solve_s = default_grid(a, b, f"{name_a}-{name_b}", cache)
    ident = identity_grid(target.shape[0])
    pre = (morph.precompute(a, color_spaces=("ycbcr", "rgb")), morph.precompute(b, color_spaces=("ycbcr", "rgb")))
    fa, fb = figures(a), figures(b)
    sharp = resample.DEFAULT_FILTER
    disp = np.abs(target - ident).max() * size
    print(f"== {name_a} -> {name_b} at {size}² (grid N={target.shape[0]}, max displacement {disp:.1f} texels"
          f"{f', solved in {solve_s:.0f} s' if solve_s else ', cached'})")
    cols = ("identity grid (full)", "default grid bilinear", f"default grid {sharp}", "ref: lanczos3, no clamp",
            "linear", f"{sharp} / identity", "bilinear / identity", "ref / identity")
    print(f"{'α':>5} | " + " | ".join(f"{c:^22}" for c in cols))
    print(f"{'':>5} | " + " | ".join([f"{'std':>6} {'g_alb':>7} {'g_h':>7}"] * len(cols)))
    variants = [("ident", ident, {"filter": "bilinear"}), ("bil", target, {"filter": "bilinear"}),
                ("sharp", target, {}), ("ref", target, {"filter": "lanczos3", "dering": False}),
                ("lin", target, {"mode": "linear"})]
    if ideal:  # the band-limited fetch, unclamped and clamped to bicubic_sharp's 4×4 footprint; the default
        # filter with that plain clamp (the previous default); the ridge clamp re-done in NumPy at --ridge K
        variants += [("plain", target, {"filter": "bicubic_sharp", "fetch": RidgeFetch(0.0)}),
                     ("ideal", target, {"filter": "bicubic_sharp", "fetch": IdealFetch(clamp=False)}),
                     ("ideal_c", target, {"filter": "bicubic_sharp", "fetch": IdealFetch(clamp=True)}),
                     ("ridge", target, {"filter": "bicubic_sharp", "fetch": RidgeFetch(ridge_k)})]
    keeps: dict = {}  # variant -> α -> its figures over the identity grid's
    heights: dict = {}  # (variant, α) -> the frame's height, for the pictures
    for al in ALPHAS:
        interp = (1 - al) * fa + al * fb
        rows = {}
        for key, tgt, kw in variants:
            m = frame(a, b, tgt, al, pre, **kw)
            rows[key] = figures(m)[:3] / interp[:3]
            if png_dir is not None and al in (0.25, 0.5, 0.75) and key in ("sharp", "bil", "lin"):
                rows.setdefault("_png", {})[key] = m.albedo
            if png_dir is not None and ideal and key in ("ident", "ideal", "ideal_c", "sharp", "plain"):
                heights[key, al] = np.asarray(m.height, np.float32)
        for key, _, _ in variants[1:]:
            if al not in FOLDED:  # the fixed-point inverse over a fold duplicates texels: no sharpness figure
                keeps.setdefault(key, {})[al] = rows[key] / rows["ident"]
        cells = [rows[k] for k in ("ident", "bil", "sharp", "ref", "lin")] + [rows[k] / rows["ident"]
                                                                             for k in ("sharp", "bil", "ref")]
        mark = "*" if al in FOLDED else " "
        print(f"{al:5.2f}{mark}| " + " | ".join(f"{c[0]:6.3f} {c[1]:7.3f} {c[2]:7.3f}" for c in cells))
        if png_dir is not None and "_png" in rows:
            save_crops(png_dir, f"{name_a}-{name_b}_a{int(al * 100):02d}", rows["_png"])
    if FOLDED:
        print("  * the displaced grid id + α(f − id) folds at this α although f does not: fixed-point inverse used "
              "(the raster inverse refuses folds); left out of the worst figures")
        FOLDED.clear()
    labels = {"bil": "bilinear", "sharp": f"{sharp} (default)", "plain": f"{sharp}, no ridge allowance",
              "ref": "lanczos3, no clamp", "lin": "linear mode",
              "ideal": "ideal (band-limited)", "ideal_c": "ideal, footprint clamp",
              "ridge": f"ridge clamp {ridge_k:g} (NumPy)"}
    shown = [k for k in labels if k in keeps and k != "lin"]
    print("each default-grid figure over the identity grid's (std, g_alb, g_h), per α; then the worst (at α) "
          "and the largest (over 1: contrast added)")
    print(f"  {'fetch':<24}" + "".join(f"{f'α = {al}':>22}" for al in keeps["sharp"]) + f"{'worst (α)':>45}"
          + f"{'largest':>22}")
    for key in shown:
        arr = np.array([keeps[key][al] for al in keeps[key]])
        als = list(keeps[key])
        print(f"  {labels[key]:<24}" + "".join(f"{r[0]:8.3f}{r[1]:7.3f}{r[2]:7.3f}" for r in arr)
              + "".join(f"{arr[:, i].min():8.3f} ({als[int(arr[:, i].argmin())]:.2f})" for i in range(3))
              + f"{arr[:, 0].max():8.3f}{arr[:, 1].max():7.3f}{arr[:, 2].max():7.3f}")
    worst = min(float(v.min()) for v in keeps["sharp"].values())
    worst_ref = min(float(v.min()) for v in keeps["ref"].values())
    print(f"worst reference/identity figure (what the warp's own stretching leaves; no filter does better "
          f"than this one by much): {worst_ref:.3f}")
    if ideal:
        worst_ideal = min(float(v.min()) for v in keeps["ideal"].values())
        errs = [ideal_check(p.banks["full_ycbcr"].reshape(-1, 9), (size, size)) for p in pre]
        rel = np.max([e[0] for e in errs], axis=0)  # the banks' channels: roughness, metallic, height,
        ab = np.max([e[1] for e in errs], axis=0)  # the three detail channels, the three gaussianised albedo ones
        print(f"worst ideal (band-limited) figure: {worst_ideal:.3f}; the ideal fetch against the direct DFT at "
              f"300 random points of both banks, max error over the channel's std: height {rel[2]:.1e}, albedo "
              f"{rel[6:9].max():.1e}, worst channel ({int(rel.argmax())}) {rel.max():.1e}; absolute ≤ {ab.max():.1e}")
        if png_dir is not None:
            al = min(keeps["sharp"], key=lambda x: keeps["sharp"][x][2])
            save_heights(png_dir, f"{name_a}-{name_b}_height_a{int(al * 100):02d}",
                         [heights[k, al] for k in ("ident", "ideal", "ideal_c", "plain", "sharp")])
        _IDEAL.clear()
    status = "ok" if worst >= TARGET_KEEP else "BELOW TARGET"
    print(f"worst {sharp}/identity figure over α: {worst:.3f} (target ≥ {TARGET_KEEP}) {status}")
    if worst < TARGET_KEEP:
        failures.append(f"{name_a}->{name_b}: sharp/identity {worst:.3f}")
    # endpoints with the default grid and the default filter: α = 0 fetches A at texel centres
    # (p₁ = q), α = 1 fetches B at f(f⁻¹(q)) = q. Compared with the identity-grid frame (the
    # fetch's own error) and with the input (that adds the histogram tables' round trip, which
    # misses a few isolated texels in the tails of a histogram, the same on the identity grid)
    ends = []
    for al, m_in in ((0.0, a), (1.0, b)):
        sharp_m = frame(a, b, target, al, pre).albedo
        ident_m = frame(a, b, ident, al, pre, filter="bilinear").albedo
        d_in = np.abs(sharp_m - m_in.albedo).max(-1)
        ends.append((np.abs(sharp_m - ident_m).max() * 255, d_in.max() * 255, 100 * np.mean(d_in > 1 / 255)))
    worst_end = max(e[0] for e in ends)
    print(f"endpoints (default grid, {sharp}) vs the identity-grid frame: α=0 {ends[0][0]:.3f}/255, "
          f"α=1 {ends[1][0]:.3f}/255 (target ≤ 1) {'ok' if worst_end <= 1.0 else 'ABOVE TARGET'}; vs the inputs: "
          f"max {ends[0][1]:.1f}/255 and {ends[1][1]:.1f}/255, {ends[0][2]:.3f}% and {ends[1][2]:.3f}% of texels "
          f"> 1/255 (histogram tables, as on the identity grid)")
    if worst_end > 1.0:
        failures.append(f"{name_a}->{name_b}: endpoints {worst_end:.2f}/255 off the identity-grid frame")
    colour_rows(a, b, target, pre, failures, f"{name_a}->{name_b}")
    print()


def colour_rows(a, b, target, pre, failures, label):
    from matmorpher.matmorpher_addon.morph import frame as morph

    fa, fb = figures(a), figures(b)
    for cs in ("ycbcr", "rgb"):
        cells = []
        for al in (0.25, 0.5, 0.75):
            m = frame(a, b, target, al, pre, color_space=cs)
            out = chroma_outside(m, a, b)
            keep = figures(m) / ((1 - al) * fa + al * fb)
            cells.append(f"α={al}: {100 * out[0]:6.3f}% ({100 * out[1]:6.3f}% > 0.02), luma std {keep[0]:.3f}, "
                         f"chroma std {keep[3]:.3f}")
            if cs == morph.MorphSettings.color_space and out[0] > TARGET_FALSE:
                failures.append(f"{label}: default colour space {cs} {100 * out[0]:.3f}% outside the hull")
        tag = " (default)" if cs == morph.MorphSettings.color_space else ""
        print(f"colour {cs}{tag}: outside the chroma hull (margin 0.01) | " + " | ".join(cells))


def save_crops(png_dir: Path, stem: str, albedos: dict):
    from matmorpher.matmorpher_addon.io.saving import save_map

    png_dir.mkdir(parents=True, exist_ok=True)
    crops = [albedos[k][:256, :256] for k in ("sharp", "bil", "lin")]
    sheet = np.concatenate([np.concatenate([c, np.ones((256, 4, 3), np.float32)], 1) for c in crops], 1)[:, :-4]
    save_map(png_dir / f"{stem}.png", np.clip(sheet, 0, 1), "png8", map_name="albedo")


def save_heights(png_dir: Path, stem: str, maps: list):
    """256² crops of height maps side by side (stretched to the first one's 0.5–99.5% range), and a 4×
    enlargement (nearest texel) of their top-left 64² corner, where single texels can be seen."""
    from matmorpher.matmorpher_addon.io.saving import save_map

    png_dir.mkdir(parents=True, exist_ok=True)
    lo, hi = np.percentile(maps[0][:256, :256], [0.5, 99.5])
    for suffix, crops in (("", [m[:256, :256] for m in maps]),
                          ("_zoom", [np.kron(m[:64, :64], np.ones((4, 4), np.float32)) for m in maps])):
        sheet = np.concatenate([np.concatenate([(c - lo) / (hi - lo), np.ones((256, 4), np.float32)], 1)
                                for c in crops], 1)[:, :-4]
        save_map(png_dir / f"{stem}{suffix}.png", np.clip(sheet, 0, 1), "png8", map_name="height")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--size", type=int, default=1024)
    ap.add_argument("--pairs", default="all", help="'all' or comma-separated indices into the three pairs")
    ap.add_argument("--filters", action="store_true", help="print the filter comparison first")
    ap.add_argument("--ideal", action="store_true",
                    help="add the band-limited (ideal) fetch, unclamped and clamped, as a reference: the "
                         "translation-by-random-phases table and two more rows per pair (≈ 4× the time)")
    ap.add_argument("--ridge", type=float, default=0.25, metavar="K",
                    help="with --ideal or --filters: the ridge-clamp experiment's k (RidgeFetch; default 0.25)")
    ap.add_argument("--no-road", action="store_true", help="skip the road markings → wood colour pair")
    ap.add_argument("--png", type=Path, help="write 256² albedo crops (sharp | bilinear | linear) here")
    ap.add_argument("--cache", type=Path, default=Path(tempfile.gettempdir()) / "matmorpher_bench_grids")
    args = ap.parse_args(argv)
    if args.filters:
        filter_table(args.ridge if args.ideal else None)
    failures: list[str] = []
    pairs = PAIRS if args.pairs == "all" else [PAIRS[int(i)] for i in args.pairs.split(",")]
    if not SHARED.is_dir():
        print(f"shared materials not found at {SHARED}; nothing to measure", file=sys.stderr)
        return 1
    if args.ideal:
        phase_table(list(dict.fromkeys(n for pair in pairs for n in pair)), args.size, args.ridge)
    for pa, pb in pairs:
        run_pair(pa, pb, args.size, args.cache, args.png, failures, ideal=args.ideal, ridge_k=args.ridge)
    if not args.no_road:
        from matmorpher.matmorpher_addon.morph import frame as morph

        a, b = load("road_markings", args.size), load("wood_floor_040", args.size)
        target, _ = default_grid(a, b, "road_markings-wood_floor_040", args.cache)
        pre = (morph.precompute(a, color_spaces=("ycbcr", "rgb")), morph.precompute(b, color_spaces=("ycbcr", "rgb")))
        print(f"== road_markings (procedural) -> wood_floor_040 at {args.size}², default grid")
        colour_rows(a, b, target, pre, failures, "road_markings->wood_floor_040")
        if args.png is not None:
            for cs in ("ycbcr", "rgb"):
                m = frame(a, b, target, 0.5, pre, color_space=cs)
                save_crops(args.png, f"road_{cs}_a50", {"sharp": m.albedo, "bil": a.albedo, "lin": b.albedo})
    print("all targets met" if not failures else "targets missed: " + "; ".join(failures))
    return 0 if not failures else 2


if __name__ == "__main__":
    sys.exit(main())
