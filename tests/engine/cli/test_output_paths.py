# SPDX-License-Identifier: GPL-3.0-or-later
"""Output paths (``cli.output_paths``) are checked before any work: one line naming the flag, nothing loaded."""

from __future__ import annotations

import pytest

from matmorpher.matmorpher_addon import cli
from matmorpher.matmorpher_addon.io import materials as io_materials


@pytest.fixture
def no_work(monkeypatch):
    def fail(*args, **kwargs):
        raise AssertionError("materials were loaded before the output path was checked")
    monkeypatch.setattr(io_materials, "load_pair", fail)
    monkeypatch.setattr(io_materials, "load_material", fail)


@pytest.fixture
def pair(tmp_path):
    for side in "ab":
        (tmp_path / side).mkdir()
        (tmp_path / side / "albedo.png").write_bytes(b"")  # never read: the check comes first
    (tmp_path / "file.txt").write_text("x")
    return tmp_path


@pytest.mark.parametrize("argv, flag, words", [
    (["morph", "{a}", "{b}", "--alpha", "0.5", "--out", "{file}"], "--out", "a file of that name exists"),
    (["morph", "{a}", "{b}", "--frames", "3", "--out", "{file}/sub"], "--out", "is a file, not a folder"),
    (["transport", "{a}", "{b}", "--out", "{a}"], "--out", "must end in .npz"),
    (["transport", "{a}", "{b}", "--out", "{file}/g.npz"], "--out", "is a file, not a folder"),
    (["transport", "{a}", "{b}", "--out", "{dir}.npz"], "--out", "is a folder"),
    (["contours", "{a}", "--json", "{a}"], "--json", "is a folder"),
    (["contours", "{a}", "--png", "{file}/c.png"], "--png", "is a file, not a folder"),
    (["demo", "--out", "{file}"], "--out", "a file of that name exists"),
])
def test_bad_output_fails_before_any_work(pair, no_work, capsys, argv, flag, words):
    (pair / "d.npz").mkdir()
    fill = {"a": str(pair / "a"), "b": str(pair / "b"), "file": str(pair / "file.txt"), "dir": str(pair / "d")}
    code = cli.main([arg.format(**fill) for arg in argv])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert err.startswith(f"matmorpher: error: {flag} ") and words in err, err
