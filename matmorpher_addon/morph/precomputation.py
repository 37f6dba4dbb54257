# SPDX-License-Identifier: GPL-3.0-or-later
"""What each material needs once for all its morph frames (Gauthier et al. 2021, §5.1–5.2). Uses no bpy.

:func:`precompute` computes, for one material, the gaussianised albedo and its inverse-CDF
tables (:mod:`.histogram_blend`, §5.1 Alg. 1), the height factor and the RNM detail map
(:mod:`.normal_details`, §5.2 Alg. 2), packed into the images the ``shaders`` programs sample
(``X.rmh``, ``X.detail``, ``X.gauss_*``); :class:`MaterialPrecomputation` holds them, with the
sharp fetch's dering bounds (:mod:`.resample`) and the "height" transition's structure signal
(:mod:`.transition`) computed on first use. docs/design/formulas.md holds the formulas.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from ...shaders import morph_programs as programs
from .. import notices
from ..errors import MatMorpherError
from ..material import Material
from ..progress import Progress, check
from . import histogram_blend
from . import normal_details
from . import resample
from .settings import COLOR_SPACES, MorphSettings

log = logging.getLogger(__name__)

__all__ = ["MaterialPrecomputation", "precompute", "frame_bounds"]

F32 = np.float32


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
    _warp_images: dict = field(default_factory=dict, repr=False)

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

    def cached_warp_image(self, key: tuple, other: "MaterialPrecomputation", compute) -> np.ndarray:
        """The warp image of this material (A) towards ``other`` (B) under ``key``, from ``compute()``
        on a miss; the last four are kept, so the frames of a sequence compute it once.

        Parameters
        ----------
        key : tuple
            What the image depends on besides B (the transport grid, the structured flag, wrap).
        other : MaterialPrecomputation
            B, kept with its image (an ``id`` in ``key`` is reused once B is freed).
        compute : callable
            ``compute() -> (H, W, 3) float32 ndarray``.

        Returns
        -------
        (H, W, 3) float32 ndarray
        """
        hit = self._warp_images.get(key)
        if hit is None or hit[0] is not other:
            hit = (other, compute())
            with _BOUNDS_LOCK:
                if len(self._warp_images) >= 4:
                    self._warp_images.pop(next(iter(self._warp_images)))
                self._warp_images[key] = hit
        return hit[1]


#: One computation of a material's fetch bounds (or one update of its warp images) at a time: a
#: bake's frames run in parallel.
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
        plan = histogram_blend.histogram_plan(m.albedo)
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
