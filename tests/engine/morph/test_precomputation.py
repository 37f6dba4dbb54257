# SPDX-License-Identifier: GPL-3.0-or-later
"""What a material needs once for all its frames (morph/precomputation.py): the packed banks and
their views, the dering bounds kept per bank, the warp images kept per (B, transport)."""

import numpy as np
import pytest

from matmorpher.matmorpher_addon.errors import Cancelled, MatMorpherError
from matmorpher.matmorpher_addon.material import Material
from matmorpher.matmorpher_addon.morph import precomputation
from matmorpher.matmorpher_addon.morph import resample
from matmorpher.matmorpher_addon.morph.settings import MorphSettings
from matmorpher.shaders import morph_programs as mp


def random_material(h, w, seed):
    rng = np.random.default_rng(seed)
    n = np.zeros((h, w, 3), np.float32)
    n[..., 2] = 1.0
    return Material(albedo=rng.random((h, w, 3)).astype(np.float32), normal=n,
                    roughness=rng.random((h, w)).astype(np.float32), metallic=np.zeros((h, w), np.float32),
                    height=rng.random((h, w)).astype(np.float32))


def test_the_precomputation_keeps_the_bounds_of_its_bank():
    a = random_material(16, 16, 14)
    pre = precomputation.precompute(a)
    cs = MorphSettings.color_space
    first = pre.fetch_bounds("full", cs, "bicubic", True)
    assert pre.fetch_bounds("full", cs, "bicubic", True) is first and "fetch_bounds" in pre.time_s
    assert precomputation.frame_bounds(pre, pre, MorphSettings(mode="linear")) is None
    assert precomputation.frame_bounds(pre, pre, MorphSettings(filter="bilinear")) is None
    assert precomputation.frame_bounds(pre, pre, MorphSettings(filter="bicubic"))["A"] is first
    bank = pre.banks[f"full_{cs}"]
    assert first.source == resample.data_address(bank.reshape(-1, 9)) and first.shape == (16, 16)


@pytest.mark.parametrize("first", ["rgb", "ycbcr"])
def test_the_packed_banks_hold_the_maps_and_their_views(first):
    """Both first colour spaces (the RGB one packs in one banded pass) give the same bank layout:
    rmh, detail and the gaussianised albedo, and a second colour space computed on first use."""
    m = random_material(12, 20, 3)
    pre = precomputation.precompute(m, color_spaces=(first,))
    bank = pre.banks[f"full_{first}"]
    assert bank.shape == (12, 20, 9) and bank.dtype == np.float32
    np.testing.assert_array_equal(pre.rmh, np.dstack([m.roughness, m.metallic, m.height]))
    assert pre.detail.shape == (12, 20, 3)
    np.testing.assert_array_equal(bank[..., 6:9], pre.gauss(first).gauss)
    other = "ycbcr" if first == "rgb" else "rgb"
    assert f"full_{other}" not in pre.banks
    g = pre.gauss(other)
    np.testing.assert_array_equal(pre.banks[f"full_{other}"][..., :6], bank[..., :6])
    np.testing.assert_array_equal(pre.banks[f"full_{other}"][..., 6:9], g.gauss)
    images = pre.images("A", mp.MorphConfig(mode="warp"))
    np.testing.assert_array_equal(images["A.albedo"], m.albedo)
    np.testing.assert_array_equal(images["A.normal"], m.normal)


def test_precompute_refuses_no_or_an_unknown_colour_space():
    m = random_material(8, 8, 1)
    with pytest.raises(MatMorpherError, match="at least one colour space"):
        precomputation.precompute(m, color_spaces=())
    with pytest.raises(MatMorpherError, match="colour space 'hsv'"):
        precomputation.precompute(m, color_spaces=("hsv",))
    with pytest.raises(Cancelled):
        precomputation.precompute(m, progress=lambda f, msg: False)


def test_the_warp_images_are_kept_per_b_and_key_the_last_four():
    pre_a = precomputation.precompute(random_material(8, 8, 1))
    pre_b = precomputation.precompute(random_material(8, 8, 2))
    calls = []

    def compute(v):
        def run():
            calls.append(v)
            return np.full((8, 8, 3), v, np.float32)
        return run

    first = pre_a.cached_warp_image(("k", 0), pre_b, compute(0))
    assert pre_a.cached_warp_image(("k", 0), pre_b, compute(9)) is first and calls == [0]
    other_b = precomputation.precompute(random_material(8, 8, 3))
    assert pre_a.cached_warp_image(("k", 0), other_b, compute(1))[0, 0, 0] == 1  # another B: recomputed
    for v in range(2, 6):
        pre_a.cached_warp_image(("k", v), pre_b, compute(v))
    assert calls == [0, 1, 2, 3, 4, 5]
    pre_a.cached_warp_image(("k", 0), other_b, compute(6))  # the oldest was dropped
    assert calls[-1] == 6
