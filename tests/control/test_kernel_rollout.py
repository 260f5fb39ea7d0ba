"""The rollout in one kernel launch (PPOSettings.rollout="kernel") against the numpy
collection it replaces: the same rollout buffer (to float32 rounding) where the actions
agree, a body's training bit-identical whatever its group, slot or Taichi thread count, and
its a* and policy still replaying to the recorded fitness."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

from aiea_service.body import random_body
from aiea_service.control.batched import GroupTrainer, train_bodies
from aiea_service.control.batched.rollout import collect
from aiea_service.control.ppo import PPOSettings, evaluate, load_policy
from aiea_service.sim.policy_rollout import fused_task
from aiea_service.tasks import get_task

pytestmark = pytest.mark.slow  # real simulations of whole episodes, and PPO


def _bodies(seed: int, n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [random_body(rng) for _ in range(n)]


def _trainers(bodies, seeds, **kw):
    return {r: GroupTrainer("Walker-v0", bodies, seeds, PPOSettings(rollout=r, **kw)) for r in ("numpy", "kernel")}


def _collect(tr):
    """One rollout into tr.buf, without a learner step (the weights stay as they are)."""
    noise = tr._noise()
    if tr.collector is not None:
        tr.last_obs, tr.last_starts = tr.collector.collect(tr.net, tr.buf, tr.last_obs, tr.last_starts, noise,
                                                           tr.clock)
    else:
        tr.last_obs, tr.last_starts = collect(tr.env, tr.net.numpy_policy(), tr.buf, tr.last_obs, tr.last_starts,
                                              noise, tr.clock)


def test_only_tasks_with_an_in_kernel_form_take_the_kernel():
    assert fused_task(get_task("Walker-v0")) is not None
    assert fused_task(get_task("Catcher-v0")) is None  # objects, a world redrawn at reset
    assert fused_task(get_task("Flipper-v0")) is None  # orientation, task state
    trs = _trainers(_bodies(3, 1), [1])
    assert trs["kernel"].kernel and not trs["numpy"].kernel
    tr = GroupTrainer("Flipper-v0", _bodies(3, 1), [1], PPOSettings(rollout="kernel"))
    assert not tr.kernel  # the numpy collection, as before


def test_first_update_matches_the_numpy_collection_to_float32_rounding():
    """Same weights, noise and bodies: the two collections part only by float32 summation order
    (the actor's dot products), a few ulps at first, growing through the chaotic simulation."""
    trs = _trainers(_bodies(1, 3), [5, 6, 7], n_envs=2)
    for tr in trs.values():
        tr.update()
    a, b = trs["numpy"].buf, trs["kernel"].buf
    for name, tol in (("obs", 1e-5), ("actions", 1e-5), ("rewards", 1e-6), ("values", 1e-5), ("advantages", 1e-4)):
        x, y = getattr(a, name)[:8], getattr(b, name)[:8]
        assert np.abs(x - y).max() < tol, name
    assert np.array_equal(a.episode_starts, b.episode_starts)
    ea, eb = trs["numpy"].env, trs["kernel"].env
    assert np.array_equal(ea.obs_rms.count, eb.obs_rms.count) and np.array_equal(ea.ret_rms.count, eb.ret_rms.count)
    assert np.allclose(ea.obs_rms.mean, eb.obs_rms.mean, atol=1e-3) and np.allclose(ea.ret_rms.var, eb.ret_rms.var,
                                                                                    rtol=1e-3)


def test_whole_episodes_with_the_same_actions_match_exactly_where_the_physics_is_shared():
    """With the actor's weights zeroed, both collections act std * noise (bit-equal actions), so
    the simulations are the same bits: four rollouts (512 steps) cross the 500-step time limit,
    its autoreset and bootstrap, the reward normalisation and the running statistics."""
    trs = _trainers(_bodies(2, 2), [3, 4])
    for tr in trs.values():
        with torch.no_grad():
            for name in ("pi0", "pi1", "act"):
                tr.net.w[name].zero_()
                tr.net.b[name].zero_()
    bufs = {r: [] for r in trs}
    for _ in range(4):
        for r, tr in trs.items():
            _collect(tr)
            bufs[r].append({k: getattr(tr.buf, k).copy() for k in ("obs", "actions", "rewards", "episode_starts",
                                                                     "values", "advantages")})
    for u in range(4):
        x, y = bufs["numpy"][u], bufs["kernel"][u]
        assert np.array_equal(x["actions"], y["actions"])
        assert np.array_equal(x["episode_starts"], y["episode_starts"])
        for k in ("obs", "rewards", "values", "advantages"):
            assert np.allclose(x[k], y[k], rtol=1e-5, atol=1e-5), (u, k)
    starts = np.concatenate([b["episode_starts"] for b in bufs["kernel"]])
    assert starts[500].all() and starts[1:500].sum() == 0  # the time limit, then the autoreset
    ea, eb = trs["numpy"].env, trs["kernel"].env
    assert np.allclose(ea.obs_rms.mean, eb.obs_rms.mean, rtol=1e-9, atol=1e-12)
    assert np.allclose(ea.obs_rms.var, eb.obs_rms.var, rtol=1e-9, atol=1e-12)
    assert np.allclose(ea.returns, eb.returns, rtol=1e-6)


SETTINGS = PPOSettings(updates=2, eval_every=1, n_steps=32, n_minibatches=2, rollout="kernel")
TARGET = _bodies(21, 1)[0]


def _same(a, b) -> None:
    assert a.fitness == b.fitness
    assert np.array_equal(a.actions, b.actions)
    assert a.evaluations == b.evaluations
    ma, sa = load_policy(a.policy)
    mb, sb = load_policy(b.policy)
    for k, v in ma.policy.state_dict().items():
        assert torch.equal(v, mb.policy.state_dict()[k]), k
    assert np.array_equal(sa["mean"], sb["mean"]) and np.array_equal(sa["var"], sb["var"])


@pytest.fixture(scope="module")
def alone():
    return train_bodies("Walker-v0", [TARGET], [7], SETTINGS)[0]


def test_a_body_is_bit_identical_alone_in_a_group_and_in_another_slot(alone):
    others = _bodies(22, 5)
    group = train_bodies("Walker-v0", [TARGET] + others[:3], [7, 100, 101, 102], SETTINGS)
    _same(alone, group[0])
    moved = train_bodies("Walker-v0", others[3:] + [TARGET], [200, 201, 7], SETTINGS)
    _same(alone, moved[2])
    assert group[1].fitness != alone.fitness  # the companions trained as bodies of their own


CHILD = """
import json, sys
import numpy as np
from aiea_service.sim import kernels as K
K.init("cpu", int(sys.argv[1]))
from aiea_service.body import random_body
from aiea_service.control.batched import train_bodies
from aiea_service.control.ppo import PPOSettings
bodies = [random_body(np.random.default_rng(21))] + [random_body(np.random.default_rng(s)) for s in (5, 6)]
s = PPOSettings(updates=2, eval_every=1, n_steps=32, n_minibatches=2, rollout="kernel")
r = train_bodies("Walker-v0", bodies, [7, 8, 9], s)
print(json.dumps([[x.fitness, x.actions.tolist()] for x in r]))
"""


def test_the_taichi_thread_count_does_not_change_a_body():
    out = {}
    for threads in (1, 2):
        res = subprocess.run([sys.executable, "-c", CHILD, str(threads)], capture_output=True, text=True, check=True)
        out[threads] = json.loads(res.stdout.strip().splitlines()[-1])
    assert out[1] == out[2]


def test_a_star_and_the_policy_replay_to_the_recorded_fitness(alone):
    """What `aiea verify` checks (a* open loop), and the stored policy in closed loop."""
    from aiea_service.tasks.rollout import rollout

    res = rollout("Walker-v0", [TARGET], [alone.actions.astype(np.float64)])
    assert list(res.returns) == [alone.fitness]
    model, stats = load_policy(alone.policy)
    ret, acts, _ = evaluate(model, "Walker-v0", TARGET, stats, SETTINGS.clip_obs, seed=7)
    assert ret == alone.fitness and np.array_equal(acts, alone.actions)


LANES_CHILD = """
import json
import numpy as np
import torch
from aiea_service.body import random_body
from aiea_service.control.batched import GroupTrainer
from aiea_service.control.ppo import PPOSettings
rng = np.random.default_rng(4)
bodies = [random_body(rng) for _ in range(8)]
block = GroupTrainer("Walker-v0", bodies, list(range(8)), PPOSettings(rollout="kernel"))
alone = GroupTrainer("Walker-v0", bodies[:1], [0], PPOSettings(rollout="kernel"))
for tr in (block, alone):
    tr.update()
    tr.update()
same = {name: bool(np.array_equal(getattr(block.buf, name)[:, :1], getattr(alone.buf, name)))
        for name in ("obs", "actions", "rewards", "values", "advantages")}
same["obs_rms"] = bool(np.array_equal(block.env.obs_rms.mean[:1], alone.env.obs_rms.mean))
same["weights"] = all(bool(torch.equal(block.net.w[k][:1], alone.net.w[k])) for k in block.net.w)
print(json.dumps({"layouts": [block.env.tb.sim.layout, alone.env.tb.sim.layout], "same": same}))
"""


def test_a_lanes_block_of_eight_gives_the_bits_of_the_packed_layout():
    """Eight bodies fill a block of SIMD lanes; the first of them alone runs packed. The physics
    is the same bits in both layouts and the actor, reward and normalisation are the same code.
    A fresh process: the lanes run only on the thread that initialised Taichi."""
    res = subprocess.run([sys.executable, "-c", LANES_CHILD], capture_output=True, text=True, check=True)
    out = json.loads(res.stdout.strip().splitlines()[-1])
    assert out["layouts"] == ["simd", "packed"]
    assert all(out["same"].values()), out["same"]
