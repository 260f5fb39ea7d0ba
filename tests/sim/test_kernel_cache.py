"""kernel_cache: a process that dies without a clean exit (as Ray workers do) still leaves
Taichi's offline cache filled, so the next process on the machine does not compile again."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# Builds a packed simulator (its constructor runs ensure_compiled), steps it, then dies by
# SIGKILL: without the clean-exiting child, Taichi would write nothing.
KILLED = """
import os, signal
import numpy as np
from aiea_service.body import random_body
from aiea_service.sim.simulator import BatchSimulator
from aiea_service.sim.world import load_world, place_robot
w = place_robot(load_world("Walker-v0.json"), random_body(np.random.default_rng(1)), 1, 1)
sim = BatchSimulator([w], layout="packed", threads=1)
sim.step(np.ones((1, sim.max_actuators)))
print(sim.kernel_cache, flush=True)
os.kill(os.getpid(), signal.SIGKILL)
"""

AGAIN = """
from aiea_service.sim import kernels as K, kernel_cache as C
K.init("cpu", 1)
print(C.ensure_compiled("cpu", "packed"))
"""


def _run(code: str, cache: Path, **env) -> subprocess.CompletedProcess:
    full = {**os.environ, "AIEA_TAICHI_CACHE": str(cache), "AIEA_KERNEL_WARMUP": "1", **env}
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, env=full, capture_output=True, text=True,
                          timeout=600)


def test_a_killed_process_leaves_the_cache_filled(tmp_path):
    cache = tmp_path / "ticache"
    r = _run(KILLED, cache)
    assert r.returncode == -9, r.stderr[-2000:]
    assert r.stdout.split() == ["compiled"], r.stdout + r.stderr[-2000:]
    assert "compiling the simulator's packed kernels" in r.stderr
    assert list(cache.rglob("*.tic")), "Taichi's offline cache is empty"
    (mark,) = cache.glob("aiea-compiled-packed-cpu-t1-*.json")
    assert json.loads(mark.read_text())["threads"] == 1
    r = _run(AGAIN, cache)
    assert r.returncode == 0 and r.stdout.split() == ["cached"], r.stdout + r.stderr[-2000:]


def test_other_thread_counts_and_switching_off(tmp_path):
    cache = tmp_path / "ticache"
    code = AGAIN.replace('K.init("cpu", 1)', 'K.init("cpu", 2)')
    # a marker for 1 thread is not one for 2: Taichi's own cache key includes the thread count
    cache.mkdir()
    from aiea_service.sim import kernel_cache as C

    assert C.cache_key("cpu", 1, "packed") != C.cache_key("cpu", 2, "packed")
    assert C.cache_key("cpu", 1, "packed") != C.cache_key("cpu", 1, "simd")
    r = _run(code, cache, AIEA_KERNEL_WARMUP="0")
    assert r.returncode == 0 and r.stdout.split() == ["off"], r.stdout + r.stderr[-2000:]
    assert not list(cache.glob("aiea-compiled-*"))
