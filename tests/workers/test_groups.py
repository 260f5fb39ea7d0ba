"""RayEvaluator group tasks (real Ray, tiny PPO): several bodies per task, results once and in
request order, a dead worker retries its whole group, cancel stops a group in flight."""

import dataclasses
import sys
import threading
import time

import numpy as np
import pytest

from aiea_service.control.ppo import PPOSettings
from aiea_service.evolution.evaluator import LocalEvaluator, RealRequest, RunCancelled
from tests.workers.test_retries import CrashingSettings

pytestmark = pytest.mark.slow  # Ray session, real PPO groups

ENGINES = ["sb3", "batched"]


@pytest.fixture(scope="module", autouse=True)
def by_value(ray_session):
    import tests.workers.test_retries as retries

    ray_session.cloudpickle.register_pickle_by_value(retries)  # CrashingSettings travels to the workers
    ray_session.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield
    ray_session.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])
    ray_session.cloudpickle.unregister_pickle_by_value(retries)


def requests(settings, n=3, first=40):
    from aiea_service.body import random_body

    rng = np.random.default_rng(first)
    return [RealRequest(first + i, "Walker-v0", random_body(rng), first + i, settings) for i in range(n)]


@pytest.mark.parametrize("engine", ENGINES)
def test_groups_of_two_give_the_local_results_once(engine):
    from workers.evaluator import RayEvaluator

    settings = PPOSettings(updates=2, n_steps=16, eval_every=2, engine=engine)
    reqs = requests(settings)
    ev = RayEvaluator(pool_size=1, group_size=2)
    seen = []
    try:
        results = ev.evaluate(reqs, progress=seen.append)
    finally:
        ev.close()
    assert [r.eval_id for r in results] == [40, 41, 42] and all(r.status == "ok" for r in results)
    assert sorted(r.eval_id for r in seen) == [40, 41, 42]  # progress once per body
    assert ev.stats["groups"] == 2 and ev.stats["trainings"] == 3
    assert results[0].task_id == results[1].task_id != results[2].task_id  # one task per group
    assert all(len(r.node_id) == 56 and r.worker for r in results)
    local = LocalEvaluator().evaluate(reqs)  # a group task is a pure function of its requests
    assert [r.fitness for r in local] == [r.fitness for r in results]
    assert all(np.array_equal(a.actions, b.actions) for a, b in zip(local, results))
    if engine == "batched":  # the group's cost, split evenly
        assert results[0].timings["group_size"] == 2.0 and results[2].timings["group_size"] == 1.0
        assert results[0].timings["wall_s"] == results[1].timings["wall_s"]


def test_default_group_size_follows_the_ppo_slots(ray_session):
    from workers.evaluator import RayEvaluator

    batched = requests(PPOSettings(updates=2, engine="batched"), n=5)
    ev = RayEvaluator(pool_size=1).connect()  # the session's 2 CPUs less 0.25 for the pool: one PPO slot
    assert ev.ppo_slots() == 1 and ev.group_size_for(batched) == 5  # the whole generation in one task
    assert ev.group_size_for(requests(PPOSettings(updates=2, engine="sb3"), n=5)) == 1  # sb3: a task per body, as before
    half = RayEvaluator(pool_size=1, num_cpus=0.5).connect()  # three 0.5-CPU slots: groups of ceil(5/3)
    assert half.ppo_slots() == 3 and half.group_size_for(batched) == 2
    assert RayEvaluator(pool_size=1, group_size=4).connect().group_size_for(batched) == 4
    ev.close()
    assert ray_session.is_initialized()


def test_a_dead_worker_retries_its_whole_group(tmp_path):
    from workers.evaluator import RayEvaluator

    s = CrashingSettings(updates=1, n_steps=16, eval_every=1, marker=str(tmp_path / "crashed"))
    ev = RayEvaluator(max_retries=2, group_size=2, pool_size=1)
    seen = []
    results = ev.evaluate(requests(s, n=2, first=60), progress=seen.append)
    assert (tmp_path / "crashed").exists()  # the first attempt died mid-group ...
    assert [r.status for r in results] == ["ok", "ok"] and results[0].task_id == results[1].task_id
    assert sorted(r.eval_id for r in seen) == [60, 61]  # ... the retry trained both, reported once each
    assert ev.stats["system_failures"] == 0 and ev.stats["groups"] == 1

    always = dataclasses.replace(s, always=True)
    ev = RayEvaluator(max_retries=0, group_size=2, pool_size=1)
    results = ev.evaluate(requests(always, n=2, first=62))
    assert [r.status for r in results] == ["failed", "failed"] and all("WorkerCrashedError" in r.error
                                                                        for r in results)
    assert ev.stats["system_failures"] == 1  # one group task lost


def test_cancel_stops_a_group_in_flight(ray_session):
    from workers.evaluator import RayEvaluator

    long = PPOSettings(updates=2000, n_steps=64, eval_every=2000, engine="sb3")  # minutes
    ev = RayEvaluator(pool_size=1, group_size=2)
    seen = []
    threading.Timer(3.0, ev.cancel.set).start()
    with pytest.raises(RunCancelled, match="2 trainings in flight"):
        ev.evaluate(requests(long, n=2, first=80), progress=seen.append)
    ev.close()
    assert seen == []
    total = ray_session.cluster_resources().get("CPU", 0)
    deadline = time.monotonic() + 60  # the force-cancelled group gives its CPU back
    while time.monotonic() < deadline and ray_session.available_resources().get("CPU", 0) < total:
        time.sleep(0.5)
    assert ray_session.available_resources().get("CPU", 0) == total
