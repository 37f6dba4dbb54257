# SPDX-License-Identifier: GPL-3.0-or-later
"""Random soft α maps that tile, for growing a data set from one pair (``matmorpher amplify``). Uses no bpy.

An α map drives a spatially varying morph (paper §5.3): where α is 0 the texel is
A's, where it is 1 it is B's. For material-database amplification (paper §2, §8) one
pair gives many samples by drawing many α maps. Each map here is

    α(u, v) = smoothstep(t − w, t + w, n(u, v)),

with ``n`` a two-octave periodic value noise on the unit torus (``io.procedural.PeriodicNoise``:
a lattice of ``cells`` × ``cells`` random values with C1 interpolation, plus an octave of
twice the frequency at half the amplitude), normalised to [0, 1] over the map, ``t`` a
threshold drawn between the 30th and 70th percentiles of ``n`` (so both materials show,
in proportions that vary from map to map) and ``w`` = ``softness`` (in units of n's range)
the half-width of the transition. Why these choices:

- *tileable*: the noise is periodic on the unit square and evaluated at texel centres,
  so the map wraps without a seam, like the materials it blends;
- *soft-edged*: the README asks for smooth α maps (a hard edge makes the displaced grid
  fold); the steepest slope is bounded by the noise's (resolution-independent, in UV) and
  the smoothstep's 1.5 / (2w);
- *seeded*: a map is a pure function of (shape, seed, cells, softness), so a rerun or
  another worker draws the very same map; the texel values are quantised to the levels of a
  16-bit PNG, so the ``alpha.png`` written beside a sample loses nothing (``matmorpher amplify`` bakes
  with the map read back from that file).
"""

from __future__ import annotations

import numpy as np

from ..io.procedural import PeriodicNoise

__all__ = ["random_alpha_map", "quantise16"]


def quantise16(alpha: np.ndarray) -> np.ndarray:
    """α rounded to the 65,536 levels of a 16-bit PNG (what ``save_map(..., "png16")`` stores).

    Parameters
    ----------
    alpha : ndarray
        Values in [0, 1].

    Returns
    -------
    float32 ndarray
        ``round(α · 65535) / 65535``.
    """
    return (np.round(np.clip(alpha, 0.0, 1.0) * 65535.0) / 65535.0).astype(np.float32)


def random_alpha_map(shape: tuple[int, int], seed: int, *, cells: int = 3, softness: float = 0.2) -> np.ndarray:
    """One seeded, tileable, soft-edged random α map (see the module docstring).

    Parameters
    ----------
    shape : (int, int)
        (H, W) of the working grid.
    seed : int
        Any non-negative integer; equal seeds give equal maps.
    cells : int
        Lattice cells of the coarse noise octave per side (larger: smaller blobs).
    softness : float
        Half-width of the transition, in units of the noise's range, in (0, 0.5].

    Returns
    -------
    (H, W) float32 ndarray
        Values in [0, 1], quantised to 16 bits (:func:`quantise16`).
    """
    h, w = (int(shape[0]), int(shape[1]))
    if h < 1 or w < 1:
        raise ValueError(f"α map shape {shape}: both sides must be 1 or more")
    if not 0.0 < softness <= 0.5:
        raise ValueError(f"softness {softness}: use a value in (0, 0.5]")
    rng = np.random.default_rng(int(seed))
    octaves = [PeriodicNoise(rng, cells * 2 ** o) for o in range(2)]
    u = ((np.arange(w) + 0.5) / w).astype(np.float32)
    v = ((np.arange(h) + 0.5) / h).astype(np.float32)
    n = sum((0.5 ** o) * noise(u, v) for o, noise in enumerate(octaves))
    lo, hi = float(n.min()), float(n.max())
    n = (n - lo) / max(hi - lo, 1e-12)
    t = float(np.quantile(n, rng.uniform(0.3, 0.7)))
    x = np.clip((n - (t - softness)) / (2.0 * softness), 0.0, 1.0)
    return quantise16(x * x * (3.0 - 2.0 * x))
