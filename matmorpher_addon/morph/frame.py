# SPDX-License-Identifier: GPL-3.0-or-later
"""One morph frame M_α of two materials along a transport grid (Gauthier et al. 2021, §5.3). Uses no bpy.

:func:`morph_frame` evaluates :func:`shaders.morph_programs.morph_texel` over every output
texel q with the NumPy op set (:mod:`.numpy_ops`, :mod:`.evaluate_program`): p₁ = f_S⁻¹(q)
from :mod:`.inverse_warp`, α = α_S(p₁), p₂ = f(p₁) (:func:`frame_points`), reading the images
of :func:`.precomputation.precompute` — the same programs the Blender node groups are traced
from. :func:`program_inputs` assembles those images and tables for either backend.
Settings: :class:`.settings.MorphSettings`. Method: docs/design/formulas.md, "Warp and its inverse".
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass

import numpy as np

from ...shaders import morph_programs as programs
from ...shaders.ops import LUT_SIZE
from .. import notices
from ..coords import texel_centres_uv
from ..errors import MatMorpherError
from ..material import Material, MaterialInfo
from ..progress import Progress, check, sub_range
from ..transport.grid_geometry import evaluate_grid, evaluate_grid_triangulated
from . import histogram_blend
from . import inverse_warp as iw
from .evaluate_program import evaluate
from .numpy_ops import NumpyOps
from .precomputation import MaterialPrecomputation, frame_bounds, precompute
from .settings import COLOR_SPACES, INVERSES, MODES, TRANSITIONS, MorphSettings

log = logging.getLogger(__name__)

# MorphSettings, MaterialPrecomputation, precompute and frame_bounds are defined in .settings and
# .precomputation; they are the arguments of a frame, so a caller of morph_frame finds them here too.
__all__ = ["morph_frame", "frame_points", "FrameReport", "program_inputs", "pair_program_inputs", "prepare_alpha",
           "displacement_image", "warp_image", "MorphSettings", "MaterialPrecomputation", "precompute",
           "frame_bounds", "MODES", "COLOR_SPACES", "TRANSITIONS", "INVERSES"]

F32 = np.float32


def prepare_alpha(alpha, shape: tuple[int, int], *, wrap: bool = True) -> float | np.ndarray:
    """α as a float in [0, 1] or an (H, W) float32 map on the working grid.

    Out-of-range values are clamped and a map of another size is resampled
    (anti-aliased), each with a warning.

    Parameters
    ----------
    alpha : float or array_like
        A value, or a greyscale map over A's domain.
    shape : (int, int)
        (H, W) of the working grid.
    wrap : bool
        Tileable: the resampling wraps around the borders.

    Returns
    -------
    float or (H, W) float32 ndarray

    Raises
    ------
    MatMorpherError
        NaN/Inf, or a map that is not a greyscale image.
    """
    checked = iw.check_alpha(alpha)  # the one validation: numbers, NaN, shape, range
    if np.ndim(checked) == 0:
        return checked
    m = checked
    if m.shape != tuple(shape):
        from ..io.materials import resample_image

        notices.warn(f"alpha map is {m.shape[1]}x{m.shape[0]}, the materials {shape[1]}x{shape[0]}; "
                     f"resampled to the materials' size", stacklevel=3)
        m = np.clip(resample_image(m, tuple(shape), wrap=wrap), F32(0), F32(1))
    return np.ascontiguousarray(m, F32)


#: Texels per band of :func:`displacement_image` (its float32 temporaries are a few times this).
DISPLACEMENT_BAND_TEXELS = 1 << 20


def displacement_image(target: np.ndarray, shape: tuple[int, int],
                       structures: tuple[np.ndarray, np.ndarray] | None = None, *, wrap: bool = True) -> np.ndarray:
    """The ``warp`` image of the op protocol: f(q) − q at the texel centres of ``shape``, and τ(q).

    Textures store the displacement, not the absolute position (docs/design/formulas.md, "Grid target convention").

    Parameters
    ----------
    target : (N, N, 2) ndarray
        The transport grid (bilinear f).
    shape : (int, int)
        (H, W) of the image.
    structures : (ndarray, ndarray), optional
        A's and B's structure signals (:meth:`MaterialPrecomputation.structure`, on one grid:
        ``shape`` or a coarser one, :func:`.transition.signal_shape`): the third channel then
        holds the "height" transition's times τ (:func:`.transition.transition_times`, from the
        signals resampled to ``shape`` when they are coarser), else 0.
    wrap : bool
        The materials tile (B's signal is sampled with Repeat).

    Returns
    -------
    (H, W, 3) float32 ndarray
        (du, dv, τ or 0).
    """
    from .transition import transition_times

    H, W = shape
    out = np.zeros((H, W, 3), F32)
    sa, sb = structures if structures is not None else (None, None)
    if sa is not None and (sa.shape != (H, W) or sb.shape != (H, W)):
        # signals on their capped grid (transition.signal_shape): smooth, so bilinear is enough
        from ..io.materials import resample_image

        sa, sb = (resample_image(np.asarray(x, F32), (H, W), wrap=wrap) for x in (sa, sb))
    band = max(1, DISPLACEMENT_BAND_TEXELS // max(W, 1))
    for r0 in range(0, H, band):  # bands of rows: f and its temporaries never exist for the whole image
        r1 = min(H, r0 + band)
        uv = texel_centres_uv(H, W, rows=(r0, r1)).astype(F32)
        f = evaluate_grid(target, uv)
        out[r0:r1, :, :2] = f - uv
        if sa is not None:
            out[r0:r1, :, 2] = transition_times(sa[r0:r1], sb, f, wrap=wrap)
    return out


def warp_image(pre_a: MaterialPrecomputation, pre_b: MaterialPrecomputation, target: np.ndarray,
               config: programs.MorphConfig) -> np.ndarray:
    """:func:`displacement_image` of ``target`` on A's grid, with τ when ``config`` is structured.

    Kept with A's precomputation for the last few (B, transport) pairs, so the frames of a sequence
    compute it once.
    """
    t = np.ascontiguousarray(target, np.float64)
    key = (id(pre_b), t.shape, hash(t.tobytes()), bool(config.structured), bool(config.wrap))

    def compute() -> np.ndarray:
        structures = (pre_a.structure(), pre_b.structure()) if config.structured else None
        return displacement_image(t, pre_a.shape, structures, wrap=config.wrap)

    return pre_a.cached_warp_image(key, pre_b, compute)


def program_inputs(pre_a: MaterialPrecomputation, pre_b: MaterialPrecomputation, config: programs.MorphConfig,
                   *, target: np.ndarray | None = None, alpha_map: np.ndarray | None = None,
                   ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], programs.MorphConfig]:
    """Images, lookup tables and the config (with the height factors) for the ``shaders`` programs.

    One source for both backends: the NumPy bake uses it, and the Blender node
    groups pack the same arrays as float images.

    Parameters
    ----------
    pre_a, pre_b : MaterialPrecomputation
        :func:`precompute` of A and B.
    config : shaders.morph_programs.MorphConfig
        Mode, colour space, wrap.
    target : (N, N, 2) ndarray, optional
        Adds the ``warp`` displacement image (modes other than ``linear``), with the "height"
        transition's times τ in its third channel when ``config.structured``.
    alpha_map : (H, W) ndarray, optional
        Adds the ``alpha`` image (its value in all three channels).

    Returns
    -------
    images : dict
        Protocol image name (``"A.rmh"``, ``"warp"``, ...) -> (H, W, 3) float32.
    luts : dict
        Table name (``"A.lut_rgb"``, ``"T"``, ...) -> an (N, 3) or (N,) float32 table (N = ``LUT_SIZE``).
    config : MorphConfig
        ``config`` with the height factors h_A, h_B set.
    """
    config = dataclasses.replace(config, height_factor_a=pre_a.height_factor.factor,
                                 height_factor_b=pre_b.height_factor.factor)
    images = {**pre_a.images("A", config), **pre_b.images("B", config)}
    luts = {**pre_a.luts("A", config), **pre_b.luts("B", config)}
    if config.mode == "full":
        luts["T"] = histogram_blend.t_table(LUT_SIZE)
    if target is not None and config.mode != "linear":
        images["warp"] = warp_image(pre_a, pre_b, target, config)
    if alpha_map is not None:
        images["alpha"] = np.repeat(np.asarray(alpha_map, F32)[..., None], 3, axis=2)
    return images, luts, config


def pair_program_inputs(a: Material, b: Material, config: programs.MorphConfig, *, target: np.ndarray | None = None,
                        progress: Progress | None = None,
                        ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], programs.MorphConfig]:
    """:func:`precompute` A and B in ``config``'s colour space, then :func:`program_inputs`.

    What the Blender morph material packs as float images (the node groups run the same
    ``shaders`` programs on them as the NumPy bake).

    Parameters
    ----------
    a, b : Material
        The two materials, on the same texel grid.
    config : shaders.morph_programs.MorphConfig
        Mode, colour space and wrap of the programs.
    target : (N, N, 2) array, optional
        The transport grid; adds the ``warp`` displacement image (modes other than ``linear``).
    progress : Progress, optional
        ``progress(fraction, message)``; A takes the first half, B the second; False cancels.

    Returns
    -------
    images, luts, config
        As :func:`program_inputs`: the config carries the height factors h_A, h_B.

    Raises
    ------
    Cancelled
        When ``progress`` returns False.
    """
    pre_a = precompute(a, color_spaces=(config.color_space,), wrap=config.wrap, progress=sub_range(progress, 0.0, 0.5))
    pre_b = precompute(b, color_spaces=(config.color_space,), wrap=config.wrap, progress=sub_range(progress, 0.5, 1.0))
    return program_inputs(pre_a, pre_b, config, target=target)


@dataclass
class FrameReport:
    """Timings of one :func:`morph_frame` call (seconds), filled in when the caller passes one."""

    inverse_s: float = 0.0
    """the inverse warp (with the raster inverse it also interpolates p₂ = f(p₁))"""
    warp_s: float = 0.0
    """p₂ = f(p₁) evaluated afterwards (fixed-point inverse; 0 when the raster gave it)"""
    shade_s: float = 0.0
    total_s: float = 0.0
    inverse_cpu_s: float = 0.0
    """CPU seconds of this process (all threads) in each stage: on a loaded machine the
    wall clock measures the neighbours, the CPU time the work."""
    warp_cpu_s: float = 0.0
    shade_cpu_s: float = 0.0
    total_cpu_s: float = 0.0



def frame_points(target: np.ndarray, alpha, shape: tuple[int, int], settings: MorphSettings,
                 *, report: FrameReport | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Where each output texel q of a frame fetches A and B: p₁ = f_S⁻¹(q) and p₂ = f(p₁) (paper §5.3).

    Parameters
    ----------
    target : (N, N, 2) ndarray
        The transport grid.
    alpha : float or (H, W) ndarray
        α or the α_S map (already :func:`prepare_alpha`-ed).
    shape : (int, int)
        (H, W) of the frame.
    settings : MorphSettings
        ``mode`` (``linear``: p₁ = p₂ = q), ``inverse``, ``wrap``, ``fixed_point_iterations``.
    report : FrameReport, optional
        Filled with the inverse's and the forward warp's timings.

    Returns
    -------
    p1, p2 : (H, W, 2) float32 ndarrays
        UV points (Blender's convention, v up).
    """
    H, W = shape
    report = report if report is not None else FrameReport()
    t0 = time.perf_counter()
    c0 = time.process_time()
    if settings.mode == "linear":
        p1 = texel_centres_uv(H, W).astype(F32)
        return p1, p1
    p2 = None
    if settings.inverse == "raster":
        # p2 = f(p1) as a second rasterised attribute: the same triangles, exact at α = 1
        # (~1e-5 texel), and cheaper than evaluating f at every p1 afterwards
        res = iw.rasterize_inverse(target, alpha, shape, wrap=settings.wrap, forward=True)
        p1, p2 = res.p1, res.p2
    else:
        p1 = iw.fixed_point_inverse(target, alpha, shape, iterations=settings.fixed_point_iterations,
                                    wrap=settings.wrap)
    report.inverse_s = time.perf_counter() - t0
    report.inverse_cpu_s = time.process_time() - c0
    t1 = time.perf_counter()
    c1 = time.process_time()
    p1 = np.asarray(p1, F32)
    # p2 with the interpolant the inverse inverted: triangles for the rasteriser,
    # bilinear for the fixed point (so α = 1 returns B exactly in both)
    if p2 is not None:
        p2 = np.asarray(p2, F32)
    elif settings.inverse == "raster":
        p2 = evaluate_grid_triangulated(target, p1)
    else:
        p2 = evaluate_grid(target, p1)
    report.warp_s = time.perf_counter() - t1
    report.warp_cpu_s = time.process_time() - c1
    return p1, p2



def morph_frame(a: Material, b: Material, target: np.ndarray, alpha, settings: MorphSettings | None = None,
                pre_a: MaterialPrecomputation | None = None, pre_b: MaterialPrecomputation | None = None,
                *, progress: Progress | None = None, report: FrameReport | None = None) -> Material:
    """The morph M_α of ``a`` into ``b`` along ``target`` (Gauthier et al. 2021, §5.3).

    Parameters
    ----------
    a, b : Material
        The two materials, on the same texel grid (``io.materials.load_pair``).
    target : (N, N, 2) ndarray
        The transport grid, ``target[l, k] = f(k/(N−1), l/(N−1))``.
    alpha : float or (H, W) ndarray
        α, or an α_S map over A's domain. Outside [0, 1]: clamped with a warning; a map of
        another size: resampled with a warning.
    settings : MorphSettings, optional
        Mode, transition, colour space, filter, inverse, wrap (the defaults when None).
    pre_a, pre_b : MaterialPrecomputation, optional
        :func:`.precomputation.precompute` of ``a`` and ``b`` (computed here when None or
        when their grid or wrap does not match).
    progress : Progress, optional
        ``progress(fraction, message) -> bool | None``; returning False cancels.
    report : FrameReport, optional
        Filled with this call's timings (a returned record, not module state: two frames
        computed at once each get their own).

    Returns
    -------
    Material
        On the same grid, float32: albedo (H, W, 3) sRGB-encoded in [0, 1], unit OpenGL
        normals (H, W, 3), roughness, metallic and height (H, W).

    Raises
    ------
    MatMorpherError
        Different grids, a bad α, a folded grid, a bad setting.
    Cancelled
        When ``progress`` returns False.
    """
    t_start = time.perf_counter()
    c_start = time.process_time()
    settings = settings if settings is not None else MorphSettings()
    a.validate()
    b.validate()
    if a.shape != b.shape:
        raise MatMorpherError(f"materials {a.info.name or 'A'} ({a.resolution[0]}x{a.resolution[1]}) and "
                              f"{b.info.name or 'B'} ({b.resolution[0]}x{b.resolution[1]}) are on different grids; "
                              f"load them with io.materials.load_pair to resample both to one")
    shape = a.shape
    H, W = shape
    alpha = prepare_alpha(alpha, shape, wrap=settings.wrap)
    is_map = np.ndim(alpha) == 2
    pres = []
    for m, pre in ((a, pre_a), (b, pre_b)):
        if pre is None or pre.shape != shape or pre.wrap != settings.wrap:
            if pre is not None:
                log.info("precomputation of %s does not match the frame (grid or wrap); recomputing", m.info.name)
            pre = precompute(m, color_spaces=(settings.color_space,), wrap=settings.wrap)
        pres.append(pre)
    pre_a, pre_b = pres
    check(progress, 0.05, "inverse warp", job="morph")

    report = report if report is not None else FrameReport()
    p1, p2 = frame_points(target, alpha, shape, settings, report=report)
    config = programs.MorphConfig(mode=settings.mode, color_space=settings.color_space, wrap=settings.wrap,
                                  alpha_source="image" if is_map else "value",
                                  fixed_point_iterations=settings.fixed_point_iterations,
                                  transition=settings.transition,
                                  transition_width=float(settings.transition_width))
    # the "height" transition reads τ(p₁) from the warp image (p₁, p₂ themselves come from the raster)
    images, luts, config = program_inputs(pre_a, pre_b, config, target=target if config.structured else None)
    if is_map:
        images["alpha"] = alpha  # (H, W): the backend reads it as R (no 3-channel copy)
    # linear mode fetches at texel centres, where every filter returns the texel: bilinear is cheapest
    fetch_filter = "bilinear" if settings.mode == "linear" else settings.filter
    bounds = frame_bounds(pre_a, pre_b, settings)
    ops = NumpyOps(images, luts, material_shape=shape, filter=fetch_filter, bounds=bounds)

    def program(o, p1, p2):
        al = programs.alpha_at(o, p1, alpha if not is_map else None, config)
        return programs.morph_texel(o, p1, p2, al, config)

    t2 = time.perf_counter()
    c2 = time.process_time()
    out = evaluate(program, ops, {"p1": p1, "p2": p2}, shape, wrap=settings.wrap,
                   tile_rows=settings.tile_rows, threads=settings.threads, progress=sub_range(progress, 0.1, 1.0))
    report.shade_s = time.perf_counter() - t2
    report.shade_cpu_s = time.process_time() - c2
    report.total_s = time.perf_counter() - t_start
    report.total_cpu_s = time.process_time() - c_start
    a_desc = "map" if is_map else f"{alpha:.4g}"
    info = MaterialInfo(name=f"{a.info.name or 'A'}→{b.info.name or 'B'} α={a_desc} ({settings.mode})",
                        bit_depth={k: "float" for k in ("albedo", "normal", "roughness", "metallic", "height")},
                        warnings=list(pre_a.warnings) + list(pre_b.warnings))
    res = Material(albedo=out["albedo"], normal=out["normal"], roughness=out["roughness"],
                   metallic=out["metallic"], height=out["height"], info=info)
    log.info("morph frame %dx%d %s: inverse %.3f s, warp %.3f s, shade %.3f s", W, H, settings.mode,
             report.inverse_s, report.warp_s, report.shade_s)
    return res
