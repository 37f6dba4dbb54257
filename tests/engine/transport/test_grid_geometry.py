# SPDX-License-Identifier: GPL-3.0-or-later
"""The grid convention (``transport/grid_geometry.py``; its triangles and path Jacobians: ``test_fold_free.py``)."""

from __future__ import annotations

import pytest

from matmorpher.matmorpher_addon import transport as tg


def test_identity_grid_convention():
    g = tg.identity_grid(5)
    assert g.shape == (5, 5, 2)
    assert tuple(g[0, 4]) == (1.0, 0.0) and tuple(g[4, 0]) == (0.0, 1.0)   # target[l, k] = (k, l)/(N-1)
    assert (tg.grid_jacobians(g) == pytest.approx(1.0))
