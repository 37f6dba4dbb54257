# SPDX-License-Identifier: GPL-3.0-or-later
"""The transport's linear solver (``transport/linear_solver.py``): multigrid-preconditioned CG against SuperLU."""

from __future__ import annotations

import numpy as np

from matmorpher.matmorpher_addon import transport as tg
from transport_cases import line_network, smooth_warp


def test_multigrid_matches_direct_solver():
    P = line_network(1 / 4, 1 / 256)
    Q = smooth_warp(P, 0.01)
    # every solve to a tight tol: the two solvers then agree to 1e-5 whatever the data weight
    kw = dict(grid_size=40, iterations=2, intermediate_reduction=0.0, tol=1e-8)
    a = tg.solve_transport(P, Q, tg.TransportSettings(solver="direct", **kw))
    b = tg.solve_transport(P, Q, tg.TransportSettings(solver="multigrid", **kw))
    assert np.abs(a.target - b.target).max() < 1e-5
