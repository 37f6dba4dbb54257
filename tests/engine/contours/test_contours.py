# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests of D(M, θ) (matmorpher_addon/contours/extraction.py) and ``matmorpher contours``."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from scipy import ndimage

from matmorpher.matmorpher_addon.contours.extraction import (
    CONTOUR_CHANNELS, channel_image, downsample, image_contours, material_contours, parse_channels,
    resample_polyline)
from matmorpher.matmorpher_addon.coords import uv_to_pixel_xy
from matmorpher.matmorpher_addon.errors import MatMorpherError
from matmorpher.matmorpher_addon.material import flat_material


def _disk(n, cx, cy, r, ss=4):
    t = (np.arange(n * ss) + 0.5) / ss - 0.5
    xx, yy = np.meshgrid(t, t)
    return ((xx - cx) ** 2 + (yy - cy) ** 2 < r * r).astype(np.float64).reshape(n, ss, n, ss).mean(axis=(1, 3))


def _material(n=128):
    """Height: a bright disk in the upper left; albedo: a dark square in the lower right."""
    m = flat_material(n, n, name="synthetic")
    h = 0.2 + 0.6 * _disk(n, 0.3 * n, 0.3 * n, 0.17 * n)
    m.height[:] = ndimage.gaussian_filter(h, 1.0)
    sq = np.zeros((n, n))
    sq[int(0.6 * n):int(0.85 * n), int(0.55 * n):int(0.8 * n)] = 1.0
    sq = ndimage.gaussian_filter(sq, 1.0)
    m.albedo[:] = (0.7 - 0.4 * sq)[..., None]
    return m


def test_channel_names_are_checked():
    assert parse_channels("height, Albedo") == ("height", "albedo")
    assert parse_channels(["normal"]) == ("normal",)
    with pytest.raises(MatMorpherError) as e:
        material_contours(_material(32), ("height", "colour"))
    msg = str(e.value)
    assert "colour" in msg and "channels" in msg and all(c in msg for c in CONTOUR_CHANNELS)
    with pytest.raises(MatMorpherError):
        parse_channels("")
    with pytest.raises(MatMorpherError):
        material_contours(_material(32), max_size=4)


def test_progress_and_cancel():
    from matmorpher.matmorpher_addon.errors import Cancelled

    m = _material(96)
    seen = []
    material_contours(m, ("height", "albedo"), progress=lambda f, msg: seen.append((f, msg)))
    fr = [f for f, _ in seen]
    assert fr == sorted(fr) and fr[-1] == 1.0 and len(seen) > 4
    assert any("albedo" in msg for _, msg in seen)
    calls = []

    def stop(f, msg):
        calls.append(f)
        return len(calls) < 3
    with pytest.raises(Cancelled):
        material_contours(m, ("height",), progress=stop)


def test_constant_map_gives_no_contours_and_a_warning():
    m = flat_material(64, 64)
    with pytest.warns(UserWarning, match="constant"):
        r = material_contours(m, ("height", "roughness"))
    assert r.points.shape == (0, 2) and r.curves_uv == []
    assert r.per_channel == {"height": 0, "roughness": 0}
    assert r.warnings


def test_height_contours_in_uv_follow_the_disk():
    n = 128
    m = _material(n)
    r = material_contours(m, ("height",), tileable=False)
    assert r.image_size == (n, n)
    assert r.points.shape[0] > 50 and r.points.dtype == np.float64
    xy = uv_to_pixel_xy(r.points, n, n)
    d = np.abs(np.hypot(xy[:, 0] - 0.3 * n, xy[:, 1] - 0.3 * n) - 0.17 * n)
    assert np.median(d) < 0.2
    # the disk is in the upper left of the image: v (up) is large, u small
    assert (r.points[:, 1] > 0.5).all() and (r.points[:, 0] < 0.5).all()


def test_union_of_channels_is_a_superset():
    m = _material(128)
    h = material_contours(m, ("height",))
    ha = material_contours(m, ("height", "albedo"))
    assert ha.per_channel["height"] == h.per_channel["height"] > 0
    assert ha.per_channel["albedo"] > 0
    assert ha.points.shape[0] == h.points.shape[0] + ha.per_channel["albedo"]
    # every height point is in the union
    from scipy.spatial import cKDTree
    d, _ = cKDTree(ha.points).query(h.points)
    assert d.max() < 1e-12
    assert set(ha.channel_of_curve) == {"height", "albedo"}


def test_even_spacing_and_cap():
    m = _material(128)
    r = material_contours(m, ("height",), spacing_px=2.0)
    for c in r.curves_px:
        if c.shape[0] > 3:
            step = np.hypot(*np.diff(c, axis=0).T)
            assert np.all(step <= 2.0 + 1e-9) and np.median(step) > 1.6
    capped = material_contours(m, ("height",), spacing_px=2.0, max_points=20)
    assert capped.points.shape == (20, 2)
    assert np.isin(capped.points[:, 0], r.points[:, 0]).all()
    # resample_polyline on a straight line: exact spacing, end kept
    line = np.stack([np.linspace(0, 10, 7), np.zeros(7)], axis=1)
    res = resample_polyline(line, 1.0)
    assert np.allclose(res[:, 0], np.arange(11))


def test_downsampling_to_max_size():
    n = 256
    m = _material(n)
    r = material_contours(m, ("height",), max_size=128)
    assert r.image_size == (128, 128)
    xy = uv_to_pixel_xy(r.points, 128, 128)
    d = np.abs(np.hypot(xy[:, 0] - 0.3 * 128 + 0.25, xy[:, 1] - 0.3 * 128 + 0.25) - 0.17 * 128)
    assert np.median(d) < 0.3
    # area averaging of an integer factor and anti-aliased resize of another
    img = np.random.default_rng(0).random((96, 64))
    assert downsample(img, 48).shape == (48, 32)
    assert downsample(img, 40).shape == (40, 27)
    assert downsample(img, 200) is img


def test_tileable_half_shift_gives_shifted_points():
    n = 128
    m = _material(n)
    # move the disk across the border: the texture wraps
    m.height[:] = np.roll(m.height, (40, 40), axis=(0, 1))
    s = m.with_maps(height=np.roll(m.height, (n // 2, n // 2), axis=(0, 1)).copy())
    a = material_contours(m, ("height",), spacing_px=0)
    b = material_contours(s, ("height",), spacing_px=0)
    assert a.points.shape[0] > 50
    from scipy.spatial import cKDTree
    shifted = np.mod(b.points - 0.5, 1.0)
    d, _ = cKDTree(np.mod(a.points, 1.0), boxsize=1.0).query(np.mod(shifted, 1.0))
    assert np.mean(d < 0.02 / n) > 0.97
    assert ((a.points >= 0) & (a.points <= 1)).all()


def test_channel_greyscale_conventions():
    m = flat_material(8, 8)
    m.albedo[:] = [1.0, 0.0, 0.0]
    g, step = channel_image(m, "albedo")
    assert np.allclose(g, 0.2126 * 255)
    g, _ = channel_image(m, "normal")
    assert np.allclose(g, 255.0)  # z = 1
    m.info.bit_depth["height"] = "uint8"
    _, step = channel_image(m, "height")
    assert step == pytest.approx(1.0)


def test_partial_range_8bit_height_raises_q():
    """An 8-bit height using 60 levels is stretched to 0-255: Q grows with its real step."""
    m = _material(64)
    m.height[:] = np.round(m.height * 60) / 255.0
    m.info.bit_depth["height"] = "uint8"
    r = material_contours(m, ("height",))
    span = (m.height.max() - m.height.min()) * 255
    assert r.q_used["height"] == pytest.approx(2.0 * 255.0 / span, rel=1e-3)


def test_image_contours_of_a_single_map():
    n = 96
    img = 0.2 + 0.5 * _disk(n, 47.3, 48.6, 25.7, ss=8)
    img = np.round(ndimage.gaussian_filter(img, 1.0) * 255) / 255
    r = image_contours(img, tileable=False, spacing_px=0)
    assert len(r.curves_px) == 1
    c = r.curves_px[0]
    err = np.hypot(c[:, 0] - 47.3, c[:, 1] - 48.6) - 25.7
    assert np.sqrt(np.mean(err ** 2)) < 0.1


def test_real_shared_materials_give_thousands_of_points(shared_set):
    from matmorpher.matmorpher_addon.io.materials import load_material

    counts = {}
    for name in ("paving_stones_130", "metal_plates_006", "mossy_bricks_075b"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m = load_material(shared_set(name))
        r = material_contours(m, ("height",), max_size=256)
        counts[name] = r.points.shape[0]
        assert max(r.image_size) == 256
    # at 256 px; at 1024 px there are about 4-16 times more
    for name, c in counts.items():
        assert 300 <= c <= 200_000, counts


# ------------------------------------------------------------------ command line

def _write_png(path, arr):
    from matmorpher.matmorpher_addon.io.images import write_image
    write_image(path, arr, "png8")


def test_cli_contours_on_an_image(tmp_path, capsys):
    from matmorpher.matmorpher_addon.cli import main

    n = 96
    img = 0.2 + 0.5 * _disk(n, 47.3, 48.6, 25.7, ss=8)
    img = ndimage.gaussian_filter(img, 1.0)
    src = tmp_path / "disk.png"
    _write_png(src, img)
    out_json, out_png = tmp_path / "c.json", tmp_path / "c.png"
    rc = main(["contours", str(src), "--json", str(out_json), "--png", str(out_png), "--no-tileable"])
    assert rc == 0
    line = capsys.readouterr().out.strip().splitlines()[0]  # the summary; the report follows
    assert "1 curves" in line and "points" in line and " s" in line
    doc = json.loads(out_json.read_text())
    assert doc["image_size"] == [n, n]
    assert len(doc["curves"]) == 1
    pts = np.array(doc["curves"][0])
    assert np.median(np.abs(np.hypot(pts[:, 0] - 47.3, pts[:, 1] - 48.6) - 25.7)) < 0.1
    from matmorpher.matmorpher_addon.io.images import read_image
    pix, info = read_image(out_png)
    assert pix.shape == (n, n, 3)
    assert (pix[..., 0] - pix[..., 1] > 0.3).sum() > 50  # red curve pixels
    assert not list(tmp_path.glob(".*partial*"))


def test_cli_contours_on_a_material_folder_and_errors(tmp_path, capsys):
    from matmorpher.matmorpher_addon.cli import main

    n = 64
    m = _material(n)
    folder = tmp_path / "mat"
    folder.mkdir()
    _write_png(folder / "height.png", m.height)
    _write_png(folder / "albedo.png", m.albedo)
    out_json = tmp_path / "m.json"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rc = main(["contours", str(folder), "--channels", "height,albedo", "--json", str(out_json)])
    assert rc == 0
    doc = json.loads(out_json.read_text())
    assert doc["image_size"] == [n, n] and len(doc["curves"]) >= 2
    capsys.readouterr()
    assert main(["contours", str(folder), "--channels", "height,gloss"]) == 2
    err = capsys.readouterr().err
    assert "gloss" in err and "valid values" in err and len(err.strip().splitlines()) == 1
    assert main(["contours", str(tmp_path / "missing.png")]) == 2


def test_quantisation_step_follows_a_reduced_working_grid(shared_set):
    """A set loaded at 128 px was averaged 8x: its 8-bit staircase is 8x finer, so Q is not inflated."""
    from matmorpher.matmorpher_addon.io.materials import load_material, resample_material

    full = load_material(shared_set("paving_stones_130"))
    small = resample_material(full, (128, 128))
    # single scale: at 128 px this set's one height curve is near the NFA threshold, which the
    # multi-scale detection's shared budget (ε = 0.9 at factor 1) moves; the Q rule is what is tested
    r_small = material_contours(small, ("height",), scales=(1,))
    r_direct = material_contours(full, ("height",), max_size=128, scales=(1,))
    assert r_small.q_used["height"] == pytest.approx(r_direct.q_used["height"], rel=0.05)
    assert r_small.points.shape[0] > 0


def test_auto_surveys_again_at_full_size_when_half_size_finds_nothing(shared_set):
    """Auto surveys the channels at half the size; paving_stones_130's 2-3 px joints at 256 px vanish
    at 128, which made auto pick no channel (an identity transport) although the height has curves."""
    from matmorpher.matmorpher_addon.io.materials import load_material

    m = load_material(shared_set("paving_stones_130"))
    half = material_contours(m, ("height",), max_size=128)
    assert half.points.shape[0] == 0  # the premise: nothing at the survey's size
    full = material_contours(m, ("height",), max_size=256)
    auto = material_contours(m, "auto", max_size=256)
    assert auto.channels == ("height",)
    assert auto.points.shape[0] >= 0.9 * full.points.shape[0] > 1000


def test_cli_contours_as_a_process_of_its_own_writes_what_main_writes(tmp_path, capsys):
    """The plain command (its own process: ``cli.entry`` with its start-up and exit shortcuts) prints
    and writes what ``main`` in this process does, and the JSON holds each coordinate rounded to 6
    decimals by Python's ``round``."""
    import os
    import subprocess
    import sys

    from matmorpher.matmorpher_addon.cli import main

    n = 128
    rng = np.random.default_rng(5)
    img = sum(0.25 * _disk(n, *rng.uniform(25, 100, 2), rng.uniform(8, 20), ss=4) for _ in range(4))
    src = tmp_path / "disks.png"
    _write_png(src, np.clip(ndimage.gaussian_filter(img, 1.0) + 0.1, 0, 1))
    env = dict(os.environ, MATMORPHER_SERVER="off", PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    r = subprocess.run([sys.executable, "-m", "matmorpher", "contours", str(src), "--json", str(tmp_path / "a.json")],
                       env=env, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    capsys.readouterr()
    assert main(["contours", str(src), "--json", str(tmp_path / "b.json")]) == 0
    out = capsys.readouterr().out

    def untimed(text):  # the summary line ends with the detection's seconds
        return [line.rsplit(",", 1)[0] if i == 0 else line for i, line in enumerate(text.splitlines())]

    assert untimed(r.stdout) == untimed(out) and r.stderr == ""
    assert (tmp_path / "a.json").read_bytes() == (tmp_path / "b.json").read_bytes()
    from matmorpher.matmorpher_addon.io.images import read_image

    pix, info = read_image(src)
    res = image_contours(pix[..., 0], bit_depth=info.bit_depth, spacing_px=0.0)
    assert len(res.curves_px) >= 4
    doc = {"image_size": [n, n], "curves": [[[round(float(x), 6), round(float(y), 6)] for x, y in c]
                                            for c in res.curves_px]}
    assert (tmp_path / "a.json").read_text() == json.dumps(doc, separators=(",", ":"))


def test_the_idle_blas_setting_is_taken_only_before_numpy_loads_and_never_over_the_users():
    import os
    import subprocess
    import sys

    from matmorpher.matmorpher_addon import cli

    before = os.environ.get("OPENBLAS_THREAD_TIMEOUT")
    cli._idle_blas_threads()  # NumPy is loaded in this process: too late, nothing is set
    assert os.environ.get("OPENBLAS_THREAD_TIMEOUT") == before
    probe = ("import os; from matmorpher.matmorpher_addon import cli; cli._idle_blas_threads(); "
             "print(os.environ.get('OPENBLAS_THREAD_TIMEOUT'))")
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
    env.pop("OPENBLAS_THREAD_TIMEOUT", None)
    for given, expected in ((None, "4"), ("12", "12")):
        e = dict(env, **({"OPENBLAS_THREAD_TIMEOUT": given} if given else {}))
        r = subprocess.run([sys.executable, "-c", probe], env=e, capture_output=True, text=True, timeout=120)
        assert r.returncode == 0 and r.stdout.strip() == expected, r.stderr


def test_json_coordinates_are_rounded_as_python_rounds_them():
    """Brute force against ``round(x, 6)``, bit for bit: uniform coordinates, coordinates a few units
    in the last place either side of a half at the 7th decimal, exact ties, negatives, large values."""
    from matmorpher.matmorpher_addon.io.curves_json import rounded_values

    rng = np.random.default_rng(11)
    x = rng.uniform(-5.0, 1030.0, 400_000)
    ties = (np.floor(x * 1e6) + 0.5) / 1e6
    near = ties + rng.integers(-4, 5, x.size) * np.spacing(ties)
    exact = np.array([0.5, 1.5, 2.5, 0.0000005, 0.0000015, 1e-7, -1e-7, -0.0, 0.0, 123.4565, 2.0 ** 40 + 0.5,
                      1e17, 5e-5, np.inf, -np.inf])
    pts = np.concatenate([x, near, rng.uniform(-1e5, 1e5, 100_000), np.round(x, 7), exact])
    pts = pts[: pts.size // 2 * 2].reshape(-1, 2)
    got = rounded_values(pts)
    want = np.array([[round(float(a), 6), round(float(b), 6)] for a, b in pts])
    assert np.array_equal(got.view(np.int64), want.view(np.int64))
    assert json.dumps(rounded_values(pts[:5000]).tolist()) == json.dumps(want[:5000].tolist())
