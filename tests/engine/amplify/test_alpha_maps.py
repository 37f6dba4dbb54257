# SPDX-License-Identifier: GPL-3.0-or-later
"""Random soft α maps (``amplify.alpha_maps``): seeded, tileable, soft, both materials shown."""

from __future__ import annotations

import numpy as np

from matmorpher.matmorpher_addon.amplify.alpha_maps import random_alpha_map


def test_random_alpha_maps_are_seeded_tileable_soft_and_show_both_materials():
    a = random_alpha_map((128, 96), 7)
    assert a.shape == (128, 96) and a.dtype == np.float32
    assert np.array_equal(a, random_alpha_map((128, 96), 7))          # seeded
    assert not np.array_equal(a, random_alpha_map((128, 96), 8))
    assert a.min() <= 0.02 and a.max() >= 0.98                        # both materials show
    assert np.array_equal(a, np.round(a * 65535) / 65535)              # exactly what alpha.png stores
    for axis in (0, 1):
        steps = np.abs(np.diff(a, axis=axis))
        seam = np.abs(np.take(a, 0, axis=axis) - np.take(a, -1, axis=axis))
        # tileable: the wrap-around step is like any other step; soft: α changes by at most 30 per unit
        # of UV (a transition spans ≥ 1/30 of the tile, ~34 texels at 1K), whatever the resolution
        assert seam.max() <= steps.max() + 1e-6
        assert steps.max() * a.shape[axis] < 30
    # the same map at another resolution: sampled from the same function of UV
    big = random_alpha_map((256, 192), 7)
    assert np.abs(big[::2, ::2] - a).mean() < 0.05
