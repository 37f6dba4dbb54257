# SPDX-License-Identifier: GPL-3.0-or-later
"""Lateral regions and the Mann–Whitney test of the smooth contour detector (§2.9–2.11), batched
over pieces: interval rasterisation of line and arc regions, the binned pre-test bound of U, the
exact U from one sort, and the NFA decision."""

from __future__ import annotations

import math

import numpy as np

from ... import jit
from . import regions_jit
from .base import SmoothContourStats, ragged, stage_clock
from .constants import BINS, CLASS_EDGES, KAPPA, OPERATOR_MASK, OPERATOR_PAIRS, SCAN_MIN_SLOPE, SQRT2, W_MAX
from .fits import piece_models
from .nfa import log10_nt, log10_p_upper, mod2pi

__all__ = ["RegionTester"]

class RegionTester:
    """Lateral regions and Mann–Whitney tests (§2.9–2.11) of pieces (gi, gk) of the point arrays X, Y, in batches.

    Parameters
    ----------
    D : (Y, X) float64 ndarray
        The difference image of §2.1.
    X, Y : (M,) float64 ndarray
        The chains' points, concatenated (pixels).
    q : float
        The quantisation step Q; region 1 is shifted by κ·Q (§2.10).
    xy_size : float
        X·Y of the number of tests (scaled by ε^(−2/3) to test against ε).
    stats : SmoothContourStats
        Receives the batch, piece and sample counts and the ``ev_*`` CPU times.
    compiled : bool
        Build ``Dext`` and ``bins`` with the compiled twin (the same arrays, in one pass).

    Attributes
    ----------
    Dext : (2·X·Y,) float64 ndarray
        D, then D + κQ: a sample of pixel q in region 1 reads ``Dext[q + X·Y]``.
    bins : (2·X·Y,) uint8 ndarray
        The pre-test's value bin of each entry of ``Dext``.
    vmin, scale : float
        The integer quantisation of the values in the exact test's sort keys.
    """

    _VAL_BITS = 31
    _VAL_SCALE = float(2 ** 20)

    def __init__(self, D: np.ndarray, X: np.ndarray, Y: np.ndarray, q: float, xy_size: float,
                 stats: SmoothContourStats, compiled: bool = False):
        self.D = D
        self.Dflat = D.ravel()
        self.Hh, self.Ww = D.shape
        self.X, self.Y = X, Y
        self.shift = KAPPA * q
        self.N = D.size
        self.xy_size = xy_size
        self.stats = stats
        dmin = float(D.min()) if D.size else 0.0
        self.vmin = dmin
        span = float(D.max()) - dmin + self.shift + 1.0 if D.size else 1.0
        # values are packed as integers at a resolution of span / 2^31 or finer
        self.scale = min(self._VAL_SCALE, (2 ** self._VAL_BITS - 2) / span)
        # global value bins for the pre-test (any monotone binning gives an upper bound of U)
        flat = self.Dflat
        stride = max(1, flat.size // 100_000)
        sample = np.concatenate([flat[::stride], flat[::stride] + self.shift]) if flat.size else np.zeros(1)
        edges = np.unique(np.quantile(sample, np.linspace(0.0, 1.0, BINS + 1)[1:-1]))
        # Dext: D, then D + κQ (the region-1 values): samples index it by pixel + N·(region 1);
        # bins[q]: bin of D(q) (region 2); bins[N + q]: bin of D(q) + κQ (region 1)
        if compiled:  # one pass over the image (jit.call: a failure falls back with the whole detection)
            self.Dext = np.empty(2 * flat.size, np.float64)
            self.bins = np.empty(2 * flat.size, np.uint8)
            jit.call(regions_jit.value_tables, flat, self.shift, edges, self.Dext, self.bins)
            return
        self.Dext = np.concatenate([flat, flat + self.shift])
        # (counting the edges <= v by comparisons: much faster than searchsorted on 10^6 unsorted values)
        self.bins = np.zeros(2 * flat.size, np.uint8)
        b2, b1 = self.bins[:flat.size], self.bins[flat.size:]
        shifted = self.Dext[flat.size:]
        for e in edges.tolist():
            b2 += flat >= e
            b1 += shifted >= e

    def _tick(self, name: str) -> None:
        t = stage_clock()
        self.stats.stage_s[name] = self.stats.stage_s.get(name, 0.0) + t - self._t0
        self._t0 = t

    def evaluate(self, gi: np.ndarray, gk: np.ndarray, details: bool = False):
        """Whether each piece (gi, gk) is accepted (NFA < 1 for one of the six operators, §2.11).

        Parameters
        ----------
        gi, gk : (P,) int64 ndarray
            First and last point of each piece.
        details : bool
            Also return the statistics (and skip the pre-test).

        Returns
        -------
        (P,) bool ndarray
            The verdicts; with ``details`` a pair (verdicts, dict of ``U``, ``n1``, ``n2``, ``log_nfa``:
            (P, 6) per operator, ``L``: (P,) lengths in px, ``line``: (P,) bool).
        """
        P = gi.size
        if P == 0:
            return np.zeros(0, bool)
        self.stats.batches += 1
        self.stats.pieces_evaluated += P
        self._t0 = stage_clock()
        X, Y = self.X, self.Y
        md = piece_models(X, Y, gi, gk)
        lengths = gk - gi + 1
        # bounding box of the piece's points, truncated as the reference does
        pos, _, off = ragged(gi, gk - gi + 1)
        xs, ys = X[pos], Y[pos]
        x0 = np.floor(np.minimum.reduceat(xs, off)).astype(np.int64) - 3
        x1 = np.floor(np.maximum.reduceat(xs, off)).astype(np.int64) + 2
        y0 = np.floor(np.minimum.reduceat(ys, off)).astype(np.int64) - 3
        y1 = np.floor(np.maximum.reduceat(ys, off)).astype(np.int64) + 2
        del pos, xs, ys
        x0 = np.clip(x0, 0, self.Ww - 1)
        x1 = np.clip(x1, 0, self.Ww - 1)
        y0 = np.clip(y0, 0, self.Hh - 1)
        y1 = np.clip(y1, 0, self.Hh - 1)
        self._tick('ev_box')
        line = md["line"]
        two_pi = 2.0 * math.pi
        a_i = np.arctan2(md["yi"] - md["cy"], md["xi"] - md["cx"])
        a_j = np.arctan2(md["yj"] - md["cy"], md["xj"] - md["cx"])
        a_k = np.arctan2(md["yk"] - md["cy"], md["xk"] - md["cx"])
        before = np.mod(a_j - a_i, two_pi) < np.mod(a_k - a_i, two_pi)
        s = np.where(before, 1.0, -1.0)
        alpha0 = np.where(before, a_i, a_k)
        delta_ang = np.where(before, np.mod(a_k - a_i, two_pi), np.mod(a_i - a_k, two_pi))
        L = np.where(line, md["chord"], md["R"] * delta_ang)

        rows, vals = [], []
        # lines: exact class intervals per scan line (no per-pixel tests); degenerate ones per pixel below
        fast = line & self._scan_ok(md)
        if fast.any():
            self._line_scan(np.nonzero(fast)[0], md, x0, x1, y0, y1, rows, vals)
        self._tick('ev_lines')
        for is_line in (True, False):
            sel_p = np.nonzero((line == is_line) & ~fast)[0]
            if sel_p.size == 0:
                continue
            bh = y1[sel_p] - y0[sel_p] + 1
            pos, rr, _ = ragged(y0[sel_p], bh)
            p_ = sel_p[rr]
            yv = pos.astype(np.float64)
            bx0 = x0[p_].astype(np.float64)
            bx1 = x1[p_].astype(np.float64)
            if is_line:
                dyv = yv - md["yi"][p_]
                xi = md["xi"][p_]
                lo, hi = bx0, bx1
                for a_, b_, l_, h_ in ((md["nx"][p_], md["ny"][p_] * dyv, -W_MAX, W_MAX),
                                       (md["ux"][p_], md["uy"][p_] * dyv, 0.0, md["chord"][p_])):
                    big = np.abs(a_) > 1e-12
                    sa = np.where(big, a_, 1.0)
                    t1 = xi + (l_ - b_) / sa
                    t2 = xi + (h_ - b_) / sa
                    inside = (b_ >= l_ - 1e-9) & (b_ <= h_ + 1e-9)
                    lo = np.maximum(lo, np.where(big, np.minimum(t1, t2), np.where(inside, -np.inf, np.inf)))
                    hi = np.minimum(hi, np.where(big, np.maximum(t1, t2), np.where(inside, np.inf, -np.inf)))
                segs = [(lo, hi)]
            else:
                dy = yv - md["cy"][p_]
                R = md["R"][p_]
                cxv = md["cx"][p_]
                a2 = (R + W_MAX) ** 2 - dy * dy
                b2 = np.where(R > W_MAX, (R - W_MAX) ** 2 - dy * dy, -1.0)
                aa = np.sqrt(np.maximum(a2, 0.0))
                bb = np.sqrt(np.maximum(b2, 0.0))
                ok = a2 >= 0.0
                hole = b2 > 0.0
                lo1 = np.where(ok, np.maximum(bx0, cxv - aa), np.inf)
                hi1 = np.where(ok, np.minimum(bx1, np.where(hole, cxv - bb, cxv + aa)), -np.inf)
                lo2 = np.where(ok & hole, np.maximum(bx0, cxv + bb), np.inf)
                hi2 = np.where(ok & hole, np.minimum(bx1, cxv + aa), -np.inf)
                segs = [(lo1, hi1), (lo2, hi2)]
            prev_end = None
            for lo, hi in segs:
                xs = np.ceil(np.nan_to_num(lo, posinf=1e18, neginf=-1e18) - 1e-7).astype(np.int64)
                xe = np.floor(np.nan_to_num(hi, posinf=1e18, neginf=-1e18) + 1e-7).astype(np.int64)
                if prev_end is not None:
                    xs = np.maximum(xs, prev_end + 1)
                prev_end = xe
                cnt = np.maximum(xe - xs + 1, 0)
                nz = np.nonzero(cnt)[0]  # rows with pixels
                cnt, xs, pr, yr = cnt[nz], xs[nz], p_[nz], pos[nz]
                qx, rid, _ = ragged(xs, cnt)  # rid: the row of each pixel (gathers beat repeats)
                qxf = qx.astype(np.float64)
                if is_line:
                    nxr, uxr = md["nx"][pr], md["ux"][pr]
                    dyr = yr - md["yi"][pr]
                    cl_ = md["ny"][pr] * dyr - nxr * md["xi"][pr]
                    cm_ = md["uy"][pr] * dyr - uxr * md["xi"][pr] - 0.5 * md["chord"][pr]
                    lam = nxr[rid] * qxf + cl_[rid]
                    mu = uxr[rid] * qxf + cm_[rid]
                    dd = np.abs(lam)
                    keep = (np.abs(mu) <= (0.5 * L[pr])[rid]) & (dd <= W_MAX)
                    side1 = lam < 0.0
                else:
                    fx = qxf - md["cx"][pr][rid]
                    fy = (yr - md["cy"][pr])[rid]
                    rho = np.sqrt(fx * fx + fy * fy) - md["R"][pr][rid]
                    ang = mod2pi(np.arctan2(fy, fx) - alpha0[pr][rid])
                    dd = np.abs(rho)
                    keep = (ang <= delta_ang[pr][rid]) & (dd <= W_MAX)
                    side1 = s[pr][rid] * rho > 0.0
                keep &= dd > 0.0
                k_ = np.nonzero(keep)[0]
                d_ = dd[k_]
                sd_ = side1[k_]
                rk = rid[k_]
                # code = (piece * 2 + region-2 flag) * 64 + lateral class * 16
                cls_ = (d_ > CLASS_EDGES[0]).astype(np.int64) + (d_ > CLASS_EDGES[1]) + (d_ > CLASS_EDGES[2])
                rows.append((pr[rk] * 2 + ~sd_) * 64 + (cls_ << 4))
                vals.append((yr * self.Ww)[rk] + qx[k_] + sd_ * self.N)
        self._tick('ev_regions')
        code = np.concatenate(rows)  # (piece * 2 + region-2 flag) * 64 + class * 16 (low 4 bits: pre-test bin)
        if code.size == 0:
            none = np.zeros((P, 6))
            empty = {"U": none, "n1": none, "n2": none, "log_nfa": np.full((P, 6), np.inf), "L": L, "line": line}
            return (np.zeros(P, bool), empty) if details else np.zeros(P, bool)
        pix = np.concatenate(vals)  # pixel index, + N for region 1 (values shifted by κQ)
        self.stats.region_samples += int(pix.size)
        if not details:
            # Pre-test: counting same-bin pairs as wins bounds U from above, so a piece whose
            # bound is not meaningful is rejected without sorting its values.
            nb = BINS
            hist = np.bincount(code + self.bins[pix], minlength=P * 8 * nb)
            hist = hist.reshape(P, 2, 4, nb).astype(np.float64)
            u_up = np.matmul(hist[:, 1], np.cumsum(hist[:, 0], axis=-1).transpose(0, 2, 1))  # (P, c2, c1)
            maybe, _ = self._decide(u_up, hist[:, 0].sum(-1), hist[:, 1].sum(-1), L, False)
            self._tick('ev_pretest')
            self.stats.pieces_pretest_rejected += int(P - maybe.sum())
            if not maybe.any():
                return np.zeros(P, bool)
            if not maybe.all():
                sub = np.nonzero(maybe)[0]
                newid = np.cumsum(maybe) - 1
                k_ = np.nonzero(maybe[code >> 7])[0]
                c_ = code[k_]
                acc_sub = self._exact(newid[c_ >> 7], (c_ >> 6) & 1, (c_ >> 4) & 3, pix[k_], sub.size, L[sub],
                                      line[sub], False)
                out = np.zeros(P, bool)
                out[sub] = acc_sub
                return out
        return self._exact(code >> 7, (code >> 6) & 1, (code >> 4) & 3, pix, P, L, line, details)

    # scan-line thresholds of λ in order along the scan (for an increasing λ), and strictness:
    # region 1 class c is −t_{c+1} ≤ λ < −t_c, region 2 class c is t_c < λ ≤ t_{c+1}
    _LAM_T = np.array([-W_MAX, -2.0, -SQRT2, -0.5, 0.0, 0.0, 0.5, SQRT2, 2.0, W_MAX])
    _LAM_STRICT = np.array([False] * 5 + [True] * 5)
    _SEG_CLASS = np.array([3, 2, 1, 0, 0, 1, 2, 3], np.int64)  # segments 0-3 and 5-8 (4: λ == 0, dropped)
    _SCAN_MAX_SLOPE = 0.4
    """Beyond this |λ| slope along the scan lines (chords over ~24° from the scan axis) a scan line crosses
    the strip in under ~14 pixels: only the strip's ends are solved per line and the classes per pixel."""

    @classmethod
    def _scan_ok(cls, md):
        """Line pieces whose λ is constant along the scan lines or varies enough for the interval solution."""
        rowscan = np.abs(md["ux"]) >= np.abs(md["uy"])
        a = np.where(rowscan, md["nx"], md["ny"])
        aa = np.abs(a)
        return (md["chord"] > 0) & ((a == 0.0) | (aa >= SCAN_MIN_SLOPE))

    def _line_scan(self, sel, md, x0, x1, y0, y1, rows, vals):
        """Region samples of line pieces ``sel`` from exact per-scan-line intervals.

        A chord within 45° of the x axis is scanned by rows, the others by columns. Along
        a scan line t, λ = a·t + c and μ = a_μ·t + c_μ are computed as the per-pixel code
        would (monotone in t in floating point), so each class of §2.9 is an interval of
        t whose ends follow from (threshold − c)/a; ends within 1e-6 of an integer are
        decided by evaluating the predicate exactly on the neighbouring pixels.
        """
        W = self.Ww
        rowscan = np.abs(md["ux"][sel]) >= np.abs(md["uy"][sel])
        for rs in (True, False):
            ps = sel[rowscan == rs]
            if ps.size == 0:
                continue
            if rs:
                l0, l1, t0, t1 = y0[ps], y1[ps], x0[ps], x1[ps]
            else:
                l0, l1, t0, t1 = x0[ps], x1[ps], y0[ps], y1[ps]
            pos, rr, _ = ragged(l0, l1 - l0 + 1)  # scan lines
            p_ = ps[rr]
            lv = pos.astype(np.float64)
            xi, yi = md["xi"][p_], md["yi"][p_]
            nx_, ny_, ux_, uy_ = md["nx"][p_], md["ny"][p_], md["ux"][p_], md["uy"][p_]
            h = 0.5 * md["chord"][p_]
            if rs:  # the per-pixel formulas: λ = nx·x + (ny·(y − yi) − nx·xi), μ likewise with u, − chord/2
                a, c = nx_, ny_ * (lv - yi) - nx_ * xi
                am, cm = ux_, uy_ * (lv - yi) - ux_ * xi - h
            else:
                a, c = ny_, nx_ * (lv - xi) - ny_ * yi
                am, cm = uy_, ux_ * (lv - xi) - uy_ * yi - h
            tlo = t0[rr]
            thi = t1[rr] + 1
            # μ: from the first t with sgn·(μ + sgn·h) ≥ 0 to the first with sgn·(μ − sgn·h) > 0
            sm = np.where(am >= 0.0, 1.0, -1.0)
            mthr = np.stack([-sm * h, sm * h], axis=1)
            mb = self._breaks(am, cm, sm, mthr, np.array([False, True]), tlo, thi)
            sg = np.where(a >= 0.0, 1.0, -1.0)
            steep = np.abs(a) > self._SCAN_MAX_SLOPE
            if steep.any():  # short crossings: only the strip's ends per line, classes per pixel
                self._steep_scan(rs, steep, a, c, sg, mb, tlo, thi, pos, p_, rows, vals)
                keep = ~steep
                if not keep.any():
                    continue
                a, c, sg, mb, tlo, thi, pos, p_ = (v[keep] for v in (a, c, sg, mb, tlo, thi, pos, p_))
            lb = self._breaks(a, c, sg, sg[:, None] * self._LAM_T[None, :], self._LAM_STRICT, tlo, thi)
            lb = np.maximum(lb, mb[:, :1])
            lb = np.minimum(lb, mb[:, 1:])
            st = np.concatenate([lb[:, 0:4], lb[:, 5:9]], axis=1)
            en = np.concatenate([lb[:, 1:5], lb[:, 6:10]], axis=1)
            cnt = (en - st).ravel()
            nz = np.nonzero(cnt > 0)[0]
            if nz.size == 0:
                continue
            cnt = cnt[nz]
            line_i, seg = nz // 8, nz % 8
            reg2 = (seg >= 4) == (sg[line_i] > 0)
            code_seg = (p_[line_i] * 2 + reg2) * 64 + (self._SEG_CLASS[seg] << 4)
            off = np.cumsum(cnt) - cnt
            sid = np.repeat(np.arange(nz.size), cnt)  # one repeat; the rest are cheaper gathers
            pix = np.arange(int(cnt.sum()), dtype=np.int64)
            if rs:
                pix += (pos[line_i] * W + st.ravel()[nz] - off + ~reg2 * self.N)[sid]
            else:
                pix -= off[sid]
                pix *= W
                pix += (pos[line_i] + st.ravel()[nz] * W + ~reg2 * self.N)[sid]
            rows.append(code_seg[sid])
            vals.append(pix)

    def _steep_scan(self, rs, steep, a, c, sg, mb, tlo, thi, pos, p_, rows, vals):
        """Scan lines that cross the strip in few pixels: exact strip ends, then λ and its class per pixel
        (the per-pixel formula along the scan line)."""
        i = np.nonzero(steep)[0]
        a, c, sg, mb, tlo, thi, pos, p_ = a[i], c[i], sg[i], mb[i], tlo[i], thi[i], pos[i], p_[i]
        lb = self._breaks(a, c, sg, sg[:, None] * np.array([-W_MAX, W_MAX])[None, :], np.array([False, True]),
                          tlo, thi)
        st = np.maximum(lb[:, 0], mb[:, 0])
        cnt = np.minimum(lb[:, 1], mb[:, 1]) - st
        nz = np.nonzero(cnt > 0)[0]
        if nz.size == 0:
            return
        cnt = cnt[nz]
        off = np.cumsum(cnt) - cnt
        sid = np.repeat(np.arange(nz.size), cnt)
        t = np.arange(int(cnt.sum()), dtype=np.int64)
        t += (st[nz] - off)[sid]
        lam = a[nz][sid] * t.astype(np.float64) + c[nz][sid]
        d = np.abs(lam)
        if not d.all():  # a pixel on the curve belongs to neither region
            k = np.nonzero(d)[0]
            sid, t, lam, d = sid[k], t[k], lam[k], d[k]
        reg1 = lam < 0.0
        cls_ = (d > CLASS_EDGES[0]).astype(np.int64) + (d > CLASS_EDGES[1]) + (d > CLASS_EDGES[2])
        rows.append((p_[nz][sid] * 2 + ~reg1) * 64 + (cls_ << 4))
        W = self.Ww
        if rs:
            vals.append((pos[nz] * W)[sid] + t + reg1 * self.N)
        else:
            vals.append(pos[nz][sid] + t * W + reg1 * self.N)

    @staticmethod
    def _breaks(a, c, sg, thr, strict, tlo, thi):
        """For each scan line and threshold, the first t in [tlo, thi) where sg·(a·t + c − thr) ≥ 0 (> 0 if
        strict) holds, else thi; the predicate is monotone in t (sg = sign of a, or +1 when a = 0)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            ts = (thr - c[:, None]) / a[:, None]
            # first t >= ts; for a strict predicate that is ceil(ts) too unless ts is an integer,
            # and ends within 1e-6 of an integer are decided exactly below
            t = np.ceil(ts)
            near = np.abs((t - ts) - 0.5) > 0.5 - 1e-6
        zero = a == 0.0
        if zero.any():
            cz = c[zero, None]
            ok = np.where(strict[None, :], cz > thr[zero], cz >= thr[zero])
            t[zero] = np.where(ok, -np.inf, np.inf)
            near[zero] = False
        t = np.minimum(np.maximum(t, tlo[:, None]), thi[:, None])
        out = t.astype(np.int64)
        if near.any():
            li, ji = np.nonzero(near)
            aa, cc, ss, th, sj = a[li], c[li], sg[li], thr[li, ji], strict[ji]

            def pred(tt):
                v = ss * (aa * tt.astype(np.float64) + cc - th)
                return np.where(sj, v > 0.0, v >= 0.0)

            r = np.rint(ts[li, ji])
            r = np.clip(np.nan_to_num(r), tlo[li] - 1, thi[li] + 1).astype(np.int64)
            # the true end is within one of the rounded guess: first true among r − 1, r, r + 1
            res = np.where(pred(r - 1), r - 1, np.where(pred(r), r, r + 1))
            out[li, ji] = np.clip(res, tlo[li], thi[li])
        return out

    def _exact(self, row, r2i, cls, pix, P, L, line, details):
        """Mann–Whitney U of each piece from one packed-integer sort."""
        vals = self.Dext[pix]
        # pack (piece, value, region-2 flag, class) into one sortable integer
        qv = np.floor((vals - self.vmin) * self.scale).astype(np.int64)
        key = (row << (self._VAL_BITS + 3)) | (qv << 3) | (r2i << 2) | cls
        self._tick('ev_key')
        key.sort()
        self._tick('ev_sort')
        n = key.size
        row_s = key >> (self._VAL_BITS + 3)
        low = key & 7  # region-2 flag << 2 | class
        counts = np.bincount(row_s * 8 + low, minlength=8 * P).reshape(P, 2, 4).astype(np.float64)
        n1 = counts[:, 0, :]
        n2 = counts[:, 1, :]
        low8 = low.astype(np.int8)
        is2 = low8 >= 4
        i2 = np.nonzero(is2)[0]
        pstart = np.searchsorted(row_s, np.arange(P), side="left")
        ps = np.minimum(pstart, n - 1)
        row2 = row_s[i2]
        bidx = row2 * 4 + (low8[i2] - 4)
        grp = key >> 3
        prev = np.maximum(i2 - 1, 0)
        cross_tie = (grp[i2] == grp[prev]) & (i2 > 0) & ~is2[prev]
        gfirst = None
        if cross_tie.any():
            newg = np.ones(n, bool)
            newg[1:] = grp[1:] != grp[:-1]
            gfirst = np.maximum.accumulate(np.where(newg, np.arange(n), 0))[i2]
        U = np.empty((P, 4, 4))
        for c in range(4):
            m = low8 == c
            cum = np.cumsum(m, dtype=np.int32)
            base = cum[ps] - m[ps]
            base[pstart >= n] = cum[-1]
            # region 1 sorts before region 2 at equal values: cum[i2] counts region-1 values <= v
            w = cum[i2] - base[row2]
            if gfirst is not None:  # half of the ties: (#< + #<=) / 2
                lt = cum[gfirst] - m[gfirst] - base[row2]
                w = 0.5 * (w + lt)
            U[:, :, c] = np.bincount(bidx, weights=w, minlength=4 * P).reshape(P, 4)
        self._tick('ev_U')
        accepted, detail = self._decide(U, n1, n2, L, details)
        if details:
            detail["L"] = L
            detail["line"] = line
            return accepted, detail
        return accepted

    def _decide(self, U, n1, n2, L, details):
        """Accept flags from U[p, c2, c1] and the class counts n1[p, c], n2[p, c] (§2.11), all operators at once."""
        M = OPERATOR_MASK
        N1 = n1 @ M.T
        N2 = n2 @ M.T
        u = U.reshape(U.shape[0], 16) @ OPERATOR_PAIRS  # integer or half-integer sums: exact in any order
        valid = (N1 > 0) & (N2 > 0)
        sd = np.sqrt(np.where(valid, N1 * N2 * (N1 + N2 + 1.0) / 12.0, 1.0))
        z = (u - 0.5 * N1 * N2) / sd
        lnfa = np.where(valid, log10_nt(self.xy_size, L)[:, None] + log10_p_upper(z), np.inf)
        accepted = (lnfa < 0.0).any(axis=1)
        detail = {"U": u, "n1": N1, "n2": N2, "log_nfa": lnfa} if details else {}
        return accepted, detail
