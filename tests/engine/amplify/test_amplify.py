# SPDX-License-Identifier: GPL-3.0-or-later
"""``matmorpher amplify``: a library grown into a data set on a local pool and on a real Dask cluster.

Three small generated materials (``procedural``: tiles, planks, road markings, 64 px), a
coarse transport (8×8 grid, 2 iterations) so each run takes seconds. The cluster is a
``distributed.LocalCluster`` of two worker processes on 127.0.0.1 started here.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from matmorpher.matmorpher_addon.amplify import samples as amplify
from matmorpher.matmorpher_addon import cli
from matmorpher.matmorpher_addon.amplify.alpha_maps import random_alpha_map
from matmorpher.matmorpher_addon.amplify.library import all_pairs, content_hash, partner_pairs

MAPS = ("albedo", "normal", "roughness", "metallic", "height")
FAST = ["--grid-size", "8", "--iterations", "2"]


def _manifest(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines() if line.strip()]


def _summary(out: Path) -> dict:
    return json.loads((out / "summary.json").read_text())


def _check_complete(out: Path, expected: int) -> list[dict]:
    """Every sample a complete folder, one done row each, nothing half-written left."""
    rows = _manifest(out)
    names = [r["sample"] for r in rows]
    assert len(names) == len(set(names)) == expected
    assert all(r["status"] == "done" for r in rows), [r["error"] for r in rows if r["status"] != "done"]
    for r in rows:
        for m in MAPS:
            assert (out / r[m]).is_file() and (out / r[m]).stat().st_size > 0
        assert json.loads((out / r["sample"] / "sample.json").read_text())["key"] == r["key"]
    leftovers = [p.name for p in out.iterdir() if p.name.endswith((".partial", ".old"))]
    assert leftovers == []
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == sorted(
        names + ["manifest.jsonl", "summary.json"])
    return rows


@pytest.fixture(scope="module")
def local_run(library, tmp_path_factory):
    out = tmp_path_factory.mktemp("amplify_local") / "dataset"
    status = cli.main(["amplify", str(library), "--out", str(out), "--frames", "2", "--workers", "2", *FAST])
    return status, out


# ----------------------------------------------------------------------------- local pool

def test_local_pool_makes_every_sample_once_and_counts_work(local_run, library):
    status, out = local_run
    assert status == 0
    rows = _check_complete(out, 6 * 2)
    assert {(r["a"], r["b"]) for r in rows} == set(all_pairs(["road", "tiles", "wood/planks"]))
    assert sorted({r["alpha"] for r in rows}) == [0.0, 1.0]
    summary = _summary(out)
    assert summary["done"] == summary["total"] == 12 and summary["finished"]
    work = summary["work"]
    assert work["material_prepared"] == 3 and work["material_cached"] == 0   # once per material, not per pair
    assert work["transport_computed"] == 6                                    # once per pair
    assert work["material_computed"] == 0 and work["samples_baked"] == 12
    assert len(summary["peak_rss_mb"]) >= 1 and all(v > 0 for v in summary["peak_rss_mb"].values())
    hashes = {r["a"]: r["a_hash"] for r in rows}
    assert hashes["tiles"] == content_hash(library / "tiles")


def test_manifest_is_one_flat_table(local_run):
    """What pandas and Hugging Face ``datasets`` need to read JSON lines with no custom code: the same
    columns in every row, one type per column (None aside), scalars only."""
    rows = _manifest(local_run[1])
    keys = list(rows[0])
    assert all(list(r) == keys for r in rows)
    for k in keys:
        types = {type(r[k]) for r in rows if r[k] is not None}
        assert types <= {int, float} or len(types) <= 1, (k, types)
        assert not types & {dict, list}, k


def test_pandas_reads_the_manifest(local_run):
    pd = pytest.importorskip("pandas")  # not a dependency: where it is installed, it reads the file as it is
    rows = _manifest(local_run[1])
    table = pd.read_json(local_run[1] / "manifest.jsonl", lines=True)
    assert table.shape == (12, len(rows[0])) and set(table["status"]) == {"done"}
    assert sorted(table["sample"]) == sorted(r["sample"] for r in rows)


def test_a_sample_equals_the_morph_command(local_run, library, tmp_path):
    """The cached per-material work gives the same maps as ``matmorpher morph`` from scratch."""
    out = local_run[1]
    assert cli.main(["morph", str(library / "tiles"), str(library / "road"), "--alpha", "1.0", *FAST,
                     "--out", str(tmp_path / "m")]) == 0
    for m in MAPS:
        assert (tmp_path / "m" / f"{m}.png").read_bytes() == (out / "tiles__road__f0002" / f"{m}.png").read_bytes(), m


def test_rerun_skips_complete_samples_and_reuses_the_cache(local_run, library, capsys):
    status, out = local_run
    mtimes = {p: p.stat().st_mtime_ns for p in out.glob("*/albedo.png")}
    assert cli.main(["amplify", str(library), "--out", str(out), "--frames", "2", "--workers", "1", *FAST]) == 0
    summary = _summary(out)
    assert summary["skipped"] == 12 and summary["done"] == 0
    assert summary["work"]["material_cached"] == 3 and summary["work"]["material_prepared"] == 0
    assert {p: p.stat().st_mtime_ns for p in out.glob("*/albedo.png")} == mtimes
    _check_complete(out, 12)
    assert "12 already there" in capsys.readouterr().err


def test_alpha_maps_and_values_and_a_failing_material(library, tmp_path, save_library):
    lib = save_library(tmp_path / "lib", 48)
    (lib / "broken").mkdir()
    (lib / "broken" / "albedo.png").write_bytes(b"\x89PNG\r\n\x1a\n" + b"x" * 40)  # not an image
    out = tmp_path / "maps"
    status = cli.main(["amplify", str(lib), "--out", str(out), "--partners", "1", "--seed", "4", "--alpha-maps", "2",
                       "--workers", "1", *FAST])
    assert status == 1  # the broken material
    rows = _manifest(out)
    bad = [r for r in rows if r["status"] != "done"]
    assert len(bad) == 1 and bad[0]["sample"] == "material:broken" and "albedo.png" in bad[0]["error"]
    good = [r for r in rows if r["status"] == "done"]
    pairs = [p for p in partner_pairs(["broken", "road", "tiles", "wood/planks"], 1, 4) if "broken" not in p]
    assert len(pairs) == 3 and sorted({(r["a"], r["b"]) for r in good}) == sorted(pairs)
    assert len(good) == 2 * len(pairs)  # two α maps per pair
    from matmorpher.matmorpher_addon.io.images import read_image

    for r in good:
        assert r["kind"] == "alpha_map" and r["alpha"] is None
        img, _ = read_image(out / r["alpha_map"])
        levels = np.round(np.asarray(img, np.float64).reshape(48, 48) * 65535)
        assert np.array_equal(levels, np.round(random_alpha_map((48, 48), r["alpha_seed"]) * 65535.0))
    out2 = tmp_path / "values"
    assert cli.main(["amplify", str(lib / "wood"), "--pairs", _csv(tmp_path, lib), "--out", str(out2),
                     "--alpha", "0.25", "0.75", "--workers", "1", *FAST]) == 0
    assert sorted(r["sample"] for r in _manifest(out2)) == ["t2r__a0.2500", "t2r__a0.7500"]


def _csv(tmp_path: Path, lib: Path) -> str:
    path = tmp_path / "pairs.csv"
    path.write_text(f"a,b,name\n{lib / 'tiles'},{lib / 'road'},t2r\n")
    return str(path)


def test_bad_setup_fails_in_one_line_before_any_work(library, tmp_path, capsys):
    cases = [
        (["--out", str(library / "wood" / "out")], "is inside the library"),
        (["--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9", "--connect-timeout", "1"],
         "no Dask scheduler answered within 1 s"),
        (["--out", str(tmp_path / "o"), "--lambda", "-1"], "--lambda"),
        (["--out", str(tmp_path / "o"), "--alpha", "1.5"], "--alpha 1.5"),
    ]
    for extra, text in cases:
        t0 = time.perf_counter()
        args = ["amplify", str(library), *extra] + ([] if "--alpha" in extra else ["--frames", "2"])
        assert cli.main(args) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and text in err[0], err
        assert time.perf_counter() - t0 < 8
    assert not (tmp_path / "o").exists() and not (library / "wood" / "out").exists()


def _published_records(out: Path) -> list[Path]:
    """The records of published samples: a sample being written lives in a hidden ``.NAME.*.partial`` folder."""
    if not out.is_dir():
        return []
    return [p for p in out.glob("*/" + amplify.RECORD) if not p.parent.name.startswith(".")]


def _run_and_kill(cmd: list[str], out: Path, expected: int) -> int:
    """Run amplify in a subprocess; when its first sample is complete, SIGKILL the worker that made it."""
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed = None
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None and killed is None:
        records = _published_records(out)
        if records:
            pid = int(json.loads(records[0].read_text())["worker"].rsplit(":", 1)[1])
            os.kill(pid, signal.SIGKILL)
            killed = pid
        time.sleep(0.02)
    _, err = proc.communicate(timeout=180)
    assert killed is not None, f"the run ended before a worker could be killed:\n{err}"
    assert proc.returncode == 0, err
    _check_complete(out, expected)
    return killed


def test_a_killed_local_worker_costs_only_its_samples(library, tmp_path):
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "matmorpher", "amplify", str(library), "--out", str(out), "--frames", "6",
           "--workers", "2", *FAST]
    _run_and_kill(cmd, out, 6 * 6)
    assert _summary(out)["pool_restarts"] >= 1


def test_ctrl_c_keeps_what_is_done_and_a_rerun_goes_on(library, tmp_path):
    out = tmp_path / "interrupted"
    cmd = [sys.executable, "-m", "matmorpher", "amplify", str(library), "--out", str(out), "--frames", "6",
           "--workers", "2", *FAST]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and proc.poll() is None and not _published_records(out):
        time.sleep(0.02)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "finished samples are kept" in err
    kept = _manifest(out)
    assert 1 <= len(kept) < 36 and all(r["status"] == "done" for r in kept)
    assert _summary(out)["interrupted"] is True
    _check_complete(out, len(kept))  # what the manifest lists is there and whole; nothing half-written
    assert cli.main(["amplify", str(library), "--out", str(out), "--frames", "6", "--workers", "2", *FAST]) == 0
    _check_complete(out, 36)
    summary = _summary(out)
    assert summary["skipped"] == len(kept) and summary["done"] == 36 - len(kept)


# ----------------------------------------------------------------------------- Dask cluster

@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    c = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                 dashboard_address=":0", silence_logs=50)
    yield c
    c.close()


def test_cluster_maps_are_byte_identical_to_the_local_pool(cluster, local_run, library, tmp_path):
    out = tmp_path / "on_cluster"
    assert cli.main(["amplify", str(library), "--out", str(out), "--frames", "2", "--scheduler",
                     cluster.scheduler_address, *FAST]) == 0
    rows = _check_complete(out, 12)
    summary = _summary(out)
    assert summary["runner"] == "dask" and summary["work"]["material_prepared"] == 3
    assert len({r["worker"] for r in rows}) >= 1
    local = local_run[1]
    for r in rows:
        for m in MAPS:
            assert (out / r[m]).read_bytes() == (local / r[m]).read_bytes(), r[m]


def test_a_killed_cluster_worker_costs_only_its_sample(cluster, library, tmp_path):
    out = tmp_path / "killed_on_cluster"
    cmd = [sys.executable, "-m", "matmorpher", "amplify", str(library), "--out", str(out), "--frames", "6",
           "--scheduler", cluster.scheduler_address, *FAST]
    _run_and_kill(cmd, out, 6 * 6)


def test_workers_of_another_engine_version_are_refused(library, tmp_path, capsys):
    distributed = pytest.importorskip("distributed")
    preload = tmp_path / "other_engine.py"
    preload.write_text("from matmorpher.matmorpher_addon.amplify import samples\nsamples._VERSION = '0.0.1+elsewhere'\n")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=":0", silence_logs=50, preload=[str(preload)]) as c:
        assert cli.main(["amplify", str(library), "--out", str(tmp_path / "o"), "--frames", "2", "--scheduler",
                         c.scheduler_address, *FAST]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "runs matmorpher engine 0.0.1+elsewhere" in err[0], err
    assert not (tmp_path / "o").exists()
