# SPDX-License-Identifier: GPL-3.0-or-later
"""Messages name settings by key; each interface renders the key in its own words."""

from __future__ import annotations

import numpy as np
import pytest

from matmorpher.matmorpher_addon import cli
from matmorpher.matmorpher_addon.errors import SETTINGS, Cancelled, MatMorpherError, render


def test_placeholders_render_per_interface_and_leave_other_braces():
    exc = MatMorpherError("folds at α = 0.6; raise {setting} or lower {frames} in {dir}/{x}", setting="lambda")
    assert exc.setting == "lambda"
    assert exc.render({"lambda": "--lambda", "frames": "--frames"}) == \
        "folds at α = 0.6; raise --lambda or lower --frames in {dir}/{x}"
    # no name in the interface: the plain label; str() is the library's rendering
    assert str(exc) == f"folds at α = 0.6; raise {SETTINGS['lambda']} or lower {SETTINGS['frames']} in {{dir}}/{{x}}"
    assert render("no setting: {setting}") == "no setting: {setting}"
    assert str(Cancelled("stopped")) == "stopped" and isinstance(Cancelled("x"), MatMorpherError)


def test_command_line_flags_cover_the_engine_keys_it_offers():
    names = cli.flag_names(cli.build_parser())
    assert names["lambda"] == "--lambda" and names["alpha_map"] == "--alpha-map" and names["out"] == "--out"
    for key in ("frames", "format", "alpha", "grid_size", "direction", "resolution", "mode", "color_space",
                "transition"):
        assert names[key] == "--" + key.replace("_", "-")


def test_an_engine_fold_error_speaks_each_interfaces_language(tmp_path):
    from matmorpher.matmorpher_addon.bake.sequence import bake
    from matmorpher.matmorpher_addon.io.procedural import demo_pair

    a, b = demo_pair(32, seed=0)
    n = 4
    u = np.linspace(0, 1, n)
    grid = np.stack(np.meshgrid(u, u), axis=-1)
    grid[1, 1], grid[2, 2] = grid[2, 2].copy(), grid[1, 1].copy()  # two vertices swapped: folds
    with pytest.raises(MatMorpherError) as info:
        bake(a, b, grid, 0.5, tmp_path / "out")
    exc = info.value
    assert exc.setting == "grid" and "α = " in str(exc)
    assert "--grid" in exc.render(cli.flag_names(cli.build_parser()))
    assert "--" not in str(exc) and SETTINGS["grid"] in str(exc)
    assert not (tmp_path / "out").exists()


def test_command_line_prints_the_flag(tmp_path, capsys):
    from matmorpher.matmorpher_addon.cli.commands.demo import save_demo_material
    from matmorpher.matmorpher_addon.io.procedural import demo_pair

    a, b = demo_pair(32, seed=0)
    save_demo_material(tmp_path / "a", a)
    save_demo_material(tmp_path / "b", b)
    (tmp_path / "file").write_text("not a folder")
    code = cli.main(["morph", str(tmp_path / "a"), str(tmp_path / "b"), "--alpha", "0.5", "--mode", "linear",
                     "--resolution", "32", "--out", str(tmp_path / "file" / "sub")])
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err  # checked before any work: no progress line either
    last = err[0]
    assert code == 2 and last.startswith("matmorpher: error: ")
    assert "--out" in last and "{" not in last


@pytest.mark.parametrize("argv, needles", [
    (["morph", "a", "b", "--alpha", "0.5", "--format", "jpg", "--out", "x"], ("morph:", "--format", "'jpg'", "png8")),
    (["morph", "a", "--alpha", "0.5", "--out", "x"], ("morph:", "required: B")),
    (["morph", "a", "b", "--alpha", "0.5", "--frames", "2", "--out", "x"], ("--frames", "--alpha")),
    (["transport", "a", "b", "--boundary", "peroidic", "--out", "g.npz"], ("transport:", "--boundary", "periodic")),
    (["nosuch"], ("'nosuch'", "morph")),
])
def test_usage_errors_are_one_line_naming_the_flag(argv, needles, capsys):
    # argparse's own errors (a misspelt choice, a missing argument) print the whole usage above
    # the error by default: 15 lines for morph. The command line's rule is one line.
    with pytest.raises(SystemExit) as info:
        cli.main(argv)
    assert info.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert err[0].startswith("matmorpher: error: ") and "--help" in err[0], err
    for needle in needles:
        assert needle in err[0], (needle, err)


@pytest.mark.parametrize("extra, start", [
    (["--channels", "hieght"], "--channels: unknown 'hieght'"),
    (["--channels", ","], "--channels: none selected"),
    (["--max-size", "0"], "--max-size 0 is too small"),
    (["--q", "-1"], "--q -1.0 must be >= 0"),
])
def test_contour_setting_errors_name_the_flag(tmp_path, capsys, extra, start):
    # they used to name the engine's parameter ("contour max_size: 0", "contour channels: ...")
    from matmorpher.matmorpher_addon.cli.commands.demo import save_demo_material
    from matmorpher.matmorpher_addon.io.procedural import demo_pair

    save_demo_material(tmp_path / "a", demo_pair(32, seed=0)[0])
    assert cli.main(["contours", str(tmp_path / "a"), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"matmorpher: error: {start}"), err
