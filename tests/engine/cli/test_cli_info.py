# SPDX-License-Identifier: GPL-3.0-or-later
"""``matmorpher info``: a material's report as text and JSON, and its one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from matmorpher.matmorpher_addon.cli import main
from matmorpher.matmorpher_addon.io.materials import load_material


def test_info_json(shared_set, capsys):
    assert main(["info", str(shared_set("mossy_bricks_075b")), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["resolution"] == [1024, 512]
    assert report["normal_convention"] == "opengl"
    assert report["bit_depth"]["height"] == "uint16"
    assert set(report["maps"]) == {"albedo", "normal", "roughness", "height"}
    assert "metallic: missing, 0" in report["defaults_applied"]


def test_info_text_and_directx(shared_set, capsys):
    assert main(["info", str(shared_set("wood_floor_040"))]) == 0
    out = capsys.readouterr().out
    assert "directx (detected)" in out and "metallic   (missing)" in out


def test_info_bad_folder_is_one_line_exit_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "matmorpher", "info", str(tmp_path / "missing")],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "material folder not found" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_info_on_an_albedo_only_folder_says_what_was_done(tmp_path, capsys):
    """No normal map: the height is flat, not "integrated from the normal map"."""
    from matmorpher.matmorpher_addon.cli import main
    from matmorpher.matmorpher_addon.io.images import write_image

    write_image(tmp_path / "albedo.png", np.random.default_rng(0).random((16, 16, 3), dtype=np.float32), "png8")
    assert main(["info", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "integrated from the normal map" not in out
    assert "height: missing, flat" in out and "normal: missing, flat" in out
    m = load_material(tmp_path)
    assert np.all(m.height == 0.5) and np.all(m.normal[..., 2] == 1.0)
    # with a normal map the height is still integrated from it
    write_image(tmp_path / "normal.png", np.full((16, 16, 3), (0.5, 0.5, 1.0), np.float32), "png8")
    assert any("integrated from the normal map" in d for d in load_material(tmp_path).info.defaults_applied)


def test_info_text_without_a_normal_map(tmp_path, capsys):
    # no normal file: no convention was detected or given, so none is printed as if it were
    from matmorpher.matmorpher_addon.io.images import write_image

    (tmp_path / "m").mkdir()
    write_image(tmp_path / "m" / "albedo.png", np.full((16, 16, 3), 0.5, np.float32), "png8")
    assert main(["info", str(tmp_path / "m")]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "normal     (no normal map file)" in lines and not any("opengl" in ln for ln in lines), lines
