# SPDX-License-Identifier: GPL-3.0-or-later
"""process_memory: the allocator keeps freed image-sized blocks for reuse in the engine's own processes."""

import os
import subprocess
import sys

import pytest

_PROBE = r"""
import resource, sys
import numpy as np
from matmorpher.matmorpher_addon import process_memory

if sys.argv[1] == "keep":
    print("set", process_memory.keep_freed_memory(), process_memory.keep_freed_memory())

def faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt

def stage():  # arrays of a 1024 px detection's sizes, some alive together, freed stage by stage
    total = 0.0
    for count, n in ((3, 1_500_000), (2, 2_500_000), (1, 1_200_000), (2, 1_000_000)):
        arrays = [np.ones(n) for _ in range(count)]
        total += sum(float(a[-1]) for a in arrays)
    return total

stage(); stage()
before = faults()
for _ in range(5):
    stage()
print("faults", faults() - before)
"""


def _run(mode: str, **env) -> dict:
    r = subprocess.run([sys.executable, "-c", _PROBE, mode], capture_output=True, text=True, timeout=120,
                       env={**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p), **env})
    assert r.returncode == 0, r.stderr
    return {line.split()[0]: line.split()[1:] for line in r.stdout.splitlines()}


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator only")
def test_freed_blocks_are_reused_instead_of_mapped_again():
    default = int(_run("default")["faults"][0])
    kept = _run("keep")
    assert kept["set"] == ["True", "False"]  # set once; a second call does nothing
    # by default the stages' blocks keep being mapped afresh (14,000 pages in five rounds here); kept,
    # they are reused
    assert default > 5000
    assert int(kept["faults"][0]) < default / 10


def test_the_users_own_allocator_settings_are_left_alone():
    assert _run("keep", MALLOC_TRIM_THRESHOLD_="1000000")["set"] == ["False", "False"]
