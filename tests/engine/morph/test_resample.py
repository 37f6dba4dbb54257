# SPDX-License-Identifier: GPL-3.0-or-later
"""The reconstruction filters of matmorpher_addon.morph.resample and the sharp fetch of the bakes."""

import numpy as np
import pytest

from matmorpher.matmorpher_addon import jit
from matmorpher.matmorpher_addon.morph import frame as morph
from matmorpher.matmorpher_addon.morph import resample
from matmorpher.matmorpher_addon.errors import MatMorpherError
from matmorpher.matmorpher_addon.material import Material
from matmorpher.matmorpher_addon.morph.numpy_ops import NumpyOps
from matmorpher.matmorpher_addon.transport import identity_grid


def centres(h, w):
    """UVs of the texel centres of an h × w image, (h, w) each."""
    r, c = np.mgrid[0:h, 0:w]
    return ((c + 0.5) / w).astype(np.float32), (1.0 - (r + 0.5) / h).astype(np.float32)


def shifted(h, w, dx, dy):
    u, v = centres(h, w)
    return u + np.float32(dx / w), v - np.float32(dy / h)  # +dx columns, +dy rows


@pytest.mark.parametrize("name", resample.FILTERS)
def test_every_filter_interpolates_the_texel_centres(name):
    rng = np.random.default_rng(1)
    data = rng.random((24 * 20, 5)).astype(np.float32)
    u, v = centres(24, 20)
    out = resample.sample(data, (24, 20), u, v, filter=name, dering=False)
    assert np.abs(out.T - data).max() < 1e-5


@pytest.mark.skipif(not jit.available(), reason="Numba not available")
@pytest.mark.parametrize("name", resample.SHARP_FILTERS)
@pytest.mark.parametrize("wrap", [True, False])
@pytest.mark.parametrize("channels", [3, 9, 12])
def test_compiled_kernel_matches_the_numpy_reference(name, wrap, channels):
    rng = np.random.default_rng(2)
    h, w = 17, 23
    data = rng.random((h * w, channels)).astype(np.float32)
    u = rng.uniform(-0.3, 1.3, 4000).astype(np.float32)  # outside [0, 1]: wrap or clamp
    v = rng.uniform(-0.3, 1.3, 4000).astype(np.float32)
    for dering in (True, False):
        got = resample.sample(data, (h, w), u, v, wrap=wrap, filter=name, dering=dering)
        bounds = resample.fetch_bounds(data, (h, w), filter=name, wrap=wrap) if dering else None
        ref = resample._sample_numpy(data, (h, w), u, v, wrap, name, bounds)
        assert got.shape == (channels, 4000)
        assert np.abs(got - ref).max() < 2e-6


@pytest.mark.parametrize("name", ["bicubic", "lanczos3"])
@pytest.mark.parametrize("wrap", [True, False])
def test_the_bounds_are_the_range_of_the_taps(name, wrap):
    # brute force, independent of both implementations: for each sample, the min and max of the
    # k × k texels its taps read (wrapped or clamped indices); the dering clamp must be that range,
    # widened by at most one code step (1/255 of the channel's range), and the compiled bounds
    # must equal the NumPy ones code for code
    rng = np.random.default_rng(12)
    h, w, C = 15, 21, 9
    data = rng.random((h * w, C)).astype(np.float32)
    data[:, 4] *= 0.01  # channels of very different ranges
    data[:, 5] = 0.25  # a constant channel
    b = resample.fetch_bounds(data, (h, w), filter=name, wrap=wrap, ridge=0.0)  # the plain footprint range
    span = data.max(0) - data.min(0)
    inv = np.where(span > 0, 255.0 / np.where(span > 0, span, 1), 0).astype(np.float64)
    ref_codes = resample._bounds_numpy(data, (h, w), resample.taps(name), wrap, data.min(0).astype(np.float64), inv)
    assert np.array_equal(b.codes, ref_codes)
    u = rng.uniform(0.02, 0.98, 3000).astype(np.float32)
    v = rng.uniform(0.02, 0.98, 3000).astype(np.float32)
    if wrap:
        u, v = u * 1.4 - 0.2, v * 1.4 - 0.2
    k = resample.taps(name)
    x0 = np.floor(u.astype(np.float64) * w - 0.5).astype(int)
    y0 = np.floor((1 - v.astype(np.float64)) * h - 0.5).astype(int)
    if not wrap:  # Extend: within half a texel of the border, the range of the nearest texel's taps
        x0, y0 = np.clip(x0, 0, w - 1), np.clip(y0, 0, h - 1)  # (one more row or column than read)
    img = data.reshape(h, w, C)
    lo = np.full((u.size, C), np.inf)
    hi = np.full((u.size, C), -np.inf)
    for j in range(k):
        for i in range(k):
            rr, cc = y0 + j - (k // 2 - 1), x0 + i - (k // 2 - 1)
            rr, cc = (rr % h, cc % w) if wrap else (np.clip(rr, 0, h - 1), np.clip(cc, 0, w - 1))
            lo, hi = np.minimum(lo, img[rr, cc]), np.maximum(hi, img[rr, cc])
    free = resample.sample(data, (h, w), u, v, wrap=wrap, filter=name, dering=False).T
    got = resample.sample(data, (h, w), u, v, wrap=wrap, filter=name, bounds=b).T
    step = span / 255 + 1e-6
    assert (got >= lo - step).all() and (got <= hi + step).all()
    inside = (free >= lo) & (free <= hi)
    assert np.abs(got - free)[inside].max() < 1e-6  # within the range: untouched
    assert np.abs(got - np.clip(free, lo, hi)).max() <= step.max()
    assert np.abs(got[:, 5] - 0.25).max() < 1e-6
    assert (~inside).mean() > 0.05  # the filter did overshoot the range somewhere


@pytest.mark.parametrize("wrap", [True, False])
def test_ridges_and_valleys_widen_the_bounds_by_their_excess(wrap):
    # brute force, independent of both implementations: per floor texel, the excess of a 2-texel
    # ridge (valley) across x over the core rows y0, y0+1, and across y over the core columns; the
    # bounds must be the footprint range widened by RIDGE_OVERSHOOT × that excess (within a code step),
    # and the compiled codes must equal the NumPy ones
    rng = np.random.default_rng(21)
    h, w, C = 11, 13, 9
    img = rng.random((h, w, C)).astype(np.float32) * 0.2
    img[:, 5:7, 0] += 0.8  # a 2-texel line along y, another along x, a groove
    img[3:5, :, 1] += 0.8
    img[:, 8:10, 2] -= 0.5
    data = img.reshape(-1, C)
    k = resample.RIDGE_OVERSHOOT
    b = resample.fetch_bounds(data, (h, w), wrap=wrap)
    plain = resample.fetch_bounds(data, (h, w), wrap=wrap, ridge=0.0)
    assert b.ridge == k and plain.ridge == 0.0
    m = resample._code_margin(k)
    step = (data.max(0) - data.min(0)).astype(np.float64) / (255 - 2 * m)
    ref = resample._bounds_numpy(data, (h, w), 4, wrap, data.min(0) - m * step, 1.0 / step, k)
    assert np.array_equal(b.codes, ref)

    def at(r, c):
        return img[r % h, c % w] if wrap else img[min(max(r, 0), h - 1), min(max(c, 0), w - 1)]

    up = np.zeros((h, w, C))
    dn = np.zeros((h, w, C))
    for r in range(h):
        for c in range(w):
            rx = np.min([np.minimum(at(y, c), at(y, c + 1)) - np.maximum(at(y, c - 1), at(y, c + 2))
                         for y in (r, r + 1)], axis=0)
            ry = np.min([np.minimum(at(r, x), at(r + 1, x)) - np.maximum(at(r - 1, x), at(r + 2, x))
                         for x in (c, c + 1)], axis=0)
            vx = np.min([np.minimum(at(y, c - 1), at(y, c + 2)) - np.maximum(at(y, c), at(y, c + 1))
                         for y in (r, r + 1)], axis=0)
            vy = np.min([np.minimum(at(r - 1, x), at(r + 2, x)) - np.maximum(at(r, x), at(r + 1, x))
                         for x in (c, c + 1)], axis=0)
            up[r, c] = np.maximum(0, np.maximum(rx, ry))
            dn[r, c] = np.maximum(0, np.maximum(vx, vy))
    lo0, hi0 = plain.decode()
    lo, hi = b.decode()
    assert np.abs(lo - (lo0 - k * dn.reshape(-1, C))).max(axis=0).max() <= 2 * step.max() + 1e-6
    assert np.abs(hi - (hi0 + k * up.reshape(-1, C))).max(axis=0).max() <= 2 * step.max() + 1e-6
    assert up[:, 5, 0].min() > 0.5 and up[3, :, 1].min() > 0.5 and dn[:, 8, 2].min() > 0.2  # the lines are found
    assert (up.reshape(-1, C) > 0).mean() < 0.5  # … and not everywhere


def test_a_two_texel_line_keeps_its_peak_between_its_texels():
    # the band-limited value half-way between a 2-texel line's texels is 1.27 × its height (Keys a = −1:
    # 1.25); the plain footprint clamp cuts it to 1, the ridge allowance keeps it, and a step edge beside
    # it still does not overshoot
    h, w = 32, 32
    r, c = np.mgrid[0:h, 0:w]
    img = ((c == 10) | (c == 11)).astype(np.float32) + (c >= 22).astype(np.float32)
    data = img.reshape(-1, 1)
    u, v = shifted(h, w, 0.5, 0.3)
    out = resample.sample(data, (h, w), u, v).reshape(h, w)
    plain = resample.sample(data, (h, w), u, v, bounds=resample.fetch_bounds(data, (h, w), ridge=0.0)).reshape(h, w)
    assert plain[:, 10].max() <= 1.0 + 1e-6 and out[:, 10].min() > 1.2
    assert out[:, 16:].min() >= -1e-6 and out[:, 16:].max() <= 1.0 + 1e-6  # the step at column 22
    with pytest.raises(ValueError, match="ridge"):
        resample.fetch_bounds(data, (h, w), ridge=2.0)


def test_given_bounds_are_used_only_for_their_own_array():
    rng = np.random.default_rng(13)
    img = rng.random((16, 16, 9)).astype(np.float32)
    other = (img * 0.1).astype(np.float32)
    uv = np.stack([*shifted(16, 16, 0.4, 0.3), np.zeros((16, 16), np.float32)])
    own = resample.fetch_bounds(img.reshape(-1, 9), (16, 16), filter="bicubic")
    wrong = resample.fetch_bounds(other.reshape(-1, 9), (16, 16), filter="bicubic")
    outs = []
    for bounds in (None, {"A": own}, {"A": wrong}):
        ops = NumpyOps({"A.x": img}, filter="bicubic", bounds=bounds)
        ops.begin_tile((16, 16))
        outs.append(ops.sample("A.x", uv, True))
    assert np.abs(outs[0] - outs[1]).max() < 1e-6 and np.abs(outs[0] - outs[2]).max() < 1e-6
    with pytest.raises(ValueError, match="do not fit"):
        resample.sample(img.reshape(-1, 9), (16, 16), uv[0], uv[1], filter="lanczos3", bounds=own)


def test_catmull_rom_reproduces_quadratics_the_others_constants():
    # Keys (1981): a = -1/2 is the only cubic convolution of third order (exact on quadratics and
    # ramps); a = -0.75 trades that for sharpness (a ripple of < 0.1 × the slope per texel on a
    # ramp); every filter reproduces constants (Lanczos-3 normalised to sum 1)
    h, w = 32, 40
    r, c = np.mgrid[0:h, 0:w].astype(np.float64)
    quad = (0.3 + 0.01 * c + 0.02 * r + 0.0004 * c * c - 0.0003 * c * r).astype(np.float32).reshape(-1, 1)
    lin = (0.2 + 0.013 * c - 0.007 * r).astype(np.float32).reshape(-1, 1)
    rng = np.random.default_rng(3)
    x = rng.uniform(3, w - 4, 500)
    y = rng.uniform(3, h - 4, 500)
    u, v = ((x + 0.5) / w).astype(np.float32), (1 - (y + 0.5) / h).astype(np.float32)
    exact_q = 0.3 + 0.01 * x + 0.02 * y + 0.0004 * x * x - 0.0003 * x * y
    exact_l = 0.2 + 0.013 * x - 0.007 * y
    cr = resample.sample(quad, (h, w), u, v, wrap=False, filter="catmull_rom", dering=False)[0]
    assert np.abs(cr - exact_q).max() < 2e-5
    got = resample.sample(lin, (h, w), u, v, wrap=False, filter="catmull_rom", dering=False)[0]
    assert np.abs(got - exact_l).max() < 2e-5
    got = resample.sample(lin, (h, w), u, v, wrap=False, filter="bicubic", dering=False)[0]
    assert 1e-4 < np.abs(got - exact_l).max() < 0.1 * 0.013
    bil = resample.sample(quad, (h, w), u, v, wrap=False, filter="bilinear", dering=False)[0]
    assert np.abs(bil - exact_q).max() > 1e-4  # (the check can fail: bilinear is not exact on quadratics)
    const = np.full((h * w, 1), 0.625, np.float32)
    for name in resample.FILTERS:
        assert np.abs(resample.sample(const, (h, w), u, v, filter=name, dering=False) - 0.625).max() < 1e-5


def test_white_noise_keeps_the_analytic_std_at_a_half_texel_shift():
    # white noise resampled at offset (½, ½): std ratio = Σ_i w_i² (separable weights, per axis
    # Σ w² — bilinear 0.5, Catmull-Rom 164/256, bicubic a = -0.75 0.72266): a known answer that
    # also says how much sharper each filter is
    h = w = 512
    data = np.random.default_rng(4).standard_normal((h * w, 1)).astype(np.float32)
    u, v = shifted(h, w, 0.5, 0.5)
    for name in ("bilinear", "catmull_rom", "bicubic"):
        wts = resample.weights(name, np.array(0.5))
        expected = float(np.sum(wts ** 2))
        got = resample.sample(data, (h, w), u, v, filter=name, dering=False)[0].std() / data.std()
        assert got == pytest.approx(expected, rel=0.01), name
    assert expected == pytest.approx(0.72266, abs=1e-4)


def test_wrap_repeats_and_extend_clamps_at_the_seam():
    rng = np.random.default_rng(5)
    h, w = 16, 16
    img = rng.random((h, w, 9)).astype(np.float32)
    u, v = shifted(h, w, 0.37, 0.61)
    for name in resample.SHARP_FILTERS:
        a = resample.sample(img.reshape(-1, 9), (h, w), u, v, filter=name)
        # the same positions moved by whole tiles read the same values
        b = resample.sample(img.reshape(-1, 9), (h, w), u + 1, v - 2, filter=name)
        assert np.abs(a - b).max() < 1e-5
        # the seam: sampling the image rolled by 8 texels at the rolled positions gives the same
        rolled = np.roll(img, (8, 8), axis=(0, 1)).reshape(-1, 9)
        c = resample.sample(rolled, (h, w), u + np.float32(0.5), v - np.float32(0.5), filter=name)
        assert np.abs(a - c).max() < 1e-5
        # Extend: left of the first column reads the first column (rows equal in a column ramp)
        ramp = np.tile(np.linspace(0, 1, w, dtype=np.float32), (h, 1)).reshape(-1, 1)
        left = resample.sample(ramp, (h, w), np.full(5, -0.2, np.float32), np.full(5, 0.5, np.float32),
                               wrap=False, filter=name)
        assert np.abs(left).max() < 1e-6


def test_dering_keeps_hard_edges_within_their_plateaus():
    h, w = 64, 64
    r, c = np.mgrid[0:h, 0:w]
    edge = (c * np.cos(0.3) + r * np.sin(0.3) > 30).astype(np.float32).reshape(-1, 1)
    u, v = shifted(h, w, 0.37, 0.21)
    for name in resample.SHARP_FILTERS:
        ring = resample.sample(edge, (h, w), u, v, filter=name, dering=False)
        clean = resample.sample(edge, (h, w), u, v, filter=name, dering=True)
        assert ring.max() > 1.05 and ring.min() < -0.05  # these filters do ring …
        assert clean.min() >= 0.0 and clean.max() <= 1.0  # … and the clamp removes it


def _material(h, w, seed, grain=0.0):
    """Random maps; ``grain`` > 0: band-limited like a real texture's grain (Gaussian, σ in texels)."""
    from scipy.ndimage import gaussian_filter

    rng = np.random.default_rng(seed)

    def noise(*shape):
        x = rng.random(shape)
        if grain:
            x = gaussian_filter(x, [grain, grain] + [0] * (len(shape) - 2), mode="wrap")
            x = 0.5 + (x - x.mean()) / (4 * x.std())
        return np.clip(x, 0, 1).astype(np.float32)

    height = noise(h, w)
    n = np.zeros((h, w, 3), np.float32)
    n[..., 2] = 1.0
    return Material(albedo=noise(h, w, 3), normal=n, roughness=noise(h, w),
                    metallic=np.zeros((h, w), np.float32), height=height)


def test_the_sharp_fetch_is_sharper_on_a_sub_texel_shifted_grid():
    # a grid shifted by one texel: at α = ½ both A and B are fetched half-way between texels,
    # where the bilinear fetch loses most; the sharp default keeps much more of the albedo's
    # and the height's contrast, and is near what the identity grid (texel centres) gives
    h = w = 64
    a, b = _material(h, w, 6, grain=0.7), _material(h, w, 7, grain=0.7)
    n = 17
    shift = identity_grid(n).copy()
    shift[..., 0] += 1.0 / w
    pa, pb = morph.precompute(a), morph.precompute(b)

    def std(grid, name):
        m = morph.morph_frame(a, b, grid, 0.5, morph.MorphSettings(filter=name), pa, pb)
        return m.albedo.std(), m.height.std()

    ident = std(identity_grid(n), "bilinear")
    bil = std(shift, "bilinear")
    sharp = std(shift, resample.DEFAULT_FILTER)
    for i in range(2):
        assert sharp[i] > 1.05 * bil[i]
        assert ident[i] - sharp[i] < 0.4 * (ident[i] - bil[i])  # recovers most of the loss


def test_endpoints_are_the_inputs_with_the_sharp_fetch():
    h = w = 32
    a, b = _material(h, w, 8), _material(h, w, 9)
    grid = identity_grid(9).copy()
    grid[..., 0] += 0.3 / w
    pa, pb = morph.precompute(a), morph.precompute(b)
    m0 = morph.morph_frame(a, b, grid, 0.0, morph.MorphSettings(), pa, pb)
    m1 = morph.morph_frame(a, b, grid, 1.0, morph.MorphSettings(), pa, pb)
    assert np.abs(m0.albedo - a.albedo).max() < 1 / 255
    assert np.abs(m1.albedo - b.albedo).max() < 1 / 255
    assert np.abs(m1.height - b.height).max() < 1e-3


def test_bad_filter_names_say_which_setting():
    with pytest.raises(MatMorpherError, match="filter 'sinc'.*bicubic"):
        morph.MorphSettings(filter="sinc")
    with pytest.raises(ValueError, match="filter must be one of"):
        NumpyOps({}, filter="nearest")


def test_only_the_materials_images_are_filtered():
    # the warp displacement and α stay bilinear (smooth fields; the inverse warp samples α bilinearly)
    rng = np.random.default_rng(10)
    img = rng.random((8, 8, 3)).astype(np.float32)
    uv = np.stack([*shifted(8, 8, 0.5, 0.5), np.zeros((8, 8), np.float32)])
    sharp = NumpyOps({"A.rmh": img, "warp": img}, filter="bicubic")
    plain = NumpyOps({"A.rmh": img, "warp": img})
    for ops in (sharp, plain):
        ops.begin_tile((8, 8))
    assert np.abs(sharp.sample("warp", uv, True) - plain.sample("warp", uv, True)).max() < 1e-6
    assert np.abs(sharp.sample("A.rmh", uv, True) - plain.sample("A.rmh", uv, True)).max() > 1e-2
