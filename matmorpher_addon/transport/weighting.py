# SPDX-License-Identifier: GPL-3.0-or-later
"""The two weightings of the transport's data term, as strategies of the outer iterations. Uses no bpy.

``TransportSettings.weighting`` chooses how the fit term weighs each point's k
neighbours and, with it, the rules around every solve (the objective and both weightings are
written out in ``docs/design/formulas.md``, "Transport grid"):

- :class:`Normalized` (the default): normalised per-point weights with a confidence,
  reverse correspondences, coarse-to-fine iterations, the boundary constraints made
  exact after each solve, every step projected onto the α-path bounds, the optional
  distortion energy.
- :class:`Authors`: the authors' program reproduced faithfully: their multiplicative
  weights, δ = ⌊t/T⌋ (the grid stays at rest until the last iteration, so an unchanged
  system is not solved again), every solve exact, nothing projected (their grids fold).

:func:`weighting` gives the strategy of a settings object; :mod:`.solve` asks it instead
of branching on the name.
"""

from __future__ import annotations

import logging

import numpy as np

from .. import jit
from . import weighting_jit

log = logging.getLogger(__name__)

__all__ = ["Weighting", "Normalized", "Authors", "weighting", "pair_weights"]


def pair_weights(d: np.ndarray, settings, scale: float = 1.0) -> np.ndarray:
    """Per-neighbour weights w_ij (n, k) of the data term, by ``settings.weighting``.

    Parameters
    ----------
    d : (n, k) ndarray
        Distances of each moved point to its k nearest targets (UV).
    settings : TransportSettings
    scale : float
        Factor of the normalised weights (point subsampling, reference points).

    Returns
    -------
    (n, k) float64 ndarray
    """
    return weighting(settings).weights(d, scale)


class Weighting:
    """What the outer iterations do that depends on the weighting (see the module docstring)."""

    name = ""
    coarse_to_fine = True
    """the first iterations may run on a point subsample and a coarser grid."""
    reverse_pairs = True
    """every target point also pulls its nearest moved point."""
    projects = True
    """each solution is made exact on the boundary and each step projected onto the α-path bounds."""

    def __init__(self, settings):
        self.settings = settings
        self._last_key = None

    def weights(self, d: np.ndarray, scale: float = 1.0) -> np.ndarray:
        raise NotImplementedError

    def delta(self, t: int, T: int) -> float:
        """The fraction δ of the way to the iteration's solution the grid moves."""
        return t / T

    def unchanged(self, fp: np.ndarray) -> bool:
        """Whether the moved points are those of the previous iteration (its system needs no new solve)."""
        return False

    def data_term(self, d, j, Qx, Qy, Q2, scale: float) -> tuple[np.ndarray, np.ndarray, float]:
        """Per point: the total weight W, the weighted centroid C of its neighbours and Σ w q² (the
        energy's constant), the data term reduced to one target per point."""
        wij = self.weights(d, scale)
        W = wij.sum(axis=1, dtype=np.float64)
        Wsafe = np.where(W > 0, W, 1.0)
        C = np.stack([(wij * Qx[j]).sum(1), (wij * Qy[j]).sum(1)], axis=1) / Wsafe[:, None]
        return W, C, float((wij * Q2[j]).sum())

    def repair_rounds(self, t: int, T: int) -> int:
        s = self.settings
        return 0 if (t < T and not s.repair_each_iteration) else int(s.repair_rounds)

    def solve_options(self, t: int, T: int, coarse: bool, rnd: int, coarse_upto: int) -> tuple[float, bool]:
        """(residual reduction, refresh the multigrid hierarchy) of one linear solve: intermediate
        iterations stop early and reuse the preconditioner; the last one solves to ``tol``."""
        s = self.settings
        reduction = 0.0 if t == T else (max(s.intermediate_reduction, s.coarse_reduction) if coarse
                                        else s.intermediate_reduction)
        return reduction, (t == T or t % 3 == 1 or rnd > 0 or t == coarse_upto + 1)


class Normalized(Weighting):
    """exp(−d²/κ) max(ε, d)^(s−2), normalised over each point's k neighbours, times a confidence."""

    name = "normalized"

    def weights(self, d: np.ndarray, scale: float = 1.0) -> np.ndarray:
        s = self.settings
        d2 = (d * d).astype(np.float32)   # weights need no double precision; float32 exp/log are twice as fast
        w = np.exp(-d2 / s.kernel + 0.5 * (s.s - 2.0) * np.log(np.maximum(s.eps * s.eps, d2)))
        tot = w.sum(axis=1, keepdims=True)
        tot[tot == 0] = 1.0
        d1 = d[:, :1] if d.shape[1] == 1 else d.min(axis=1, keepdims=True)
        conf = (np.minimum(1.0, (np.maximum(s.eps, d1) / s.confidence_scale) ** (s.s - 2.0))
                * np.exp(-(d1 ** 2) / s.kernel))
        return (w * ((s.data_weight * scale) * conf / tot)).astype(np.float64)

    def data_term(self, d, j, Qx, Qy, Q2, scale: float):
        s = self.settings
        if jit.available():
            try:
                W, Cx, Cy, const_raw = jit.call(weighting_jit.data_term, d, j, Qx, Qy, Q2, float(s.kernel),
                                                float(s.s), float(s.eps), float(s.confidence_scale),
                                                float(s.data_weight * scale))
                return W, np.stack([Cx, Cy], axis=1), const_raw
            except jit.KernelFailure as exc:
                jit.fall_back(log, "transport", exc)
        return super().data_term(d, j, Qx, Qy, Q2, scale)


class Authors(Weighting):
    """The authors' program: r = exp(−d²/κ) (d² + ε)^((s−2)/2) multiplying each fit row, squared."""

    name = "authors"
    coarse_to_fine = False
    reverse_pairs = False
    projects = False

    def weights(self, d: np.ndarray, scale: float = 1.0) -> np.ndarray:
        s = self.settings
        d2 = (d * d).astype(np.float32)
        # r squared: one exp for both factors
        return np.exp(-2.0 * d2.astype(np.float64) / s.kernel + (s.s - 2.0) * np.log(d2.astype(np.float64) + s.eps))

    def delta(self, t: int, T: int) -> float:
        return t // T

    def unchanged(self, fp: np.ndarray) -> bool:
        # the integer step leaves the grid at rest until the last iteration: the same system again
        key = fp.tobytes()
        same = key == self._last_key
        self._last_key = key
        return same

    def repair_rounds(self, t: int, T: int) -> int:
        return 0

    def solve_options(self, t, T, coarse, rnd, coarse_upto):
        return 0.0, True


def weighting(settings) -> Weighting:
    """The strategy of ``settings.weighting`` (a new one per solve: :class:`Authors` keeps state).

    Parameters
    ----------
    settings : TransportSettings

    Returns
    -------
    Weighting
        :class:`Normalized` or :class:`Authors`.
    """
    return {"normalized": Normalized, "authors": Authors}[settings.weighting](settings)
