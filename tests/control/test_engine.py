"""control.engine.train_group: the engine dispatch, per-body failures, cost split, cancellation."""

import numpy as np
import pytest

from aiea_service.body import random_body
from aiea_service.control import engine
from aiea_service.control.engine import TrainingFailure, split_cost, train_group
from aiea_service.control.ppo import PPOSettings, TrainingResult, train_body

TINY = PPOSettings(updates=2, n_steps=16, eval_every=2, engine="sb3")
NO_ACTUATOR = np.array([[1, 2], [2, 1]], dtype=np.int8)  # a valid-looking body PPO cannot train (no action)


def bodies(n, seed=4):
    rng = np.random.default_rng(seed)
    return [random_body(rng) for _ in range(n)]


@pytest.mark.slow  # real PPO
def test_sb3_group_is_train_body_per_body():
    bs = bodies(2)
    out = train_group("Walker-v0", bs, [5, 6], TINY)
    for b, s, res in zip(bs, [5, 6], out):
        alone = train_body("Walker-v0", b, TINY, seed=s)
        assert isinstance(res, TrainingResult) and res.fitness == alone.fitness
        assert np.array_equal(res.actions, alone.actions)
        assert "group_size" not in res.timings  # sb3: a body's own measured seconds


@pytest.mark.slow  # real PPO
def test_sb3_failure_is_that_bodys_alone():
    good = bodies(1)[0]
    out = train_group("Walker-v0", [NO_ACTUATOR, good], [1, 2], TINY)
    assert isinstance(out[0], TrainingFailure) and out[0].error.split(":")[0].endswith("Error")
    assert isinstance(out[1], TrainingResult) and np.isfinite(out[1].fitness)


@pytest.mark.slow  # real PPO
def test_an_exception_of_progress_is_the_callers_not_a_failure():
    class Stop(Exception):
        pass

    def progress(*_):
        raise Stop("cancelled")

    with pytest.raises(Stop):
        train_group("Walker-v0", bodies(2), [1, 2], TINY, progress=progress)


def test_unknown_engine_is_refused():
    with pytest.raises(ValueError, match="unknown PPO engine 'nope'"):
        train_group("Walker-v0", bodies(1), [1], PPOSettings(engine="nope"))


def test_cost_split_evenly_keeps_the_learners_train_eval_proportion():
    t = split_cost({"train_cpu_s": 3.0, "eval_cpu_s": 1.0, "train_wall_s": 1.0, "eval_wall_s": 1.0}, 8.0, 4.0, 4)
    assert t["wall_s"] == 2.0 and t["cpu_s"] == 1.0 and t["group_size"] == 4.0
    assert t["group_wall_s"] == 8.0 and t["group_cpu_s"] == 4.0
    assert t["train_cpu_s"] == 0.75 and t["eval_cpu_s"] == 0.25 and t["train_wall_s"] == t["eval_wall_s"] == 1.0


class FakeBatched:
    """Isolates train_group's batched failure rule (the real learner is tested below and in its own
    tests): results derived from (body, seed) alone; any group holding a bad body raises."""

    def __init__(self):
        self.calls = []

    def __call__(self, task, bodies, seeds, settings, device="cpu", progress=None):
        self.calls.append(len(bodies))
        if any(b.shape == NO_ACTUATOR.shape for b in bodies):
            raise ValueError("a body without actuators")
        return [TrainingResult(float(b.sum() + s), np.zeros((3, 1), np.float32), b"PK", 32, 2,
                               timings={"train_cpu_s": 1.0, "eval_cpu_s": 1.0}) for b, s in zip(bodies, seeds)]


def test_batched_group_failure_is_isolated_body_by_body(monkeypatch):
    from aiea_service.control import batched

    fake = FakeBatched()
    monkeypatch.setattr(batched, "train_bodies", fake)
    good = bodies(2)
    settings = PPOSettings(updates=2, n_steps=16, eval_every=2, engine="batched")
    out = train_group("Walker-v0", [good[0], NO_ACTUATOR, good[1]], [1, 2, 3], settings)
    assert fake.calls == [3, 1, 1, 1]  # the group raised: each body again alone
    assert isinstance(out[1], TrainingFailure) and "a body without actuators" in out[1].error
    assert [out[0].fitness, out[2].fitness] == [float(good[0].sum() + 1), float(good[1].sum() + 3)]
    ok = train_group("Walker-v0", good, [1, 3], settings)
    assert fake.calls[-1] == 2 and [r.fitness for r in ok] == [out[0].fitness, out[2].fitness]
    assert all(r.timings["group_size"] == 2.0 and r.timings["wall_s"] == r.timings["group_wall_s"] / 2 for r in ok)


@pytest.mark.slow  # real PPO
def test_batched_group_equals_each_body_alone():
    """Through the dispatch: a body's batched result does not depend on its companions."""
    settings = PPOSettings(updates=2, n_steps=16, eval_every=2, engine="batched")
    bs = bodies(3, seed=8)
    group = train_group("Walker-v0", bs, [7, 8, 9], settings)
    for b, s, res in zip(bs, [7, 8, 9], group):
        (alone,) = train_group("Walker-v0", [b], [s], settings)
        assert res.fitness == alone.fitness and np.array_equal(res.actions, alone.actions)
        assert res.timings["group_size"] == 3.0 and alone.timings["group_size"] == 1.0
    assert engine.PPO_ENGINES == ("batched", "sb3")
