# SPDX-License-Identifier: GPL-3.0-or-later
"""The contour extraction operator D(M, θ) of the MatMorpher paper (§4.1; docs/design/formulas.md). Uses no bpy.

Each selected channel θ of a material becomes one greyscale image on a 0–255 scale:

- ``albedo``: luma 0.2126 R + 0.7152 G + 0.0722 B of the sRGB-encoded values (as the
  file stores them), × 255;
- ``normal``: the z component, encoded as a normal map stores it, (z + 1)/2 × 255;
- ``height``: min–max normalised to 0–255;
- ``roughness``, ``metallic``: as is, × 255.

The image is downsampled (area averaging for integer factors, anti-aliased
resizing otherwise) to at most ``max_size`` pixels on its long side, the smooth
contour detector (:mod:`.smooth`) runs on it, with wrap-around borders
for tileable textures, and the curves of all channels are pooled, resampled at an
even arc-length spacing (in detection-image pixels) and converted to UV through
:mod:`..coords`. ``points`` is the pooled set, evenly subsampled to ``max_points``
when a cap is given; ``curves_uv``/``curves_px`` keep every resampled point.

Scales. Each channel is detected at several scales (:mod:`.multiscale`):
the detection image and its averages by 2 and 4, merged without duplicates, the
NFA budget shared among the scales. ``scales=(1,)`` is the single-scale detector.

Channels. ``channels="auto"`` (the default) surveys every channel at half the detection size
and keeps the ones whose curves carry the material's structure (:mod:`.channel_choice`); only
the chosen channels are then detected at full size. ``ContourResult.choice`` records the
scores; :func:`.report.report_lines` words the report for the CLI and the sidebar.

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
from typing import Iterable

import numpy as np

from .. import notices
from ..coords import pixel_xy_to_uv
from ..errors import MatMorpherError
from ..progress import Progress, check, report, sub_range
from .channel_choice import ChannelChoice, ChannelDetection, choose_channels
from .multiscale import SCALES, ScaleReport, multiscale_contours

__all__ = ["CONTOUR_CHANNELS", "AUTO", "LOW_POINTS", "AUTO_SURVEY_MIN", "ContourResult", "material_contours",
           "pair_contours", "channel_image", "downsample", "resample_polyline", "parse_channels", "parse_channel_choice",
           "image_contours"]

log = logging.getLogger(__name__)

CONTOUR_CHANNELS = ("albedo", "roughness", "metallic", "normal", "height")

AUTO = "auto"
LOW_POINTS = 3000
"""Fewer pooled points than this: the report warns and says what to try (a transport needs a few thousand)."""
AUTO_SURVEY_MIN = 128
"""``auto`` surveys the channels at half the detection size, unless that would be under this many pixels."""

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
    scales: dict[str, list[ScaleReport]] = field(default_factory=dict)
    """channel -> what each scale found (``ScaleReport``: factor, curves and points kept after the merge)."""
    channels: tuple[str, ...] = ()
    """the channels whose curves are in the result (the ones ``auto`` chose, or the explicit ones)."""
    choice: "ChannelChoice | None" = None
    """how ``auto`` chose (None for an explicit choice)."""


def parse_channels(channels) -> tuple[str, ...]:
    """Channels as a tuple of valid names, duplicates dropped, order kept.

    Parameters
    ----------
    channels : str or iterable of str
        ``"height,albedo"`` or ``("height", "albedo")``, any case.

    Returns
    -------
    tuple of str
        Names from ``CONTOUR_CHANNELS``.

    Raises
    ------
    MatMorpherError
        No channel, or a name that is not a contour channel (the message lists the valid ones).
    """
    if isinstance(channels, str):
        names = [c.strip().lower() for c in channels.split(",") if c.strip()]
    else:
        names = [str(c).strip().lower() for c in channels]
    if not names:
        raise MatMorpherError(f"{{channels}}: none selected; choose one or more of {', '.join(CONTOUR_CHANNELS)}")
    bad = [n for n in names if n not in CONTOUR_CHANNELS]
    if bad:
        raise MatMorpherError(
            f"{{channels}}: unknown {', '.join(repr(b) for b in bad)}; valid values: {', '.join(CONTOUR_CHANNELS)}")
    return tuple(dict.fromkeys(names))


def parse_channel_choice(channels) -> str | tuple[str, ...]:
    """``"auto"`` (any case, alone) or the explicit channels of :func:`parse_channels`.

    Parameters
    ----------
    channels : str or iterable of str

    Returns
    -------
    str or tuple of str
        ``AUTO``, or the explicit channels.

    Raises
    ------
    MatMorpherError
        ``auto`` listed with other channels, or as :func:`parse_channels`.
    """
    if isinstance(channels, str) and channels.strip().lower() == AUTO:
        return AUTO
    if not isinstance(channels, str) and len(list(channels)) == 1 and str(list(channels)[0]).lower() == AUTO:
        return AUTO
    if isinstance(channels, str) and AUTO in [c.strip().lower() for c in channels.split(",")]:
        raise MatMorpherError("{channels}: 'auto' chooses the channels itself; give it alone "
                              f"or list channels from {', '.join(CONTOUR_CHANNELS)}")
    return parse_channels(channels)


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

    Parameters
    ----------
    m : Material
    name : str
        A contour channel (albedo is its luminance, normal its z component).

    Returns
    -------
    (ndarray, float)
        The image, and its quantisation step (0 for float files: continuous).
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
    """Anti-aliased downsampling so the long side is ≤ max_size (area averaging for integer factors).

    Parameters
    ----------
    img : (H, W) ndarray
    max_size : int
        Longest side allowed; a smaller image is returned as it is (never upsampled).
    wrap : bool
        Tileable image: the filter wraps around the borders.

    Returns
    -------
    (H', W') ndarray
    """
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


def _detection_size(shape, max_size: int) -> tuple[int, int]:
    """(W, H) of the image :func:`downsample` makes of an (H, W) map."""
    h, w = shape[:2]
    long_side = max(h, w)
    if long_side <= max_size:
        return (w, h)
    f = long_side / max_size
    fi = int(round(f))
    if abs(f - fi) < 1e-9 and h % fi == 0 and w % fi == 0:
        return (w // fi, h // fi)
    return (max(1, int(round(w / f))), max(1, int(round(h / f))))


def resample_polyline(xy: np.ndarray, spacing: float) -> np.ndarray:
    """Points at even arc-length spacing along a polyline, both ends kept (closed curves not repeated).

    Parameters
    ----------
    xy : (n, 2) ndarray
        The polyline (a closed curve repeats its first point last).
    spacing : float
        Arc length between points, in the polyline's units; 0 or less returns a copy.

    Returns
    -------
    (m, 2) ndarray
    """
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


def _grey_curves(g, step, label, warn_list, *, normalise, Q, tileable, spacing_px, scales=SCALES,
                 progress=None, quiet=False):
    """Resampled multi-scale curves (pixel units) of one 0–255 greyscale image, the Q used, raw point count,
    the per-scale reports and the (normalised) image the detector saw."""
    lo, hi = float(g.min()), float(g.max())
    if not hi - lo > 1e-6 * max(1.0, abs(hi)):
        msg = f"{label} is constant: no contours"
        if not quiet:
            warn_list.append(msg)
            notices.warn(msg, stacklevel=3)
        return [], None, 0, [], g
    if normalise:
        stretch = 255.0 / (hi - lo)
        g = (g - lo) * stretch
        step *= stretch
    q_eff = Q * max(1.0, step)
    res = multiscale_contours(g, Q=Q, step=step, wrap=tileable, scales=scales, progress=progress)
    out = []
    W, H = g.shape[1], g.shape[0]
    for c in res.curves:
        r = resample_polyline(c, spacing_px)
        if tileable:
            r[:, 0] = np.mod(r[:, 0] + 0.5, W) - 0.5
            r[:, 1] = np.mod(r[:, 1] + 0.5, H) - 0.5
        out.append(r)
    log.info("%s: %s (Q=%.3g, %.2fs)", label, ", ".join(f"1/{s.factor}: {s.curves} curves {s.points} points"
                                                        for s in res.scales), q_eff, res.time_s)
    return out, q_eff, res.raw_points, res.scales, g


def _finish(curves_px, channel_of, per_channel, q_used, raw, size, names, warn_list, max_points, t0,
            scales=None, choice=None):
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
                         channel_of_curve=channel_of, q_used=q_used, raw_points=raw, scales=scales or {},
                         channels=tuple(names), choice=choice)


def image_contours(grey: np.ndarray, *, bit_depth: str = "uint8", max_size: int = 1024, tileable: bool = True,
                   spacing_px: float = 1.0, max_points: int | None = None, Q: float = 2.0,
                   name: str = "image", scales: tuple[int, ...] = SCALES) -> ContourResult:
    """Contours of one greyscale image with values in [0, 1] (a single map file), same output as a material.

    Parameters
    ----------
    grey : (H, W) ndarray
        Values in [0, 1].
    bit_depth : str
        Storage of the file (``"uint8"``, ``"uint16"``, ``"half"``, ``"float"``): sets the quantisation step.
    max_size, tileable, spacing_px, max_points, Q, scales
        As for :func:`material_contours`.
    name : str
        The image's name in warnings.

    Returns
    -------
    ContourResult
        Its one channel is called ``"image"``.

    Raises
    ------
    MatMorpherError
        A bad setting.
    """
    t0 = time.perf_counter()
    _check_settings(max_size, spacing_px, Q, max_points)
    full = max(np.shape(grey))
    g = downsample(np.asarray(grey, np.float32) * np.float32(255.0), int(max_size), wrap=tileable).astype(np.float64)
    step = _STEP_OF_DEPTH.get(bit_depth, 0.0) * 255.0 * max(g.shape) / full
    warn_list: list[str] = []
    curves, q_eff, raw, reports, _ = _grey_curves(g, step, name, warn_list, normalise=False, Q=Q,
                                                  tileable=tileable, spacing_px=spacing_px, scales=scales)
    q_used = {"image": q_eff} if q_eff is not None else {}
    return _finish(curves, ["image"] * len(curves), {"image": int(sum(c.shape[0] for c in curves))}, q_used,
                   raw, (g.shape[1], g.shape[0]), ["image"], warn_list, max_points, t0, scales={"image": reports})


def _check_settings(max_size, spacing_px, Q, max_points):
    if int(max_size) < 16:
        raise MatMorpherError(f"{{max_size}} {max_size} is too small; use 16 or more (default 1024)")
    if not spacing_px >= 0:
        raise MatMorpherError(f"{{spacing}} {spacing_px} must be >= 0 (0: keep the detector's points)")
    if not Q >= 0:
        raise MatMorpherError(f"{{q}} {Q} must be >= 0 (default 2)")
    if max_points is not None and int(max_points) < 0:
        raise MatMorpherError(f"{{max_points}} {max_points} must be >= 0 (0 or None: no cap)")


def _detect_channel(m, name, *, max_size, tileable, spacing_px, Q, scales, label, warn_list, progress,
                    quiet) -> tuple[ChannelDetection, tuple[int, int]]:
    g, step = channel_image(m, name)
    full = max(g.shape)
    g = downsample(g, int(max_size), wrap=tileable).astype(np.float64)
    step *= max(g.shape) / full  # averaging f x f texels leaves steps about 1/f as coarse
    curves, q_eff, n_raw, reports, seen = _grey_curves(
        g, step, f"contour channel {name!r} of {label}", warn_list, normalise=(name == "height"), Q=Q,
        tileable=tileable, spacing_px=spacing_px, scales=scales, progress=progress, quiet=quiet)
    return ChannelDetection(name, curves, q_eff, n_raw, reports, seen), (g.shape[1], g.shape[0])


def material_contours(m, channels: Iterable[str] | str = AUTO, *, max_size: int = 1024,
                      tileable: bool = True, spacing_px: float = 1.0, max_points: int | None = None,
                      Q: float = 2.0, scales: tuple[int, ...] = SCALES,
                      progress: Progress | None = None) -> ContourResult:
    """D(M, θ): smooth contours of the selected channels of a material, pooled, in UV.

    Parameters
    ----------
    m : Material
        The material (maps in [0, 1], normals unit vectors).
    channels : str or iterable of str
        ``"auto"`` (choose, see :func:`.channel_choice.choose_channels`), or names from
        ``CONTOUR_CHANNELS`` (or ``"height,albedo"``).
    max_size : int
        Long side of the detection image, pixels (inputs are downsampled, never upsampled).
    tileable : bool
        Filter with wrap-around borders (no false contours along the image border).
    spacing_px : float
        Even spacing of the resampled points, detection-image pixels (0: the detector's points).
    max_points : int, optional
        Cap on the pooled points (evenly subsampled); None or 0: no cap.
    Q : float
        Quantisation parameter of the detector, 8-bit levels (see the module docstring).
    scales : tuple of int
        Downsampling factors of the multi-scale detection (``(1,)``: the single-scale detector).
    progress : callable, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.

    Returns
    -------
    ContourResult
        The curves (UV and pixels), the pooled points, per-channel and per-scale counts, the
        channels used (and how ``auto`` chose) and the warnings (constant channels, few points).

    Raises
    ------
    MatMorpherError
        Unknown channel name, a bad setting.
    Cancelled
        When ``progress`` returns False.
    """
    t0 = time.perf_counter()
    request = parse_channel_choice(channels)
    auto = request == AUTO
    names = CONTOUR_CHANNELS if auto else request
    _check_settings(max_size, spacing_px, Q, max_points)
    if any(int(f) < 1 for f in scales) or 1 not in [int(f) for f in scales]:
        raise MatMorpherError(f"contour scales: {tuple(scales)} must hold 1 and factors >= 1 (default {SCALES})")
    warn_list: list[str] = []
    size = None
    label = getattr(getattr(m, "info", None), "name", "") or "the material"

    def detect_all(chans, lo, hi, *, size_px, scl, spacing, quiet):
        out, sz = [], None
        for ci, name in enumerate(chans):
            a = lo + (hi - lo) * ci / len(chans)
            check(progress, a, f"contours: {name}", job="contour detection")
            det, sz = _detect_channel(m, name, max_size=size_px, tileable=tileable, spacing_px=spacing, Q=Q,
                                      scales=scl, label=label, warn_list=warn_list, quiet=quiet,
                                      progress=sub_range(progress, a, a + (hi - lo) / len(chans), name))
            out.append(det)
        return out, sz

    choice = None
    if auto:
        # survey every channel at half the size (its scales 1, 1/2 are the full size's 1/2, 1/4: a quarter
        # of the work per channel), choose, then detect only the chosen ones at full size
        survey_size = int(max_size) // 2 if int(max_size) // 2 >= AUTO_SURVEY_MIN else int(max_size)
        if survey_size < int(max_size):
            survey_scales = tuple(f for f in scales if 2 * f <= max(scales)) or (1,)
        else:
            survey_scales = tuple(scales)
        survey, _ = detect_all(CONTOUR_CHANNELS, 0.0, 0.4, size_px=survey_size, scl=survey_scales, spacing=1.0,
                               quiet=True)
        choice = choose_channels(survey, tileable=tileable)
        if not choice.chosen and _detection_size(m.shape, survey_size) != _detection_size(m.shape, max_size):
            # nothing at half size is not nothing at full size: structures 2-3 px wide at the full size
            # (paving_stones_130's joints at 256 px: 1,599 height points) vanish when it is halved, so
            # survey again at the full size before giving up (the transport would be the identity)
            survey_size, survey_scales = int(max_size), tuple(scales)
            survey, _ = detect_all(CONTOUR_CHANNELS, 0.0, 0.4, size_px=survey_size, scl=survey_scales, spacing=1.0,
                                   quiet=True)
            choice = choose_channels(survey, tileable=tileable)
        log.info("contour channels auto for %s: %s (explained energy %s)", label, ", ".join(choice.chosen) or "none",
                 ", ".join(f"{k} {v:.2f}" for k, v in choice.scores.items()))
        if survey_size == int(max_size) and spacing_px == 1.0:  # a small map: the survey was the detection
            keep = sorted((d for d in survey if d.name in choice.chosen), key=lambda d: choice.chosen.index(d.name))
        elif choice.chosen:
            keep, _ = detect_all(choice.chosen, 0.4, 1.0, size_px=max_size, scl=scales, spacing=spacing_px,
                                 quiet=False)
        else:
            keep = []
        size = _detection_size(m.shape, max_size)
    else:
        keep, size = detect_all(names, 0.0, 1.0, size_px=max_size, scl=scales, spacing=spacing_px, quiet=False)
    curves_px: list[np.ndarray] = []
    channel_of: list[str] = []
    per_channel: dict[str, int] = {}
    q_used: dict[str, float] = {}
    raw = 0
    for d in keep:
        raw += d.raw
        if d.q is not None:
            q_used[d.name] = d.q
        curves_px.extend(d.curves)
        channel_of.extend([d.name] * len(d.curves))
        per_channel[d.name] = d.points
    report(progress, 1.0, "contours done")
    used = [d.name for d in keep] if keep or not auto else ["any channel (auto)"]
    res = _finish(curves_px, channel_of, per_channel, q_used, raw, size, used, warn_list, max_points, t0,
                  scales={d.name: d.scales for d in keep}, choice=choice)
    res.channels = tuple(d.name for d in keep)
    return res


def pair_contours(a, b, channels: Iterable[str] | str = AUTO, *, progress: Progress | None = None,
                  memo=None, **options) -> tuple[ContourResult, ContourResult]:
    """:func:`material_contours` of A and of B with the same channels and options.

    Parameters
    ----------
    a, b : Material
        The two materials of a transport.
    channels : str or names
        As for :func:`material_contours` (``"auto"`` chooses per material).
    progress : Progress, optional
        A takes the first half, B the second; returning False cancels.
    memo : ``memo.ContourMemo``, optional
        Results of earlier detections to reuse for unchanged maps and settings (the sidebar's).
    **options
        Passed to :func:`material_contours` (``max_size``, ``Q``, ``max_points``, ``tileable``, ...).

    Returns
    -------
    (ContourResult, ContourResult)
        The contours of A and of B.

    Raises
    ------
    Cancelled
        When ``progress`` returns False.
    """
    out = []
    for i, (m, label) in enumerate(((a, "A"), (b, "B"))):
        check(progress, 0.5 * i, f"contours of {label}", job="contour detection")
        detect = material_contours if memo is None else memo.get
        out.append(detect(m, channels, progress=sub_range(progress, 0.5 * i, 0.5 * (i + 1)), **options))
    check(progress, 1.0, "contours done", job="contour detection")
    return out[0], out[1]
