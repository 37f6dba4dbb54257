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
  but softer (0.90 of the std at a ½-texel shift).
- ``bicubic`` — Keys with a = −0.75 (the "bicubic" of most image editors), 4×4 taps:
  0.96 of the std and 0.95 of the gradient at a ½-texel shift; **the default of the bakes**.
- ``lanczos3`` — the windowed sinc sinc(x)·sinc(x/3), |x| < 3, 6×6 taps normalised per
  axis: the sharpest (0.97 / 0.98), at 2.2× the cost of ``bicubic``, which the 2K bake
  budget does not leave room for.

Sharp filters ring at hard edges (overshoot beyond the step: Catmull-Rom 12%, bicubic
18%, Lanczos-3 21%). ``dering`` (on in the bakes) clamps each channel to the range of
the 2×2 texels around the sample — the bilinear footprint: no halo beside an edge, no
value outside the input's range, at the price of some sharpness on fine texture (bicubic
0.95 → 0.94 of the gradient at a ½-texel shift) and on 8-bit heights, whose equal
neighbours hold the value as bilinear does. Normals are renormalised by the programs
after the fetch (``shaders.morph_programs.fetch``). Figures: ``tests/benchmarks/
bench_sharpness.py --filters``.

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

import numpy as np

from . import jit

log = logging.getLogger(__name__)

__all__ = ["FILTERS", "SHARP_FILTERS", "DEFAULT_FILTER", "taps", "weights", "sample"]

F32 = np.float32
FILTERS = ("bilinear", "catmull_rom", "bicubic", "lanczos3")
SHARP_FILTERS = ("catmull_rom", "bicubic", "lanczos3")
DEFAULT_FILTER = "bicubic"
_TAPS = {"bilinear": 2, "catmull_rom": 4, "bicubic": 4, "lanczos3": 6}
#: the parameter a of Keys' cubic convolution kernel per 4-tap filter
KEYS_A = {"catmull_rom": -0.5, "bicubic": -0.75}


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


def _sample_numpy(data: np.ndarray, shape, u, v, wrap: bool, name: str, dering: bool) -> np.ndarray:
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
    if dering:
        corners = [data[index(y0 + a, H) * W + index(x0 + b, W)] for a in (0, 1) for b in (0, 1)]
        np.clip(acc, np.minimum.reduce(corners), np.maximum.reduce(corners), out=acc)
    return np.ascontiguousarray(acc.T, F32)


# ------------------------------------------------------------------ compiled kernels
# Literal loop bounds everywhere (taps per axis, and CHANNELS = 9: the packed banks of
# morph.MaterialPrecomputation): LLVM then keeps the nine sums and ranges in registers and
# vectorises over the channels — ~3× faster than with the channel count as an argument.
CHANNELS = 9


@jit.kernel
def _sample9(data, H, W, u, v, wrap, lanczos, a, dering, out):  # pragma: no cover - compiled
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
            # clamp to the range of the 2×2 texels around the sample (taps centre, centre + 1
            # of each axis); the range of all taps would cost 2× the whole fetch
            b00 = (rows[centre] + cols[centre]) * 9
            b01 = (rows[centre] + cols[centre + 1]) * 9
            b10 = (rows[centre + 1] + cols[centre]) * 9
            b11 = (rows[centre + 1] + cols[centre + 1]) * 9
            for c in range(9):
                p, q, d, e = data[b00 + c], data[b01 + c], data[b10 + c], data[b11 + c]
                out[c, s] = min(max(out[c, s], min(min(p, q), min(d, e))), max(max(p, q), max(d, e)))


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


def _compiled(data: np.ndarray, shape, u, v, wrap: bool, name: str, dering: bool) -> np.ndarray:
    H, W = shape
    C = data.shape[1]
    if C != CHANNELS:  # the kernels read nine channels: pad (small images, tests) or split
        if C > CHANNELS:
            return np.concatenate([_compiled(data[:, i:i + CHANNELS], shape, u, v, wrap, name, dering)
                                   for i in range(0, C, CHANNELS)])
        padded = np.zeros((data.shape[0], CHANNELS), F32)
        padded[:, :C] = data
        return _compiled(padded, shape, u, v, wrap, name, dering)[:C]
    flat = np.ascontiguousarray(data, F32).reshape(-1)
    out = np.empty((CHANNELS, u.size), F32)
    jit.call(_sample9, flat, H, W, u, v, wrap, name == "lanczos3", KEYS_A.get(name, 0.0), dering, out)
    return out


def sample(data: np.ndarray, shape: tuple[int, int], u: np.ndarray, v: np.ndarray, *, wrap: bool = True,
           filter: str = DEFAULT_FILTER, dering: bool = True) -> np.ndarray:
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
        Clamp each sample to the range of its 2×2 nearest texels (no overshoot at edges).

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
    if jit.available() and filter in SHARP_FILTERS:
        try:
            return _compiled(data, (H, W), u, v, bool(wrap), filter, bool(dering))
        except jit.KernelFailure as exc:
            jit.fall_back(log, "resample", exc)
    return _sample_numpy(data, (H, W), u, v, bool(wrap), filter, bool(dering))
