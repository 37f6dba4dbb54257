# SPDX-License-Identifier: GPL-3.0-or-later
"""The settings of a morph frame (:class:`MorphSettings`) and their choices. Uses no bpy.

Modes (Gauthier et al. 2021, §6.1 ablation): ``linear`` (per-texel lerp, no warp), ``warp``
(transport, plain blends), ``full`` (transport + histogram-aware albedo §5.1 + squared
roughness + normal reorientation §5.2). docs/design/formulas.md holds the formulas.
"""

from __future__ import annotations

from dataclasses import dataclass

from ...shaders import morph_programs as programs
from ..errors import MatMorpherError
from . import resample

__all__ = ["MorphSettings", "MODES", "COLOR_SPACES", "TRANSITIONS", "INVERSES"]

MODES = programs.MODES
"""the morph modes: "full", "warp", "linear"."""
COLOR_SPACES = programs.COLOR_SPACES
"""the albedo's blend spaces of the full mode: "rgb", "ycbcr"."""
TRANSITIONS = programs.TRANSITIONS
"""how the full mode blends over the surface: "height", "uniform"."""
INVERSES = ("raster", "fixed_point")
"""the inverse warps: the rasterised exact inverse, or the fixed-point iteration."""


@dataclass
class MorphSettings:
    """How a frame is morphed (docs/design/formulas.md; the options of ``matmorpher morph``).

    Raises
    ------
    MatMorpherError
        On construction, a value outside the choices below (:data:`MODES`, :data:`TRANSITIONS`,
        :data:`COLOR_SPACES`, ``resample.FILTERS``, :data:`INVERSES`), a transition width outside
        (0, 1], negative ``fixed_point_iterations`` or ``tile_rows`` < 1.
    """

    mode: str = "full"
    """"full" | "warp" | "linear"."""
    transition: str = "height"
    """How the full mode blends over the surface: "height" (the default: each texel changes from A to
    B around its own time, B's raised structures emerging out of A — a front instead of a double
    image, :mod:`.transition`) | "uniform" (the paper's blend: ratio α at every texel)."""
    transition_width: float = programs.TRANSITION_WIDTH
    """The "height" transition's width w in α: each texel changes while α crosses an interval of length w."""
    color_space: str = "ycbcr"
    """"ycbcr" (the default: luma histogram-blended, chroma mixed linearly, so every chroma is a
    convex combination of the inputs' — no invented colours) | "rgb" (each channel on its own,
    the paper's Algorithm 1 as written: chroma may leave the inputs' hull)."""
    filter: str = resample.DEFAULT_FILTER
    """Reconstruction filter of the fetches of A and B (``resample.FILTERS``): "bicubic_sharp" (Keys
    a = −1, deringed; the default), "bicubic" (a = −0.75), "catmull_rom", "lanczos3", or "bilinear"
    (what the live node group does)."""
    inverse: str = "raster"
    """"raster" (exact f_S⁻¹, the bake default) | "fixed_point" (what the Blender UV path uses)."""
    wrap: bool = True
    """The materials tile: Repeat sampling, wrap-around Sobel, the grid's shifted copies."""
    fixed_point_iterations: int = 16
    """Steps of the fixed-point inverse (``inverse="fixed_point"``), ≥ 0."""
    tile_rows: int | None = None
    """Rows per tile of the NumPy evaluation (None: max(32, 65536 // W)); no effect on results."""
    threads: int | None = None
    """Worker threads of the NumPy evaluation (None: min(2, CPUs) or $MATMORPHER_THREADS);
    no effect on results."""

    def __post_init__(self):
        if self.mode not in MODES:
            raise MatMorpherError(f"morph mode {self.mode!r} is not one of {', '.join(MODES)}; pick one of them")
        if self.transition not in TRANSITIONS:
            raise MatMorpherError(f"transition {self.transition!r} is not one of {', '.join(TRANSITIONS)}")
        if not 0.0 < float(self.transition_width) <= 1.0:
            raise MatMorpherError(f"transition width {self.transition_width} must be in (0, 1]")
        if self.color_space not in COLOR_SPACES:
            raise MatMorpherError(f"colour space {self.color_space!r} is not one of {', '.join(COLOR_SPACES)}")
        if self.filter not in resample.FILTERS:
            raise MatMorpherError(f"filter {self.filter!r} is not one of {', '.join(resample.FILTERS)}")
        if self.inverse not in INVERSES:
            raise MatMorpherError(f"inverse warp {self.inverse!r} is not one of {', '.join(INVERSES)}")
        if int(self.fixed_point_iterations) < 0:
            raise MatMorpherError("fixed_point_iterations must be 0 or more")
        if self.tile_rows is not None and int(self.tile_rows) < 1:
            raise MatMorpherError("tile_rows must be 1 or more (or None for automatic)")
