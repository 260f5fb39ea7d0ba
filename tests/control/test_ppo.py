"""PPO real evaluation: plumbing and the a* contract (never learning progress)."""

import numpy as np
import pytest

from aiea_service.control.ppo import PPOSettings, load_policy, train_body
from aiea_service.tasks.rollout import rollout

BODY = np.array([[3, 3, 3], [3, 0, 3], [4, 0, 4]])


@pytest.fixture(scope="module")
def trained():
    return train_body("Walker-v0", BODY, PPOSettings(updates=3, eval_every=2, n_steps=32), seed=3)


@pytest.mark.slow  # real PPO
def test_schedule_and_bookkeeping(trained):
    assert trained.updates == 3
    assert [u for u, _ in trained.evaluations] == [2, 3]  # every eval_every updates and at the last
    assert trained.env_steps == 3 * 32
    assert trained.fitness == max(r for _, r in trained.evaluations)
    assert trained.actions.dtype == np.float32 and trained.actions.shape == (500, 7)
    assert trained.actions.min() >= 0.6 and trained.actions.max() <= 1.6
    for key in ("train_wall_s", "train_cpu_s", "eval_wall_s", "wall_s", "cpu_s"):
        assert trained.timings[key] >= 0


@pytest.mark.slow  # real PPO
def test_replaying_a_star_reproduces_the_fitness_exactly(trained):
    res = rollout("Walker-v0", [BODY], [trained.actions.astype(np.float64)])
    assert res.returns[0] == trained.fitness


@pytest.mark.slow  # real PPO
def test_stored_policy_reproduces_a_star(trained):
    from aiea_service.control.ppo import evaluate

    model, stats = load_policy(trained.policy)
    assert stats is not None and stats["mean"].shape == (2 + 2 * 16,)
    ret, acts, _ = evaluate(model, "Walker-v0", BODY, stats, 10.0)
    assert ret == trained.fitness and np.array_equal(acts, trained.actions)


@pytest.mark.slow  # real PPO
def test_same_seed_same_training():
    s = PPOSettings(updates=1, eval_every=1, n_steps=16, n_minibatches=2)
    a = train_body("Walker-v0", BODY, s, seed=5)
    b = train_body("Walker-v0", BODY, s, seed=5)
    assert a.fitness == b.fitness and np.array_equal(a.actions, b.actions)


def test_bad_settings_are_refused():
    with pytest.raises(ValueError, match="divisible"):
        train_body("Walker-v0", BODY, PPOSettings(n_steps=30, n_minibatches=4))
