# SPDX-License-Identifier: GPL-3.0-or-later
"""Reconstruction filters for fetching a material's maps between texels. Uses no bpy.

Every morph frame samples A at p₁ = f_S⁻¹(q) and B at p₂ = f(p₁), almost never at
texel centres. A bilinear fetch there is a low-pass filter: at a ½-texel offset it
keeps 0.80 of the albedo luma's standard deviation and 0.71 of its mean gradient
(paving_stones_130), so a morph sequence goes soft between its crisp endpoints.
The filters (``FILTERS``), all interpolating (the texel centres return the texels,
so the endpoints of a morph are unchanged):

- ``bilinear`` — 2×2 taps, the Blender Image Texture node's *Linear*, what the live
  node group does. (:mod:`.numpy_backend` runs it in its own sparse gather.)
- ``catmull_rom`` — Keys' cubic convolution with a = −½, 4×4 taps: exact on quadratics,
  but the softest of the sharp ones.
- ``bicubic`` — Keys with a = −0.75 (the "bicubic" of most image editors), 4×4 taps.
- ``bicubic_sharp`` — Keys with a = −1 (Rifman's original cubic convolution), 4×4 taps:
  **the default of the bakes**. Against the band-limited (Fourier) shift of six CC0 maps
  (albedo luma and height, three sub-texel shifts) its error is that of the best Keys
  kernel (rms 0.107 of the std; a = −0.75: 0.108, −0.9: 0.106, −½: 0.105 unclamped but
  softest) and it keeps the most of the gradient (0.978 on average, a = −0.75 0.948; the
  band-limited shift keeps 0.91–1.02 per map): not sharper than the signal on average.
- ``lanczos3`` — the windowed sinc sinc(x)·sinc(x/3), |x| < 3, 6×6 taps normalised per
  axis: the truest (rms 0.093) but softer than ``bicubic_sharp`` after the clamp, at 2.6× its
  cost, which the 2K bake budget does not leave room for.

Sharp filters ring at hard edges (overshoot beyond the step: 12–30%). ``dering`` (on in the
bakes) clamps each channel to the range of the texels the taps read — the 4×4 (6×6)
footprint, not only the 2×2 texels around the sample: a step edge's overshoot lies beyond
both its levels, so it is removed either way, but fine texture keeps more of its contrast
(paving → metal with the a = −0.75 kernel: worst mean gradient 0.932 against 0.924 with the
2×2 clamp). The range is precomputed once per image (:func:`fetch_bounds`, 2 bytes per
channel, kept with the material's packed bank by
``morph.MaterialPrecomputation.fetch_bounds``), so the kernel reads two codes per channel
instead of comparing 16 taps (which cost 1.5× the 2×2 clamp).

The range is widened on 2-texel ridges and valleys (``RIDGE_OVERSHOOT``): a line two texels
wide (facade_005's mortar grid in its height, wood grain near the Nyquist frequency, a metal
plate's seam) has its band-limited peak *between* its texels, 27% of its height above them, and
a plain clamp cuts it off — the line goes dim and wide at a ½-texel phase. Where the sample's
two core texels of both core rows (columns) lie above the two outer ones, the clamp lets the
filter overshoot by a quarter of that excess (Keys a = −1 gives 25%). A step edge is no ridge,
so its overshoot is still removed: no halos. Measured through the morph against an ideal
(band-limited) fetch, ``bench_sharpness.py --ideal``: the plain clamp lost 5–7% of the height
gradient on those maps, 80–95% of it beside 2-texel ridges. Normals are renormalised by the
programs after the fetch (``shaders.morph_programs.fetch``). Figures:
``tests/benchmarks/bench_sharpness.py --filters [--ideal]``.

Positions are Blender UVs (:mod:`.coords`): texel (r, c) of an H × W image has its
centre at u = (c + ½)/W, v = 1 − (r + ½)/H. ``wrap``: Repeat (tileable materials),
else Extend (the edge texel repeated).

The compiled kernel (:mod:`.jit`, one pass per sample over its taps, the nine channels
of a packed bank in registers) and the NumPy code compute the same sums (float32 vs
float64: within 5e-7); the NumPy code runs without Numba and is the reference the
tests compare against.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from .. import jit

log = logging.getLogger(__name__)

__all__ = ["FILTERS", "SHARP_FILTERS", "DEFAULT_FILTER", "RIDGE_OVERSHOOT", "FetchBounds", "fetch_bounds", "taps",
           "weights", "sample"]

F32 = np.float32
FILTERS = ("bilinear", "catmull_rom", "bicubic", "bicubic_sharp", "lanczos3")
SHARP_FILTERS = ("catmull_rom", "bicubic", "bicubic_sharp", "lanczos3")
DEFAULT_FILTER = "bicubic_sharp"
_TAPS = {"bilinear": 2, "catmull_rom": 4, "bicubic": 4, "bicubic_sharp": 4, "lanczos3": 6}
#: the parameter a of Keys' cubic convolution kernel per 4-tap filter
KEYS_A = {"catmull_rom": -0.5, "bicubic": -0.75, "bicubic_sharp": -1.0}
#: the dering clamp's allowance on 2-texel ridges and valleys, as a fraction of their height above
#: their sides (:func:`fetch_bounds`): the band-limited peak of a 2-texel line between its texels is
#: +27% of its height, Keys a = −1 gives +25%
RIDGE_OVERSHOOT = 0.25


def taps(name: str) -> int:
    """Taps per axis of filter ``name``.

    Parameters
    ----------
    name : str
        One of :data:`FILTERS`.

    Returns
    -------
    int
        2 (bilinear), 4 (Catmull-Rom, bicubic) or 6 (Lanczos-3).

    Raises
    ------
    KeyError
        An unknown filter.
    """
    return _TAPS[name]


def _check(name: str) -> None:
    if name not in _TAPS:
        raise ValueError(f"filter must be one of {', '.join(FILTERS)}, not {name!r}")


# ------------------------------------------------------------------ weights (NumPy reference)
def _keys(d: np.ndarray, a: float) -> np.ndarray:
    d = np.abs(d)
    inner = ((a + 2.0) * d - (a + 3.0)) * d * d + 1.0
    outer = a * (((d - 5.0) * d + 8.0) * d - 4.0)
    return np.where(d <= 1.0, inner, np.where(d < 2.0, outer, 0.0))


def weights(name: str, t: np.ndarray) -> np.ndarray:
    """Per-axis weights of the taps at x₀ − taps/2 + 1 … x₀ + taps/2 (float64).

    Parameters
    ----------
    name : str
        One of :data:`FILTERS`.
    t : ndarray
        The fractional offset, in [0, 1), of each sample from its texel x₀.

    Returns
    -------
    (taps, ...) float64 ndarray
        The weights of each sample's taps; they sum to 1.
    """
    _check(name)
    t = np.asarray(t, np.float64)
    if name == "bilinear":
        return np.stack([1.0 - t, t])
    if name in KEYS_A:
        return np.stack([_keys(t + 1.0 - j, KEYS_A[name]) for j in range(4)])
    d = np.stack([t + 2.0 - j for j in range(6)])  # distance of the sample from each tap
    w = np.sinc(d) * np.sinc(d / 3.0)
    return w / w.sum(axis=0)


def _sample_numpy(data: np.ndarray, shape, u, v, wrap: bool, name: str, bounds: "FetchBounds | None") -> np.ndarray:
    H, W = shape
    C = data.shape[1]
    x = np.asarray(u, np.float64).ravel() * W - 0.5
    y = (1.0 - np.asarray(v, np.float64).ravel()) * H - 0.5
    x0f, y0f = np.floor(x), np.floor(y)
    wx, wy = weights(name, x - x0f), weights(name, y - y0f)
    x0, y0 = x0f.astype(np.int64), y0f.astype(np.int64)
    k = taps(name)
    off = 1 - k // 2

    def index(i, n):
        return i % n if wrap else np.clip(i, 0, n - 1)

    acc = np.zeros((x.size, C), np.float64)
    for j in range(k):
        row = index(y0 + off + j, H) * W
        for i in range(k):
            acc += (wy[j] * wx[i])[:, None] * data[row + index(x0 + off + i, W)]
    if bounds is not None:  # the range of the taps, looked up at the floor texel (see FetchBounds)
        lo, hi = bounds.decode()
        t = index(y0, H) * W + index(x0, W)
        np.clip(acc, lo[t], hi[t], out=acc)
    return np.ascontiguousarray(acc.T, F32)


# ------------------------------------------------------------------ the dering bounds
@dataclass(frozen=True)
class FetchBounds:
    """Per texel t and channel c, the range of the texels a filter's taps read for a sample whose
    floor texel (x₀, y₀) is t: the dering clamp of :func:`sample`. Computed once per image and
    filter (:func:`fetch_bounds`; the bakes keep it with the material's packed bank), so the
    kernel reads 2 bytes per channel instead of finding the min and max of 16 or 36 taps.

    Stored as uint8 codes rounded outwards on a per-channel scale (``lo ≥ offset + code·scale``
    … ``hi ≤``): 18 bytes per texel of a nine-channel bank (half the bank), the range widened by
    at most one code step: 1/255 of the channel's range, or 1/169 with the ridge allowance (whose
    codes reach a quarter of the range beyond the channel's min and max, which keep codes of their
    own). With Extend borders a sample within half a texel of the image's edge (floor texel −1)
    reads the bounds of texel 0: one row or column more than its taps.
    """

    codes: np.ndarray
    """(H·W, 2C) uint8: the C lower codes, then the C upper codes of each texel"""
    offset: np.ndarray
    """(C,) float32: the value of code 0 per channel (the channel's minimum)"""
    scale: np.ndarray
    """(C,) float32: value per code step per channel"""
    shape: tuple[int, int]
    taps: int
    wrap: bool
    source: int = 0
    """address of the data it was computed from (the backend's check that a given bank matches)"""
    ridge: float = 0.0
    """the overshoot allowed on 2-texel ridges and valleys (:func:`fetch_bounds`)"""

    @property
    def channels(self) -> int:
        return self.offset.shape[0]

    def fits(self, shape, channels: int, filter: str, wrap: bool) -> bool:
        return (tuple(shape) == self.shape and channels == self.channels and taps(filter) == self.taps
                and bool(wrap) == self.wrap)

    def decode(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi), each (H·W, C) float32."""
        C = self.channels
        lo = self.offset + self.scale * self.codes[:, :C].astype(F32)
        hi = self.offset + self.scale * self.codes[:, C:].astype(F32)
        return lo.astype(F32), hi.astype(F32)

    def select(self, start: int, stop: int) -> "FetchBounds":
        """The bounds of channels start … stop − 1 (padded with constant-0 channels past the end)."""
        C = self.channels
        idx = np.arange(start, stop)
        ok = idx < C
        n = stop - start
        codes = np.zeros((self.codes.shape[0], 2 * n), np.uint8)
        codes[:, :n][:, ok] = self.codes[:, idx[ok]]
        codes[:, n:][:, ok] = self.codes[:, C + idx[ok]]
        offset = np.zeros(n, F32)
        scale = np.zeros(n, F32)
        offset[ok], scale[ok] = self.offset[idx[ok]], self.scale[idx[ok]]
        return FetchBounds(codes, offset, scale, self.shape, self.taps, self.wrap, self.source, self.ridge)


#: a code rounded outwards by this much more than float32 decoding can err (~1e-5 of a step)
_CODE_GUARD = 1e-3


def _quantise(lo: np.ndarray, hi: np.ndarray, offset, inv, margin: int = 0):
    # codes margin and 255 − margin are the channel's min and max (margin > 0 leaves room for the
    # ridge allowance beyond them): a bound at the channel's extreme gets that code, not one more
    # step outwards, so the clamp keeps the values in the channel's range where no ridge widens it
    x = (lo.astype(np.float64) - offset) * inv
    y = (hi.astype(np.float64) - offset) * inv
    qlo = np.floor(x - _CODE_GUARD)
    qhi = np.ceil(y + _CODE_GUARD)
    qlo = np.where(x > margin - 0.5, np.maximum(qlo, margin), qlo)
    qhi = np.where(y < 255 - margin + 0.5, np.minimum(qhi, 255 - margin), qhi)
    return np.clip(qlo, 0, 255).astype(np.uint8), np.clip(qhi, 0, 255).astype(np.uint8)


def _code_margin(ridge: float) -> int:
    """Codes kept below the channel's min and above its max for the ridge allowance (≤ ridge × its range)."""
    return int(math.ceil(255.0 * ridge / (1.0 + 2.0 * ridge) - 1e-9)) if ridge > 0 else 0


def _along(img: np.ndarray, d: int, axis: int, wrap: bool) -> np.ndarray:
    """img[t + d] along ``axis`` at each t (wrapped, or clamped at the borders)."""
    n = img.shape[axis]
    idx = np.arange(n) + d
    return np.take(img, idx % n if wrap else np.clip(idx, 0, n - 1), axis=axis)


def _ridge_excess(img: np.ndarray, wrap: bool) -> tuple[np.ndarray, np.ndarray]:
    """Per floor texel (x₀, y₀) and channel, how far a 2-texel ridge (valley) through the sample's
    core rises above (sinks below) its sides: along x, min over the core rows y₀, y₀ + 1 of
    min(v[x₀], v[x₀+1]) − max(v[x₀−1], v[x₀+2]); the same along y; the larger of the two, ≥ 0."""
    up = np.zeros_like(img)
    dn = np.zeros_like(img)
    for axis, other in ((1, 0), (0, 1)):
        before, near, far = (_along(img, d, axis, wrap) for d in (-1, 1, 2))
        ridge = np.minimum(img, near) - np.maximum(before, far)
        valley = np.minimum(before, far) - np.maximum(img, near)
        up = np.maximum(up, np.minimum(ridge, _along(ridge, 1, other, wrap)))
        dn = np.maximum(dn, np.minimum(valley, _along(valley, 1, other, wrap)))
    return up, dn


def _bounds_numpy(data: np.ndarray, shape, k: int, wrap: bool, offset, inv, ridge: float = 0.0) -> np.ndarray:
    H, W = shape
    C = data.shape[1]
    img = data.reshape(H, W, C)
    r = np.arange(H)
    c = np.arange(W)
    lo = hi = None
    for j in range(k):  # the window of the taps: rows t − (k/2 − 1) … t + k/2, the same for columns
        rows = (r + j - (k // 2 - 1))
        rows = rows % H if wrap else np.clip(rows, 0, H - 1)
        for i in range(k):
            cols = (c + i - (k // 2 - 1))
            cols = cols % W if wrap else np.clip(cols, 0, W - 1)
            tap = img[rows][:, cols]
            lo = tap.copy() if lo is None else np.minimum(lo, tap)
            hi = tap.copy() if hi is None else np.maximum(hi, tap)
    if ridge > 0:
        up, dn = _ridge_excess(img, wrap)
        # in float64, as the compiled kernel does: the codes then agree exactly
        lo = lo.astype(np.float64) - ridge * dn.astype(np.float64)
        hi = hi.astype(np.float64) + ridge * up.astype(np.float64)
    qlo, qhi = _quantise(lo.reshape(-1, C), hi.reshape(-1, C), offset, inv, _code_margin(ridge))
    return np.concatenate([qlo, qhi], axis=1)


def fetch_bounds(data: np.ndarray, shape: tuple[int, int], *, filter: str = DEFAULT_FILTER,
                 wrap: bool = True, ridge: float | None = None) -> FetchBounds:
    """The dering bounds of the image ``data`` ((H·W, C) rows) for ``filter``'s taps (see :class:`FetchBounds`).

    Parameters
    ----------
    data : (H·W, C) ndarray
        The image's texels, row 0 at the top.
    shape : (int, int)
        (H, W).
    filter : str
        One of :data:`SHARP_FILTERS` (its footprint sets the range each sample is clamped to).
    wrap : bool
        Tileable image (the footprint wraps around); else it is clamped at the borders.
    ridge : float, optional
        The overshoot allowed on 2-texel ridges and valleys, as a fraction of their height above
        their sides (:data:`RIDGE_OVERSHOOT` when not given; 0: the plain footprint range).

    Returns
    -------
    FetchBounds
    """
    _check(filter)
    ridge = RIDGE_OVERSHOOT if ridge is None else float(ridge)
    if not 0.0 <= ridge <= 1.0:
        raise ValueError(f"ridge must be in [0, 1], not {ridge}")
    H, W = (int(shape[0]), int(shape[1]))
    data = np.asarray(data, F32)
    if data.ndim != 2 or data.shape[0] != H * W:
        raise ValueError(f"data must be (H·W, C) = ({H * W}, C), not {data.shape}")
    C = data.shape[1]
    k = taps(filter)
    lo, hi = _channel_range(data)
    # a ridge's excess is at most the channel's range: codes 0 … 255 span it widened by ≥ ridge × the
    # range on each side, with the channel's min and max at codes m and 255 − m
    m = _code_margin(ridge)
    step = (hi.astype(np.float64) - lo) / (255 - 2 * m)
    offset = lo - m * step
    inv = np.where(step > 0, 1.0 / np.where(step > 0, step, 1.0), 0.0)
    scale = step.astype(F32)
    codes = None
    if jit.available() and C == CHANNELS:
        try:
            from ..parallel import map_bands

            codes = np.empty((H * W, 2 * C), np.uint8)
            flat, out = np.ascontiguousarray(data).reshape(-1), codes.reshape(-1)
            rows = max(16, -(-H // 8))

            def band(r0: int) -> None:
                jit.call(_bounds9, flat, H, W, k, bool(wrap), offset, inv, _CODE_GUARD, ridge, m, r0,
                         min(H, r0 + rows), out)

            map_bands(band, range(0, H, rows))
        except jit.KernelFailure as exc:
            jit.fall_back(log, "resample bounds", exc)
            codes = None
    if codes is None:
        codes = _bounds_numpy(data, (H, W), k, bool(wrap), offset, inv, ridge)
    return FetchBounds(codes, offset.astype(F32), scale, (H, W), k, bool(wrap), _address(data), ridge)


def _channel_range(data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel (min, max) of (n, C) rows. NumPy reduces over the long axis of an (n, C) array
    one element at a time (0.34 s at 2K × 9); as rows of 256 texels it vectorises (~10× faster)."""
    n, C = data.shape
    m = n - n % 256
    parts = [data[m:]] if m < n else []
    if m:
        rows = data[:m].reshape(-1, 256 * C)
        parts += [rows.min(axis=0).reshape(256, C), rows.max(axis=0).reshape(256, C)]
    both = np.concatenate(parts)
    return both.min(axis=0), both.max(axis=0)


def _address(data: np.ndarray) -> int:
    return int(data.__array_interface__["data"][0])


# ------------------------------------------------------------------ compiled kernels
# Literal loop bounds everywhere (taps per axis, and CHANNELS = 9: the packed banks of
# morph.MaterialPrecomputation): LLVM then keeps the nine sums and ranges in registers and
# vectorises over the channels — ~3× faster than with the channel count as an argument.
CHANNELS = 9


@jit.kernel
def _sample9(data, H, W, u, v, wrap, lanczos, a, dering, codes, offset, scale, out):  # pragma: no cover - compiled
    # one function with the taps' loop and the nine channels written out: LLVM keeps the nine
    # sums in registers (an accumulator array, or the taps in a called kernel, went through
    # memory: 1.5× slower)
    n = u.shape[0]
    k = 6 if lanczos else 4
    wx = np.empty(6, np.float32)
    wy = np.empty(6, np.float32)
    cols = np.empty(6, np.int64)
    rows = np.empty(6, np.int64)
    centre = k // 2 - 1
    for s in range(n):
        x = u[s] * W - 0.5
        y = (1.0 - v[s]) * H - 0.5
        x0 = math.floor(x)
        y0 = math.floor(y)
        if lanczos:
            _lanczos3_weights(x - x0, wx)
            _lanczos3_weights(y - y0, wy)
        else:
            _keys_weights(x - x0, a, wx)
            _keys_weights(y - y0, a, wy)
        _indices(int(x0) - centre, int(y0) - centre, W, H, wrap, cols, rows, k)
        a0 = a1 = a2 = a3 = a4 = a5 = a6 = a7 = a8 = np.float32(0.0)
        for j in range(k):
            for i in range(k):
                wt = wy[j] * wx[i]
                b = (rows[j] + cols[i]) * 9
                a0 += wt * data[b]
                a1 += wt * data[b + 1]
                a2 += wt * data[b + 2]
                a3 += wt * data[b + 3]
                a4 += wt * data[b + 4]
                a5 += wt * data[b + 5]
                a6 += wt * data[b + 6]
                a7 += wt * data[b + 7]
                a8 += wt * data[b + 8]
        out[0, s] = a0
        out[1, s] = a1
        out[2, s] = a2
        out[3, s] = a3
        out[4, s] = a4
        out[5, s] = a5
        out[6, s] = a6
        out[7, s] = a7
        out[8, s] = a8
        if dering:
            # clamp to the range of the taps: FetchBounds at the floor texel (x₀, y₀) (rows[centre],
            # cols[centre]), 2 bytes per channel (finding the min and max of the taps here cost 1.5× the
            # 2×2 clamp of the first version)
            t = (rows[centre] + cols[centre]) * 18
            for c in range(9):
                lo = offset[c] + scale[c] * np.float32(codes[t + c])
                hi = offset[c] + scale[c] * np.float32(codes[t + 9 + c])
                out[c, s] = min(max(out[c, s], lo), hi)


@jit.kernel
def _bounds9(data, H, W, k, wrap, offset, inv, guard, ridge, margin, r0, r1, codes):  # pragma: no cover - compiled
    # separable: the min and max over the k columns of each input row (a ring of the k rows a
    # window needs, each row computed once), then over the k rows; then outward-rounded codes.
    # Scalar accumulators and one store per value (min/max into the ring arrays tap by tap was
    # 10× slower). Rows r0 … r1 − 1 of the output (bands on the engine's threads).
    off = k // 2 - 1
    hlo = np.empty((k, W * 9), np.float32)
    hhi = np.empty((k, W * 9), np.float32)
    held = np.full(k, -(2 ** 62), np.int64)  # the (unwrapped) input row each ring slot holds
    order = np.empty(k, np.int64)
    cols = np.empty((W, k), np.int64)  # the k columns of each window, wrapped or clamped, × 9
    for x in range(W):
        for i in range(k):
            xc = x - off + i
            cols[x, i] = (xc % W if wrap else min(max(xc, 0), W - 1)) * 9
    near = np.empty((W, 4), np.int64)  # columns x − 1 … x + 2 × 9 (the ridge test's, for any k)
    for x in range(W):
        for i in range(4):
            xc = x - 1 + i
            near[x, i] = (xc % W if wrap else min(max(xc, 0), W - 1)) * 9
    rb = np.empty(4, np.int64)  # rows r − 1 … r + 2 × W × 9
    for r in range(r0, r1):
        for j in range(k):
            ur = r - off + j
            slot = ur % k
            if held[slot] == ur:
                continue
            held[slot] = ur
            yr = ur % H if wrap else min(max(ur, 0), H - 1)
            base = yr * W * 9
            for x in range(W):
                for c in range(9):
                    q = data[base + cols[x, 0] + c]
                    lo = q
                    hi = q
                    for i in range(1, k):
                        q = data[base + cols[x, i] + c]
                        lo = min(lo, q)
                        hi = max(hi, q)
                    hlo[slot, x * 9 + c] = lo
                    hhi[slot, x * 9 + c] = hi
        for j in range(k):  # the ring's slots in window order (no modulo in the loops below)
            order[j] = (r - off + j) % k
        t0 = r * W * 18
        for j in range(4):
            yr = r - 1 + j
            rb[j] = (yr % H if wrap else min(max(yr, 0), H - 1)) * W * 9
        for x in range(W):
            for c in range(9):
                lo = hlo[order[0], x * 9 + c]
                hi = hhi[order[0], x * 9 + c]
                for j in range(1, k):
                    lo = min(lo, hlo[order[j], x * 9 + c])
                    hi = max(hi, hhi[order[j], x * 9 + c])
                if ridge > 0.0:  # the NumPy twin is _ridge_excess
                    up = 0.0
                    dn = 0.0
                    for axis in range(2):
                        rise = np.inf
                        sink = np.inf
                        for m in range(1, 3):  # the two core rows (axis 0) or columns (axis 1)
                            if axis == 0:
                                b = rb[m] + c
                                p0 = data[b + near[x, 0]]
                                p1 = data[b + near[x, 1]]
                                p2 = data[b + near[x, 2]]
                                p3 = data[b + near[x, 3]]
                            else:
                                b = near[x, m] + c
                                p0 = data[rb[0] + b]
                                p1 = data[rb[1] + b]
                                p2 = data[rb[2] + b]
                                p3 = data[rb[3] + b]
                            rise = min(rise, min(p1, p2) - max(p0, p3))
                            sink = min(sink, min(p0, p3) - max(p1, p2))
                        up = max(up, rise)
                        dn = max(dn, sink)
                    lo = lo - ridge * dn
                    hi = hi + ridge * up
                xl = (lo - offset[c]) * inv[c]
                xh = (hi - offset[c]) * inv[c]
                qlo = math.floor(xl - guard)
                qhi = math.ceil(xh + guard)
                if xl > margin - 0.5:  # at the channel's extreme: its code (see _quantise)
                    qlo = max(qlo, margin)
                if xh < 255 - margin + 0.5:
                    qhi = min(qhi, 255 - margin)
                codes[t0 + x * 18 + c] = min(max(qlo, 0.0), 255.0)
                codes[t0 + x * 18 + 9 + c] = min(max(qhi, 0.0), 255.0)


@jit.kernel
def _keys_weights(t, a, w):  # pragma: no cover - compiled (the NumPy twin is weights())
    # Keys' cubic convolution kernel at the distances 1 + t, t, 1 − t, 2 − t
    d = 1.0 + t
    w[0] = a * (((d - 5.0) * d + 8.0) * d - 4.0)
    w[1] = ((a + 2.0) * t - (a + 3.0)) * t * t + 1.0
    d = 1.0 - t
    w[2] = ((a + 2.0) * d - (a + 3.0)) * d * d + 1.0
    d = 2.0 - t
    w[3] = a * (((d - 5.0) * d + 8.0) * d - 4.0)


@jit.kernel
def _lanczos3_weights(t, w):  # pragma: no cover - compiled (the NumPy twin is weights())
    # sinc(d)·sinc(d/3) at d_j = t + 2 − j: with θ = π t / 3 the six angles π d_j / 3 are
    # θ + (2 − j) π/3, so one sin and one cos give all of them (sin π d_j = ±sin 3θ);
    # twelve sin calls per sample would cost about as much as the 36 taps
    if t < 1e-6:
        for j in range(6):
            w[j] = 0.0
        w[2] = 1.0
        return
    th = math.pi * t / 3.0
    sn, cs = math.sin(th), math.cos(th)
    s3 = sn * (3.0 - 4.0 * sn * sn)  # sin 3θ = sin π t
    total = 0.0
    for j in range(6):
        k = 2 - j
        ang = k * (math.pi / 3.0)
        sk = sn * math.cos(ang) + cs * math.sin(ang)  # sin(θ + kπ/3) = sin(π d_j / 3)
        sin_pd = s3 if (abs(k) % 2 == 0) else -s3  # sin(π t + kπ)
        d = t + k
        wj = 3.0 * sin_pd * sk / (math.pi * math.pi * d * d)
        w[j] = wj
        total += wj
    for j in range(6):
        w[j] /= total


@jit.kernel
def _indices(cx0, cy0, W, H, wrap, cols, rows, k):  # pragma: no cover - compiled
    # one integer modulo per axis, then steps with a compare: a modulo per tap (eight or
    # twelve 64-bit divisions per sample) cost as much as the filter's arithmetic
    if wrap:
        cx = cx0 % W
        cy = cy0 % H
        for j in range(k):
            cols[j] = cx
            rows[j] = cy * W
            cx += 1
            if cx == W:
                cx = 0
            cy += 1
            if cy == H:
                cy = 0
    else:
        for j in range(k):
            cols[j] = min(max(cx0 + j, 0), W - 1)
            rows[j] = min(max(cy0 + j, 0), H - 1) * W


def _compiled(data: np.ndarray, shape, u, v, wrap: bool, name: str, bounds: "FetchBounds | None") -> np.ndarray:
    H, W = shape
    C = data.shape[1]
    if C != CHANNELS:  # the kernels read nine channels: pad (small images, tests) or split
        parts = []
        for i in range(0, C, CHANNELS):
            part = np.zeros((data.shape[0], CHANNELS), F32)
            part[:, :min(C, i + CHANNELS) - i] = data[:, i:i + CHANNELS]
            sub = None if bounds is None else bounds.select(i, i + CHANNELS)
            parts.append(_compiled(part, shape, u, v, wrap, name, sub)[:min(C, i + CHANNELS) - i])
        return np.concatenate(parts)
    flat = np.ascontiguousarray(data, F32).reshape(-1)
    out = np.empty((CHANNELS, u.size), F32)
    if bounds is None:
        codes, offset, scale = np.zeros(1, np.uint8), np.zeros(CHANNELS, F32), np.zeros(CHANNELS, F32)
    else:
        codes, offset, scale = bounds.codes.reshape(-1), bounds.offset, bounds.scale
    jit.call(_sample9, flat, H, W, u, v, wrap, name == "lanczos3", KEYS_A.get(name, 0.0), bounds is not None,
             codes, offset, scale, out)
    return out


def sample(data: np.ndarray, shape: tuple[int, int], u: np.ndarray, v: np.ndarray, *, wrap: bool = True,
           filter: str = DEFAULT_FILTER, dering: bool = True, bounds: FetchBounds | None = None) -> np.ndarray:
    """Sample an image stored as (H·W, C) rows at the UVs (u, v), with a reconstruction filter.

    Parameters
    ----------
    data : (H·W, C) ndarray
        The image's texels, row 0 at the top.
    shape : (int, int)
        (H, W).
    u, v : ndarray
        UV positions (same shape, any); texel centres at ((c + 0.5)/W, 1 − (r + 0.5)/H).
    wrap : bool
        Tileable image (Repeat); else the border texels extend (Extend).
    filter : str
        One of :data:`FILTERS`.
    dering : bool
        Clamp each channel to the range of the texels the taps read (no overshoot at edges).
    bounds : FetchBounds, optional
        :func:`fetch_bounds` of this image, filter and wrap; computed here when not given — pass
        it when sampling one image many times.

    Returns
    -------
    (C, n) float32 ndarray
        Planar samples, n = ``u.size``.

    Raises
    ------
    ValueError
        An unknown filter or ``data`` of the wrong shape.
    """
    _check(filter)
    H, W = (int(shape[0]), int(shape[1]))
    data = np.asarray(data, F32)
    if data.ndim != 2 or data.shape[0] != H * W:
        raise ValueError(f"data must be (H·W, C) = ({H * W}, C), not {data.shape}")
    u = np.ascontiguousarray(u, F32).ravel()
    v = np.ascontiguousarray(v, F32).ravel()
    if not dering or filter == "bilinear":  # bilinear stays within the range of its 2×2 taps
        bounds = None
    elif bounds is None:
        bounds = fetch_bounds(data, (H, W), filter=filter, wrap=wrap)
    elif not bounds.fits((H, W), data.shape[1], filter, wrap):
        raise ValueError(f"bounds for {bounds.shape} × {bounds.channels} channels, {bounds.taps} taps, wrap "
                         f"{bounds.wrap} do not fit this image ({H}, {W}) × {data.shape[1]}, {filter}, wrap {wrap}")
    if jit.available() and filter in SHARP_FILTERS:
        try:
            return _compiled(data, (H, W), u, v, bool(wrap), filter, bounds)
        except jit.KernelFailure as exc:
            jit.fall_back(log, "resample", exc)
    return _sample_numpy(data, (H, W), u, v, bool(wrap), filter, bounds)
