# SPDX-License-Identifier: GPL-3.0-or-later
"""One monotone progress bar for a whole command (issue 14.8)."""

from __future__ import annotations

import io

import numpy as np

from matmorpher.matmorpher_addon import cli
from matmorpher.matmorpher_addon.commands import morph as morph_cmd


def test_bake_reports_progress_that_never_goes_back(tmp_path):
    from matmorpher.matmorpher_addon.bake import bake
    from matmorpher.matmorpher_addon.procedural import demo_pair

    a, b = demo_pair(32, seed=1)
    u = np.linspace(0.0, 1.0, 4)
    seen = []
    bake(a, b, np.stack(np.meshgrid(u, u), axis=-1), [0.0, 0.25, 0.5, 0.75, 1.0], tmp_path / "o",
         frame_workers=2, progress=lambda f, m: seen.append((f, m)))
    fractions = [f for f, _ in seen]
    assert fractions == sorted(fractions), seen
    assert fractions[-1] == 1.0 and any("frame 5/5: writing" in m for _, m in seen)


def test_the_bar_draws_the_furthest_point_reached():
    out = io.StringIO()
    bar = morph_cmd.ProgressBar(stream=out, width=10, enabled=True)
    for f, m in ((0.2, "a"), (0.8, "frame 5/5: morphing"), (0.6, "frame 3/5: writing"), (1.0, "done")):
        bar(f, m)
    shown = [int(line.split("%")[0].split("]")[1]) for line in out.getvalue().split("\r") if line]
    assert shown == [20, 80, 80, 100]
    assert "frame 3/5: writing" in out.getvalue()  # the message is the latest one
    assert not morph_cmd.ProgressBar(stream=io.StringIO()).enabled  # not a terminal: no bar


def test_morph_command_progress_is_monotone_from_loading_to_the_last_frame(tmp_path, monkeypatch):
    from matmorpher.matmorpher_addon.commands.demo import save_demo_material
    from matmorpher.matmorpher_addon.procedural import demo_pair

    a, b = demo_pair(48, seed=0)
    save_demo_material(tmp_path / "a", a)
    save_demo_material(tmp_path / "b", b)
    raw = []
    original = morph_cmd.ProgressBar.__call__

    def record(self, fraction, message):
        raw.append((round(float(fraction), 4), message))
        return original(self, fraction, message)

    monkeypatch.setattr(morph_cmd.ProgressBar, "__call__", record)
    assert cli.main(["morph", str(tmp_path / "a"), str(tmp_path / "b"), "--frames", "5", "--resolution", "48",
                     "--out", str(tmp_path / "o")]) == 0
    fractions = [f for f, _ in raw]
    assert raw[0][1] == "loading A and B" and any(m.startswith("transport") for _, m in raw)
    assert fractions == sorted(fractions), [r for r, nxt in zip(raw, raw[1:]) if nxt[0] < r[0]]
    assert fractions[-1] == 1.0
