# SPDX-License-Identifier: GPL-3.0-or-later
"""Contact sheets of morphs: the five maps and a shaded rendering per frame. Uses no bpy.

``matmorpher morph``'s ``DIR/preview.png`` (docs/design/product.md). One row per frame and mode: albedo, normal,
roughness, metallic, height and a shaded rendering; the baked mode's row sits next
to the ``linear`` row (and the ``full`` row when the bake used another mode), so
the ghosting of a plain lerp and the sharp structures of the morph are compared on
the same α (paper §6, Fig. 11).

The shading is the paper's renderer in miniature (§5.3: "fed to a standard
microfacet model with a GGX normal distribution"): one point light above the
upper left of the tile, orthographic view from +z, Lambert diffuse plus GGX
specular (Smith–Schlick masking, Schlick Fresnel) in the metallic workflow
(F0 = mix(0.04, base colour, metallic), diffuse weighted by 1 − metallic), the
height raising the shaded point; linear radiance, a soft shoulder, sRGB output.
"""

from __future__ import annotations

import numpy as np

from ..material import Material
from ..io.materials import linear_to_srgb, srgb_to_linear

__all__ = ["shade", "thumbnail", "contact_sheet", "reduced", "block_mean", "COLUMNS"]

COLUMNS = ("albedo", "normal", "roughness", "metallic", "height", "shaded")
_SHADE_MAX = 512


def shade(m: Material, *, light=(0.22, 0.78, 0.55), intensity: float = 1.3, relief: float = 0.02,
          ambient: float = 0.06) -> np.ndarray:
    """Render ``m`` lit by a point light at UV ``light`` = (u, v, z).

    Parameters
    ----------
    m : Material
    light : (float, float, float)
        The light's position in UV, z above the surface.
    intensity, ambient : float
        Light and ambient strength.
    relief : float
        The height map's range in UV units (moves the shaded point up).

    Returns
    -------
    (H, W, 3) float32 ndarray
        sRGB values in [0, 1].
    """
    h, w = m.shape
    u = ((np.arange(w, dtype=np.float32) + 0.5) / w)[None, :]
    v = (1.0 - (np.arange(h, dtype=np.float32) + 0.5) / h)[:, None]
    lx = light[0] - u
    ly = light[1] - v
    lz = light[2] - relief * m.height
    d2 = lx * lx + ly * ly + lz * lz
    inv = 1.0 / np.sqrt(d2)
    l = np.stack([lx * inv, ly * inv, lz * inv], axis=-1)
    n = m.normal / np.maximum(np.linalg.norm(m.normal, axis=-1, keepdims=True), 1e-8)
    view = np.array([0.0, 0.0, 1.0], np.float32)
    half = l + view
    half /= np.linalg.norm(half, axis=-1, keepdims=True)
    nl = np.clip(np.sum(n * l, -1), 0.0, 1.0)
    nv = np.clip(n[..., 2], 1e-4, 1.0)
    nh = np.clip(np.sum(n * half, -1), 0.0, 1.0)
    vh = np.clip(half[..., 2], 0.0, 1.0)
    base = srgb_to_linear(np.clip(m.albedo, 0.0, 1.0))
    metal = m.metallic[..., None]
    a = np.maximum(m.roughness, 0.03) ** 2
    a2 = a * a
    ndf = a2 / (np.pi * (nh * nh * (a2 - 1.0) + 1.0) ** 2)
    k = a / 2.0
    g = (nl / (nl * (1 - k) + k)) * (nv / (nv * (1 - k) + k))
    f0 = 0.04 * (1 - metal) + base * metal
    fres = f0 + (1 - f0) * ((1 - vh) ** 5)[..., None]
    spec = fres * (ndf * g / np.maximum(4.0 * nl * nv, 1e-4))[..., None]
    diffuse = (1 - fres) * (1 - metal) * base / np.pi
    radiance = (diffuse + spec) * (nl * intensity / d2)[..., None] + ambient * base * (1 - 0.5 * metal)
    return linear_to_srgb(np.clip(1.0 - np.exp(-radiance * 1.6), 0.0, 1.0))


def block_mean(img: np.ndarray, factor: int) -> np.ndarray:
    """Mean of ``factor`` × ``factor`` blocks (the rows and columns beyond whole blocks dropped).

    Parameters
    ----------
    img : (H, W[, C]) ndarray
    factor : int
        1 or less returns ``img`` itself.

    Returns
    -------
    (H // f, W // f[, C]) float32 ndarray
    """
    if factor <= 1:
        return img
    h, w = img.shape[:2]
    hh, ww = h // factor * factor, w // factor * factor
    x = img[:hh, :ww].reshape(hh // factor, factor, ww // factor, factor, *img.shape[2:])
    return x.mean(axis=(1, 3)).astype(np.float32)


def _resize(img: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Area-averaging downsample (block mean, then a small bilinear step) to ``shape``."""
    factor = max(1, min(img.shape[0] // shape[0], img.shape[1] // shape[1]))
    img = block_mean(img, factor)
    if img.shape[:2] == tuple(shape):
        return img
    from skimage.transform import resize

    return resize(img, tuple(shape) + img.shape[2:], order=1, mode="edge", anti_aliasing=False,
                  preserve_range=True).astype(np.float32)


def reduced(m: Material, factor: int) -> Material:
    """``m`` reduced by an integer factor (block means; normals renormalised).

    Parameters
    ----------
    m : Material
    factor : int

    Returns
    -------
    Material
        ``m`` itself for a factor of 1.
    """
    factor = max(1, int(factor))
    if factor == 1:
        return m
    n = block_mean(m.normal, factor)
    n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-8)
    return m.with_maps(albedo=block_mean(m.albedo, factor), normal=n,
                       roughness=block_mean(m.roughness, factor), metallic=block_mean(m.metallic, factor),
                       height=block_mean(m.height, factor))


def thumbnail(m: Material, size: int = 160) -> np.ndarray:
    """One contact-sheet row for ``m``: the five maps and the shaded rendering side by side.

    Parameters
    ----------
    m : Material
    size : int
        Width of each of the six pictures, px.

    Returns
    -------
    (th, 6 * size, 3) float32 ndarray
        sRGB, th = size·H/W.
    """
    h, w = m.shape
    th = max(1, int(round(size * h / w)))
    small = reduced(m, max(1, max(m.shape) // _SHADE_MAX))
    tiles = [
        _resize(m.albedo, (th, size)),
        _resize(m.normal * 0.5 + 0.5, (th, size)),
        *[np.repeat(_resize(m.map(k), (th, size))[..., None], 3, axis=2) for k in ("roughness", "metallic", "height")],
        _resize(shade(small), (th, size)),
    ]
    return np.clip(np.concatenate(tiles, axis=1), 0.0, 1.0)


# ----------------------------------------------------------------------------- labels

# A 5x7 pixel font for the few labels the sheet needs (rows of 5 bits, top first).
_FONT = {
    "a": "01110 10001 10001 11111 10001 10001 10001", "b": "11110 10001 10001 11110 10001 10001 11110",
    "c": "01110 10001 10000 10000 10000 10001 01110", "d": "11110 10001 10001 10001 10001 10001 11110",
    "e": "11111 10000 10000 11110 10000 10000 11111", "f": "11111 10000 10000 11110 10000 10000 10000",
    "g": "01110 10001 10000 10111 10001 10001 01111", "h": "10001 10001 10001 11111 10001 10001 10001",
    "i": "01110 00100 00100 00100 00100 00100 01110", "k": "10001 10010 10100 11000 10100 10010 10001",
    "l": "10000 10000 10000 10000 10000 10000 11111", "m": "10001 11011 10101 10101 10001 10001 10001",
    "n": "10001 11001 10101 10011 10001 10001 10001", "o": "01110 10001 10001 10001 10001 10001 01110",
    "p": "11110 10001 10001 11110 10000 10000 10000", "r": "11110 10001 10001 11110 10100 10010 10001",
    "s": "01111 10000 10000 01110 00001 00001 11110", "t": "11111 00100 00100 00100 00100 00100 00100",
    "u": "10001 10001 10001 10001 10001 10001 01110", "w": "10001 10001 10001 10101 10101 10101 01010",
    "y": "10001 10001 01010 00100 00100 00100 00100", "x": "10001 10001 01010 00100 01010 10001 10001",
    "0": "01110 10001 10011 10101 11001 10001 01110", "1": "00100 01100 00100 00100 00100 00100 01110",
    "2": "01110 10001 00001 00010 00100 01000 11111", "3": "11111 00010 00100 00010 00001 10001 01110",
    "4": "00010 00110 01010 10010 11111 00010 00010", "5": "11111 10000 11110 00001 00001 10001 01110",
    "6": "00110 01000 10000 11110 10001 10001 01110", "7": "11111 00001 00010 00100 01000 01000 01000",
    "8": "01110 10001 10001 01110 10001 10001 01110", "9": "01110 10001 10001 01111 00001 00010 01100",
    "=": "00000 00000 11111 00000 11111 00000 00000", ".": "00000 00000 00000 00000 00000 01100 01100",
    "-": "00000 00000 00000 11111 00000 00000 00000", " ": "00000 00000 00000 00000 00000 00000 00000",
}
_FONT["α"] = _FONT["a"]


def _text(s: str, scale: int = 2) -> np.ndarray:
    """A (7*scale, n*6*scale) mask of ``s`` (unknown characters are blank)."""
    glyphs = []
    for ch in s.lower():
        rows = _FONT.get(ch, _FONT[" "]).split()
        g = np.array([[c == "1" for c in r] + [False] for r in rows], bool)
        glyphs.append(g)
    mask = np.concatenate(glyphs, axis=1) if glyphs else np.zeros((7, 1), bool)
    return np.kron(mask, np.ones((scale, scale), bool))


def _stamp(img: np.ndarray, text: str, r: int, c: int, colour=(1.0, 1.0, 1.0), scale: int = 2) -> None:
    mask = _text(text, scale)
    h = min(mask.shape[0], img.shape[0] - r)
    w = min(mask.shape[1], img.shape[1] - c)
    if h > 0 and w > 0:
        img[r:r + h, c:c + w][mask[:h, :w]] = colour


def contact_sheet(rows: list[tuple[str, np.ndarray]], path=None, *, labels: bool = True,
                  gap: int = 4, compression: int | None = None) -> np.ndarray:
    """Stack thumbnail rows into one sheet; write it to ``path`` if given.

    The first column is a label gutter (the row's mode and α) when ``labels``; a
    header names the six columns. The file is written atomically as an 8-bit PNG.

    Parameters
    ----------
    rows : list of (str, ndarray)
        (label, :func:`thumbnail`) pairs.
    path : path, optional
    labels : bool
        Draw the label gutter.
    gap : int
        Pixels between pictures.
    compression : int, optional
        PNG zlib level (``io.images.PNG_COMPRESSION`` by default).

    Returns
    -------
    (H, W, 3) float32 ndarray
        The sheet, sRGB.
    """
    if not rows:
        raise ValueError("contact_sheet needs at least one row")
    width = rows[0][1].shape[1]
    size = width // len(COLUMNS)
    gutter = 120 if labels else 0
    header = 22 if labels else 0
    height = header + sum(r.shape[0] + gap for _, r in rows) + gap
    sheet = np.full((height, gutter + width + 2 * gap, 3), 0.12, np.float32)
    if labels:
        for i, name in enumerate(COLUMNS):
            _stamp(sheet, name, 6, gutter + gap + i * size + 4, (0.85, 0.85, 0.85))
    y = header + gap
    for label, img in rows:
        sheet[y:y + img.shape[0], gutter + gap:gutter + gap + img.shape[1]] = img
        if labels:
            for j, part in enumerate(label.split("\n")):
                colour = (1.0, 0.8, 0.35) if part.startswith(("full", "warp")) else (0.75, 0.85, 1.0)
                _stamp(sheet, part, y + 6 + 20 * j, 6, colour)
        y += img.shape[0] + gap
    if path is not None:
        from ..io.images import write_image

        write_image(path, sheet, "png8", compression=compression)
    return sheet
