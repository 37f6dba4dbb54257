# SPDX-License-Identifier: GPL-3.0-or-later
"""Scan conversion of triangles carrying affine attributes into an image. Uses no bpy.

:class:`Raster` is the rasteriser of the inverse warp (:func:`.inverse_warp.rasterize_inverse`,
Gauthier et al. 2021, §5.3): it writes D = 2 or 4 attributes (the rest position p₁, and f(p₁))
at the texel centres each triangle covers, with one coverage rule for every edge, so a
watertight grid covers each texel exactly once (docs/design/formulas.md, "The rasterised
inverse"). Its compiled twin :mod:`.rasterizer_jit` draws the same texels with the same values
(bit for bit) one scanline at a time; the NumPy code, vectorised over spans, is the reference.
"""

from __future__ import annotations

import numpy as np

from .. import jit
from . import rasterizer_jit
from ..parallel import default_threads, map_bands

__all__ = ["Raster"]

_CHUNK_TEXELS = 1 << 21
"""texel writes per chunk of the NumPy draw (and of the compiled ``only_uncovered`` draw, which follows it)."""
_BAND_TEXELS = 1 << 19
"""the compiled scan conversion splits images of at least twice this many texels into bands of rows."""


def _band_count(h: int, w: int) -> int:
    """Bands of rows (one per thread) for the compiled scan conversion of an (h, w) image."""
    return max(1, min(default_threads(), h * w // _BAND_TEXELS, h))


class Raster:
    """Scan converter writing affine attributes (D components) per triangle into (H*W, D)."""

    def __init__(self, h: int, w: int, components: int = 2, compiled: bool = False):
        self.h, self.w = h, w
        self.d = int(components)
        self.compiled = bool(compiled)
        """draw with ``rasterizer_jit.draw`` (raises :class:`~..jit.KernelFailure` if it fails)."""
        # One (H*W, 2) array per UV pair of attributes (p1, then p2 with ``forward``).
        self.outs = [np.zeros((h * w, 2), np.float32) for _ in range(self.d // 2)]
        self.covered = np.zeros(h * w, bool)
        self.emitted = 0

    def draw(self, xs, ys, attr, *, only_uncovered: bool = False, group=None):
        """xs, ys: (T, 3) pixel coordinates (x = col, y = row, centres at integers);
        attr: (T, 3, D). Returns the number of texels written (per ``group`` label
        (T,) ints when given: an array of counts)."""
        if self.compiled:
            return self._draw_compiled(xs, ys, attr, only_uncovered, group)
        h, w = self.h, self.w
        ngroups = 0 if group is None else int(group.max()) + 1
        if len(xs) == 0:
            return 0 if group is None else np.zeros(ngroups, np.int64)
        order = np.argsort(ys, axis=1, kind="stable")
        xs = np.take_along_axis(xs, order, 1)
        ys = np.take_along_axis(ys, order, 1)
        attr = np.take_along_axis(attr, order[..., None], 1)
        x0, x1, x2 = xs[:, 0], xs[:, 1], xs[:, 2]
        y0, y1, y2 = ys[:, 0], ys[:, 1], ys[:, 2]
        det = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        r0 = np.maximum(np.ceil(y0), 0).astype(np.int64)
        r2 = np.minimum(np.ceil(y2), h).astype(np.int64)
        nrows = np.where(det != 0, np.maximum(r2 - r0, 0), 0)
        # Also drop triangles entirely left or right of the image.
        xmin, xmax = xs.min(1), xs.max(1)
        nrows[(np.ceil(xmax) <= 0) | (np.ceil(xmin) >= w)] = 0
        keep = np.nonzero(nrows)[0]
        if len(keep) == 0:
            return 0 if group is None else np.zeros(ngroups, np.int64)
        x0, x1, x2, y0, y1, y2, det, r0, nrows = (v[keep] for v in (x0, x1, x2, y0, y1, y2, det, r0, nrows))
        attr = attr[keep]
        a0 = attr[:, 0]
        da1 = attr[:, 1] - a0
        da2 = attr[:, 2] - a0
        # Attribute gradient (d/dx, d/dy) of the affine interpolant, per triangle and component.
        dadx = (da1 * (y2 - y0)[:, None] - da2 * (y1 - y0)[:, None]) / det[:, None]
        dady = (da2 * (x1 - x0)[:, None] - da1 * (x2 - x0)[:, None]) / det[:, None]

        # One span per (triangle, row).
        tri = np.repeat(np.arange(len(keep)), nrows)
        first = np.cumsum(nrows) - nrows
        row = r0[tri] + (np.arange(len(tri)) - first[tri])
        rowf = row.astype(np.float64)
        xa0, ya0, xa2, ya2 = x0[tri], y0[tri], x2[tri], y2[tri]
        # Edge intercepts with the row, each edge oriented from its lower to its upper end,
        # so both triangles sharing an edge compute the same bits.
        x_long = xa0 + (rowf - ya0) * ((xa2 - xa0) / (ya2 - ya0))
        lower = rowf < y1[tri]
        sxa = np.where(lower, xa0, x1[tri])
        sya = np.where(lower, ya0, y1[tri])
        sxb = np.where(lower, x1[tri], xa2)
        syb = np.where(lower, y1[tri], ya2)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_short = sxa + (rowf - sya) * ((sxb - sxa) / (syb - sya))
        x_short = np.where(syb > sya, x_short, x_long)
        left = np.minimum(x_long, x_short)
        right = np.maximum(x_long, x_short)
        c0 = np.maximum(np.ceil(left), 0).astype(np.int64)
        c1 = np.minimum(np.ceil(right), w).astype(np.int64)
        ncols = np.maximum(c1 - c0, 0)
        good = ncols > 0
        if not good.any():
            return 0 if group is None else np.zeros(ngroups, np.int64)
        tri, row, c0, ncols = tri[good], row[good], c0[good], ncols[good]
        # Spans in raster order: an exactly-once cover then writes whole chunks as slices.
        order = np.argsort(row * w + c0, kind="stable")
        tri, row, c0, ncols = tri[order], row[order], c0[order], ncols[order]
        counts = None
        if group is not None:
            counts = np.bincount(np.asarray(group)[keep][tri], weights=ncols, minlength=ngroups).astype(np.int64)
        # Attribute at the span's first texel, and its step along the row.
        start = (a0[tri] + dadx[tri] * (c0 - x0[tri])[:, None]
                 + dady[tri] * (row - y0[tri])[:, None]).astype(np.float32)
        step = dadx[tri].astype(np.float32)
        starts = [np.ascontiguousarray(start[:, j]) for j in range(self.d)]
        steps = [np.ascontiguousarray(step[:, j]) for j in range(self.d)]
        fstart = row * w + c0
        outv = [o.view(np.uint64).reshape(-1) for o in self.outs]  # one 8-byte store per texel and pair

        written = 0
        total = np.cumsum(ncols)
        bounds = np.searchsorted(total, np.arange(_CHUNK_TEXELS, total[-1], _CHUNK_TEXELS))
        for s0, s1 in zip(np.r_[0, bounds], np.r_[bounds, len(ncols)]):
            if s1 <= s0:
                continue
            n = ncols[s0:s1]
            count = int(n.sum())
            f0 = int(fstart[s0])
            contiguous = (not only_uncovered and f0 + count <= h * w
                          and bool(np.all(fstart[s0 + 1:s1] == fstart[s0:s1 - 1] + n[:-1])))
            # np.repeat is sequential, much cheaper than gathering by span index.
            offs = np.arange(count, dtype=np.int64) - np.repeat(np.cumsum(n) - n, n)
            flat = None if contiguous else np.repeat(fstart[s0:s1], n) + offs
            offf = offs.astype(np.float32)
            new = ~self.covered[flat] if (only_uncovered and not contiguous) else None
            for k, o in enumerate(self.outs):
                # Contiguous: compute straight into the output rows.
                val = o[f0:f0 + count] if contiguous else np.empty((count, 2), np.float32)
                for j in (0, 1):
                    np.multiply(np.repeat(steps[2 * k + j][s0:s1], n), offf, out=val[:, j])
                    val[:, j] += np.repeat(starts[2 * k + j][s0:s1], n)
                if not contiguous:
                    valv = val.view(np.uint64).reshape(-1)
                    if new is not None:
                        outv[k][flat[new]] = valv[new]
                    else:
                        outv[k][flat] = valv
            if contiguous:
                self.covered[f0:f0 + count] = True
                written += count
                continue
            if new is not None:
                flat = flat[new]
            self.covered[flat] = True
            written += len(flat)
        if only_uncovered or counts is None:
            return written
        return counts

    def _draw_compiled(self, xs, ys, attr, only_uncovered: bool, group):
        """:meth:`draw` by the compiled kernel: the same texels, values and counts, no per-span arrays.
        Plain draws of large images run as bands of rows on the shared threads."""
        h, w = self.h, self.w
        ngroups = 0 if group is None else int(group.max()) + 1
        xs = np.ascontiguousarray(xs, np.float64)
        ys = np.ascontiguousarray(ys, np.float64)
        attr = np.ascontiguousarray(attr, np.float64)
        g = np.zeros(len(xs), np.int64) if group is None else np.ascontiguousarray(group, np.int64)
        out1 = self.outs[0].reshape(-1)
        out2 = self.outs[1].reshape(-1) if self.d == 4 else np.empty(0, np.float32)
        cov = self.covered.view(np.uint8)

        def run(mode, total, lo, hi):
            counts = np.zeros(max(ngroups, 1), np.int64)
            n = jit.call(rasterizer_jit.draw, xs, ys, attr, h, w, out1, out2, cov, g, counts, mode, _CHUNK_TEXELS,
                          total, lo, hi)
            return int(n), counts

        if only_uncovered:
            total = run(rasterizer_jit.COUNT, 0, 0, h)[0]
            return run(rasterizer_jit.WRITE_UNCOVERED, total, 0, h)[0]
        bands = _band_count(h, w)
        edges = [h * i // bands for i in range(bands + 1)]
        parts = map_bands(lambda i: run(rasterizer_jit.WRITE, 0, edges[i], edges[i + 1]), range(bands))
        written = sum(p[0] for p in parts)
        return written if group is None else sum(p[1] for p in parts)[:ngroups]
