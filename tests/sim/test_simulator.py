"""BatchSimulator behaviour: unstable and exploding instances, compile-once, resets."""

import numpy as np

from aiea_service.body import random_body
from aiea_service.sim import kernels as K
from aiea_service.sim.simulator import BatchSimulator
from aiea_service.sim.world import load_world, place_robot
from aiea_service.tasks.replay import make_case, replay
from aiea_service.tasks.runner import TaskBatch
from tests.conftest import load_case


def walker_worlds(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    base = load_world("Walker-v0.json")
    return [place_robot(base, random_body(rng), 1, 1) for _ in range(n)]


def test_unstable_step_repeats_state_and_costs_three():
    """Carrier-v0 fixed/sine trips EvoGym's self-intersection abort at step 314."""
    case = load_case("Carrier-v0__fixed__sine.npz")
    out = replay([make_case("Carrier-v0", case["body"], case["actions"])])[0]
    assert out["terminated"] and out["unstable"] and out["steps"] == 314
    assert out["com"][-1] == out["com"][-2]  # the aborted step does not advance the snapshot
    assert abs(out["rewards"][-1] - (-3.0)) < 1e-12
    assert abs(out["rewards"][-1] - case["reward"][-1]) < 1e-9


def test_exploding_instance_is_flagged_and_others_continue():
    worlds = walker_worlds(3)
    ref = BatchSimulator(worlds, layout="packed")
    sim = BatchSimulator(worlds, layout="packed")  # the test edits the packed layout's arrays
    acts = np.full((3, sim.max_actuators), 1.2)
    # Instance 1 flies off to |x| > 1e6 (the "failed" guard); instance 2 gets a NaN coordinate,
    # which EvoGym's own self-intersection test also catches (NaN boxes overlap everything).
    F = sim.backend.rows.F.to_numpy()
    n = 2 * sim.n_points[1]
    F[1, sim._o["pos"]: sim._o["pos"] + n: 2] += 2e6
    F[1, sim._o["plast"]: sim._o["plast"] + n: 2] += 2e6
    F[2, sim._o["pos"] + 3] = np.nan
    sim.backend.rows.F.from_numpy(F)
    for _ in range(5):
        status = sim.step(acts)
        ref.step(acts)
    assert status.tolist() == [K.OK, K.FAILED, K.UNSTABLE]
    same = [0]
    assert not sim.state().live[1] and not sim.state().live[2]
    np.testing.assert_array_equal(sim.state().pos[same], ref.state().pos[same])
    assert np.isfinite(sim.state().pos[1]).all()  # the snapshot keeps its last good state
    sim.reset(np.array([False, True, False]))
    assert sim.state().live[1] and sim.step(acts)[1] == K.OK


def test_kernels_compile_once_for_new_bodies_sizes_and_tasks():
    TaskBatch("Walker-v0", [random_body(np.random.default_rng(1))]).step(np.ones((1, 25)))
    before = len(K.step_kernel._primal.compiled_kernels)
    rng = np.random.default_rng(5)
    for task, n in (("Walker-v0", 7), ("Carrier-v0", 3), ("Walker-v0", 1)):
        tb = TaskBatch(task, [random_body(rng) for _ in range(n)])
        tb.reset()
        tb.step(np.ones((n, 25)))
    assert len(K.step_kernel._primal.compiled_kernels) == before == 1


def test_reset_restores_initial_state_exactly():
    sim = BatchSimulator(walker_worlds(2, seed=3))
    p0 = sim.state().pos.copy()
    for _ in range(10):
        sim.step(np.full((2, sim.max_actuators), 1.5))
    assert not np.array_equal(sim.state().pos, p0)
    sim.reset(np.array([True, False]))
    np.testing.assert_array_equal(sim.state().pos[0], p0[0])
    assert not np.array_equal(sim.state().pos[1], p0[1])


def test_actions_are_clipped_like_evogym():
    worlds = walker_worlds(1, seed=9)
    a, b = BatchSimulator(worlds), BatchSimulator(worlds)
    rng = np.random.default_rng(0)
    for _ in range(20):
        raw = rng.uniform(-1, 3, size=(1, a.max_actuators))
        a.step(raw)
        b.step(np.clip(raw, 0.6, 1.6))
    np.testing.assert_array_equal(a.state().pos, b.state().pos)
