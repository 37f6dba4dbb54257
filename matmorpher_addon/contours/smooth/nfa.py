# SPDX-License-Identifier: GPL-3.0-or-later
"""The a-contrario statistics of the smooth contour detector (§2.7, §2.11): the Gaussian tail
with Winitzki's erf as the reference computes it, the number of tests, and the minimal length L_min."""

from __future__ import annotations

import math

import numpy as np

from .constants import LOG10_NFA_UNDERFLOW, NT_CURV, SQRT2, W_MAX, WINITZKI_A

__all__ = ["log10_p_upper", "mod2pi", "log10_nt", "minimal_length"]


def log10_p_upper(z: np.ndarray) -> np.ndarray:
    """log10 of 1 − Φ(z) with Winitzki's erf, as the reference computes it (-307 on underflow)."""
    z = np.asarray(z, dtype=np.float64)
    x = z / SQRT2
    x2 = x * x
    ax2 = WINITZKI_A * x2
    with np.errstate(over="ignore", invalid="ignore"):
        e = np.exp(-x2 * (4.0 / math.pi + ax2) / (1.0 + ax2))
        erf = np.sign(x) * np.sqrt(1.0 - e)
        p = 0.5 * (1.0 - erf)
        out = np.where(p > 0.0, np.log10(np.where(p > 0.0, p, 1.0)), LOG10_NFA_UNDERFLOW)
    return out


def mod2pi(x: np.ndarray) -> np.ndarray:
    """``np.mod(x, 2π)`` for x in [−2π, 2π] (differences of two atan2 angles), the same values
    (up to the sign of zero) at a tenth of the cost."""
    two_pi = 2.0 * math.pi
    return np.where(x < 0.0, x + two_pi, np.where(x >= two_pi, x - two_pi, x))


def log10_nt(xy_size: float, length: np.ndarray) -> np.ndarray:
    """log10 of the number of tests NT = (XY)^{3/2}·4.6232·L²·6 of §2.11.

    Parameters
    ----------
    xy_size : float
        X·Y of the image (scaled by ε^(−2/3) to test against ε instead of 1).
    length : ndarray
        The pieces' lengths L, in pixels.

    Returns
    -------
    ndarray
        log10 NT per piece.
    """
    return 1.5 * math.log10(xy_size) + math.log10(NT_CURV * 6.0) + 2.0 * np.log10(np.maximum(length, 1e-300))


def minimal_length(width: int, height: int) -> int:
    """L_min of §2.7: one more than the shortest length whose best possible piece is meaningful.

    Parameters
    ----------
    width, height : int
        Size of the image the detector runs on (padded size when wrapping).

    Returns
    -------
    int
        The smallest index span k − i of a piece that is tried (14 for 1024²).
    """
    xy = float(width) * float(height)
    for L in range(1, 100000):
        n = L * W_MAX
        z = (n * n / 2.0) / math.sqrt(n * n * (2.0 * n + 1.0) / 12.0)
        if float(log10_nt(xy, np.array(float(L)))) + float(log10_p_upper(np.array(z))) < 0.0:
            return L + 1
    raise RuntimeError("no minimal length")  # pragma: no cover
