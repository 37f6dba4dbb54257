# SPDX-License-Identifier: GPL-3.0-or-later
"""The contour extraction operator D(M, θ) of the MatMorpher paper (§4.1; SPEC §4.1). Uses no bpy.

Each selected channel θ of a material becomes one greyscale image on a 0–255 scale:

- ``albedo``: luma 0.2126 R + 0.7152 G + 0.0722 B of the sRGB-encoded values (as the
  file stores them), × 255;
- ``normal``: the z component, encoded as a normal map stores it, (z + 1)/2 × 255;
- ``height``: min–max normalised to 0–255;
- ``roughness``, ``metallic``: as is, × 255.

The image is downsampled (area averaging for integer factors, anti-aliased
resizing otherwise) to at most ``max_size`` pixels on its long side, the smooth
contour detector (:mod:`.smooth_contours`) runs on it, with wrap-around borders
for tileable textures, and the curves of all channels are pooled, resampled at an
even arc-length spacing (in detection-image pixels) and converted to UV through
:mod:`.coords`. ``points`` is the pooled set, evenly subsampled to ``max_points``
when a cap is given; ``curves_uv``/``curves_px`` keep every resampled point.

Quantisation. ``Q`` is given in 8-bit levels of the 0–255 scale, the detector's
own convention (Q = 2 for photographs). When stretching a channel to 0–255 makes
its real quantisation step coarser than one level (an 8-bit height map that uses
100 of its 256 levels has steps of 2.55 after min–max normalisation), ``Q`` is
multiplied by that step, so the staircases of the file's own quantisation are
never taken for contours; downsampling by f divides the step by f (averaging
f × f texels turns one staircase step into f finer ones). A finer real step
(16-bit, half or float maps) does not lower ``Q``: a contour must still stand
2/255 of the channel's range above its surroundings, which keeps compression
noise and the smooth ramps of 16-bit height maps from producing contours.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Callable, Iterable

import numpy as np

from .coords import pixel_xy_to_uv
from . import notices
from .errors import Cancelled, MatMorpherError
from .smooth_contours import detect_smooth_contours_ex

__all__ = ["CONTOUR_CHANNELS", "ContourResult", "material_contours", "channel_image",
           "downsample", "resample_polyline", "parse_channels", "image_contours"]

log = logging.getLogger(__name__)

CONTOUR_CHANNELS = ("albedo", "roughness", "metallic", "normal", "height")

_STEP_OF_DEPTH = {"uint8": 1.0 / 255.0, "uint16": 1.0 / 65535.0, "half": 1.0 / 2048.0}
_LUMA = np.array([0.2126, 0.7152, 0.0722], np.float64)


@dataclass
class ContourResult:
    """Contours of one material: D(M, θ)."""

    curves_uv: list[np.ndarray]
    """resampled polylines, (n, 2) UV (Blender's: origin bottom-left, v up)."""
    points: np.ndarray
    """(M, 2) float64 UV: all curve points pooled (after the optional cap)."""
    image_size: tuple[int, int]
    """(W, H) of the detection image (after downsampling)."""
    per_channel: dict[str, int] = field(default_factory=dict)
    """channel -> number of resampled points it contributed (before the cap)."""
    time_s: float = 0.0
    warnings: list[str] = field(default_factory=list)
    curves_px: list[np.ndarray] = field(default_factory=list)
    """the same polylines in IPOL pixel units of the detection image (x = column, y = row)."""
    channel_of_curve: list[str] = field(default_factory=list)
    q_used: dict[str, float] = field(default_factory=dict)
    """channel -> the Q the detector ran with (see the module docstring)."""
    raw_points: int = 0
    """points output by the detector, before resampling."""


def parse_channels(channels) -> tuple[str, ...]:
    """Channels as a tuple of valid names; accepts "height,albedo" or an iterable."""
    if isinstance(channels, str):
        names = [c.strip().lower() for c in channels.split(",") if c.strip()]
    else:
        names = [str(c).strip().lower() for c in channels]
    if not names:
        raise MatMorpherError(f"contour channels: none selected; choose one or more of {', '.join(CONTOUR_CHANNELS)}")
    bad = [n for n in names if n not in CONTOUR_CHANNELS]
    if bad:
        raise MatMorpherError(
            f"contour channels: unknown {', '.join(repr(b) for b in bad)}; valid values: {', '.join(CONTOUR_CHANNELS)}")
    return tuple(dict.fromkeys(names))


def _quant_step(m, name: str) -> float:
    info = getattr(m, "info", None)
    depth = getattr(info, "bit_depth", {}) or {}
    step = _STEP_OF_DEPTH.get(str(depth.get(name, "float")), 0.0)
    # A material already brought to a smaller working grid (load_pair(resolution=...)) was averaged
    # like the detector's own downsampling: its steps are finer than the file's by the same factor.
    source = (getattr(info, "source_resolution", {}) or {}).get(name)
    if source:
        step *= min(1.0, max(m.shape) / max(source))
    return step


def channel_image(m, name: str) -> tuple[np.ndarray, float]:
    """Greyscale (H, W) float32 image of one channel on the 0–255 scale, and its real quantisation step there.

    The step is in 0–255 units *before* the min–max stretch of the height (which
    :func:`material_contours` applies after downsampling). float32 keeps an 8K map
    at 256 MB; the detector works in float64 on the downsampled image.
    """
    step = _quant_step(m, name)
    if name == "albedo":
        g = np.asarray(m.albedo, np.float32) @ (_LUMA * 255.0).astype(np.float32)
    elif name == "normal":
        g = (np.asarray(m.normal[..., 2], np.float32) + np.float32(1.0)) * np.float32(127.5)  # one file level = 1
    else:
        g = np.asarray(getattr(m, name), np.float32) * np.float32(255.0)
    return g, step * 255.0


def downsample(img: np.ndarray, max_size: int, *, wrap: bool = True) -> np.ndarray:
    """Anti-aliased downsampling so the long side is ≤ max_size (area averaging for integer factors)."""
    h, w = img.shape
    long_side = max(h, w)
    if long_side <= max_size:
        return img
    f = long_side / max_size
    fi = int(round(f))
    if abs(f - fi) < 1e-9 and h % fi == 0 and w % fi == 0:
        return img.reshape(h // fi, fi, w // fi, fi).mean(axis=(1, 3), dtype=np.float64)
    from skimage.transform import resize

    shape = (max(1, int(round(h / f))), max(1, int(round(w / f))))
    return resize(np.asarray(img, np.float64), shape, order=1, mode="wrap" if wrap else "edge",
                  anti_aliasing=True, preserve_range=True)


def resample_polyline(xy: np.ndarray, spacing: float) -> np.ndarray:
    """Points at even arc-length spacing along a polyline, both ends kept (closed curves not repeated)."""
    xy = np.asarray(xy, np.float64)
    if xy.shape[0] < 2 or spacing <= 0:
        return xy.copy()
    closed = xy.shape[0] > 2 and np.array_equal(xy[0], xy[-1])
    seg = np.hypot(*np.diff(xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    total = s[-1]
    if total <= 0:
        return xy[:1].copy()
    n = max(1, int(math.floor(total / spacing + 1e-9)))
    t = np.linspace(0.0, n * spacing, n + 1)
    if not closed and total - t[-1] > 0.5 * spacing:
        t = np.append(t, total)
    if closed and total - t[-1] < 0.5 * spacing:
        t = t[:-1]
    return np.stack([np.interp(t, s, xy[:, 0]), np.interp(t, s, xy[:, 1])], axis=1)


def _grey_curves(g, step, label, warn_list, *, normalise, Q, tileable, spacing_px, progress=None):
    """Resampled detector curves (pixel units) of one 0–255 greyscale image, the Q used, raw point count."""
    lo, hi = float(g.min()), float(g.max())
    if not hi - lo > 1e-6 * max(1.0, abs(hi)):
        msg = f"{label} is constant: no contours"
        warn_list.append(msg)
        notices.warn(msg, stacklevel=3)
        return [], None, 0
    if normalise:
        stretch = 255.0 / (hi - lo)
        g = (g - lo) * stretch
        step *= stretch
    q_eff = Q * max(1.0, step)
    res = detect_smooth_contours_ex(g, Q=q_eff, wrap=tileable, progress=progress)
    out = []
    W, H = g.shape[1], g.shape[0]
    for c in res.curves:
        r = resample_polyline(c, spacing_px)
        if tileable:
            r[:, 0] = np.mod(r[:, 0] + 0.5, W) - 0.5
            r[:, 1] = np.mod(r[:, 1] + 0.5, H) - 0.5
        out.append(r)
    log.info("%s: %d curves, %d points (Q=%.3g, %.2fs)", label, len(out), res.stats.points, q_eff, res.stats.time_s)
    return out, q_eff, res.stats.points


def _finish(curves_px, channel_of, per_channel, q_used, raw, size, names, warn_list, max_points, t0):
    W, H = size
    curves_uv = [pixel_xy_to_uv(c, H, W) for c in curves_px]
    pts = np.concatenate(curves_uv, axis=0) if curves_uv else np.zeros((0, 2), np.float64)
    if max_points and pts.shape[0] > int(max_points):
        keep = np.unique(np.round(np.linspace(0, pts.shape[0] - 1, int(max_points))).astype(np.int64))
        pts = pts[keep]
    if pts.shape[0] == 0 and not warn_list:
        msg = f"no contours found in {', '.join(names)}; the transport will be the identity"
        warn_list.append(msg)
        notices.warn(msg, stacklevel=3)
    return ContourResult(curves_uv=curves_uv, points=pts, image_size=(W, H), per_channel=per_channel,
                         time_s=time.perf_counter() - t0, warnings=warn_list, curves_px=curves_px,
                         channel_of_curve=channel_of, q_used=q_used, raw_points=raw)


def image_contours(grey: np.ndarray, *, bit_depth: str = "uint8", max_size: int = 1024, tileable: bool = True,
                   spacing_px: float = 1.0, max_points: int | None = None, Q: float = 2.0,
                   name: str = "image") -> ContourResult:
    """Contours of one greyscale image with values in [0, 1] (a single map file), same output as a material."""
    t0 = time.perf_counter()
    _check_settings(max_size, spacing_px, Q, max_points)
    full = max(np.shape(grey))
    g = downsample(np.asarray(grey, np.float32) * np.float32(255.0), int(max_size), wrap=tileable).astype(np.float64)
    step = _STEP_OF_DEPTH.get(bit_depth, 0.0) * 255.0 * max(g.shape) / full
    warn_list: list[str] = []
    curves, q_eff, raw = _grey_curves(g, step, name, warn_list, normalise=False, Q=Q, tileable=tileable,
                                      spacing_px=spacing_px)
    q_used = {"image": q_eff} if q_eff is not None else {}
    return _finish(curves, ["image"] * len(curves), {"image": int(sum(c.shape[0] for c in curves))}, q_used,
                   raw, (g.shape[1], g.shape[0]), [name], warn_list, max_points, t0)


def _check_settings(max_size, spacing_px, Q, max_points):
    if int(max_size) < 16:
        raise MatMorpherError(f"contour max_size: {max_size} is too small; use 16 or more (default 1024)")
    if not spacing_px >= 0:
        raise MatMorpherError(f"contour spacing_px: {spacing_px} must be >= 0 (0: keep the detector's points)")
    if not Q >= 0:
        raise MatMorpherError(f"contour Q: {Q} must be >= 0 (default 2)")
    if max_points is not None and int(max_points) < 0:
        raise MatMorpherError(f"contour max_points: {max_points} must be >= 0 (0 or None: no cap)")


def material_contours(m, channels: Iterable[str] | str = ("height",), *, max_size: int = 1024,
                      tileable: bool = True, spacing_px: float = 1.0, max_points: int | None = None,
                      Q: float = 2.0,
                      progress: Callable[[float, str], bool | None] | None = None) -> ContourResult:
    """D(M, θ): smooth contours of the selected channels of a material, pooled, in UV.

    Parameters
    ----------
    m : Material
    channels : names from ``CONTOUR_CHANNELS`` (or "height,albedo")
    max_size : long side of the detection image (inputs are downsampled, never upsampled)
    tileable : filter with wrap-around borders (no false contours along the image border)
    spacing_px : even spacing of the resampled points, in detection-image pixels (0: the detector's points)
    max_points : optional cap on the pooled points (evenly subsampled); None or 0: no cap
    Q : quantisation parameter of the detector, in 8-bit levels (see the module docstring)
    progress : ``progress(fraction, message) -> bool | None``; returning False cancels

    Raises
    ------
    MatMorpherError
        Unknown channel name, a bad setting.
    """
    t0 = time.perf_counter()
    names = parse_channels(channels)
    _check_settings(max_size, spacing_px, Q, max_points)
    warn_list: list[str] = []
    curves_px: list[np.ndarray] = []
    channel_of: list[str] = []
    per_channel: dict[str, int] = {}
    q_used: dict[str, float] = {}
    raw = 0
    size = None
    label = getattr(getattr(m, "info", None), "name", "") or "the material"
    for ci, name in enumerate(names):
        if progress is not None and progress(ci / len(names), f"contours: {name}") is False:
            raise Cancelled("contour detection cancelled")
        g, step = channel_image(m, name)
        full = max(g.shape)
        g = downsample(g, int(max_size), wrap=tileable).astype(np.float64)
        size = (g.shape[1], g.shape[0])
        step *= max(g.shape) / full  # averaging f x f texels leaves steps about 1/f as coarse
        sub = None
        if progress is not None:
            def sub(f, msg, ci=ci):
                return progress((ci + f) / len(names), f"{name}: {msg}")
        curves, q_eff, n_raw = _grey_curves(g, step, f"contour channel {name!r} of {label}", warn_list,
                                            normalise=(name == "height"), Q=Q, tileable=tileable,
                                            spacing_px=spacing_px, progress=sub)
        raw += n_raw
        if q_eff is not None:
            q_used[name] = q_eff
        curves_px.extend(curves)
        channel_of.extend([name] * len(curves))
        per_channel[name] = int(sum(c.shape[0] for c in curves))
    if progress is not None:
        progress(1.0, "contours done")
    return _finish(curves_px, channel_of, per_channel, q_used, raw, size, names, warn_list, max_points, t0)
