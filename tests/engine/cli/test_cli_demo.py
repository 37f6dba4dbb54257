# SPDX-License-Identifier: GPL-3.0-or-later
"""``matmorpher demo`` end to end at a small size, and its checks before any work."""

from __future__ import annotations

from matmorpher.matmorpher_addon.cli import main

MAPS = ("albedo", "normal", "roughness", "metallic", "height")


def test_demo_small(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--resolution", "48", "--frames", "3"])
    assert rc == 0
    for name in ("hex_tiles", "wood_planks"):
        assert sorted(p.name for p in (out / "materials" / name).iterdir()) == sorted(f"{m}.png" for m in MAPS)
    assert (out / "grid.npz").is_file()
    assert (out / "morph" / "preview.png").is_file()
    assert (out / "morph" / "albedo_0003.png").is_file()
    text = capsys.readouterr().out
    assert str(out / "morph") in text and "matmorpher morph" in text


def test_demo_bad_frames_fails_before_any_work(tmp_path, capsys):
    # --frames 0 used to be found by the bake, after the materials were written and the transport
    # solved (~10 s at the default size), leaving DIR/materials/ behind.
    out = tmp_path / "demo"
    rc = main(["demo", "--out", str(out), "--resolution", "32", "--frames", "0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--frames 0" in err[0], err
    assert not out.exists()
