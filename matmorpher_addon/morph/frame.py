# SPDX-License-Identifier: GPL-3.0-or-later
"""One morph frame M_α of two materials along a transport grid (paper §5.3, docs/design/formulas.md "Warp and its inverse"). Uses no bpy.

:func:`precompute` prepares what each material needs once (docs/design/formulas.md, paper §5.1–5.2): the
gaussianised albedo and its inverse-CDF table (:mod:`.histogram_blend`), the
height factor and the RNM detail map (:mod:`.normal_details`), packed into the
images the ``shaders`` programs sample (``X.rmh``, ``X.detail``, ``X.gauss_*``).
:func:`morph_frame` then evaluates :func:`shaders.morph_programs.morph_texel` over
every output texel q with the NumPy backend: p₁ = f_S⁻¹(q) from
:mod:`.inverse_warp` (rasterised, or the fixed-point iteration), α = α_S(p₁),
p₂ = f(p₁) — the same programs the Blender node groups are traced from.

Modes: ``linear`` (per-texel lerp, no warp), ``warp`` (transport, plain blends),
``full`` (transport + histogram-aware albedo + squared roughness + normal
reorientation).
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from ...shaders import morph_programs as programs
from ...shaders.ops import LUT_SIZE
from . import histogram_blend
from . import normal_details
from .. import notices
from . import resample
from . import inverse_warp as iw
from ..coords import texel_centres_uv
from ..errors import MatMorpherError
from ..transport.grid_geometry import evaluate_grid
from ..material import Material, MaterialInfo
from .numpy_ops import NumpyOps
from .evaluate_program import evaluate
from ..progress import Progress, check, sub_range

log = logging.getLogger(__name__)

__all__ = ["MorphSettings", "MaterialPrecomputation", "precompute", "morph_frame", "program_inputs",
           "pair_program_inputs", "prepare_alpha", "FrameReport", "evaluate_grid_triangulated", "displacement_image",
           "frame_points"]

F32 = np.float32

MODES = programs.MODES
COLOR_SPACES = programs.COLOR_SPACES
TRANSITIONS = programs.TRANSITIONS
INVERSES = ("raster", "fixed_point")


@dataclass
class MorphSettings:
    """How a frame is morphed (docs/design/formulas.md; ``matmorpher morph``)."""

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
    convex combination of the inputs' — no invented colours) | "rgb" (each channel on its own:
    2.6% of texels outside the inputs' chroma hull on a grey road with white lines → wood, README)."""
    filter: str = resample.DEFAULT_FILTER
    """Reconstruction filter of the fetches of A and B (``resample.FILTERS``): "bicubic_sharp" (Keys
    a = −1, deringed; the default), "bicubic" (a = −0.75), "catmull_rom", "lanczos3", or "bilinear"
    (what the live node group does)."""
    inverse: str = "raster"
    """"raster" (exact f_S⁻¹, the bake default) | "fixed_point" (what the Blender UV path uses)."""
    wrap: bool = True
    """The materials tile: Repeat sampling, wrap-around Sobel, the grid's shifted copies."""
    fixed_point_iterations: int = 16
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


@dataclass
class MaterialPrecomputation:
    """Everything the programs read of one material (cache it per material).

    The ``full``-mode images live in one (H, W, 9) array per colour space —
    channels 0–2 ``rmh`` (roughness, metallic, height), 3–5 ``detail``, 6–8
    ``gauss_<cs>`` — so the NumPy backend gathers all three with one fetch; the
    ``linear``/``warp`` images (rmh, albedo, normal) are packed on first use.
    """

    name: str
    shape: tuple[int, int]
    wrap: bool
    height_factor: normal_details.HeightFactorResult
    gaussianisation: dict[str, histogram_blend.Gaussianisation]
    """colour space -> gaussianised albedo and inverse-CDF tables."""
    banks: dict[str, np.ndarray]
    """"full_rgb" / "full_ycbcr" / "plain" -> packed (H, W, 9) float32 images."""
    time_s: dict[str, float] = field(default_factory=dict)
    """seconds per stage: "height_factor", then for an RGB first colour space "histograms"
    and "pack" (details, gaussianised lookup and packing in one banded pass), otherwise
    "details" and "gaussianise_<cs>"; "gaussianise_<cs>" for colour spaces added later."""
    warnings: list[str] = field(default_factory=list)
    bounds: dict[tuple[str, str, bool], resample.FetchBounds] = field(default_factory=dict, repr=False)
    """(bank, filter, wrap) -> the sharp fetch's dering bounds of that packed bank (:meth:`fetch_bounds`)"""
    _material: Material | None = field(default=None, repr=False)
    _structure: np.ndarray | None = field(default=None, repr=False)
    _times: dict = field(default_factory=dict, repr=False)

    def structure(self) -> np.ndarray:
        """The smoothed, standardised structure signal of the "height" transition
        (:func:`.transition.structure_signal`), computed on first use ("structure" in ``time_s``)."""
        with _BOUNDS_LOCK:
            if self._structure is None:
                from . import transition

                t0 = time.perf_counter()
                albedo = self._material.albedo if self._material is not None else None
                self._structure = transition.structure_signal(self.rmh[..., 2], albedo, wrap=self.wrap)
                self.time_s["structure"] = time.perf_counter() - t0
            return self._structure

    # views into the packed arrays --------------------------------------------------
    @property
    def rmh(self) -> np.ndarray:
        return next(iter(self.banks.values()))[..., 0:3]

    @property
    def detail(self) -> np.ndarray:
        return self._full_any()[..., 3:6]

    def _full_any(self) -> np.ndarray:
        for cs in COLOR_SPACES:
            if f"full_{cs}" in self.banks:
                return self.banks[f"full_{cs}"]
        raise KeyError("no full-mode images")

    def gauss(self, color_space: str = "rgb") -> histogram_blend.Gaussianisation:
        """The gaussianisation in ``color_space``, computed and packed on first use."""
        self._ensure_full(color_space)
        return self.gaussianisation[color_space]

    def _ensure_full(self, color_space: str) -> np.ndarray:
        key = f"full_{color_space}"
        if key not in self.banks:
            if self._material is None:
                raise MatMorpherError(f"precomputation of {self.name!r} has no {color_space} albedo; "
                                      f"recompute it with color_spaces including {color_space!r}")
            t0 = time.perf_counter()
            src = self._full_any()
            bank = np.empty(src.shape, F32)
            bank[..., :6] = src[..., :6]
            g = histogram_blend.gaussianise(self._material.albedo, color_space, out=bank[..., 6:9])
            self.gaussianisation[color_space] = g
            self.time_s[f"gaussianise_{color_space}"] = g.time_s
            self.banks[key] = bank
            self.time_s["pack"] = self.time_s.get("pack", 0.0) + time.perf_counter() - t0 - g.time_s
        return self.banks[key]

    def _ensure_plain(self) -> np.ndarray:
        if "plain" not in self.banks:
            if self._material is None:
                raise MatMorpherError(f"precomputation of {self.name!r} lacks its material's albedo and normal")
            m = self._material
            bank = np.empty(self.shape + (9,), F32)
            bank[..., 0:3] = self.rmh
            bank[..., 3:6] = m.albedo
            bank[..., 6:9] = m.normal
            self.banks["plain"] = bank
        return self.banks["plain"]

    def images(self, prefix: str, config: programs.MorphConfig) -> dict[str, np.ndarray]:
        """The ``prefix.*`` images (views into the packed arrays) the programs of ``config`` sample."""
        if config.mode == "full":
            bank = self._ensure_full(config.color_space)
            return {f"{prefix}.rmh": bank[..., 0:3], f"{prefix}.detail": bank[..., 3:6],
                    f"{prefix}.gauss_{config.color_space}": bank[..., 6:9]}
        bank = self._ensure_plain()
        return {f"{prefix}.rmh": bank[..., 0:3], f"{prefix}.albedo": bank[..., 3:6],
                f"{prefix}.normal": bank[..., 6:9]}

    def fetch_bounds(self, mode: str, color_space: str, filter: str, wrap: bool) -> resample.FetchBounds:
        """The dering bounds (``resample.FetchBounds``) of the bank the programs of ``mode`` and
        ``color_space`` sample, for ``filter``: computed on first use (half the bank's memory;
        "fetch_bounds" in ``time_s``) and kept here, so every frame of a bake reads them instead of
        searching its taps' range. Thread-safe: a bake's parallel frames compute them once."""
        name = f"full_{color_space}" if mode == "full" else "plain"
        key = (name, filter, bool(wrap))
        with _BOUNDS_LOCK:
            hit = self.bounds.get(key)
            if hit is None:
                bank = self._ensure_full(color_space) if mode == "full" else self._ensure_plain()
                t0 = time.perf_counter()
                hit = self.bounds[key] = resample.fetch_bounds(bank.reshape(-1, bank.shape[2]), self.shape,
                                                               filter=filter, wrap=wrap)
                self.time_s["fetch_bounds"] = self.time_s.get("fetch_bounds", 0.0) + time.perf_counter() - t0
        return hit

    def luts(self, prefix: str, config: programs.MorphConfig) -> dict[str, np.ndarray]:
        """The ``prefix.lut_*`` table (4096, 3) of ``config`` (none outside ``full``)."""
        if config.mode != "full":
            return {}
        return {f"{prefix}.lut_{config.color_space}": self.gauss(config.color_space).lut}


#: One computation of a material's fetch bounds at a time (a bake's frames run in parallel).
_BOUNDS_LOCK = threading.Lock()


def frame_bounds(pre_a: MaterialPrecomputation, pre_b: MaterialPrecomputation,
                 settings: MorphSettings) -> dict[str, resample.FetchBounds] | None:
    """The ``A`` and ``B`` dering bounds a frame with ``settings`` fetches with (None for the
    bilinear fetch, and in ``linear`` mode, which fetches at texel centres). A bake calls it once
    before its frames, so the bounds are computed on all cores before the frames run.

    Parameters
    ----------
    pre_a, pre_b : MaterialPrecomputation
        The two materials' precomputations (the bounds are kept there, per filter and wrap).
    settings : MorphSettings

    Returns
    -------
    dict or None
        ``{"A": FetchBounds, "B": FetchBounds}``, or None when the frames need none.
    """
    fetch = "bilinear" if settings.mode == "linear" else settings.filter
    if fetch not in resample.SHARP_FILTERS:
        return None
    return {p: pre.fetch_bounds(settings.mode, settings.color_space, fetch, settings.wrap)
            for p, pre in (("A", pre_a), ("B", pre_b))}


#: Rows per band of the packing pass of :func:`precompute` (a (rows, W, 9) band stays in cache).
_PACK_ROWS = 8


def precompute(m: Material, *, color_spaces: tuple[str, ...] = (MorphSettings.color_space,), wrap: bool = True,
               progress: Progress | None = None) -> MaterialPrecomputation:
    """Gaussianisation, inverse-CDF tables, height factor and detail map of ``m`` (docs/design/formulas.md, paper §5.1–5.2).

    Parameters
    ----------
    m : Material
    color_spaces : tuple of {"rgb", "ycbcr"}
        The albedo's Gaussianisations computed now; others are computed on first use
        (:meth:`MaterialPrecomputation.gauss`).
    wrap : bool
        The material tiles (periodic filters for the height factor and the details).
    progress : Progress, optional
        ``progress(fraction, message)``; returning False cancels.

    Returns
    -------
    MaterialPrecomputation
        What every frame of a morph reuses: the packed images, the tables, the height
        factor, and the time of each stage.

    Raises
    ------
    MatMorpherError
        An invalid material, no or an unknown colour space.
    Cancelled
        When ``progress`` returns False.
    """
    m.validate()
    if not color_spaces:
        raise MatMorpherError("precompute needs at least one colour space ('rgb' or 'ycbcr')")
    for cs in color_spaces:
        if cs not in COLOR_SPACES:
            raise MatMorpherError(f"colour space {cs!r} is not one of {', '.join(COLOR_SPACES)}")

    job = f"precomputation of {m.info.name or 'material'}"

    def step(f, msg):
        check(progress, f, msg, job=job)

    H, W = m.shape
    times: dict[str, float] = {}
    step(0.0, "height factor and normal details")
    first = color_spaces[0]
    t0 = time.perf_counter()
    height = np.asarray(m.height, F32)
    normal = np.asarray(m.normal, F32)
    factor = normal_details.height_factor(height, normal, wrap=wrap)
    times["height_factor"] = time.perf_counter() - t0
    step(0.3, "gaussianising the albedo")
    bank = np.empty((H, W, 9), F32)
    if first == "rgb":
        # one banded pass assembles all nine channels of a band in cache and writes the
        # bank once, contiguously: packing channel groups one after another into the
        # interleaved (H, W, 9) array moves every cache line of it three times (~3× slower)
        t1 = time.perf_counter()
        plan = histogram_blend._plan(m.albedo)
        times["histograms"] = time.perf_counter() - t1
        t2 = time.perf_counter()
        rows = _PACK_ROWS
        src = (np.asarray(m.roughness, F32), np.asarray(m.metallic, F32), height)

        def band(r0: int) -> None:
            r1 = min(H, r0 + rows)
            tmp = np.empty((r1 - r0, W, 9), F32)
            for c, a in enumerate(src):
                tmp[..., c] = a[r0:r1]
            normal_details.detail_rows(height, normal, factor.factor, wrap, r0, r1, out=tmp[..., 3:6])
            tmp[..., 6:9] = plan.rows(r0, r1)
            bank[r0:r1] = tmp

        from ..parallel import map_bands

        map_bands(band, range(0, H, rows))
        times["pack"] = time.perf_counter() - t2
        g = histogram_blend.Gaussianisation(color_space="rgb", gauss=bank[..., 6:9], lut=plan.luts,
                                            time_s=times["histograms"])
        del plan
    else:
        bank[..., 0] = m.roughness
        bank[..., 1] = m.metallic
        bank[..., 2] = height
        det = normal_details.compute_details(height, normal, wrap=wrap, factor=factor.factor, out=bank[..., 3:6])
        times["details"] = det.time_s
        g = histogram_blend.gaussianise(m.albedo, first, out=bank[..., 6:9])
        times[f"gaussianise_{first}"] = g.time_s
    det = normal_details.DetailResult(factor=factor, detail=bank[..., 3:6], time_s=0.0)
    pre = MaterialPrecomputation(name=m.info.name, shape=(H, W), wrap=wrap, height_factor=det.factor,
                                 gaussianisation={first: g}, banks={f"full_{first}": bank}, time_s=times,
                                 warnings=list(det.factor.warnings), _material=m)
    for w in det.factor.warnings:
        notices.warn(f"{m.info.name or 'material'}: {w}", stacklevel=2)
    for cs in color_spaces[1:]:
        pre.gauss(cs)
    step(1.0, "precomputed")
    log.info("precompute %s %dx%d: height factor %.4g (%.2f° mean), %s", m.info.name, W, H,
             det.factor.factor, det.factor.mean_angle_deg, {k: round(v, 3) for k, v in times.items()})
    return pre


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



def evaluate_grid_triangulated(target: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """f(uv) interpolated linearly on the triangles the rasteriser draws.

    ``inverse_warp`` splits grid cell (l, k) along its v00–v11 diagonal; p₂ = f(p₁)
    must use the same interpolant as the rasterised p₁ = f_S⁻¹(q), or α = 1 would not
    return B exactly (bilinear and triangulated f differ by up to ~0.1 texel on a
    coarse grid).

    Parameters
    ----------
    target : (N, N, 2) ndarray
        The transport grid.
    uv : (..., 2) ndarray
        Points in UV, clamped to [0, 1].

    Returns
    -------
    (..., 2) float32 ndarray
    """
    t = np.asarray(target, F32)
    n = t.shape[0]
    uv = np.asarray(uv, F32)
    tx = np.ascontiguousarray(t[..., 0]).ravel()
    ty = np.ascontiguousarray(t[..., 1]).ravel()
    flat_uv = uv.reshape(-1, uv.shape[-1])
    out = np.empty((flat_uv.shape[0], 2), F32)
    step = 1 << 16

    def band(s0: int) -> None:
        q = flat_uv[s0:s0 + step]
        # float32 and intp throughout: an int32 operand promotes float32 arithmetic to float64
        s = np.clip(q[:, 0], F32(0), F32(1))
        s *= F32(n - 1)
        r = np.clip(q[:, 1], F32(0), F32(1))
        r *= F32(n - 1)
        k0f = np.floor(s)
        np.minimum(k0f, F32(n - 2), out=k0f)
        l0f = np.floor(r)
        np.minimum(l0f, F32(n - 2), out=l0f)
        fs = s
        fs -= k0f
        fr = r
        fr -= l0f
        i00 = l0f.astype(np.intp)
        i00 *= n
        i00 += k0f.astype(np.intp)
        i11 = i00 + (n + 1)
        lower = fs >= fr  # triangle (v00, v10, v11) below the diagonal, else (v00, v01, v11)
        iside = np.where(lower, i00 + 1, i00 + n)
        a1 = np.where(lower, fs, fr)
        a2 = np.where(lower, fr, fs)
        for c, tab in enumerate((tx, ty)):
            v00 = np.take(tab, i00)
            side = np.take(tab, iside)
            v11 = np.take(tab, i11)
            v11 -= side
            v11 *= a2
            side -= v00
            side *= a1
            v00 += side
            v00 += v11
            out[s0:s0 + step, c] = v00

    from ..parallel import map_bands

    map_bands(band, range(0, flat_uv.shape[0], step))
    return out.reshape(uv.shape[:-1] + (2,))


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
        A's and B's structure signals (:meth:`MaterialPrecomputation.structure`, on the ``shape``
        grid): the third channel then holds the "height" transition's times τ
        (:func:`.transition.transition_times`), else 0.
    wrap : bool
        The materials tile (B's signal is sampled with Repeat).

    Returns
    -------
    (H, W, 3) float32 ndarray
        (du, dv, τ or 0).
    """
    uv = texel_centres_uv(*shape).astype(F32)
    out = np.zeros(tuple(shape) + (3,), F32)
    f = evaluate_grid(target, uv)
    out[..., :2] = f - uv
    if structures is not None:
        from .transition import transition_times

        sa, sb = structures
        if sa.shape != tuple(shape) or sb.shape != tuple(shape):
            raise MatMorpherError(f"structure signals {sa.shape}, {sb.shape} are not on the {shape} grid")
        out[..., 2] = transition_times(sa, sb, f, wrap=wrap)
    return out


def warp_image(pre_a: MaterialPrecomputation, pre_b: MaterialPrecomputation, target: np.ndarray,
               config: programs.MorphConfig) -> np.ndarray:
    """:func:`displacement_image` of ``target`` on A's grid, with τ when ``config`` is structured.

    Kept with A's precomputation for the last few (B, transport) pairs, so the frames of a sequence
    compute it once.
    """
    t = np.ascontiguousarray(target, np.float64)
    key = (id(pre_b), t.shape, hash(t.tobytes()), bool(config.structured), bool(config.wrap))
    hit = pre_a._times.get(key)
    if hit is None or hit[0] is not pre_b:  # (B kept with its image: an id is reused once B is freed)
        structures = (pre_a.structure(), pre_b.structure()) if config.structured else None
        hit = (pre_b, displacement_image(t, pre_a.shape, structures, wrap=config.wrap))
        with _BOUNDS_LOCK:
            if len(pre_a._times) >= 4:
                pre_a._times.pop(next(iter(pre_a._times)))
            pre_a._times[key] = hit
    return hit[1]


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
    """The morph M_α of ``a`` into ``b`` along ``target`` (paper §5.3).

    Parameters
    ----------
    a, b : materials on the same texel grid (``material_io.load_pair``).
    target : (N, N, 2) transport grid, ``target[l, k] = f(k/(N−1), l/(N−1))``.
    alpha : float or (H, W) α_S map over A's domain. Outside [0, 1]: clamped with a
        warning; a map of another size: resampled with a warning.
    settings : :class:`MorphSettings`.
    pre_a, pre_b : :func:`precompute` results (computed here when None or stale).
    progress : ``progress(fraction, message) -> bool | None``; returning False cancels.
    report : a :class:`FrameReport` to fill with this call's timings (a returned record, not
        module state: two frames computed at once each get their own).

    Returns
    -------
    Material on the same grid: albedo sRGB-encoded in [0, 1], unit OpenGL normals,
    roughness/metallic/height, float32.

    Raises
    ------
    MatMorpherError
        Different grids, a bad α, a folded grid, a bad setting.
    """
    t_start = time.perf_counter()
    c_start = time.process_time()
    settings = settings if settings is not None else MorphSettings()
    a.validate()
    b.validate()
    if a.shape != b.shape:
        raise MatMorpherError(f"materials {a.info.name or 'A'} ({a.resolution[0]}x{a.resolution[1]}) and "
                              f"{b.info.name or 'B'} ({b.resolution[0]}x{b.resolution[1]}) are on different grids; "
                              f"load them with material_io.load_pair to resample both to one")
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
