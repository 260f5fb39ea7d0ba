"""RayEvaluator's driver side with Ray stood in for (tests/fakes.py): groups, order, progress, a lost
worker's group, cancellation, the slots a cluster holds. The same evaluator on a real Ray session,
with real PPO, is tests/workers/test_evaluator.py and test_groups.py (slow tier)."""

import numpy as np
import pytest
from ray import exceptions as rex

from aiea_service.body import random_body
from aiea_service.control.ppo import PPOSettings
from aiea_service.evolution.evaluator import RealRequest, RunCancelled
from tests.fakes import FakeRay, fake_training
from workers.evaluator import RayEvaluator


def requests(n: int, engine: str = "batched") -> list[RealRequest]:
    rng = np.random.default_rng(3)
    settings = PPOSettings(updates=2, n_steps=16, eval_every=1, engine=engine)
    return [RealRequest(i, "Walker-v0", random_body(rng), 100 + i, settings) for i in range(n)]


def test_groups_come_back_in_request_order_with_progress_per_body(monkeypatch):
    ray = FakeRay(cpus=4).install(monkeypatch)
    reqs = requests(5)
    seen = []
    ev = RayEvaluator(pool_size=1, group_size=2, max_retries=5)
    out = ev.evaluate(reqs, progress=seen.append)
    assert [ids for ids, _ in ray.submitted] == [[0, 1], [2, 3], [4]]  # request order, group_size at most
    assert all(opts["max_retries"] == 5 and opts["num_cpus"] == 1 for _, opts in ray.submitted)
    assert [r.eval_id for r in out] == [0, 1, 2, 3, 4] and sorted(r.eval_id for r in seen) == [0, 1, 2, 3, 4]
    for req, res in zip(reqs, out):  # each result is its own request's training, unchanged
        want = fake_training(req)
        assert res.status == "ok" and res.fitness == want.fitness and np.array_equal(res.actions, want.actions)
    assert ev.stats["trainings"] == 5 and ev.stats["groups"] == 3 and ev.stats["failed"] == 0
    assert ev.evaluate([]) == []


def test_a_group_lost_after_its_retries_fails_each_of_its_bodies_only(monkeypatch):
    FakeRay(cpus=4, lose=(2,), error=rex.WorkerCrashedError()).install(monkeypatch)
    ev = RayEvaluator(pool_size=1, group_size=2, max_retries=3)
    out = ev.evaluate(requests(5))
    assert [r.status for r in out] == ["ok", "ok", "failed", "failed", "ok"]
    assert all("WorkerCrashedError (after 3 retries)" in r.error for r in out[2:4])
    assert ev.stats["system_failures"] == 1 and ev.stats["failed"] == 2


def test_losing_the_cluster_itself_fails_the_call_not_the_bodies(monkeypatch):
    ray = FakeRay(cpus=4, lose=(0,), hang=(3,), error=rex.LocalRayletDiedError()).install(monkeypatch)
    with pytest.raises(rex.LocalRayletDiedError):
        RayEvaluator(pool_size=1, group_size=2).evaluate(requests(4))
    assert ray.cancelled == [[2, 3]]  # what still ran was cancelled


def test_cancel_stops_the_groups_in_flight(monkeypatch):
    ray = FakeRay(cpus=4, hang=(2, 3)).install(monkeypatch)
    ev = RayEvaluator(pool_size=1, group_size=2)
    done = []

    def progress(res):
        done.append(res.eval_id)
        ev.cancel.set()

    with pytest.raises(RunCancelled, match="2 trainings in flight"):
        ev.evaluate(requests(4), progress=progress)
    assert sorted(done) == [0, 1] and ray.cancelled == [[2, 3]]


def test_slots_and_default_group_sizes_follow_the_cluster(monkeypatch):
    FakeRay(cpus=4).install(monkeypatch)
    ev = RayEvaluator(pool_size=2).connect()  # 4 CPUs less 2 x 0.25 for the pool: three 1-CPU slots
    assert ev.ppo_slots() == 3
    assert ev.group_size_for(requests(7)) == 3  # batched: ceil(7 / 3)
    assert ev.group_size_for(requests(7, engine="sb3")) == 1
    assert RayEvaluator(pool_size=2, num_cpus=0.5).connect().ppo_slots() == 7
    FakeRay(cpus=2).install(monkeypatch)
    tight = RayEvaluator(pool_size=8).connect()  # 8 x 0.25 would leave no slot: the actors reserve nothing
    assert tight._pool_cpus_that_fit() == 0.0 and tight.ppo_slots() == 2
