# SPDX-License-Identifier: GPL-3.0-or-later
"""``matmorpher transport`` on point files: the grid file, bad files and bad settings named."""

from __future__ import annotations

import subprocess
import sys

import numpy as np

from matmorpher.matmorpher_addon import transport as tg
from transport_cases import line_network, smooth_warp


def _cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "matmorpher.matmorpher_addon.cli", *args],
                          capture_output=True, text=True, cwd=cwd)


def test_cli_point_files(tmp_path):
    P = line_network(1 / 4, 1 / 128)
    Q = smooth_warp(P, 0.01)
    np.savetxt(tmp_path / "p.txt", P)
    np.savetxt(tmp_path / "q.txt", Q)
    out = tmp_path / "grid.npz"
    r = _cli("transport", "--points-a", str(tmp_path / "p.txt"), "--points-b", str(tmp_path / "q.txt"),
             "--grid-size", "24", "--iterations", "4", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "on the α path" in r.stdout and len(r.stdout.strip().splitlines()) == 1
    with np.load(out) as z:
        assert z["target"].shape == (24, 24, 2)
        assert int(z["folds"]) == 0 and float(z["min_jacobian"]) > 0
        assert float(z["path_min_jacobian"]) >= tg.TransportSettings().fold_margin
        assert str(z["regularity_energy"]) == "distortion" and float(z["stiffness"]) == 1000.0
        assert str(z["direction"]) == "a2b" and tuple(z["points_used"]) == (len(P), len(Q))
        assert z["energy"].shape == (4,) and float(z["registration"]) < float(z["registration_identity"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.npz", "p.txt", "q.txt"]


def test_cli_bad_point_file_names_file_and_line(tmp_path):
    (tmp_path / "p.txt").write_text("0.1 0.2\n# comment\n0.3 zz\n")
    (tmp_path / "q.txt").write_text("0.1 0.2\n0.5 0.5\n")
    r = _cli("transport", "--points-a", str(tmp_path / "p.txt"), "--points-b", str(tmp_path / "q.txt"),
             "--out", str(tmp_path / "g.npz"))
    assert r.returncode == 2
    assert "p.txt" in r.stderr and "line 3" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "g.npz").exists()
    (tmp_path / "p.txt").write_text("0.1 1.2\n")
    r = _cli("transport", "--points-a", str(tmp_path / "p.txt"), "--points-b", str(tmp_path / "q.txt"),
             "--out", str(tmp_path / "g.npz"))
    assert r.returncode == 2 and "line 1" in r.stderr and "[0,1]" in r.stderr


def test_cli_bad_setting(tmp_path):
    np.savetxt(tmp_path / "p.txt", line_network(1 / 4, 1 / 64))
    r = _cli("transport", "--points-a", str(tmp_path / "p.txt"), "--points-b", str(tmp_path / "p.txt"),
             "--lambda", "0", "--out", str(tmp_path / "g.npz"))
    assert r.returncode == 2 and "lambda" in r.stderr and not (tmp_path / "g.npz").exists()
