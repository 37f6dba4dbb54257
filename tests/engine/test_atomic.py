# SPDX-License-Identifier: GPL-3.0-or-later
"""Outputs get the mode a new file normally gets (0666 minus the umask), not mkstemp's 0600."""

from __future__ import annotations

import json
import os
import stat

import numpy as np
import pytest

from matmorpher.matmorpher_addon import cli
from matmorpher.matmorpher_addon.atomic import atomic_output


@pytest.fixture(params=[0o022, 0o002])  # 0o077 would give 0600 either way: it cannot tell
def umask(request):
    old = os.umask(request.param)
    yield request.param
    os.umask(old)


def _mode(p) -> int:
    return stat.S_IMODE(os.stat(p).st_mode)


def test_every_command_output_has_the_normal_mode(tmp_path, umask):
    from matmorpher.matmorpher_addon.cli.commands.demo import save_demo_material
    from matmorpher.matmorpher_addon.io.procedural import demo_pair

    want = 0o666 & ~umask
    a, b = demo_pair(32, seed=0)
    save_demo_material(tmp_path / "a", a)
    save_demo_material(tmp_path / "b", b)
    assert cli.main(["transport", str(tmp_path / "a"), str(tmp_path / "b"), "--grid-size", "8",
                     "--iterations", "2", "--out", str(tmp_path / "g.npz")]) == 0
    assert cli.main(["morph", str(tmp_path / "a"), str(tmp_path / "b"), "--grid", str(tmp_path / "g.npz"),
                     "--frames", "2", "--out", str(tmp_path / "seq")]) == 0
    assert cli.main(["contours", str(tmp_path / "a"), "--json", str(tmp_path / "c.json"),
                     "--png", str(tmp_path / "c.png")]) == 0
    outputs = [tmp_path / "g.npz", tmp_path / "c.json", tmp_path / "c.png", *(tmp_path / "a").iterdir(),
               *(tmp_path / "seq").iterdir()]
    assert len(outputs) > 10 and (tmp_path / "seq" / "preview.png") in outputs
    assert {p.name: oct(_mode(p)) for p in outputs} == {p.name: oct(want) for p in outputs}
    json.loads((tmp_path / "c.json").read_text())


def test_a_failed_write_leaves_nothing(tmp_path):
    with pytest.raises(RuntimeError):
        with atomic_output(tmp_path / "x.png") as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("disk full")
    assert list(tmp_path.iterdir()) == []
    with atomic_output(tmp_path / "y.txt") as tmp:
        assert tmp.name.startswith(".y.") and tmp.parent == tmp_path and _mode(tmp) == 0o600
        tmp.write_text("done")
    assert [p.name for p in tmp_path.iterdir()] == ["y.txt"]
    assert (tmp_path / "y.txt").read_text() == "done"
