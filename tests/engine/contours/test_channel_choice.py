# SPDX-License-Identifier: GPL-3.0-or-later
"""Tests of ``channels="auto"`` (contours/channel_choice.py) and its report, on procedural materials with
known edges."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from matmorpher.matmorpher_addon.contours.extraction import material_contours, parse_channel_choice
from matmorpher.matmorpher_addon.contours.report import report_lines
from matmorpher.matmorpher_addon.errors import MatMorpherError
from procedural_edges import road_material, terrace_material


def test_auto_chooses_the_structured_channel_and_reports_it():
    road, _ = road_material(256, noise=10.0, seed=0)
    r = material_contours(road, "auto", max_size=256)
    assert r.channels == ("albedo",) and r.choice.chosen == ("albedo",)
    assert r.choice.scores["albedo"] > 0.3
    rock, _ = terrace_material(256, noise=5.0, seed=0)
    r2 = material_contours(rock, max_size=256)
    # the terraces are in the height and in the normal (its slopes); albedo and roughness are grain
    assert "height" in r2.channels or "normal" in r2.channels, r2.choice
    assert not {"albedo", "roughness"} & set(r2.channels)
    text = "\n".join(report_lines(r2, words={"q": lambda v: f"--q {v:g}"}))
    assert f"channels (auto): {r2.channels[0]}" in text and "1/1:" in text and "1/4:" in text
    # explicit choices stay: the road's height (grain) gives nothing, and the report says what to try
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        h = material_contours(road, ("height",), max_size=256)
    lines = report_lines(h, words={"q": lambda v: f"--q {v:g}", "channels": lambda v: "--channels " + ",".join(v)})
    assert h.choice is None and lines[-1].startswith("warning: only 0 contour points")
    assert "--q 1" in lines[-1] and "--channels auto" in lines[-1]


def test_channel_choice_parsing():
    assert parse_channel_choice("auto") == "auto" and parse_channel_choice(["AUTO"]) == "auto"
    assert parse_channel_choice("height,albedo") == ("height", "albedo")
    with pytest.raises(MatMorpherError, match="alone"):
        parse_channel_choice("auto,height")


def test_cli_contours_auto_report(tmp_path, capsys):
    from matmorpher.matmorpher_addon.cli import main
    from matmorpher.matmorpher_addon.io.images import write_image

    road, _ = road_material(256, noise=10.0, seed=0)
    folder = tmp_path / "road"
    folder.mkdir()
    write_image(folder / "albedo.png", road.albedo, "png16")
    write_image(folder / "height.png", np.repeat(road.height[..., None], 3, axis=2), "png16")
    assert main(["contours", str(folder), "--max-size", "256"]) == 0
    out = capsys.readouterr().out
    assert "channels (auto): albedo" in out and "1/2:" in out
    assert main(["contours", str(folder), "--scales", "2,4"]) == 2
    assert "--scales" in capsys.readouterr().err
