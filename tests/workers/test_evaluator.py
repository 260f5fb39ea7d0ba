"""RayEvaluator: real (tiny) PPO trainings as Ray tasks; application errors become failed results."""

import dataclasses

import numpy as np
import pytest

from aiea_service.evolution.evaluator import RealRequest, RealResult

pytestmark = pytest.mark.slow  # Ray session, real PPO trainings


@pytest.fixture(scope="module")
def evaluated(ray_session, tiny_settings):
    from aiea_service.body import random_body
    from workers.evaluator import RayEvaluator

    rng = np.random.default_rng(3)
    bad = dataclasses.replace(tiny_settings, n_steps=15)  # 15 steps do not split into 4 minibatches: raises
    requests = [RealRequest(7, "Walker-v0", random_body(rng), 11, tiny_settings),
                RealRequest(8, "Walker-v0", random_body(rng), 12, bad)]
    seen = []
    ev = RayEvaluator(pool_size=1)
    try:
        results = ev.evaluate(requests, progress=seen.append)
    finally:
        ev.close()
    assert ray_session.is_initialized()  # it joined the session's Ray and did not shut it down
    return requests, results, seen, ev.stats


def test_tiny_real_training(evaluated):
    requests, results, seen, _ = evaluated
    assert [r.eval_id for r in results] == [7, 8]  # request order
    ok = results[0]
    assert isinstance(ok, RealResult) and ok.status == "ok", ok.error
    assert np.isfinite(ok.fitness)
    assert ok.actions.dtype == np.float32 and ok.actions.ndim == 2 and ok.actions.shape[1] > 0
    assert ok.policy[:2] == b"PK" and ok.env_steps > 16  # policy zip bytes via the object store
    assert len(ok.node_id) == 56 and ok.task_id and ok.worker  # Ray's hex node id, task id, host:pid
    assert sorted(r.eval_id for r in seen) == [7, 8]  # progress once per training, as each finished


def test_failed_training_carries_its_message(evaluated):
    _, results, _, stats = evaluated
    bad = results[1]
    assert bad.status == "failed" and bad.fitness is None and bad.actions is None and bad.policy is None
    assert "ValueError" in bad.error and "divisible by n_minibatches" in bad.error
    assert bad.node_id and bad.task_id and bad.task_id != results[0].task_id
    assert stats["trainings"] == 2 and stats["failed"] == 1 and stats["system_failures"] == 0


def test_same_training_as_local(evaluated, tiny_settings):
    """A training is a pure function of its request: the Ray task and this process agree exactly."""
    from aiea_service.evolution.evaluator import LocalEvaluator

    requests, results, _, _ = evaluated
    local = LocalEvaluator().evaluate(requests[:1])[0]
    assert local.fitness == results[0].fitness
    assert np.array_equal(local.actions, results[0].actions)


def test_pool_never_takes_the_last_ppo_slot(ray_session):
    from workers.evaluator import RayEvaluator

    ev = RayEvaluator(pool_size=2).connect()  # the session's 2 CPUs: 0.5 for the pool leaves one PPO slot
    assert ev._pool_cpus_that_fit() == 0.25
    ev = RayEvaluator(pool_size=8).connect()  # 8 x 0.25 would leave none: the actors reserve nothing
    assert ev._pool_cpus_that_fit() == 0.0
    ev.close()
    assert ray_session.is_initialized()


def test_cancel_stops_trainings_in_flight(ray_session, tiny_settings):
    """Setting ``cancel`` makes evaluate raise RunCancelled and force-cancels the Ray tasks still running."""
    import threading

    from aiea_service.body import random_body
    from aiea_service.evolution.evaluator import RunCancelled
    from workers.evaluator import RayEvaluator

    rng = np.random.default_rng(9)
    long = dataclasses.replace(tiny_settings, updates=2000, n_steps=64, eval_every=2000)  # minutes each
    requests = [RealRequest(900 + i, "Walker-v0", random_body(rng), i, long) for i in range(2)]
    ev = RayEvaluator(pool_size=1)
    seen = []
    threading.Timer(3.0, ev.cancel.set).start()
    with pytest.raises(RunCancelled, match="in flight"):
        ev.evaluate(requests, progress=seen.append)
    ev.close()
    assert seen == []  # nothing finished: both were stopped, not waited for

    import time

    total = ray_session.cluster_resources().get("CPU", 0)
    deadline = time.monotonic() + 60  # force-cancelled tasks give their CPUs back; finished ones would take minutes
    while time.monotonic() < deadline and ray_session.available_resources().get("CPU", 0) < total:
        time.sleep(0.5)
    assert ray_session.available_resources().get("CPU", 0) == total
