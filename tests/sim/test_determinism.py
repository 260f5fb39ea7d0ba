"""An instance's trajectory is bit-identical whatever else is in the batch, its slot, the batch
size and the CPU thread count (each instance runs serially in one thread; no float atomics)."""

import hashlib
import subprocess
import sys

import numpy as np
import pytest

from aiea_service.body import random_body
from aiea_service.tasks.runner import TaskBatch

STEPS = 60


def bodies(seed: int, n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [random_body(rng) for _ in range(n)]


def trajectory(task: str, batch: list[np.ndarray], slot: int, steps: int = STEPS) -> np.ndarray:
    """Robot points of instance ``slot`` over ``steps`` steps with a fixed action sequence."""
    tb = TaskBatch(task, batch)
    tb.reset()
    rng = np.random.default_rng(123)
    width = int(tb.n_actuators.max())
    mine = rng.uniform(0.6, 1.6, size=(steps, int(tb.n_actuators[slot])))
    noise = np.random.default_rng(len(batch) + slot)
    out = []
    for t in range(steps):
        acts = noise.uniform(0.6, 1.6, size=(len(batch), width))  # companions get arbitrary actions
        acts[slot, : mine.shape[1]] = mine[t]
        tb.step(acts)
        out.append(tb.sim.snapshot_pos()[slot, : tb.sim.n_robot_points[slot]].copy())
    return np.array(out)


def digest(arr: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(arr).tobytes()).hexdigest()


def test_same_instance_different_companions_slots_and_sizes():
    target = bodies(7, 1)[0]
    alone = trajectory("Walker-v0", [target], 0)
    others = bodies(8, 20)
    a = trajectory("Walker-v0", [target] + others[:3], 0)
    b = trajectory("Walker-v0", others[:5] + [target] + others[5:9], 5)
    c = trajectory("Walker-v0", others[10:20] + [target], 10)
    for other in (a, b, c):
        assert np.array_equal(alone, other)
    assert np.abs(alone[-1] - alone[0]).max() > 1e-4  # it really moved


def test_carrier_companions_do_not_leak():
    target = bodies(3, 1)[0]
    alone = trajectory("Carrier-v0", [target], 0, 40)
    mixed = trajectory("Carrier-v0", bodies(4, 6) + [target], 6, 40)
    assert np.array_equal(alone, mixed)


SCRIPT = """
import sys, hashlib, numpy as np
from aiea_service.sim import kernels
kernels.init("cpu", threads=int(sys.argv[1]))
from tests.sim.test_determinism import bodies, trajectory, digest
b = bodies(11, 6)
print(digest(trajectory("Walker-v0", b, 2)))
"""


@pytest.mark.slow  # subprocesses, one per thread count
def test_thread_count_does_not_change_results():
    outs = []
    for threads in (1, 2):
        r = subprocess.run([sys.executable, "-c", SCRIPT, str(threads)], capture_output=True, text=True, timeout=300)
        assert r.returncode == 0, r.stderr[-2000:]
        outs.append(r.stdout.strip().splitlines()[-1])
    assert outs[0] == outs[1]
    assert outs[0] == digest(trajectory("Walker-v0", bodies(11, 6), 2))
