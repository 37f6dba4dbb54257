# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.rasterizer` (docs/design/compiled.md): ``Raster.draw`` as one kernel. Uses no bpy.

The NumPy rasteriser builds arrays over every (triangle, row) span and every texel
write (about 0.7 GB at 4096²); :func:`draw` walks the same spans one scanline at a
time and writes the texels straight into the output arrays, with no temporary larger
than the triangle list.

It reproduces the NumPy code bit for bit, operation for operation:

- per triangle: the vertices stably sorted by y, ``det``, the row range, the culling
  of triangles left or right of the image, and the attribute gradients (float64, same
  expressions and order);
- per span: the long and short edge intercepts, ``ceil`` coverage, the start value
  (float64, cast to float32) and the float32 step; each texel is
  ``float32(step * float32(offset)) + start`` in float32, as NumPy's two passes;
- the write order: spans by (row, first column, triangle), as the NumPy code's stable
  sort, so where spans overlap (a grid whose image overlaps itself) the same span wins;
- ``only_uncovered`` draws (the tiled copies of a grid that was not welded) follow the
  NumPy code's chunks of ``_CHUNK_TEXELS`` texel writes: a texel uncovered when a chunk
  starts takes the chunk's last write, one covered by an earlier chunk keeps its value.
  That needs the total number of writes in advance, so those draws run a counting pass
  first (they are the small border copies).

Without Numba (or with ``MATMORPHER_NO_JIT=1``) the NumPy code runs.
"""

from __future__ import annotations

import numpy as np

from .. import jit

__all__ = ["draw", "COUNT", "WRITE", "WRITE_UNCOVERED"]

COUNT = 0
"""mode: only count the texel writes (returns them; writes nothing)."""
WRITE = 1
"""mode: write every covered texel (later spans in raster order win)."""
WRITE_UNCOVERED = 2
"""mode: write only texels uncovered at the start of their chunk (``only_uncovered``)."""


@jit.kernel
def draw(xs, ys, attr, h, w, out1, out2, covered, group, counts, mode, chunk, total, row_lo, row_hi):
    """Scan-convert triangles ``xs``, ``ys`` (T, 3) pixel coordinates with attributes ``attr``
    (T, 3, D), D = 2 (into ``out1``) or 4 (also ``out2``), both (h*w*2,) float32 (the (h*w, 2)
    outputs flattened).

    ``covered`` (h*w,) uint8 (a bool array's bytes) is set to 1 where written; ``counts``
    (groups,) int64 receives the texel writes per ``group`` label (T,). ``mode``: COUNT,
    WRITE or WRITE_UNCOVERED; the last needs ``total``, the count a COUNT pass returned,
    and ``chunk`` the NumPy code's chunk size. Only rows ``row_lo <= r < row_hi`` are drawn
    (WRITE: bands of rows are independent, so they can run on several threads; the other
    modes need the whole image). Returns the number of texel writes.
    """
    nt = xs.shape[0]
    d = attr.shape[2]
    # ---- per triangle: sorted vertices, row range, gradients (the NumPy code's arrays)
    tx = np.empty((nt, 3))
    ty = np.empty((nt, 3))
    tr0 = np.empty(nt, np.int64)
    tr2 = np.empty(nt, np.int64)
    ta0 = np.empty((nt, 4))
    tdx = np.empty((nt, 4))
    tdy = np.empty((nt, 4))
    tg = np.empty(nt, np.int64)
    kept = 0
    for t in range(nt):
        # stable argsort of the three y (insertion sort, strict comparison keeps ties in order)
        o0, o1, o2 = 0, 1, 2
        if ys[t, o1] < ys[t, o0]:
            o0, o1 = o1, o0
        if ys[t, o2] < ys[t, o1]:
            o1, o2 = o2, o1
            if ys[t, o1] < ys[t, o0]:
                o0, o1 = o1, o0
        x0 = xs[t, o0]
        x1 = xs[t, o1]
        x2 = xs[t, o2]
        y0 = ys[t, o0]
        y1 = ys[t, o1]
        y2 = ys[t, o2]
        det = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        r0f = np.ceil(y0)
        if r0f < 0.0:
            r0f = 0.0
        r2f = np.ceil(y2)
        if r2f > h:
            r2f = float(h)
        r0 = int(r0f)
        r2 = int(r2f)
        if det == 0 or r2 <= r0:
            continue
        # the band (after the NumPy code's culling, which uses the whole image's rows)
        if r0 < row_lo:
            r0 = row_lo
        if r2 > row_hi:
            r2 = row_hi
        if r2 <= r0:
            continue
        xmin = min(xs[t, 0], min(xs[t, 1], xs[t, 2]))
        xmax = max(xs[t, 0], max(xs[t, 1], xs[t, 2]))
        if np.ceil(xmax) <= 0 or np.ceil(xmin) >= w:
            continue
        tx[kept, 0] = x0
        tx[kept, 1] = x1
        tx[kept, 2] = x2
        ty[kept, 0] = y0
        ty[kept, 1] = y1
        ty[kept, 2] = y2
        tr0[kept] = r0
        tr2[kept] = r2
        tg[kept] = group[t]
        for j in range(d):
            a0 = attr[t, o0, j]
            da1 = attr[t, o1, j] - a0
            da2 = attr[t, o2, j] - a0
            ta0[kept, j] = a0
            tdx[kept, j] = (da1 * (y2 - y0) - da2 * (y1 - y0)) / det
            tdy[kept, j] = (da2 * (x1 - x0) - da1 * (x2 - x0)) / det
        kept += 1
    if kept == 0:
        return 0
    # ---- triangles bucketed by first row, in triangle order
    bstart = np.zeros(h + 1, np.int64)
    for k in range(kept):
        bstart[tr0[k] + 1] += 1
    for r in range(h):
        bstart[r + 1] += bstart[r]
    border = np.empty(kept, np.int64)
    fill = bstart[:h].copy()
    for k in range(kept):
        border[fill[tr0[k]]] = k
        fill[tr0[k]] += 1
    rfirst = tr0[border[0]]
    rlast = 0
    for k in range(kept):
        if tr2[k] > rlast:
            rlast = tr2[k]

    # ---- chunks (WRITE_UNCOVERED): texels first covered in the current chunk are marked 2
    nchunks_last = (total - 1) // chunk if total > 0 else 0
    buf = np.empty(chunk + w + 1 if mode == 2 else 1, np.int64)
    nbuf = 0
    cur_chunk = 0
    cum = 0

    act = np.empty(kept, np.int64)
    kc0 = np.empty(kept, np.int64)
    kc1 = np.empty(kept, np.int64)
    na = 0
    written = 0
    st = np.zeros(4, np.float32)
    sp = np.zeros(4, np.float32)
    for r in range(rfirst, rlast):
        m = 0
        for i in range(na):
            k = act[i]
            if tr2[k] > r:
                act[m] = k
                m += 1
        na = m
        for q in range(bstart[r], bstart[r + 1]):
            act[na] = border[q]
            na += 1
        if na == 0:
            continue
        rowf = float(r)
        # spans of this row (the NumPy code's edge intercepts)
        for i in range(na):
            k = act[i]
            xa0 = tx[k, 0]
            xa1 = tx[k, 1]
            xa2 = tx[k, 2]
            ya0 = ty[k, 0]
            ya1 = ty[k, 1]
            ya2 = ty[k, 2]
            x_long = xa0 + (rowf - ya0) * ((xa2 - xa0) / (ya2 - ya0))
            if rowf < ya1:
                sxa, sya, sxb, syb = xa0, ya0, xa1, ya1
            else:
                sxa, sya, sxb, syb = xa1, ya1, xa2, ya2
            if syb > sya:
                x_short = sxa + (rowf - sya) * ((sxb - sxa) / (syb - sya))
            else:
                x_short = x_long
            left = min(x_long, x_short)
            right = max(x_long, x_short)
            c0f = np.ceil(left)
            if c0f < 0.0:
                c0f = 0.0
            c1f = np.ceil(right)
            if c1f > w:
                c1f = float(w)
            kc0[i] = int(c0f)
            kc1[i] = int(c1f)
        # raster order: (first column, triangle); the list stays nearly sorted from row to row
        for i in range(1, na):
            k = act[i]
            c0 = kc0[i]
            c1 = kc1[i]
            p = i - 1
            while p >= 0 and (kc0[p] > c0 or (kc0[p] == c0 and act[p] > k)):
                act[p + 1] = act[p]
                kc0[p + 1] = kc0[p]
                kc1[p + 1] = kc1[p]
                p -= 1
            act[p + 1] = k
            kc0[p + 1] = c0
            kc1[p + 1] = c1
        for i in range(na):
            c0 = kc0[i]
            n = kc1[i] - c0
            if n <= 0:
                continue
            k = act[i]
            counts[tg[k]] += n
            if mode == 0:
                written += n
                continue
            xoff = float(c0) - tx[k, 0]
            yoff = rowf - ty[k, 0]
            for j in range(d):
                st[j] = np.float32(ta0[k, j] + tdx[k, j] * xoff + tdy[k, j] * yoff)
                sp[j] = np.float32(tdx[k, j])
            base = r * w + c0
            if mode == 2:
                cum += n
                ch = cum // chunk
                if ch > nchunks_last:
                    ch = nchunks_last
                if ch != cur_chunk:
                    for b in range(nbuf):
                        covered[buf[b]] = 1
                    nbuf = 0
                    cur_chunk = ch
            s0, s1, s2, s3 = sp[0], sp[1], sp[2], sp[3]
            t0, t1, t2, t3 = st[0], st[1], st[2], st[3]
            if mode == 1:
                # plain loops over the span (vectorised by the compiler)
                for o in range(n):
                    covered[base + o] = 1
                for o in range(n):
                    of = np.float32(o)
                    f2 = 2 * (base + o)
                    out1[f2] = s0 * of + t0
                    out1[f2 + 1] = s1 * of + t1
                if d == 4:
                    for o in range(n):
                        of = np.float32(o)
                        f2 = 2 * (base + o)
                        out2[f2] = s2 * of + t2
                        out2[f2 + 1] = s3 * of + t3
                written += n
                continue
            for o in range(n):
                f = base + o
                cv = covered[f]
                if cv == 1:
                    continue
                if cv == 0:
                    covered[f] = 2
                    buf[nbuf] = f
                    nbuf += 1
                of = np.float32(o)
                out1[2 * f] = s0 * of + t0
                out1[2 * f + 1] = s1 * of + t1
                if d == 4:
                    out2[2 * f] = s2 * of + t2
                    out2[2 * f + 1] = s3 * of + t3
                written += 1
    for b in range(nbuf):
        covered[buf[b]] = 1
    return written
