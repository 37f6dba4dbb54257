# SPDX-License-Identifier: GPL-3.0-or-later
"""Normal maps: decoding stored pixels, telling OpenGL from DirectX, height from normals and back. Uses no bpy.

What the loader (``io.materials``) and the Blender material reader do with a normal map
(docs/design/formulas.md, conventions): memory always holds unit OpenGL (+Y up) normals.
"""

from __future__ import annotations

import numpy as np

from ..errors import MatMorpherError

__all__ = ["decode_normals", "height_gradient_rows_cols", "detect_normal_convention",
           "integrate_normals_frankot_chellappa", "normals_from_height"]


def decode_normals(pixels: np.ndarray, is_float: bool, path: str = "normal map") -> tuple[np.ndarray, list[str]]:
    """Stored normal-map pixels to unit vectors (convention unchanged).

    Integer files hold ``(n + 1) / 2``; float files either that or raw vectors
    (recognised by negative values). Two-channel maps get ``z = sqrt(1 - x² - y²)``;
    zero-length texels become +Z, normals pointing into the surface are lifted
    (|z|).

    Parameters
    ----------
    pixels : (H, W, C) ndarray
        The file's pixels, C >= 2.
    is_float : bool
        The file stores floats (EXR, float TIFF).
    path : str
        The file, for the notes and the error message.

    Returns
    -------
    normals : (H, W, 3) float32 ndarray
        Unit normals in the file's convention.
    notes : list of str
        What was assumed (two channels, zero-length texels), for the load report.

    Raises
    ------
    MatMorpherError
        One-channel pixels (a height or grey map named "normal").
    """
    notes: list[str] = []
    c = pixels.shape[2]
    if c == 1:
        raise MatMorpherError(f"{path}: a one-channel image cannot be a normal map; "
                              f"pass it as the height map instead")
    xy_or_xyz = pixels[:, :, : min(c, 3)]
    raw = is_float and float(np.min(xy_or_xyz)) < -0.01
    v = xy_or_xyz if raw else xy_or_xyz * 2.0 - 1.0
    if c == 2 or (c >= 3 and float(np.abs(pixels[:, :, 2]).max()) == 0.0 and not raw):
        xy = v[:, :, :2]
        z = np.sqrt(np.clip(1.0 - (xy * xy).sum(axis=2), 0.0, 1.0))
        v = np.concatenate([xy, z[:, :, None]], axis=2)
        notes.append(f"{path}: two-channel normal map, z reconstructed")
    length = np.linalg.norm(v, axis=2)
    # Under 0.1 the stored vector is quantisation noise around (0, 0, 0): it has no usable direction.
    zero = length < 0.1
    if zero.any():
        notes.append(f"{path}: {int(zero.sum())} zero-length normals replaced by +Z")
        v = np.where(zero[:, :, None], np.array([0, 0, 1], np.float32), v)
        length = np.where(zero, 1.0, length)
    n = (v / length[:, :, None]).astype(np.float32)
    # Normals pointing into the surface are invalid in tangent space; lift them onto the horizon.
    if (n[:, :, 2] < 0).any():
        n[:, :, 2] = np.abs(n[:, :, 2])
    return n, notes


def height_gradient_rows_cols(height: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Central differences (wrap-around) of a height map, in height units per texel.

    Parameters
    ----------
    height : (H, W) ndarray

    Returns
    -------
    (d/d_col, d/d_row) : two (H, W) float arrays
    """
    gx = 0.5 * (np.roll(height, -1, axis=1) - np.roll(height, 1, axis=1))
    gr = 0.5 * (np.roll(height, -1, axis=0) - np.roll(height, 1, axis=0))
    return gx, gr


def _corr(a: np.ndarray, b: np.ndarray) -> float:
    a = a.ravel().astype(np.float64) - a.mean()
    b = b.ravel().astype(np.float64) - b.mean()
    d = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / d) if d > 0 else 0.0


def detect_normal_convention(normal: np.ndarray, height: np.ndarray | None) -> tuple[str, float]:
    """Guess the convention of a decoded normal map.

    With a height map: an OpenGL (+Y up) normal has n_y ∝ -dh/dv = +dh/d_row, so
    ``corr(n_y, dh/d_row) > 0``; DirectX flips the sign. Without one: the gradient
    field (-n_x/n_z, -n_y/n_z) of the right convention is integrable, the wrong one
    has a large curl; compare the two curls.

    Parameters
    ----------
    normal : (H, W, 3) ndarray
        Unit normals as decoded by :func:`decode_normals`.
    height : (H, W) ndarray or None
        The material's height map, when it has one.

    Returns
    -------
    (str, float)
        ``"opengl"`` or ``"directx"``, and a confidence in [0, 1] (0: no evidence either way).
    """
    n, h = _downsample_for_analysis(normal, height)
    if h is not None and float(h.std()) > 1e-6:
        _, gr = height_gradient_rows_cols(h)
        c = _corr(n[:, :, 1], gr)
        if abs(c) > 0.02:
            return ("opengl" if c > 0 else "directx"), abs(c)
    # The curl lives in the finest scales, which averaging would erase: use full-resolution texels
    # (a central crop keeps the cost bounded on 4K/8K maps).
    rows, cols = normal.shape[:2]
    r0, c0 = max(0, (rows - 1024) // 2), max(0, (cols - 1024) // 2)
    n = normal[r0:r0 + 1024, c0:c0 + 1024]
    nz = np.clip(n[:, :, 2], 0.05, None)
    p = -n[:, :, 0] / nz              # dh/d_col
    q_gl = n[:, :, 1] / nz            # dh/d_row for OpenGL (dh/dv = -n_y/n_z, v = -row)

    def curl(q: np.ndarray) -> float:
        dq_dcol = 0.5 * (np.roll(q, -1, 1) - np.roll(q, 1, 1))
        dp_drow = 0.5 * (np.roll(p, -1, 0) - np.roll(p, 1, 0))
        return float(np.mean(np.abs(dq_dcol - dp_drow)))

    c_gl, c_dx = curl(q_gl), curl(-q_gl)
    total = c_gl + c_dx
    if total <= 0:
        return "opengl", 0.0
    return ("opengl" if c_gl <= c_dx else "directx"), abs(c_dx - c_gl) / total


def _downsample_for_analysis(normal, height, max_size=512):
    h_, w_ = normal.shape[:2]
    step = max(1, int(np.ceil(max(h_, w_) / max_size)))
    if step == 1:
        return normal, height
    n = normal[: h_ // step * step, : w_ // step * step].reshape(h_ // step, step, w_ // step, step, 3).mean(axis=(1, 3))
    hh = None
    if height is not None and height.shape == normal.shape[:2]:
        hh = height[: h_ // step * step, : w_ // step * step].reshape(h_ // step, step, w_ // step, step).mean(axis=(1, 3))
    return n, hh


def integrate_normals_frankot_chellappa(normal: np.ndarray) -> np.ndarray:
    """Height from an OpenGL normal map by Frankot–Chellappa FFT integration, min-max normalised to [0, 1].

    The gradient (dh/d_col, dh/d_row) = (-n_x/n_z, +n_y/n_z) is projected onto the
    integrable (periodic) fields in the Fourier domain. Heights are relative: the
    scale of a normal map's relief is unknown, hence the normalisation.

    Parameters
    ----------
    normal : (H, W, 3) ndarray
        Unit OpenGL normals.

    Returns
    -------
    (H, W) float32 ndarray
        Heights in [0, 1] (0.5 everywhere for a flat map).
    """
    nz = np.clip(normal[:, :, 2].astype(np.float64), 0.05, None)
    p = -normal[:, :, 0] / nz
    q = normal[:, :, 1] / nz
    rows, cols = p.shape
    wx = 2 * np.pi * np.fft.fftfreq(cols)[None, :]
    wy = 2 * np.pi * np.fft.fftfreq(rows)[:, None]
    # Spectral derivative of the central difference used elsewhere would be i·sin(w); i·w is the
    # classic choice and matches smooth fields best.
    denom = wx ** 2 + wy ** 2
    denom[0, 0] = 1.0
    hf = (-1j * wx * np.fft.fft2(p) - 1j * wy * np.fft.fft2(q)) / denom
    hf[0, 0] = 0.0
    h = np.real(np.fft.ifft2(hf))
    lo, hi = h.min(), h.max()
    if hi - lo < 1e-12:
        return np.full(p.shape, 0.5, np.float32)
    return ((h - lo) / (hi - lo)).astype(np.float32)


def normals_from_height(height: np.ndarray, strength: float = 8.0) -> np.ndarray:
    """OpenGL normals of a height map (central differences, wrap-around).

    Parameters
    ----------
    height : (H, W) ndarray
    strength : float
        Relief: texels per unit height.

    Returns
    -------
    (H, W, 3) float32 ndarray
        Unit normals.
    """
    gx, gr = height_gradient_rows_cols(height.astype(np.float32))
    n = np.stack([-strength * gx, strength * gr, np.ones_like(gx)], axis=2)
    return (n / np.linalg.norm(n, axis=2, keepdims=True)).astype(np.float32)
