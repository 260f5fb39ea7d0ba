"""launch.Launcher: the step kernel launched without Taichi's per-call Python path gives the
same trajectories as Taichi's normal call, and AIEA_FAST_LAUNCH=0 keeps the normal call."""

import numpy as np
import pytest

from aiea_service.body import random_body
from aiea_service.sim import kernels as K
from aiea_service.sim.launch import Launcher
from aiea_service.sim.simulator import BatchSimulator
from aiea_service.sim.world import load_world, place_robot


def _run(monkeypatch, fast: bool, steps: int = 40):
    monkeypatch.setenv("AIEA_FAST_LAUNCH", "1" if fast else "0")
    rng = np.random.default_rng(3)
    base = load_world("Walker-v0.json")
    sim = BatchSimulator([place_robot(base, random_body(rng), 1, 1) for _ in range(3)], layout="packed")
    acts = np.random.default_rng(4).uniform(0.6, 1.6, size=(steps, 3, sim.max_actuators))
    status = [sim.step(a) for a in acts]
    return sim, np.array(status), sim.state()


def test_fast_launch_matches_taichis_call_bit_for_bit(monkeypatch):
    fast, st_fast, s_fast = _run(monkeypatch, True)
    slow, st_slow, s_slow = _run(monkeypatch, False)
    assert fast.backend.step_launch.fast, "the fast path was not taken on this Taichi"
    assert not slow.backend.step_launch.fast
    np.testing.assert_array_equal(st_fast, st_slow)
    np.testing.assert_array_equal(s_fast.pos, s_slow.pos)  # bit for bit
    np.testing.assert_array_equal(s_fast.vel, s_slow.vel)


def test_launcher_rejects_a_wrong_argument_count():
    K.init()
    rng = np.random.default_rng(5)
    sim = BatchSimulator([place_robot(load_world("Walker-v0.json"), random_body(rng), 1, 1)], layout="packed")
    launch = Launcher(K.step_kernel)
    r = sim.backend.rows
    args = (1, r.F, r.I, r.O, sim.io, r.st_i, r.st_f)
    launch(*args)
    launch(*args)
    assert launch.fast
    with pytest.raises(TypeError, match="7 arguments needed, 6 given"):
        launch(*args[:-1])
