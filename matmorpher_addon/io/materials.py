# SPDX-License-Identifier: GPL-3.0-or-later
"""Loading PBR material sets into :class:`Material` records in the engine's conventions. Uses no bpy.

A material comes from a folder (its maps found by name, :mod:`.map_names`) or from
explicit per-map paths; the conventions are those of docs/design/formulas.md. What the
loader does:

- albedo kept as sRGB-encoded values (8/16-bit files as stored; float files, which
  hold linear values, are encoded to sRGB); other maps are data;
- normals decoded to unit vectors in the OpenGL (+Y) convention: DirectX maps are
  detected by comparing the map with the height map's gradient (or, without a
  height map, by which convention gives the more integrable gradient field) and
  flipped; two-channel maps get z reconstructed; zero-length texels become +Z;
- missing maps get defaults (metallic 0, roughness 0.5); a missing height map is
  integrated from the normals (Frankot–Chellappa); a missing normal map is derived
  from the height; gloss maps are inverted to roughness;
- maps of one set with different sizes are resampled (anti-aliased) to the largest
  one, with a warning; :func:`load_pair` brings two materials to one working grid.

Source files are only ever read; :mod:`.saving` writes maps.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Mapping

import numpy as np

from .. import notices
from ..errors import MatMorpherError
from ..material import MAP_NAMES, Material, MaterialInfo
from .images import read_image
from .map_names import MAP_TOKENS, find_maps
from .normal_maps import (decode_normals, detect_normal_convention, integrate_normals_frankot_chellappa,
                          normals_from_height)

log = logging.getLogger(__name__)

NORMAL_CONVENTIONS = ("auto", "opengl", "directx")
MIN_RESOLUTION = 8
"""the smallest working resolution (long side, pixels) a pair can be brought to."""


# ----------------------------------------------------------------------------- conversions

def srgb_to_linear(c: np.ndarray) -> np.ndarray:
    """The sRGB EOTF per channel: sRGB-encoded values in [0, 1] to linear ones (float32).

    The op-set twin is ``shaders.morph_programs.srgb_to_linear``.

    Parameters
    ----------
    c : array_like
        sRGB-encoded values.

    Returns
    -------
    ndarray, float32
        Linear values, same shape.
    """
    c = np.asarray(c, np.float32)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4).astype(np.float32)


def linear_to_srgb(c: np.ndarray) -> np.ndarray:
    """The inverse of :func:`srgb_to_linear`: linear values (negatives clamped to 0) to sRGB-encoded ones.

    Parameters
    ----------
    c : array_like
        Linear values.

    Returns
    -------
    ndarray, float32
        sRGB-encoded values, same shape.
    """
    c = np.clip(np.asarray(c, np.float32), 0.0, None)
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * np.power(c, 1 / 2.4) - 0.055).astype(np.float32)


def _to_grey(pixels: np.ndarray) -> np.ndarray:
    c = pixels.shape[2]
    if c == 1:
        return pixels[:, :, 0]
    if c == 2:  # grey + alpha
        return pixels[:, :, 0]
    return pixels[:, :, :3].mean(axis=2)


def _to_rgb(pixels: np.ndarray) -> np.ndarray:
    c = pixels.shape[2]
    if c == 1 or c == 2:
        return np.repeat(pixels[:, :, :1], 3, axis=2)
    return pixels[:, :, :3]


def resample_image(img: np.ndarray, shape: tuple[int, int], *, wrap: bool = True) -> np.ndarray:
    """Anti-aliased resampling of an image to another grid.

    Parameters
    ----------
    img : (H, W) or (H, W, C) float32 ndarray
    shape : (int, int)
        The new (H', W').
    wrap : bool
        Tileable image: the filter wraps around the borders.

    Returns
    -------
    (H', W'[, C]) float32 ndarray
        ``img`` itself when the shape is already ``shape``.
    """
    if img.shape[:2] == tuple(shape):
        return img
    from skimage.transform import resize

    down = shape[0] < img.shape[0] or shape[1] < img.shape[1]
    out = resize(img, shape + img.shape[2:], order=1, mode="wrap" if wrap else "edge",
                 anti_aliasing=down, preserve_range=True)
    return out.astype(np.float32)


def resample_material(m: Material, resolution: tuple[int, int]) -> Material:
    """The material on another texel grid; normals renormalised. The input record is not changed.

    Parameters
    ----------
    m : Material
    resolution : (int, int)
        The new (W, H).

    Returns
    -------
    Material
        ``m`` itself when it already has that resolution, else a new record.
    """
    w, h = resolution
    if (w, h) == m.resolution:
        return m
    from ..parallel import map_bands

    shape = (h, w)
    # the five maps on the engine's threads (SciPy's interpolation releases the GIL)
    albedo, normal, roughness, metallic, height = map_bands(
        lambda i: resample_image(m.map(MAP_NAMES[i]), shape), range(len(MAP_NAMES)))
    normal /= np.maximum(np.linalg.norm(normal, axis=2, keepdims=True), 1e-8)
    return m.with_maps(
        albedo=np.clip(albedo, 0, 1),
        normal=normal.astype(np.float32),
        roughness=np.clip(roughness, 0, 1),
        metallic=np.clip(metallic, 0, 1),
        height=np.clip(height, 0, 1),
    )


# ----------------------------------------------------------------------------- loading

def _map_sources(source) -> tuple[dict[str, tuple[Path, str | None]], str]:
    if isinstance(source, Mapping):
        maps: dict[str, tuple[Path, str | None]] = {}
        for key, path in source.items():
            if path is None:
                continue
            kind = MAP_TOKENS.get(str(key).lower(), str(key).lower())
            if kind not in MAP_NAMES and kind != "gloss":
                raise MatMorpherError(f"map name {key!r} is not known; use one of {', '.join(MAP_NAMES)} or gloss")
            p = Path(path)
            if not p.is_file():
                raise MatMorpherError(f"{p}: {key} map file not found; check the path")
            maps[kind] = (p, None)
        if not maps:
            raise MatMorpherError("no map paths given; pass at least one of albedo, normal, roughness, metallic, height")
        name = Path(next(iter(maps.values()))[0]).parent.name
        return maps, name
    folder = Path(source)
    if folder.is_file():
        raise MatMorpherError(f"{folder}: a single image is not a material; give the folder that holds its maps")
    return find_maps(folder), folder.name


def load_material(source, *, normal_convention: str = "auto", name: str | None = None) -> Material:
    """Load a material from a folder or a ``{map name: path}`` mapping (docs/design/formulas.md, conventions).

    Parameters
    ----------
    source : path or mapping
        A folder of maps found by name, or explicit per-map paths
        (keys: albedo, normal, roughness, metallic, height, gloss).
    normal_convention : {"auto", "opengl", "directx"}
        Convention of the normal file; "auto" detects it (file name hint first,
        then the comparison with the height gradient).
    name : str, optional
        The material's name in reports (default: the folder's name).

    Returns
    -------
    Material
        The five maps in engine conventions (sRGB-encoded albedo, OpenGL unit normals,
        maps in [0, 1]); missing maps get defaults, and ``info`` says what was found,
        assumed and converted.

    Raises
    ------
    MatMorpherError
        Missing folder or file, no recognisable map, unreadable image, a map that
        cannot be what its name says (one-channel normal map), bad setting.
    """
    if normal_convention not in NORMAL_CONVENTIONS:
        raise MatMorpherError(f"normal convention {normal_convention!r} is not known; use auto, opengl or directx")
    maps, default_name = _map_sources(source)
    info = MaterialInfo(name=name or default_name)
    raw: dict[str, np.ndarray] = {}
    file_info = {}
    caught: list[str] = []
    with notices.collect(caught.append):  # kept in the record, then passed on to the caller's sink
        for kind, (path, _) in maps.items():
            pixels, finfo = read_image(path)
            raw[kind] = pixels
            file_info[kind] = finfo
    for text in caught:
        info.warnings.append(text)
        notices.warn(text, stacklevel=2)
    for kind, (path, _) in maps.items():
        info.maps["roughness" if kind == "gloss" else kind] = str(path)
        info.bit_depth["roughness" if kind == "gloss" else kind] = file_info[kind].bit_depth
        info.source_resolution["roughness" if kind == "gloss" else kind] = (file_info[kind].width,
                                                                             file_info[kind].height)

    # One grid for the whole set: the largest map's.
    sizes = {k: v.shape[:2] for k, v in raw.items()}
    target = max(sizes.values(), key=lambda s: (s[0] * s[1], s))
    for kind, s in sizes.items():
        if s != target:
            msg = (f"{maps[kind][0]}: {s[1]}x{s[0]} differs from the other maps ({target[1]}x{target[0]}); "
                   f"resampled to {target[1]}x{target[0]}")
            info.warnings.append(msg)
            notices.warn(msg, stacklevel=2)
            raw[kind] = resample_image(raw[kind], target)
    h, w = target

    # Albedo: sRGB-encoded values. Float files hold linear light.
    if "albedo" in raw:
        albedo = np.clip(_to_rgb(raw["albedo"]), 0.0, None)
        if file_info["albedo"].is_float:
            albedo = linear_to_srgb(albedo)
        albedo = np.clip(albedo, 0.0, 1.0).astype(np.float32)
    else:
        albedo = np.full((h, w, 3), 0.5, np.float32)
        info.defaults_applied.append("albedo: missing, mid grey (0.5)")

    if "roughness" in raw:
        roughness = np.clip(_to_grey(raw["roughness"]), 0, 1)
    elif "gloss" in raw:
        roughness = np.clip(1.0 - _to_grey(raw["gloss"]), 0, 1)
        info.defaults_applied.append("roughness: inverted from the gloss map")
    else:
        roughness = np.full((h, w), 0.5, np.float32)
        info.defaults_applied.append("roughness: missing, 0.5")

    if "metallic" in raw:
        metallic = np.clip(_to_grey(raw["metallic"]), 0, 1)
    else:
        metallic = np.zeros((h, w), np.float32)
        info.defaults_applied.append("metallic: missing, 0")

    height = None
    if "height" in raw:
        height = _to_grey(raw["height"]).astype(np.float32)
        lo, hi = float(height.min()), float(height.max())
        if lo < 0.0 or hi > 1.0:  # float height in scene units: bring to [0, 1]
            height = ((height - lo) / (hi - lo) if hi > lo else np.full_like(height, 0.5)).astype(np.float32)
            info.defaults_applied.append(f"height: values {lo:.3g}..{hi:.3g} rescaled to [0, 1]")

    if "normal" in raw:
        normal, notes = decode_normals(raw["normal"], file_info["normal"].is_float, str(maps["normal"][0]))
        info.defaults_applied.extend(notes)
        hint = maps["normal"][1]
        if normal_convention != "auto":
            convention = normal_convention
        else:
            detected, confidence = detect_normal_convention(normal, height)
            convention = detected
            info.normal_convention_detected = True
            if hint and hint != detected:
                msg = (f"{maps['normal'][0]}: file name says {hint} but the pixels look {detected} "
                       f"(confidence {confidence:.2f}); using {detected} (force it with normal_convention)")
                info.warnings.append(msg)
                notices.warn(msg, stacklevel=2)
        info.normal_convention = convention
        if convention == "directx":
            normal[:, :, 1] *= -1.0
    else:
        normal = normals_from_height(height) if height is not None else None
        if normal is None:
            normal = np.zeros((h, w, 3), np.float32)
            normal[:, :, 2] = 1.0
            info.defaults_applied.append("normal: missing, flat")
        else:
            info.defaults_applied.append("normal: missing, derived from the height map")

    if height is None and "normal" in raw:
        height = integrate_normals_frankot_chellappa(normal)
        info.defaults_applied.append("height: missing, integrated from the normal map (Frankot-Chellappa)")
    elif height is None:  # neither map: a flat surface (integrating the flat normals gives the same)
        height = np.full((h, w), 0.5, np.float32)
        info.defaults_applied.append("height: missing, flat (0.5; there is no normal map to integrate)")

    m = Material(albedo=albedo.astype(np.float32), normal=normal.astype(np.float32),
                 roughness=roughness.astype(np.float32), metallic=metallic.astype(np.float32),
                 height=height.astype(np.float32), info=info)
    m.validate()
    log.info("loaded %s: %dx%d, maps %s", info.name, w, h, ", ".join(info.maps))
    return m


def working_resolution(a: Material, b: Material, resolution: int | None = None) -> tuple[int, int]:
    """(W, H) of the common grid of two materials.

    Parameters
    ----------
    a, b : Material
    resolution : int, optional
        Without it: the larger of the two on each axis. With it: the long side becomes
        ``resolution`` and the aspect of that common grid is kept.

    Returns
    -------
    (int, int)
        (W, H).

    Raises
    ------
    MatMorpherError
        ``resolution`` below 8.
    """
    w = max(a.resolution[0], b.resolution[0])
    h = max(a.resolution[1], b.resolution[1])
    if resolution is not None:
        if int(resolution) < MIN_RESOLUTION:
            raise MatMorpherError(f"resolution {resolution} is too small; use {MIN_RESOLUTION} pixels or more")
        scale = int(resolution) / max(w, h)
        w, h = max(1, int(round(w * scale))), max(1, int(round(h * scale)))
    return w, h


def tile_material(m: Material, rows: int = 1, cols: int = 1) -> Material:
    """``m`` repeated ``rows`` times down and ``cols`` times across (a tileable material's larger tile).

    Parameters
    ----------
    m : Material
    rows, cols : int
        Repeats along the height and the width.

    Returns
    -------
    Material
        A new record of (cols·W, rows·H) texels.
    """
    def rep(x):
        return np.ascontiguousarray(np.tile(x, (rows, cols) + (1,) * (x.ndim - 2)))
    return m.with_maps(**{n: rep(m.map(n)) for n in MAP_NAMES})


def match_aspect(a: Material, b: Material, *, tileable: bool = True) -> tuple[Material, Material, str | None]:
    """Bring two materials to one aspect ratio without stretching texels, when tiling can.

    If one material's aspect (width / height) is n times the other's (n a whole number,
    within 1 %), the wider one is tiled n times vertically: both then have the
    narrower one's aspect and every texel keeps its shape.

    Parameters
    ----------
    a, b : Material
    tileable : bool
        Only tileable materials may be tiled; False leaves both as they are.

    Returns
    -------
    (Material, Material, str or None)
        The pair, and the sentence that says what was done (None when nothing was).
    """
    ra, rb = a.resolution[0] / a.resolution[1], b.resolution[0] / b.resolution[1]
    if abs(np.log(ra / rb)) < 0.01 or not tileable:
        return a, b, None
    wide, narrow = ("A", "B") if ra > rb else ("B", "A")
    ratio = max(ra, rb) / min(ra, rb)
    n = int(round(ratio))
    if n < 2 or abs(ratio - n) > 0.01 * n:
        return a, b, None
    m = a if wide == "A" else b
    tiled = tile_material(m, rows=n)
    what = (f"material {wide} ({m.resolution[0]}x{m.resolution[1]}) is {n}x as wide for its height as "
            f"{narrow}; tiled {n}x vertically to {tiled.resolution[0]}x{tiled.resolution[1]} so that its texels "
            f"keep their shape (materials are taken as tileable)")
    return (tiled, b, what) if wide == "A" else (a, tiled, what)


def load_pair(a, b, *, resolution: int | None = None, tileable: bool = True, **kw) -> tuple[Material, Material]:
    """Load two materials on one working grid (docs/design/formulas.md).

    Materials of different aspects: tiled to one aspect when the ratio is a whole number
    (:func:`match_aspect`), else resampled with a notice naming the stretch.

    Parameters
    ----------
    a, b : path, mapping or Material
        What :func:`load_material` takes, or a loaded material.
    resolution : int, optional
        Long side of the working grid (see :func:`working_resolution`).
    tileable : bool
        The materials tile (allows :func:`match_aspect` to tile them).
    **kw
        Passed to :func:`load_material` (``normal_convention``).

    Returns
    -------
    (Material, Material)
        A and B with the same resolution.

    Raises
    ------
    MatMorpherError
        As :func:`load_material`.
    """
    ma = a if isinstance(a, Material) else load_material(a, **kw)
    mb = b if isinstance(b, Material) else load_material(b, **kw)
    sizes = f"{ma.resolution[0]}x{ma.resolution[1]} vs {mb.resolution[0]}x{mb.resolution[1]}"
    ma, mb, tiled = match_aspect(ma, mb, tileable=tileable)
    if tiled:
        notices.warn(tiled, stacklevel=2)
    res = working_resolution(ma, mb, resolution)
    stretch = [(name, res[0] / m.resolution[0] / (res[1] / m.resolution[1])) for name, m in (("A", ma), ("B", mb))]
    stretch = [(name, s) for name, s in stretch if abs(np.log(s)) >= 0.02]  # not the rounding of a size
    if stretch:
        parts = ", ".join(f"{name}'s {max(s, 1 / s):.2f}x {'horizontally' if s > 1 else 'vertically'}"
                          for name, s in stretch)
        notices.warn(f"materials have different aspects ({sizes}); both resampled to {res[0]}x{res[1]}, "
                     f"which stretches {parts}; crop them to one aspect for an undistorted morph", stacklevel=2)
    elif resolution is None and ma.resolution != mb.resolution:
        notices.warn(f"materials differ in size ({sizes}); both resampled to {res[0]}x{res[1]}", stacklevel=2)
    return resample_material(ma, res), resample_material(mb, res)
