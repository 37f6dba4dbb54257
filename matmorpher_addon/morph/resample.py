# SPDX-License-Identifier: GPL-3.0-or-later
"""The fetch of a material's maps between texels: reconstruction filters and their dering clamp. Uses no bpy.

Every morph frame samples A at p₁ = f_S⁻¹(q) and B at p₂ = f(p₁) (Gauthier et al. 2021, §5.3),
almost never at texel centres. :func:`sample` reads an image there with one of :data:`FILTERS`
(all interpolating: a texel centre returns its texel), clamping the sharp filters' overshoot to
the range of the texels their taps read (:class:`FetchBounds`, computed once per image by
:func:`fetch_bounds`, widened on 2-texel ridges by :data:`RIDGE_OVERSHOOT`). The filters, the
clamp and the ridge allowance are defined in docs/design/formulas.md, "Fetching between
texels", and compared in docs/method.md, "The fetch filter"
(``tests/benchmarks/bench_sharpness.py --filters [--ideal]`` prints their figures).

Positions are Blender UVs (:mod:`..coords`); ``wrap``: Repeat (tileable materials), else Extend.
The compiled twin (:mod:`.resample_jit`, docs/design/compiled.md) and the NumPy code, the
reference, compute the same sums (float32 against float64: within 5e-7).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from .. import jit
from . import resample_jit

log = logging.getLogger(__name__)

__all__ = ["FILTERS", "SHARP_FILTERS", "DEFAULT_FILTER", "KEYS_A", "RIDGE_OVERSHOOT", "CHANNELS", "FetchBounds",
           "fetch_bounds", "data_address", "taps", "weights", "sample"]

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
#: the channels of a packed bank (``precomputation.MaterialPrecomputation``), the only count the
#: kernels of :mod:`.resample_jit` read (other counts are padded or split into nine-channel parts)
CHANNELS = 9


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
                jit.call(resample_jit.bounds9, flat, H, W, k, bool(wrap), offset, inv, _CODE_GUARD, ridge, m, r0,
                         min(H, r0 + rows), out)

            map_bands(band, range(0, H, rows))
        except jit.KernelFailure as exc:
            jit.fall_back(log, "resample bounds", exc)
            codes = None
    if codes is None:
        codes = _bounds_numpy(data, (H, W), k, bool(wrap), offset, inv, ridge)
    return FetchBounds(codes, offset.astype(F32), scale, (H, W), k, bool(wrap), data_address(data), ridge)


def _channel_range(data: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-channel (min, max) of (n, C) rows, reduced as rows of 256 texels (NumPy reduces over the
    long axis of an (n, C) array one element at a time; over rows of 256·C values it vectorises)."""
    n, C = data.shape
    m = n - n % 256
    parts = [data[m:]] if m < n else []
    if m:
        rows = data[:m].reshape(-1, 256 * C)
        parts += [rows.min(axis=0).reshape(256, C), rows.max(axis=0).reshape(256, C)]
    both = np.concatenate(parts)
    return both.min(axis=0), both.max(axis=0)


def data_address(data: np.ndarray) -> int:
    """The address of ``data``'s first element: ``FetchBounds.source``, which tells a caller whether
    given bounds were computed from this very array."""
    return int(data.__array_interface__["data"][0])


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
    jit.call(resample_jit.sample9, flat, H, W, u, v, wrap, name == "lanczos3", KEYS_A.get(name, 0.0),
             bounds is not None, codes, offset, scale, out)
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
