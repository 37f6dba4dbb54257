# SPDX-License-Identifier: GPL-3.0-or-later
"""Compiled twin of :mod:`.corners`: one vertex colour of the fold-free relaxation. Uses no bpy.

The same steps per vertex as :func:`.corners.constrained_relax`, the 12 constraints of a vertex in
registers instead of (12, n) temporaries (equal to the NumPy result to 1e-12; only the order of a
few sums differs; ``tests/engine/transport/test_corners.py``). The rule for twins:
``docs/design/compiled.md``.
"""

from __future__ import annotations

import numpy as np

from .. import jit

__all__ = ["relax_colour"]


@jit.kernel
def relax_colour(Xf, Yf, pad_of, nbr, dead, hx_ptr, hx_ind, hx_val, hy_ptr, hy_ind, hy_val, g0c, step, free,
                 i_c, i_n, i_p, floor, tiny, dxy):
    """One vertex colour of ``corners.constrained_relax``, in place on the padded grids
    Xf, Yf ((N+2)² flat): the Gauss–Seidel step of every vertex of the colour from the same state
    (vertices of one colour are coupled through H, so all steps are computed first), then per
    vertex the fold-free fraction of its step and the slide along the constraint it met.
    ``pad_of[v]``: the flat index of vertex v in the padded grids."""
    nv = nbr.shape[1]
    for r in range(nv):  # H rows: x and y decouple
        sx = 0.0
        for a in range(hx_ptr[r], hx_ptr[r + 1]):
            c = hx_ind[a]
            sx += hx_val[a] * Xf[pad_of[c]]
        sy = 0.0
        for a in range(hy_ptr[r], hy_ptr[r + 1]):
            c = hy_ind[a]
            sy += hy_val[a] * Yf[pad_of[c]]
        dxy[r, 0] = (g0c[r, 0] - sx) * step[r, 0]
        dxy[r, 1] = (g0c[r, 1] - sy) * step[r, 1]
    bx = np.empty(12)
    by = np.empty(12)
    slack = np.empty(12)
    bd = np.empty(12)
    rr = np.empty(12)
    for r in range(nv):
        dx = dxy[r, 0]
        dy = dxy[r, 1]
        rmax = 0.0
        for c in range(12):
            ic = nbr[i_c[c], r]
            inn = nbr[i_n[c], r]
            ip = nbr[i_p[c], r]
            cx = Xf[ic]
            cy = Yf[ic]
            e1x = Xf[inn] - cx
            e1y = Yf[inn] - cy
            e2x = Xf[ip] - cx
            e2y = Yf[ip] - cy
            slack[c] = max(e1x * e2y - e1y * e2x - floor, 0.0) + dead[c, r]
            if c < 4:      # the vertex is the corner
                bx[c] = e2y - e1y
                by[c] = e1x - e2x
            elif c < 8:    # it is the previous vertex
                bx[c] = e1y
                by[c] = -e1x
            else:          # it is the next vertex
                bx[c] = -e2y
                by[c] = e2x
            bd[c] = bx[c] * dx + by[c] * dy
            rr[c] = max(bd[c], 0.0) / slack[c]
            if c == 0 or rr[c] > rmax:
                rmax = rr[c]
        f1 = 1.0 / max(rmax, 1.0)
        nx = 0.0
        ny = 0.0
        if rmax > 1.0:
            for c in range(12):
                if rr[c] >= rmax:
                    nx += bx[c]
                    ny += by[c]
        rx = (1.0 - f1) * dx
        ry = (1.0 - f1) * dy
        nn = nx * nx + ny * ny
        proj = (rx * nx + ry * ny) / (nn if nn > 0 else 1.0)
        rx = (rx - proj * nx) * free[r, 0]
        ry = (ry - proj * ny) * free[r, 1]
        m2 = 0.0
        for c in range(12):
            s2 = max(slack[c] - bd[c] * f1, tiny)
            v = max(bx[c] * rx + by[c] * ry, 0.0) / s2
            if c == 0 or v > m2:
                m2 = v
        f2 = 0.98 / max(m2, 1.0)
        me = nbr[4, r]
        Xf[me] += f1 * dx + f2 * rx
        Yf[me] += f1 * dy + f2 * ry
