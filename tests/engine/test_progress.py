# SPDX-License-Identifier: GPL-3.0-or-later
"""One monotone progress bar for a whole command."""

from __future__ import annotations

import io

import numpy as np
import pytest

from matmorpher.matmorpher_addon import cli
from matmorpher.matmorpher_addon.cli.commands import morph as morph_cmd


def test_bake_reports_progress_that_never_goes_back(tmp_path):
    from matmorpher.matmorpher_addon.bake.sequence import bake
    from matmorpher.matmorpher_addon.io.procedural import demo_pair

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
    from matmorpher.matmorpher_addon.cli.commands.demo import save_demo_material
    from matmorpher.matmorpher_addon.io.procedural import demo_pair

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


def test_sub_ranges_nest_and_a_cancel_goes_through():
    from matmorpher.matmorpher_addon.errors import Cancelled
    from matmorpher.matmorpher_addon.progress import check, report, sub_range

    seen = []

    def parent(f, m):
        seen.append((round(f, 6), m))
        return f < 0.7

    child = sub_range(parent, 0.2, 0.8, "transport")
    grandchild = sub_range(child, 0.5, 1.0, "solve")
    assert child(0.0, "start") is True and grandchild(0.0, "iteration 1") is True
    assert seen == [(0.2, "transport: start"), (0.5, "transport: solve: iteration 1")]
    assert sub_range(None, 0.0, 0.5) is None
    check(None, 0.5, "nothing to report")  # no callback: never cancels
    check(grandchild, 0.2, "iteration 2")   # 0.2 + 0.6 * (0.5 + 0.5 * 0.2) = 0.56 < 0.7: goes on
    with pytest.raises(Cancelled, match=r"^bake cancelled \(iteration 9\); nothing was written$"):
        check(sub_range(child, 0.5, 1.0, "solve"), 0.9, "iteration 9", job="bake", outcome="nothing was written")
    assert seen[-1] == (0.2 + 0.6 * 0.95, "transport: solve: iteration 9")
    # report clamps and never raises
    assert report(parent, 1.5, "done") is False and seen[-1] == (1.0, "done")
    assert report(lambda f, m: None, 0.5, "x") is True


def test_the_engine_has_one_progress_helper():
    """No engine or operator module writes its own "returns False: raise Cancelled" check again."""
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    pattern = re.compile(r"progress\([^)]*\)\s+is\s+False")
    offenders = [str(p.relative_to(root)) for pkg in ("matmorpher_addon", "operators", "node_groups")
                 for p in (root / pkg).rglob("*.py")
                 if p.name != "progress.py" and pattern.search(p.read_text(encoding="utf-8"))]
    assert offenders == []
