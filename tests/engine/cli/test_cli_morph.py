# SPDX-License-Identifier: GPL-3.0-or-later
"""``matmorpher morph`` end to end (docs/design/product.md, "Command line"), small sizes."""

from __future__ import annotations

import numpy as np
import pytest

from matmorpher.matmorpher_addon.cli import main
from matmorpher.matmorpher_addon.cli.commands.demo import save_demo_material
from matmorpher.matmorpher_addon.io.images import write_image
from matmorpher.matmorpher_addon.io.procedural import demo_pair

MAPS = ("albedo", "normal", "roughness", "metallic", "height")


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("materials")
    a, b = demo_pair(48)
    save_demo_material(root / "A", a)
    save_demo_material(root / "B", b)
    s = np.linspace(0.0, 1.0, 9)
    u, v = np.meshgrid(s, s)
    np.savez(root / "grid.npz", target=np.stack([u + 0.01 * np.sin(2 * np.pi * v), v], -1))
    return root


def one_error_line(err: str) -> str:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("matmorpher: error: ")
    assert "Traceback" not in err
    return lines[0]


def test_morph_one_alpha(folders, tmp_path, capsys):
    out = tmp_path / "out"
    rc = main(["morph", str(folders / "A"), str(folders / "B"), "--grid", str(folders / "grid.npz"),
               "--alpha", "0.5", "--out", str(out)])
    assert rc == 0
    assert sorted(p.name for p in out.iterdir()) == sorted([f"{m}.png" for m in MAPS] + ["preview.png"])
    assert str(out) in capsys.readouterr().out


def test_morph_sequence_with_progress(folders, tmp_path, capsys, monkeypatch):
    import sys

    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)  # the bar is drawn on terminals only
    out = tmp_path / "seq"
    rc = main(["morph", str(folders / "A"), str(folders / "B"), "--grid", str(folders / "grid.npz"),
               "--frames", "3", "--mode", "warp", "--color-space", "ycbcr", "--format", "png16",
               "--resolution", "32", "--out", str(out)])
    assert rc == 0
    files = sorted(p.name for p in out.iterdir())
    assert files == sorted([f"{m}_{i:04d}.png" for m in MAPS for i in (1, 2, 3)] + ["preview.png"])
    err = capsys.readouterr().err
    assert "[" in err and "100%" in err  # the text progress bar
    from matmorpher.matmorpher_addon.io.images import read_image

    img, info = read_image(out / "albedo_0002.png")
    assert img.shape[:2] == (32, 32)


def test_morph_alpha_map_other_size_is_resampled(folders, tmp_path, capsys):
    amap = tmp_path / "alpha.png"
    write_image(amap, np.tile(np.linspace(0, 1, 20, dtype=np.float32), (20, 1)), "png8")
    rc = main(["morph", str(folders / "A"), str(folders / "B"), "--grid", str(folders / "grid.npz"),
               "--alpha-map", str(amap), "--out", str(tmp_path / "o")])
    assert rc == 0
    err = capsys.readouterr().err
    assert "matmorpher: warning: --alpha-map" in err and "resampled" in err
    assert (tmp_path / "o" / "height.png").is_file()


def test_morph_without_grid_computes_transport(folders, tmp_path):
    rc = main(["morph", str(folders / "A"), str(folders / "B"), "--alpha", "1.0", "--resolution", "32",
               "--out", str(tmp_path / "t")])
    assert rc == 0
    assert (tmp_path / "t" / "albedo.png").is_file()


def test_bad_inputs_exit_2_one_line(folders, tmp_path, capsys):
    a, b = str(folders / "A"), str(folders / "B")
    grid = str(folders / "grid.npz")
    wrong = tmp_path / "wrong.npz"
    np.savez(wrong, target=np.zeros((4, 5, 2)))
    nokey = tmp_path / "nokey.npz"
    np.savez(nokey, grid=np.zeros((4, 4, 2)))
    s = np.linspace(0, 1, 5)
    f = np.stack(np.meshgrid(s, s), -1)
    f[2, 2] = [0.9, 0.9]
    folded = tmp_path / "folded.npz"
    np.savez(folded, target=f)
    broken_map = tmp_path / "broken.png"
    broken_map.write_text("not an image")
    cases = [
        (["morph", str(tmp_path / "missing"), b, "--grid", grid, "--alpha", "0.5"], "missing"),
        (["morph", a, b, "--grid", str(tmp_path / "none.npz"), "--alpha", "0.5"], "none.npz"),
        (["morph", a, b, "--grid", str(wrong), "--alpha", "0.5"], "(N, N, 2)"),
        (["morph", a, b, "--grid", str(nokey), "--alpha", "0.5"], "target"),
        (["morph", a, b, "--grid", str(folded), "--alpha", "0.5"], "folds"),
        (["morph", a, b, "--grid", grid, "--alpha-map", str(tmp_path / "nomap.png")], "nomap.png"),
        (["morph", a, b, "--grid", grid, "--alpha-map", str(broken_map)], "broken.png"),
        (["morph", a, b, "--grid", grid, "--frames", "0"], "--frames"),
        (["morph", a, b, "--grid", grid, "--alpha", "0.5", "--resolution", "0"], "--resolution 0"),
    ]
    for argv, needle in cases:
        out = tmp_path / "out_bad"
        rc = main(argv + ["--out", str(out)])
        captured = capsys.readouterr()
        assert rc == 2, (argv, captured.err)
        assert needle in one_error_line(captured.err), (argv, captured.err)
        assert not out.exists() or not any(out.iterdir()), argv


def test_alpha_outside_range_warns(folders, tmp_path, capsys):
    rc = main(["morph", str(folders / "A"), str(folders / "B"), "--grid", str(folders / "grid.npz"),
               "--alpha", "1.5", "--out", str(tmp_path / "w")])
    assert rc == 0
    assert "matmorpher: warning: --alpha 1.5 is outside [0, 1]; clamped" in capsys.readouterr().err


def test_morph_filter_and_colour_space_reach_the_bake(folders, tmp_path, monkeypatch):
    # --filter and --color-space end up in the MorphSettings of the bake; the defaults are the
    # sharp filter and YCbCr
    from matmorpher.matmorpher_addon.bake import sequence as bake_mod

    seen = []
    real = bake_mod.bake

    def spy(*args, settings=None, **kw):
        seen.append(settings)
        return real(*args, settings=settings, **kw)

    monkeypatch.setattr(bake_mod, "bake", spy)
    base = ["morph", str(folders / "A"), str(folders / "B"), "--grid", str(folders / "grid.npz"), "--alpha", "0.5"]
    assert main(base + ["--out", str(tmp_path / "d")]) == 0
    assert main(base + ["--filter", "bilinear", "--color-space", "rgb", "--out", str(tmp_path / "b")]) == 0
    assert (seen[0].filter, seen[0].color_space) == ("bicubic_sharp", "ycbcr")
    assert (seen[1].filter, seen[1].color_space) == ("bilinear", "rgb")


def test_colour_alpha_map_says_which_channels_make_alpha(folders, tmp_path, capsys):
    ramp = np.tile(np.linspace(0, 1, 48, dtype=np.float32), (48, 1))
    grey_rgb, colour = tmp_path / "grey.png", tmp_path / "colour.png"
    write_image(grey_rgb, np.stack([ramp] * 3, -1), "png8")
    write_image(colour, np.stack([ramp, 1 - ramp, np.zeros_like(ramp)], -1), "png8")
    args = ["morph", str(folders / "A"), str(folders / "B"), "--grid", str(folders / "grid.npz")]
    assert main(args + ["--alpha-map", str(grey_rgb), "--out", str(tmp_path / "g")]) == 0
    assert "colour image" not in capsys.readouterr().err  # grey stored as RGB: nothing to say
    assert main(args + ["--alpha-map", str(colour), "--out", str(tmp_path / "c")]) == 0
    err = capsys.readouterr().err
    assert "--alpha-map" in err and "mean of its red, green and blue" in err


def test_single_alpha_beside_an_earlier_sequence_says_so(folders, tmp_path, capsys):
    args = ["morph", str(folders / "A"), str(folders / "B"), "--grid", str(folders / "grid.npz"), "--out",
            str(tmp_path / "o")]
    assert main(args + ["--frames", "2"]) == 0
    capsys.readouterr()
    assert main(args + ["--alpha", "0.3"]) == 0
    err = capsys.readouterr().err
    assert "earlier sequence" in err and "albedo_0001.png" in err and "--out" in err and "{" not in err
    assert (tmp_path / "o" / "albedo.png").is_file() and (tmp_path / "o" / "albedo_0002.png").is_file()


def test_blend_flags_match_the_engine():
    """The parser's own table of the blend flags (it imports no engine) says what the engine does."""
    from matmorpher.matmorpher_addon.morph import resample
    from matmorpher.matmorpher_addon.cli.commands import morph as morph_command
    from matmorpher.matmorpher_addon.morph.frame import COLOR_SPACES, TRANSITIONS, MorphSettings

    d = MorphSettings()
    assert morph_command.BLEND_DEFAULTS == {"color_space": d.color_space, "filter": d.filter,
                                            "transition": d.transition}
    assert set(morph_command.COLOR_SPACE_CHOICES) == set(COLOR_SPACES)
    assert tuple(morph_command.TRANSITION_CHOICES) == tuple(TRANSITIONS)
    assert tuple(morph_command.FILTER_CHOICES) == tuple(resample.FILTERS)


def test_png_compression_flag_matches_the_engine(tmp_path, capsys):
    """``--png-compression``'s default is the engine's, and a level outside 0..9 is one line naming the flag."""
    from matmorpher.matmorpher_addon.io import images as io_images
    from matmorpher.matmorpher_addon.cli import main
    from matmorpher.matmorpher_addon.cli.commands import morph as morph_command

    assert morph_command.PNG_COMPRESSION_DEFAULT == io_images.PNG_COMPRESSION
    a = tmp_path / "a"
    a.mkdir()
    with pytest.raises(SystemExit) as exc:
        main(["morph", str(a), str(a), "--frames", "2", "--png-compression", "10", "--out", str(tmp_path / "o")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--png-compression" in err and "10" in err


def test_out_into_a_source_folder_is_refused_before_any_work(tmp_path, capsys):
    # `--out` naming A's own folder used to write albedo.png ... over A's maps, silently
    import os

    from matmorpher.matmorpher_addon.bake.sequence import bake
    from matmorpher.matmorpher_addon.errors import MatMorpherError
    from matmorpher.matmorpher_addon.io.materials import load_pair

    a, b = demo_pair(32)
    save_demo_material(tmp_path / "A", a)
    save_demo_material(tmp_path / "B", b)
    before = {p.name: p.read_bytes() for p in (tmp_path / "A").iterdir()}
    cwd = os.getcwd()
    try:
        os.chdir(tmp_path / "A")  # the same folder written another way: `--out .`
        for out, label in ((str(tmp_path / "A"), "A"), (".", "A"), (str(tmp_path / "B") + "/", "B")):
            rc = main(["morph", str(tmp_path / "A"), str(tmp_path / "B"), "--alpha", "0.5", "--out", out])
            line = one_error_line(capsys.readouterr().err)
            assert rc == 2 and f"material {label}'s maps" in line and "--out" in line, line
    finally:
        os.chdir(cwd)
    assert {p.name: p.read_bytes() for p in (tmp_path / "A").iterdir()} == before
    # the engine's own check (the sidebar's Bake goes through it), named in the engine's words
    ma, mb = load_pair(tmp_path / "A", tmp_path / "B")
    with pytest.raises(MatMorpherError) as info:
        bake(ma, mb, np.stack(np.meshgrid(np.linspace(0, 1, 4), np.linspace(0, 1, 4)), -1), 0.5, tmp_path / "B")
    assert info.value.setting == "out" and "material B's maps" in str(info.value)
    assert {p.name: p.read_bytes() for p in (tmp_path / "A").iterdir()} == before
