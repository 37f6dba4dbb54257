# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests of the contour memo (contours/memo.py)."""

from __future__ import annotations

from procedural_edges import road_material


def test_contour_memo_reuses_a_result_for_the_same_maps_and_settings():
    """Show Contours then Compute Transport on unchanged sources detect once (the sidebar's memo)."""
    from matmorpher.matmorpher_addon.contours.memo import ContourMemo

    road, _ = road_material(128, noise=10.0, seed=0)
    memo = ContourMemo(size=2)
    calls = []
    a = memo.get(road, "albedo", max_size=128, Q=2.0, progress=lambda f, m: calls.append(m))
    b = memo.get(road.with_maps(albedo=road.albedo.copy()), "albedo", max_size=128, Q=2.0)
    assert b is a and memo.hits == 1
    assert memo.get(road, "albedo", max_size=128, Q=1.0) is not a  # another setting
    changed = road.albedo.copy()
    changed[0, 0, 0] += 0.01
    assert memo.get(road.with_maps(albedo=changed), "albedo", max_size=128, Q=2.0) is not a  # another map
    assert memo.hits == 1
