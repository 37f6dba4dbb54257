# SPDX-License-Identifier: GPL-3.0-or-later
"""The NumPy op set of the ``shaders`` Ops protocol (:class:`NumpyOps`): what each op computes on one tile. Uses no bpy.

The programs of :mod:`shaders.morph_programs` (Gauthier et al. 2021, §5.3) call these ops; running
a program over a whole image, tile by tile on threads, is :func:`.evaluate_program.evaluate`
(docs/design/product.md, "One source of truth for the shading"). A *value* is a float32 array
over the (2-D) tile: ``(h, w)`` for a scalar, ``(3, h, w)`` for a vector — *planar*, so that
scalar × vector broadcasts along the leading axis. Python floats stay floats; a constant vector
is a ``(3, 1, 1)`` array. :func:`as_vector` and :func:`from_vector` convert (H, W, 3) arrays to
and from this layout.

- ``sample`` is bilinear between texel centres in Blender's UV convention
  (:mod:`..coords`), Repeat (``wrap=True``) or Extend borders. Images whose names
  share a prefix (``"A.rmh"``, ``"A.detail"`` …) and a size are stored together in
  one *bank* and gathered together: sampling three images of A at p1 is one
  gather of 9 channels, not three. The corner indices (int32) and weights are
  computed once per (uv, image size) and shared by every bank sampled there; the
  weighted gather itself runs in SciPy's compiled CSR kernel (``csr_matvecs``,
  one entry per row and corner: no (4, n, C) corner array), else ``np.take`` +
  ``einsum`` — the same sums in the same order.
- ``filter`` (constructor): the reconstruction filter of the *material* images
  (prefixes ``A`` and ``B``): ``"bilinear"`` as above, or a sharp filter of
  :mod:`.resample` (``"bicubic"`` …), each channel clamped to the range of the
  texels its taps read (``resample.FetchBounds``: given per prefix by the caller, which
  keeps them with the material — ``bounds`` — else computed once per bank here).
  The ``warp`` and ``alpha`` images stay bilinear: they are smooth fields, and the
  inverse warp interpolates α bilinearly too.
- ``lut`` is a linear-interpolated 1-D table lookup (``shaders.ops.Ops.lut``).
- ``height_normal`` is the wrap-around Sobel of :mod:`.normal_details` on the
  tile, which carries one row of halo above and below (:func:`.evaluate_program.evaluate`
  adds it), so tiling changes nothing.

Example::

    ops = NumpyOps(images, luts, material_shape=(H, W))
    out = evaluate(lambda o, p1, p2, a: morph_texel(o, p1, p2, a, cfg), ops,
                   {"p1": p1, "p2": p2, "a": 0.5}, (H, W))
"""

from __future__ import annotations

import logging
import threading
from typing import Any, Mapping

import numpy as np

from . import normal_details

log = logging.getLogger(__name__)

__all__ = ["NumpyOps", "as_uv3", "as_vector", "from_vector", "is_array", "F32"]

F32 = np.float32
#: Texel indices of the bilinear samples (int32: half the memory traffic of intp; banks stay < 2³¹ floats).
_IDX = np.int32

try:  # y += A·X for a CSR matrix A and a row-major X (compiled; releases the GIL like np.take)
    from scipy.sparse._sparsetools import csr_matvecs as _csr_matvecs
except ImportError:  # pragma: no cover - a SciPy without the private module: np.take + einsum
    _csr_matvecs = None


def is_array(x) -> bool:
    """Whether an op value is an array over the tile (else a Python float)."""
    return isinstance(x, np.ndarray)


def _lerp(a, b, t):
    """a + t·(b − a), in place on the one fresh temporary when the shapes allow."""
    r = b - a
    if is_array(r) and r.shape == np.broadcast_shapes(r.shape, np.shape(t), np.shape(a)) and r.dtype == F32:
        r *= t
        r += a
        return r
    return a + t * r


class _Bank:
    """Images of one prefix and size stored as one (H*W, C) float32 array."""

    def __init__(self, shape: tuple[int, int], prefix: str = ""):
        self.shape = shape
        self.prefix = prefix
        self.parts: list[np.ndarray] = []
        self.slices: dict[str, slice] = {}
        self.channels = 0
        self.data: np.ndarray | None = None
        self.bounds: dict = {}
        """(filter, wrap) -> resample.FetchBounds computed by the backend (sharp filters only)"""
        self.lock = threading.Lock()

    def add(self, name: str, img: np.ndarray) -> None:
        img = np.asarray(img, dtype=F32)
        if img.ndim == 2:
            img = img[..., None]
        c = img.shape[2]
        self.slices[name] = slice(self.channels, self.channels + c)
        self.channels += c
        self.parts.append(img.reshape(-1, c))

    def finish(self) -> None:
        if len(self.parts) == 1:
            self.data = np.ascontiguousarray(self.parts[0])
        else:
            self.data = np.concatenate(self.parts, axis=1)
        self.parts = []


def _channel_view(img) -> tuple[np.ndarray, slice] | None:
    """(base, channel slice) when ``img`` is ``base[..., s]`` of a C-contiguous (H, W, C) float32 array."""
    base = getattr(img, "base", None)
    if not isinstance(img, np.ndarray) or base is None or not isinstance(base, np.ndarray):
        return None
    if (base.ndim != 3 or img.ndim != 3 or base.dtype != F32 or img.dtype != F32 or not base.flags.c_contiguous
            or img.shape[:2] != base.shape[:2] or img.strides != base.strides):
        return None
    off = img.__array_interface__["data"][0] - base.__array_interface__["data"][0]
    c0 = off // base.itemsize
    if off % base.itemsize or c0 < 0 or c0 + img.shape[2] > base.shape[2]:
        return None
    return base, slice(c0, c0 + img.shape[2])


class NumpyOps:
    """The op protocol over float32 arrays (see the module docstring).

    Parameters
    ----------
    images : mapping name -> (H, W, C) or (H, W) float array
        The images the program samples (``shaders.ops.IMAGE_NAMES``). An image with
        fewer than 3 channels reads 0 in the missing ones.
    luts : mapping name -> (N,) or (N, C) float array
        The lookup tables (``shaders.ops.LUT_NAMES``), N entries at x_i = i/(N − 1).
    material_shape : (H_m, W_m)
        The materials' texel grid; ``height_normal`` measures its Sobel gradients in
        these texels (shaders/ops.py). Default: the shape of the first image.
    filter : one of ``resample.FILTERS``
        Reconstruction filter of the images of A and B (default ``"bilinear"``, what
        the Blender node group does; the bakes pass ``MorphSettings.filter``).
    bounds : mapping prefix -> ``resample.FetchBounds``
        The dering bounds of the ``prefix`` bank for ``filter`` (``MaterialPrecomputation.fetch_bounds``),
        used where they were computed from that bank's array and fit its shape, filter and wrap;
        otherwise the backend computes them on first use.
    """

    #: image prefixes the ``filter`` applies to (the materials; not ``warp`` or ``alpha``)
    FILTERED_PREFIXES = ("A", "B")

    def __init__(self, images: Mapping[str, np.ndarray], luts: Mapping[str, np.ndarray] | None = None,
                 *, material_shape: tuple[int, int] | None = None, filter: str = "bilinear",
                 bounds: Mapping[str, Any] | None = None):
        from .resample import FILTERS

        if filter not in FILTERS:
            raise ValueError(f"filter must be one of {', '.join(FILTERS)}, not {filter!r}")
        self.filter = filter
        self._given_bounds = dict(bounds or {})
        self._banks: dict[tuple[str, tuple[int, int]], _Bank] = {}
        self._where: dict[str, _Bank] = {}
        groups: dict[tuple[str, tuple[int, int]], list[tuple[str, np.ndarray]]] = {}
        for name, img in images.items():
            shape = tuple(np.shape(img)[:2])
            groups.setdefault((name.split(".", 1)[0], shape), []).append((name, img))
        for key, members in groups.items():
            bank = _Bank(key[1], key[0])
            shared = [_channel_view(img) for _, img in members]
            if all(v is not None for v in shared) and len({id(v[0]) for v in shared}) == 1:
                base = shared[0][0]
                bank.data = base.reshape(-1, base.shape[2])  # views of one packed array: no copy
                bank.channels = base.shape[2]
                bank.slices = {name: v[1] for (name, _), v in zip(members, shared)}
            else:
                for name, img in members:
                    bank.add(name, img)
                bank.finish()
            self._banks[key] = bank
            for name, _ in members:
                self._where[name] = bank
        self._luts: dict[str, np.ndarray] = {}
        self._steps: dict[str, np.ndarray] = {}
        for name, table in (luts or {}).items():
            t = np.asarray(table, dtype=F32)
            if t.ndim == 1:
                t = t[:, None]
            if t.shape[0] < 2:
                raise ValueError(f"lookup table {name} needs at least 2 entries")
            self._luts[name] = np.ascontiguousarray(t.T)  # (C, N): one contiguous row per channel
            # the steps L[i + 1] − L[i] (float32, exactly the ``hi − lo`` of the interpolation):
            # one gather per lookup instead of two
            self._steps[name] = np.ascontiguousarray(np.diff(self._luts[name], axis=1))
        if material_shape is None:
            material_shape = next(iter(self._banks.values())).shape if self._banks else (1, 1)
        self.material_shape = tuple(material_shape)
        self.out_shape: tuple[int, int] = self.material_shape
        self._cache: dict = {}
        self.full_height = self.material_shape[0]
        """Rows of the whole output image (set by :func:`evaluate`)."""

    def __init_subclass__(cls, **kw):
        """Subclasses that override ``height_normal`` may still return the interleaved
        (h, w, 3) layout of the first version of this backend; it is converted to planar."""
        super().__init_subclass__(**kw)
        hn = cls.__dict__.get("height_normal")
        if hn is None:
            return

        def height_normal(self, height, factor, wrap=True, _hn=hn):
            v = _hn(self, height, factor, wrap)
            if (isinstance(v, np.ndarray) and v.ndim == 3 and v.shape[-1] == 3
                    and v.shape[:2] == np.shape(height) and v.shape[0] != 3):
                v = np.ascontiguousarray(np.moveaxis(v, -1, 0), dtype=F32)
            return v

        height_normal.__doc__ = hn.__doc__
        cls.height_normal = height_normal

    # ------------------------------------------------------------ evaluation state
    def fork(self) -> "NumpyOps":
        """A copy sharing the images and tables, with its own per-tile cache (one per thread)."""
        import copy

        twin = copy.copy(self)
        twin._cache = {}
        return twin

    def begin_tile(self, out_shape: tuple[int, int]) -> None:
        """Called by :func:`evaluate` before each tile: forget cached gathers."""
        self.out_shape = tuple(out_shape)
        self._cache.clear()

    # ------------------------------------------------------------ scalar arithmetic
    def add(self, a, b):
        return a + b

    def sub(self, a, b):
        return a - b

    def mul(self, a, b):
        return a * b

    def div(self, a, b):
        if not is_array(b):
            return a * (1.0 / b) if b != 0 else (a * 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.true_divide(a, b)
        zero = b == 0
        if zero.any():
            r = np.array(np.broadcast_to(r, np.broadcast_shapes(np.shape(r), zero.shape)), F32)
            r[np.broadcast_to(zero, r.shape)] = 0.0
        return r

    def min(self, a, b):
        return np.minimum(a, b) if (is_array(a) or is_array(b)) else min(a, b)

    def max(self, a, b):
        return np.maximum(a, b) if (is_array(a) or is_array(b)) else max(a, b)

    def clamp(self, x, lo=0.0, hi=1.0):
        if is_array(x):  # maximum/minimum: np.clip costs more per element in NumPy 1.x
            r = np.maximum(x, F32(lo))
            return np.minimum(r, F32(hi), out=r)
        return min(max(x, lo), hi)

    def mix(self, a, b, t):
        if not is_array(t):
            if t == 0.0:
                return a if is_array(a) else a + 0.0 * b
            if t == 1.0:
                return b if is_array(b) else b + 0.0 * a
        return _lerp(a, b, t)

    def less_than(self, a, b):
        if is_array(a) or is_array(b):
            mask = np.less(a, b)
            f = mask.astype(F32)
            self._cache[("mask", id(f))] = (f, mask)  # select() reuses the boolean mask
            return f
        return 1.0 if a < b else 0.0

    def _mask(self, cond):
        hit = self._cache.get(("mask", id(cond)))
        if hit is not None and hit[0] is cond:
            return hit[1]
        return cond >= 0.5

    def select(self, cond, a, b):
        if not is_array(cond):
            return a if cond >= 0.5 else b
        return np.where(self._mask(cond), a, b).astype(F32, copy=False)

    def sqrt(self, x):
        if is_array(x):
            r = np.maximum(x, F32(0))
            return np.sqrt(r, out=r)
        return float(np.sqrt(max(x, 0.0)))

    def exp(self, x):
        return np.exp(x) if is_array(x) else float(np.exp(x))

    def abs(self, x):
        return np.abs(x) if is_array(x) else abs(x)

    def acos(self, x):
        if is_array(x):
            r = np.maximum(x, F32(-1))
            np.minimum(r, F32(1), out=r)
            return np.arccos(r, out=r)
        return float(np.arccos(min(max(x, -1.0), 1.0)))

    def sin(self, x):
        return np.sin(x) if is_array(x) else float(np.sin(x))

    def atan2(self, y, x):
        r = np.arctan2(y, x)
        return r if is_array(r) and r.ndim else float(r)

    def power(self, x, p):
        r = np.power(np.maximum(x, 0.0), p)
        return r.astype(F32, copy=False) if is_array(r) and r.ndim else float(r)

    # ------------------------------------------------------------ vectors (planar (3, h, w))
    def vec3(self, x, y, z):
        comps = (x, y, z)
        arrs = [c for c in comps if is_array(c)]
        if not arrs:
            return np.array(comps, dtype=F32).reshape(3, 1, 1)
        shape = np.broadcast_shapes(*(c.shape for c in arrs))
        out = np.empty((3,) + shape, F32)
        for i, c in enumerate(comps):
            out[i] = c
        return out

    def separate(self, v):
        if v.shape[1:] == (1, 1):
            return float(v[0, 0, 0]), float(v[1, 0, 0]), float(v[2, 0, 0])
        return v[0], v[1], v[2]

    def vadd(self, a, b):
        return a + b

    def vsub(self, a, b):
        return a - b

    def vmul(self, a, b):
        return a * b

    def scale(self, v, s):
        return v * s

    def vmix(self, a, b, t):
        if not is_array(t):
            if t == 0.0:
                return a
            if t == 1.0:
                return b
        return _lerp(a, b, t)

    def vselect(self, cond, a, b):
        if not is_array(cond):
            return a if cond >= 0.5 else b
        return np.where(self._mask(cond), a, b).astype(F32, copy=False)

    def dot(self, a, b):
        r = a[0] * b[0]
        r += a[1] * b[1]
        r += a[2] * b[2]
        return r

    def cross(self, a, b):
        return np.cross(a, b, axis=0).astype(F32, copy=False)

    def length(self, v):
        return np.sqrt(self.dot(v, v))

    def normalize(self, v):
        n2 = self.dot(v, v)
        np.maximum(n2, F32(1e-30), out=n2)  # v = 0 stays 0 (0 · 1e15)
        np.sqrt(n2, out=n2)
        np.divide(F32(1), n2, out=n2)
        return v * n2

    # ------------------------------------------------------------ textures
    def _weights(self, uv, shape, wrap):
        """Flat corner indices (4·n,) corner-major and bilinear weights (4, n) of the samples at ``uv``.

        Corner-major (all top-left corners, then top-right …) so that every write is
        contiguous (a texel-major (n, 4) layout would write four strided columns).
        Cached per (uv, shape, wrap): every image
        of a bank and every bank of the same size sampled at uv reuse it.
        """
        key = ("w", id(uv), shape, wrap)
        hit = self._cache.get(key)
        if hit is not None:
            return hit[1]
        H, W = shape
        it = _IDX if H * W < 2 ** 31 else np.intp
        x = uv[0] * F32(W)
        x -= F32(0.5)
        y = uv[1] * F32(-H)  # (1 − v)·H − ½
        y += F32(H - 0.5)
        x0f = np.floor(x)
        y0f = np.floor(y)
        fx = x
        fx -= x0f
        fy = y
        fy -= y0f
        x0 = x0f.astype(it).ravel()
        y0 = y0f.astype(it).ravel()
        if wrap:
            x1 = x0 + 1
            y1 = y0 + 1
            for a, m in ((x0, W), (x1, W), (y0, H), (y1, H)):
                if m & (m - 1) == 0:
                    np.bitwise_and(a, m - 1, out=a)  # power of two: two's complement wraps negatives too
                else:
                    np.remainder(a, m, out=a)
        else:
            x1 = np.clip(x0 + 1, 0, W - 1)
            y1 = np.clip(y0 + 1, 0, H - 1)
            np.clip(x0, 0, W - 1, out=x0)
            np.clip(y0, 0, H - 1, out=y0)
        y0 *= W
        y1 *= W
        n = x0.size
        idx = np.empty((4, n), it)  # the four corners of all samples: one gather
        np.add(y0, x0, out=idx[0])
        np.add(y0, x1, out=idx[1])
        np.add(y1, x0, out=idx[2])
        np.add(y1, x1, out=idx[3])
        fx = fx.ravel()
        fy = fy.ravel()
        gx = F32(1) - fx
        gy = F32(1) - fy
        w = np.empty((4, n), F32)
        np.multiply(gx, gy, out=w[0])
        np.multiply(fx, gy, out=w[1])
        np.multiply(gx, fy, out=w[2])
        np.multiply(fx, fy, out=w[3])
        res = (idx, w, uv.shape[1:])
        self._cache[key] = (uv, res)  # keep uv alive so its id is not reused
        return res

    def _gather(self, bank: _Bank, uv, wrap):
        key = ("g", id(bank), id(uv), wrap)
        hit = self._cache.get(key)
        if hit is not None:
            return hit[1]
        if self.filter != "bilinear" and bank.prefix in self.FILTERED_PREFIXES:
            from . import resample

            res = resample.sample(bank.data, bank.shape, uv[0], uv[1], wrap=wrap, filter=self.filter,
                                  bounds=self._fetch_bounds(bank, wrap))
            res = res.reshape((bank.channels,) + uv.shape[1:])
            self._cache[key] = (uv, res)
            return res
        idx, w, shp = self._weights(uv, bank.shape, wrap)
        n = w.shape[1]
        c = bank.channels
        if _csr_matvecs is not None and bank.data.size < 2 ** 31 and idx.dtype == _IDX:
            # out[t] += w_k[t] · bank[idx_k[t]] for the four corners k: SciPy's compiled sparse
            # kernel (a CSR matrix with one entry per row) does the gather and the weighted sum in
            # one loop without the (4, n, C) corner array; ~25% cheaper than np.take + einsum
            rows = self._cache.get(("indptr", n))
            if rows is None:
                rows = self._cache[("indptr", n)] = np.arange(n + 1, dtype=_IDX)
            acc = np.zeros((n, c), F32)
            flat, out = bank.data.reshape(-1), acc.reshape(-1)
            for k in range(4):
                _csr_matvecs(n, bank.data.shape[0], c, rows, idx[k], w[k], flat, out)
            res = np.ascontiguousarray(acc.T).reshape((c,) + shp)  # planar
        else:
            corners = np.take(bank.data, idx.ravel().astype(np.intp), axis=0).reshape(4, n, c)
            res = np.einsum("kn,knc->cn", w, corners).reshape((c,) + shp)  # planar
        self._cache[key] = (uv, res)
        return res

    def _fetch_bounds(self, bank: _Bank, wrap: bool):
        """The dering bounds of ``bank``: the caller's where they belong to this very array, else
        computed once (under the bank's lock: the tiles' threads share the bank)."""
        from . import resample

        given = self._given_bounds.get(bank.prefix)
        if (given is not None and given.source == resample.data_address(bank.data)
                and given.fits(bank.shape, bank.channels, self.filter, wrap)):
            return given
        key = (self.filter, wrap)
        with bank.lock:
            hit = bank.bounds.get(key)
            if hit is None:
                hit = bank.bounds[key] = resample.fetch_bounds(bank.data, bank.shape, filter=self.filter, wrap=wrap)
        return hit

    def sample(self, image: str, uv, wrap: bool):
        bank = self._where.get(image)
        if bank is None:
            raise KeyError(f"image {image!r} was not given to the NumPy backend (has: {sorted(self._where)})")
        g = self._gather(bank, uv, bool(wrap))
        s = bank.slices[image]
        c = s.stop - s.start
        if c >= 3:
            return g[s.start:s.start + 3]
        out = np.zeros((3,) + g.shape[1:], F32)
        out[:c] = g[s]
        return out

    def lut(self, table: str, x, channel: int = 0):
        t = self._luts.get(table)
        if t is None:
            raise KeyError(f"lookup table {table!r} was not given to the NumPy backend (has: {sorted(self._luts)})")
        row = t[channel]
        n = row.shape[0]
        if not is_array(x):
            return float(np.interp(min(max(x, 0.0), 1.0) * (n - 1), np.arange(n), row))
        key = ("lut", id(x), n)
        hit = self._cache.get(key)
        if hit is None:  # the same x is looked up in several tables (A's and B's inverse CDFs)
            s = np.maximum(x, F32(0))
            np.minimum(s, F32(1), out=s)
            s *= F32(n - 1)
            i0f = np.floor(s)
            np.minimum(i0f, F32(n - 2), out=i0f)
            s -= i0f  # float32 throughout (an intp operand would promote to float64)
            hit = (x, i0f.astype(np.intp), s)
            self._cache[key] = hit
        _, i0, f = hit
        r = np.take(self._steps[table][channel], i0)
        r *= f
        r += np.take(row, i0)
        return r

    # ------------------------------------------------------------ neighbourhood
    def height_normal(self, height, factor, wrap: bool = True):
        """Sobel coarse normal over the tile; the tile's first and last rows are halo."""
        if not is_array(height):
            return np.array([0.0, 0.0, 1.0], F32).reshape(3, 1, 1)
        hm, wm = self.material_shape
        ho, wo = height.shape[0] - 2, height.shape[1]
        sx_scale = wo / wm
        sy_scale = self.full_height / hm
        out = np.empty((3,) + height.shape, F32)
        normal_details.coarse_normal_rows(height, factor, wrap, out=out[:, 1:-1], sx_scale=sx_scale,
                                          sy_scale=sy_scale, planar=True)
        out[:, 0] = out[:, 1]
        out[:, -1] = out[:, -2]
        return out


def as_uv3(uv: np.ndarray) -> np.ndarray:
    """(..., 2) UV to the planar vector value (u, v, 0), shape (3, ...), float32.

    Parameters
    ----------
    uv : (..., 2) ndarray

    Returns
    -------
    (3, ...) float32 ndarray
    """
    return as_vector(uv)


def as_vector(a: np.ndarray) -> np.ndarray:
    """(..., C) array (C ≤ 3; missing components 0) to a planar (3, ...) float32 vector value.

    Parameters
    ----------
    a : (..., C) array_like

    Returns
    -------
    (3, ...) float32 ndarray
        The layout :class:`NumpyOps` computes vectors in (one contiguous plane per component).
    """
    a = np.asarray(a)
    out = np.zeros((3,) + a.shape[:-1], F32)
    for i in range(min(3, a.shape[-1])):
        out[i] = a[..., i]
    return out


def from_vector(v: np.ndarray) -> np.ndarray:
    """A planar (3, ...) vector value back to (..., 3).

    Parameters
    ----------
    v : (3, ...) array_like

    Returns
    -------
    (..., 3) ndarray
        A view (no copy).
    """
    return np.moveaxis(np.asarray(v), 0, -1)
