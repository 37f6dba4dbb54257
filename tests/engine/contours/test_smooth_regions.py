# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests of the batched lateral regions and Mann–Whitney test (contours/smooth/regions.py, §2.9–2.11)
against a brute-force evaluation of each piece."""

from __future__ import annotations

import math

import numpy as np
import pytest

from matmorpher.matmorpher_addon.contours.smooth.base import SmoothContourStats
from matmorpher.matmorpher_addon.contours.smooth.constants import KAPPA, SIGMA, W_MAX
from matmorpher.matmorpher_addon.contours.smooth.regions import RegionTester


def _brute_force_piece(D, X, Y, i, k, q):
    """Independent evaluation of one piece: regions from §2.9, U by counting pairs."""
    j = i + (k - i) // 2
    pi, pj, pk = np.array([X[i], Y[i]]), np.array([X[j], Y[j]]), np.array([X[k], Y[k]])
    u = (pk - pi) / np.linalg.norm(pk - pi)
    nu = np.array([-u[1], u[0]])
    H, W = D.shape
    x0, x1 = max(int(math.floor(X[i:k + 1].min())) - 3, 0), min(int(math.floor(X[i:k + 1].max())) + 2, W - 1)
    y0, y1 = max(int(math.floor(Y[i:k + 1].min())) - 3, 0), min(int(math.floor(Y[i:k + 1].max())) + 2, H - 1)
    samples = []  # (value, region1?, delta)
    if abs(nu @ (pj - pi)) < SIGMA:
        L = np.linalg.norm(pk - pi)
        mid = 0.5 * (pi + pk)
        for yy in range(y0, y1 + 1):
            for xx in range(x0, x1 + 1):
                qv = np.array([xx, yy], float)
                lam, mu = nu @ (qv - pi), u @ (qv - mid)
                if abs(mu) <= L / 2 and abs(lam) <= W_MAX and lam != 0:
                    samples.append((D[yy, xx], lam < 0, abs(lam)))
        is_line = True
    else:
        A = np.array([[2 * (pj - pi)[0], 2 * (pj - pi)[1]], [2 * (pk - pi)[0], 2 * (pk - pi)[1]]])
        rhs = np.array([pj @ pj - pi @ pi, pk @ pk - pi @ pi])
        c = np.linalg.solve(A, rhs)
        R = np.linalg.norm(pi - c)
        ang = lambda p: math.atan2(p[1] - c[1], p[0] - c[0])  # noqa: E731
        ai, aj, ak = ang(pi), ang(pj), ang(pk)
        s = 1 if (aj - ai) % (2 * math.pi) < (ak - ai) % (2 * math.pi) else -1
        a0 = ai if s == 1 else ak
        delta = ((ak - ai) if s == 1 else (ai - ak)) % (2 * math.pi)
        L = R * delta
        for yy in range(y0, y1 + 1):
            for xx in range(x0, x1 + 1):
                qv = np.array([xx, yy], float)
                rho = np.linalg.norm(qv - c) - R
                if (ang(qv) - a0) % (2 * math.pi) <= delta and abs(rho) <= W_MAX and rho != 0:
                    samples.append((D[yy, xx], s * rho > 0, abs(rho)))
        is_line = False
    out = []
    for w, g in ((math.sqrt(2), 0), (math.sqrt(2), 1), (2, 0), (2, 1), (W_MAX, 0), (W_MAX, 1)):
        r1 = np.array([v + KAPPA * q for v, one, d in samples if one and g / 2 < d <= w])
        r2 = np.array([v for v, one, d in samples if not one and g / 2 < d <= w])
        U = float(np.sum(r2[:, None] > r1[None, :]) + 0.5 * np.sum(r2[:, None] == r1[None, :])) \
            if r1.size and r2.size else 0.0
        out.append((U, r1.size, r2.size))
    return out, L, is_line


@pytest.mark.parametrize("shape,ties", [("line", False), ("arc_ccw", False), ("arc_cw", False),
                                        ("line", True), ("arc_ccw", True), ("steep", False), ("steep", True),
                                        ("flat", False), ("upward", False)])
def test_batched_mann_whitney_matches_brute_force(shape, ties):
    rng = np.random.default_rng(7)
    H = W = 80
    D = rng.normal(0, 3, (H, W))
    q = 0.0 if ties else 2.0
    t = np.linspace(0, 1, 40)
    if shape == "line":  # scanned by rows
        X, Y = 15 + 45 * t, 20 + 30.0 * t + 0.2 * np.sin(9 * t)
    elif shape == "steep":  # scanned by columns
        X, Y = 20 + 25.0 * t + 0.2 * np.sin(9 * t), 12 + 55 * t
    elif shape == "flat":  # chords along an integer row: λ constant on each row, the curve's row dropped
        X, Y = 10 + 55 * t, np.full(t.size, 30.0)
    elif shape == "upward":  # decreasing λ along the scan lines, the other region on the right
        X, Y = 62 - 50 * t, 20 + 14.0 * t + 0.2 * np.sin(7 * t)
    else:
        th = (0.3 + 1.6 * t) * (1 if shape == "arc_ccw" else -1)
        X, Y = 40.37 + 22.13 * np.cos(th), 39.81 + 22.13 * np.sin(th)  # generic: no pixel exactly on a class boundary
    # put a contrast across the curve so U is far from trivial
    yy, xx = np.mgrid[0:H, 0:W]
    D += 2.0 * np.sin(0.3 * xx + 0.2 * yy)
    if ties:  # integer values and no shift: many ties across the two regions
        D = np.round(D)
    stats = SmoothContourStats()
    tester = RegionTester(D, X, Y, q, float(H * W), stats)
    gi = np.array([0, 3, 5, 0])
    gk = np.array([39, 30, 25, 20])
    acc, det = tester.evaluate(gi, gk, details=True)
    for p in range(gi.size):
        ops, L, is_line = _brute_force_piece(D, X, Y, gi[p], gk[p], q)
        assert bool(det["line"][p]) == is_line
        assert det["L"][p] == pytest.approx(L, rel=1e-9)
        for o, (U, n1, n2) in enumerate(ops):
            assert det["n1"][p, o] == n1 and det["n2"][p, o] == n2
            assert det["U"][p, o] == pytest.approx(U, abs=1e-6)
