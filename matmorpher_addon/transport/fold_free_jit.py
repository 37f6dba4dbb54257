# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :func:`.fold_free.path_safe_step` (the fold-free projection along the α path).

The NumPy projection runs a few dozen rounds of gathers over the triangles that break
the bound; per round only a few arithmetic operations per triangle, so NumPy's
temporaries dominate. This kernel runs the same rounds in one loop: the same
per-triangle Jacobians (F · rest-edge inverse, products in the same order), the same
quadratic roots over the same α samples, the same order-independent vertex update,
and after each round it checks the triangles touching a shortened vertex (the only
ones that can have changed). Equal to the
NumPy result in the tests (``tests/engine/transport/test_fold_free.py``).

Without Numba (or with ``MATMORPHER_NO_JIT=1``) the NumPy code runs.
"""

from __future__ import annotations

import math

import numpy as np

from .. import jit

__all__ = ["path_safe_step"]


@jit.kernel
def _root(c0, c1, c2):
    """Largest τ ∈ [0, 1] with c0 + c1 τ + c2 τ² ≥ 0 on [0, τ] (``fold_free._smallest_root``)."""
    if c0 <= 0.0:
        return 0.0
    r = math.inf
    if abs(c2) > 1e-14:
        disc = c1 * c1 - 4.0 * c2 * c0
        if disc >= 0.0:
            sq = math.sqrt(disc)
            r1 = (-c1 - sq) / (2.0 * c2)
            r2 = (-c1 + sq) / (2.0 * c2)
            if r1 > 0.0:
                r = r1
            if r2 > 0.0 and r2 < r:
                r = r2
    elif c1 < 0.0:
        r1 = -c0 / c1
        if r1 > 0.0:
            r = r1
    return min(max(r, 0.0), 1.0)


@jit.kernel
def _jac(v, tri, inv, t, J):
    a, b, c = tri[t, 0], tri[t, 1], tri[t, 2]
    e1x, e1y = v[b, 0] - v[a, 0], v[b, 1] - v[a, 1]
    e2x, e2y = v[c, 0] - v[a, 0], v[c, 1] - v[a, 1]
    J[0] = e1x * inv[t, 0, 0] + e2x * inv[t, 1, 0]
    J[1] = e1x * inv[t, 0, 1] + e2x * inv[t, 1, 1]
    J[2] = e1y * inv[t, 0, 0] + e2y * inv[t, 1, 0]
    J[3] = e1y * inv[t, 0, 1] + e2y * inv[t, 1, 1]


@jit.kernel
def _violates(J, margin, has_bounds, lo, hi, K):
    d00, d01, d10, d11 = J[0] - 1.0, J[1], J[2], J[3] - 1.0
    tr = d00 + d11
    dt = d00 * d11 - d01 * d10
    end = 1.0 + tr + dt
    best = min(1.0, end)
    if dt > 0:
        star = -tr / (2.0 * dt)
        if star > 0.0 and star < 1.0:
            mid = 1.0 + star * tr + star * star * dt
            if mid < best:
                best = mid
    if best < margin:
        return True
    if has_bounds:
        det = J[0] * J[3] - J[1] * J[2]
        if not (det >= lo and det <= hi):
            return True
        if math.isfinite(K):
            n = J[0] * J[0] + J[1] * J[1] + J[2] * J[2] + J[3] * J[3]
            if not (n <= (K + 1.0 / K) * det):
                return True
    return False


@jit.kernel
def _fraction(J0, J1, alphas, margin, has_bounds, lo, hi, K):
    dJ0, dJ1, dJ2, dJ3 = J1[0] - J0[0], J1[1] - J0[1], J1[2] - J0[2], J1[3] - J0[3]
    D00, D01, D10, D11 = J0[0] - 1.0, J0[1], J0[2], J0[3] - 1.0
    frac = 1.0
    for i in range(alphas.shape[0]):
        al = alphas[i]
        a00, a01, a10, a11 = 1.0 + al * D00, al * D01, al * D10, 1.0 + al * D11
        b00, b01, b10, b11 = al * dJ0, al * dJ1, al * dJ2, al * dJ3
        c0 = a00 * a11 - a01 * a10 - margin
        c1 = a00 * b11 + a11 * b00 - a01 * b10 - a10 * b01
        c2 = b00 * b11 - b01 * b10
        r = _root(c0, c1, c2)
        if r < frac:
            frac = r
    if has_bounds:
        q0 = J0[0] * J0[3] - J0[1] * J0[2]
        q1 = J0[0] * dJ3 + J0[3] * dJ0 - J0[1] * dJ2 - J0[2] * dJ1
        q2 = dJ0 * dJ3 - dJ1 * dJ2
        tau = _root(q0 - lo, q1, q2)
        if math.isfinite(hi):
            tau = min(tau, _root(hi - q0, -q1, -q2))
        if math.isfinite(K):
            n0 = J0[0] * J0[0] + J0[1] * J0[1] + J0[2] * J0[2] + J0[3] * J0[3]
            n1 = 2.0 * (J0[0] * dJ0 + J0[1] * dJ1 + J0[2] * dJ2 + J0[3] * dJ3)
            n2 = dJ0 * dJ0 + dJ1 * dJ1 + dJ2 * dJ2 + dJ3 * dJ3
            c = K + 1.0 / K
            tau = min(tau, _root(c * q0 - n0, c * q1 - n1, c * q2 - n2))
        frac = min(frac, tau)
    return frac


@jit.kernel
def path_safe_step(v_old, v_new, tri, inv, alphas, margin, has_bounds, lo, hi, K, max_rounds, out):
    """``fold_free.path_safe_step`` into ``out``: the rounds used (0: the whole step is safe, ``out`` =
    v_old + (v_new − v_old)), −1 when they ran out."""
    n = v_old.shape[0]
    T = tri.shape[0]
    J = np.empty(4)
    J1 = np.empty(4)
    bad = np.empty(T, np.int64)
    for i in range(n):      # the whole step, as v_old + τ (v_new − v_old) with τ = 1
        out[i, 0] = v_old[i, 0] + 1.0 * (v_new[i, 0] - v_old[i, 0])
        out[i, 1] = v_old[i, 1] + 1.0 * (v_new[i, 1] - v_old[i, 1])
    nb = 0
    for t in range(T):
        _jac(out, tri, inv, t, J)
        if _violates(J, margin, has_bounds, lo, hi, K):
            bad[nb] = t
            nb += 1
    if nb == 0:
        return 0
    tau = np.ones(n)
    start = np.ones(n)
    for rnd in range(max_rounds):
        for i in range(n):
            start[i] = tau[i]
        for m in range(nb):
            t = bad[m]
            _jac(v_old, tri, inv, t, J)
            _jac(out, tri, inv, t, J1)
            f = 0.9 * _fraction(J, J1, alphas, margin, has_bounds, lo, hi, K)
            for c in range(3):
                vtx = tri[t, c]
                cand = f * start[vtx]
                if cand < tau[vtx]:
                    tau[vtx] = cand
        for i in range(n):
            if tau[i] < 1e-4:
                tau[i] = 0.0
            out[i, 0] = v_old[i, 0] + tau[i] * (v_new[i, 0] - v_old[i, 0])
            out[i, 1] = v_old[i, 1] + tau[i] * (v_new[i, 1] - v_old[i, 1])
        nb = 0
        for t in range(T):
            # only triangles with a shortened vertex can have changed since the first check
            if tau[tri[t, 0]] == 1.0 and tau[tri[t, 1]] == 1.0 and tau[tri[t, 2]] == 1.0:
                continue
            _jac(out, tri, inv, t, J)
            if _violates(J, margin, has_bounds, lo, hi, K):
                bad[nb] = t
                nb += 1
        if nb == 0:
            return rnd + 1
    return -1
