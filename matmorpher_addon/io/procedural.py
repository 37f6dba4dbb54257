# SPDX-License-Identifier: GPL-3.0-or-later
"""Two structured demo materials generated procedurally: hexagonal tiles and wood planks. Uses no bpy.

docs/design/product.md ("Command line", ``matmorpher demo``): the whole pipeline must run offline on materials
the project makes itself, with the structures the paper's method is about
(tiles, planks, joints; paper §6, Fig. 11). Each generator returns a
:class:`Material` with all five maps:

- height: the mesostructure (tile plateaus with bevels and grout; planks with
  bevelled seams), in [0, 1];
- albedo: per-tile / per-plank colour variation, wood grain, dirt in the joints;
- roughness and metallic: glazed vs. matte, a few brass tiles, nail heads;
- normal: the height's normal *plus* fine detail that is not in the height
  (crackle on the glaze, wood pores), so the morph's detail transfer (paper §5.2)
  has something to carry.

Every map is a function of UV only, evaluated at the texel centres: the same seed
gives the same pattern at any resolution (up to sampling), and every map tiles
(all noise is periodic on the unit square, the tile lattices fit it exactly).
Rows are evaluated in chunks so 4K materials stay within a few hundred MB.
"""

from __future__ import annotations

import numpy as np

from ..material import Material, MaterialInfo

__all__ = ["hex_tiles", "wood_planks", "road_markings", "demo_pair", "PeriodicNoise", "procedural_normals"]

_CHUNK_ROWS = 256


class PeriodicNoise:
    """Smooth value noise on the unit torus: a (gy, gx) random lattice, C1 interpolation."""

    def __init__(self, rng: np.random.Generator, gx: int, gy: int | None = None):
        self.gx, self.gy = int(gx), int(gy or gx)
        self.lattice = rng.random((self.gy, self.gx)).astype(np.float32)

    def __call__(self, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Noise at (u, v); two 1-D arrays mean the grid of their product, (len(v), len(u))."""
        u = np.asarray(u, np.float32)
        v = np.asarray(v, np.float32)
        g = self.lattice
        if u.ndim == 1 and v.ndim == 1:
            # Separable: interpolate the lattice rows along v, then along u (a few passes per texel).
            yi, yj, fy = self._axis(v, self.gy)
            rows = g[yi] + (g[yj] - g[yi]) * fy[:, None]            # (len(v), gx)
            xi, xj, fx = self._axis(u, self.gx)
            a = rows[:, xi]
            return a + (rows[:, xj] - a) * fx[None, :]
        xi, xj, fx = self._axis(u, self.gx)
        yi, yj, fy = self._axis(v, self.gy)
        flat = g.ravel()
        ri, rj = yi * self.gx, yj * self.gx
        a = flat[ri + xi]
        a += (flat[ri + xj] - a) * fx
        b = flat[rj + xi]
        b += (flat[rj + xj] - b) * fx
        return a + (b - a) * fy

    @staticmethod
    def _axis(t: np.ndarray, n: int):
        x = t * np.float32(n)
        x0 = np.floor(x)
        f = x - x0
        f = f * f * (3 - 2 * f)
        i = x0.astype(np.int32) % n
        j = i + 1
        j[j == n] = 0
        return i, j, f


def _fbm(rng, gx, gy, octaves):
    layers = [PeriodicNoise(rng, gx * 2 ** o, gy * 2 ** o) for o in range(octaves)]

    def f(u, v):
        shape = (len(v), len(u)) if np.ndim(u) == 1 and np.ndim(v) == 1 else np.broadcast(u, v).shape
        total = np.zeros(shape, np.float32)
        norm = 0.0
        for o, n in enumerate(layers):
            amp = 0.5 ** o
            total += amp * n(u, v)
            norm += amp
        return total / norm

    return f


def _smoothstep(e0, e1, x):
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def _rows(shape):
    """Yield (row slice, u, v, u1, v1) chunks of texel centres for an image ``shape`` = (H, W):
    u, v 2-D, u1 (W,) and v1 (rows,) their 1-D axes (for the separable noise)."""
    h, w = shape
    u1 = ((np.arange(w) + 0.5) / w).astype(np.float32)
    for r0 in range(0, h, _CHUNK_ROWS):
        r1 = min(h, r0 + _CHUNK_ROWS)
        v1 = (1.0 - (np.arange(r0, r1) + 0.5) / h).astype(np.float32)
        u, v = np.meshgrid(u1, v1)
        yield slice(r0, r1), u, v, u1, v1


#: Normal strength per texel: n = normalize(-k ∂H/∂x, -k ∂H/∂y, 1) with central differences in
#: texels. The morph's coarse normal is normalize(-Sobel_x H, -Sobel_y H, h) and Sobel ≈ 8 × the
#: central difference, so these materials have a height factor h = 8/k = 0.8 at every
#: resolution, inside the (0, 1] range the height-factor search covers (paper §5.2.1).
NORMAL_STRENGTH = 10.0


def procedural_normals(height: np.ndarray, detail: np.ndarray | None = None) -> np.ndarray:
    """Unit OpenGL normals of a height field (periodic), plus a fine-detail slope that the height does not have.

    Parameters
    ----------
    height : (H, W) float ndarray
        The height field, tileable.
    detail : (H, W, 2) float ndarray, optional
        Extra slope (∂/∂u, ∂/∂v) added to the height's.

    Returns
    -------
    (H, W, 3) float32 ndarray
        Unit normals, OpenGL (+Y) convention.
    """
    k = 0.5 * NORMAL_STRENGTH
    # x along columns; y is up, rows go down.
    dhdx = (np.roll(height, -1, axis=1) - np.roll(height, 1, axis=1)) * k
    dhdy = (np.roll(height, 1, axis=0) - np.roll(height, -1, axis=0)) * k
    if detail is not None:
        dhdx += detail[..., 0]
        dhdy += detail[..., 1]
    n = np.stack([-dhdx, -dhdy, np.ones_like(dhdx)], axis=-1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return n.astype(np.float32)


def _empty(shape):
    h, w = shape
    return (np.zeros((h, w, 3), np.float32), np.zeros((h, w), np.float32), np.zeros((h, w), np.float32),
            np.zeros((h, w), np.float32), np.zeros((h, w, 2), np.float32))


def _resolution(resolution) -> tuple[int, int]:
    if np.ndim(resolution) == 0:
        h = w = int(resolution)
    else:
        w, h = (int(x) for x in resolution)
    if h < 4 or w < 4:
        from ..errors import MatMorpherError
        raise MatMorpherError(f"procedural material size {w}x{h} is too small; use 4 pixels or more")
    return h, w


def hex_tiles(resolution: int | tuple[int, int] = 512, *, seed: int = 1, columns: int = 7) -> Material:
    """Glazed hexagonal tiles with grout, a few brass tiles, crackle in the glaze.

    Parameters
    ----------
    resolution : int or (int, int)
        Side in pixels, or (W, H).
    seed : int
        The random seed (same seed, same material).
    columns : int
        Tiles across (rows: 8/7 of that, rounded to an even number so the staggered
        lattice tiles the square).

    Returns
    -------
    Material
        The five maps on the (W, H) grid.
    """
    h, w = _resolution(resolution)
    rng = np.random.default_rng(seed)
    nx = int(columns)
    ny = max(2, int(round(nx * 2 / np.sqrt(3) / 2)) * 2)  # even: the stagger repeats
    tile_colour_jitter = rng.normal(0.0, 1.0, (ny, nx, 3)).astype(np.float32)
    tile_height = rng.uniform(-1.0, 1.0, (ny, nx)).astype(np.float32)
    tile_tilt = rng.normal(0.0, 1.0, (ny, nx, 2)).astype(np.float32)
    brass = rng.random((ny, nx)) < 0.12
    glaze_noise = _fbm(rng, 6, 6, 4)
    grout_noise = _fbm(rng, 24, 24, 3)
    crackle = _fbm(rng, 48, 48, 3)
    crackle2 = _fbm(rng, 48, 48, 3)
    speck = PeriodicNoise(rng, 160)
    albedo, height, rough, metal, detail = _empty((h, w))
    base = np.array([0.16, 0.42, 0.46], np.float32)      # teal glaze (sRGB)
    brass_col = np.array([0.86, 0.68, 0.34], np.float32)
    grout_col = np.array([0.62, 0.60, 0.56], np.float32)
    sx, sy = 1.0 / nx, 1.0 / ny
    for rows, u, v, u1, v1 in _rows((h, w)):
        # Nearest and second-nearest tile centres of the staggered lattice among the 3x4
        # lattice neighbours (row j depends on v only, so per row; column i per texel).
        j0 = np.floor(v1 / sy).astype(np.int64)
        d2 = np.empty((12,) + u.shape, np.float32)
        ii = np.empty((12,) + u.shape, np.int64)
        jj = np.empty((12, len(v1)), np.int64)
        c = 0
        for dj in (-1, 0, 1):
            j = j0 + dj
            off = (0.5 * (j % 2)).astype(np.float32)
            dv2 = ((v1 - (j + 0.5) * sy) ** 2).astype(np.float32)
            i0 = np.floor(u / sx - off[:, None]).astype(np.int64)
            for di in (-1, 0, 1, 2):
                i = i0 + di
                cu = (i + off[:, None] + 0.5) * sx
                d2[c] = (u - cu) ** 2 + dv2[:, None]
                ii[c] = i
                jj[c] = j
                c += 1
        k = np.argmin(d2, axis=0)[None]
        best = np.sqrt(np.take_along_axis(d2, k, 0)[0]) / sx  # in tile widths
        np.put_along_axis(d2, k, np.inf, 0)
        second = np.sqrt(d2.min(axis=0)) / sx
        bi_raw = np.take_along_axis(ii, k, 0)[0]
        bj_raw = np.take_along_axis(np.broadcast_to(jj[..., None], ii.shape), k, 0)[0]
        bi, bj = bi_raw % nx, bj_raw % ny
        bc = np.stack([(bi_raw + 0.5 * (bj_raw % 2) + 0.5) * sx, (bj_raw + 0.5) * sy], axis=-1).astype(np.float32)
        del d2, ii
        edge = (second - best) * 0.5  # ~ distance to the cell border, in tile widths
        grout_w = 0.035
        bevel = _smoothstep(grout_w, grout_w + 0.05, edge)
        in_tile = edge > grout_w
        lu = (u - bc[..., 0]) / sx
        lv = (v - bc[..., 1]) / sy
        tilt = tile_tilt[bj, bi]
        plateau = 0.78 + 0.04 * tile_height[bj, bi] + 0.02 * (tilt[..., 0] * lu + tilt[..., 1] * lv)
        gn = grout_noise(u1, v1)
        grout_h = 0.18 + 0.06 * gn
        hh = grout_h + (plateau - grout_h) * bevel
        height[rows] = hh
        is_brass = brass[bj, bi]
        gl = glaze_noise(u1, v1)
        col = base + 0.05 * tile_colour_jitter[bj, bi] + 0.08 * (gl[..., None] - 0.5)
        col = np.where(is_brass[..., None], brass_col + 0.06 * (gl[..., None] - 0.5), col)
        # Glaze pools darker towards the bevel.
        col = col * (0.75 + 0.25 * _smoothstep(grout_w, grout_w + 0.12, edge))[..., None]
        sk = speck(u1, v1)
        g = grout_col * (0.85 + 0.3 * gn[..., None]) * (0.9 + 0.2 * sk[..., None])
        albedo[rows] = np.clip(np.where(in_tile[..., None], col, g), 0.0, 1.0)
        rough[rows] = np.where(in_tile, np.where(is_brass, 0.35, 0.12) + 0.1 * gl, 0.8 + 0.15 * gn)
        metal[rows] = np.where(in_tile & is_brass, 0.95, 0.0)
        # Crackle: thin ridges of a noise's level set, only on glazed tiles.
        c1 = crackle(u1, v1) - 0.5
        c2 = crackle2(u1, v1) - 0.5
        cr = np.abs(c1) + np.abs(c2)
        ridge = (1.0 - _smoothstep(0.0, 0.02, cr)) * (in_tile & ~is_brass)
        sp = sk - 0.5
        detail[rows, :, :] = 0.0
        detail[rows, :, 0] = 0.6 * ridge * np.sign(c1) + 0.25 * sp * (~in_tile)
        detail[rows, :, 1] = 0.6 * ridge * np.sign(c2) - 0.25 * sp * (~in_tile)
    normal = procedural_normals(height, detail=detail)
    return Material(albedo=albedo, normal=normal, roughness=np.clip(rough, 0, 1), metallic=metal,
                    height=np.clip(height, 0, 1),
                    info=MaterialInfo(name=f"hex_tiles (procedural, seed {seed})",
                                      defaults_applied=["all maps generated procedurally"]))


def wood_planks(resolution: int | tuple[int, int] = 512, *, seed: int = 2, rows: int = 5,
                planks_per_row: int = 2) -> Material:
    """Oiled wood planks in staggered rows: grain, pores, bevelled seams, brass nail heads.

    Parameters
    ----------
    resolution : int or (int, int)
        Side in pixels, or (W, H).
    seed : int
    rows, planks_per_row : int
        The plank layout.

    Returns
    -------
    Material
        The five maps on the (W, H) grid.
    """
    h, w = _resolution(resolution)
    rng = np.random.default_rng(seed)
    ny = int(rows)
    k = int(planks_per_row)
    # Seam positions per row (periodic in u), staggered.
    seams = np.sort((rng.random((ny, k)) * 0.6 / k + np.arange(k)[None, :] / k
                     + rng.random((ny, 1))) % 1.0, axis=1).astype(np.float32)
    plank_tone = rng.normal(0.0, 1.0, (ny, k + 1)).astype(np.float32)
    plank_height = rng.uniform(-1.0, 1.0, (ny, k + 1)).astype(np.float32)
    grain_offset = rng.random((ny, k + 1)).astype(np.float32)
    grain = _fbm(rng, 3, 40, 3)
    warp = _fbm(rng, 2, 8, 2)
    pores = PeriodicNoise(rng, 24, 320)
    blotch = _fbm(rng, 8, 8, 3)
    albedo, height, rough, metal, detail = _empty((h, w))
    light = np.array([0.72, 0.50, 0.30], np.float32)
    dark = np.array([0.42, 0.25, 0.12], np.float32)
    sy = 1.0 / ny
    for rows_, u, v, u1, v1 in _rows((h, w)):
        r = np.minimum((v / sy).astype(np.int64), ny - 1)
        lv = v / sy - r                                       # 0..1 across the plank
        rs = seams[r]                                          # (.., k)
        # Which plank of the row: count seams left of u (periodic: the last plank wraps).
        idx = (u[..., None] >= rs).sum(-1)
        idx = np.where(idx == k, 0, idx)                        # wrapped part joins the first plank
        du_seam = np.min(np.abs(((u[..., None] - rs + 0.5) % 1.0) - 0.5), axis=-1)  # to nearest seam
        d_edge_v = np.minimum(lv, 1.0 - lv) * sy                 # to the long joints, UV units
        gap = 0.004
        bev_u = _smoothstep(gap, gap + 0.01, du_seam)
        bev_v = _smoothstep(gap, gap + 0.01, d_edge_v)
        bevel = bev_u * bev_v
        plank = 0.7 + 0.05 * plank_height[r, idx]
        height[rows_] = 0.12 + (plank - 0.12) * bevel
        go = grain_offset[r, idx]
        wv = warp(u + go, v)
        g = grain(u + go, v + 0.3 * (wv - 0.5) * sy)
        rings = 0.5 + 0.5 * np.sin(2 * np.pi * (6.0 * g + 3.0 * lv + go * 7.0))
        rings = rings ** 3
        bl = blotch(u1, v1) - 0.5
        tone = 0.5 + 0.12 * plank_tone[r, idx] + 0.15 * bl
        t = np.clip(tone - 0.35 * rings, 0.0, 1.0)[..., None]
        col = dark + (light - dark) * t
        col = col * (0.6 + 0.4 * bevel[..., None])             # dirt in the joints
        # Nail heads near each plank end, two per end across the plank.
        nails = np.zeros(u.shape, np.float32)
        for side in (-1.0, 1.0):
            nu = ((u[..., None] - rs - side * 0.018 + 0.5) % 1.0 - 0.5)  # offset from the seam
            for nvv in (0.28, 0.72):
                dn = np.hypot(np.min(np.abs(nu), axis=-1), (lv - nvv) * sy)
                nails = np.maximum(nails, 1.0 - _smoothstep(0.004, 0.006, dn))
        col = col * (1 - nails[..., None]) + np.array([0.78, 0.62, 0.38], np.float32) * nails[..., None]
        albedo[rows_] = np.clip(col, 0.0, 1.0)
        height[rows_] = height[rows_] + 0.05 * nails
        rough[rows_] = np.clip(0.42 + 0.25 * rings - 0.1 * (bevel - 1) + 0.05 * bl, 0, 1) \
            * (1 - nails) + 0.3 * nails
        metal[rows_] = 0.9 * nails
        p = pores(u + go, v) - 0.5
        detail[rows_, :, 0] = 0.15 * p * bevel
        detail[rows_, :, 1] = 1.2 * p * bevel * (0.4 + rings)
    normal = procedural_normals(height, detail=detail)
    return Material(albedo=albedo, normal=normal, roughness=np.clip(rough, 0, 1), metallic=metal,
                    height=np.clip(height, 0, 1),
                    info=MaterialInfo(name=f"wood_planks (procedural, seed {seed})",
                                      defaults_applied=["all maps generated procedurally"]))


def road_markings(resolution: int | tuple[int, int] = 512, *, seed: int = 3) -> Material:
    """Neutral grey asphalt with bright white painted lines (a colour test, not a demo material).

    Every albedo texel is grey (R = G = B): a morph of it into a saturated material
    must not invent hues, so the painted lines show at once when the colour blend
    does (a per-channel RGB blend turns such lines yellow with blue speckles). Aggregate speckle and fbm tone the asphalt; two edge lines and a
    dashed centre line, slightly raised and smoother, run along v.

    Parameters
    ----------
    resolution : int or (int, int)
    seed : int

    Returns
    -------
    Material
    """
    h, w = _resolution(resolution)
    rng = np.random.default_rng(seed)
    tone = _fbm(rng, 8, 8, 5)
    grit = PeriodicNoise(rng, max(8, w // 3), max(8, h // 3))
    albedo, rough, metal, height, detail = _empty((h, w))
    for rows_, u, v, u1, v1 in _rows((h, w)):
        t = tone(u1, v1)
        g = grit(u, v)
        base = 0.16 + 0.10 * t + 0.12 * (g - 0.5)
        # edge lines at u = 0.08 and 0.92, a dashed centre line (4 dashes per tile)
        d_edge = np.minimum(np.abs(u - 0.08), np.abs(u - 0.92))
        dash = (np.mod(v * 4.0, 1.0) < 0.55).astype(np.float32)
        paint = np.maximum(1.0 - _smoothstep(0.018, 0.021, d_edge),
                           (1.0 - _smoothstep(0.012, 0.015, np.abs(u - 0.5))) * dash)
        paint *= 0.85 + 0.3 * (g > 0.25)  # worn: the aggregate shows through in places
        paint = np.clip(paint, 0.0, 1.0)
        grey = base + (0.88 - base) * paint
        albedo[rows_] = np.clip(grey, 0.0, 1.0)[..., None]
        rough[rows_] = 0.9 - 0.35 * paint + 0.05 * (g - 0.5)
        height[rows_] = 0.45 + 0.15 * (t - 0.5) + 0.2 * (g - 0.5) + 0.15 * paint
    normal = procedural_normals(height)
    return Material(albedo=albedo, normal=normal, roughness=np.clip(rough, 0, 1), metallic=metal,
                    height=np.clip(height, 0, 1),
                    info=MaterialInfo(name=f"road_markings (procedural, seed {seed})",
                                      defaults_applied=["all maps generated procedurally"]))


def demo_pair(resolution: int | tuple[int, int] = 512, *, seed: int = 0) -> tuple[Material, Material]:
    """The demo's A (hexagonal tiles) and B (wood planks), deterministic for a seed.

    Parameters
    ----------
    resolution : int or (int, int)
    seed : int
        A takes ``seed + 1``, B ``seed + 2``.

    Returns
    -------
    (Material, Material)
    """
    return hex_tiles(resolution, seed=seed + 1), wood_planks(resolution, seed=seed + 2)
