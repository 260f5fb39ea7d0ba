"""A body's batched training is bit-identical alone, in a group of 12, in another slot and
with other companions (what keeps resume exact), and its zip opens in SB3."""

import numpy as np
import pytest
import torch

from aiea_service.control.batched_ppo import train_bodies
from aiea_service.control.ppo import PPOSettings, evaluate, load_policy
from aiea_service.sim.voxels import random_body

SETTINGS = PPOSettings(updates=2, eval_every=1, n_steps=32, n_minibatches=2)


def _bodies(seed: int, n: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [random_body(rng) for _ in range(n)]


TARGET = _bodies(21, 1)[0]


def _params(result) -> tuple[dict, dict]:
    model, stats = load_policy(result.policy)
    return {k: v.clone() for k, v in model.policy.state_dict().items()}, stats


def _same(a, b) -> None:
    assert a.fitness == b.fitness
    assert np.array_equal(a.actions, b.actions)
    assert a.evaluations == b.evaluations
    pa, sa = _params(a)
    pb, sb = _params(b)
    assert pa.keys() == pb.keys()
    for k in pa:
        assert torch.equal(pa[k], pb[k]), k
    assert np.array_equal(sa["mean"], sb["mean"]) and np.array_equal(sa["var"], sb["var"])


@pytest.fixture(scope="module")
def alone():
    return train_bodies("Walker-v0", [TARGET], [7], SETTINGS)[0]


def test_group_of_twelve_slot_and_companions_do_not_change_a_body(alone):
    others = _bodies(22, 14)
    group = train_bodies("Walker-v0", [TARGET] + others[:11], [7] + list(range(100, 111)), SETTINGS)
    _same(alone, group[0])
    moved = train_bodies("Walker-v0", others[11:14] + [TARGET], [200, 201, 202, 7], SETTINGS)
    _same(alone, moved[3])
    # the companions trained too, each as its own body (different results from the target)
    assert len({r.fitness for r in group}) > 1


def test_policy_zip_opens_in_sb3_and_reproduces_the_fitness(alone):
    model, stats = load_policy(alone.policy)
    ret, acts, _ = evaluate(model, "Walker-v0", TARGET, stats, SETTINGS.clip_obs, seed=7)
    assert ret == alone.fitness and np.array_equal(acts, alone.actions)
