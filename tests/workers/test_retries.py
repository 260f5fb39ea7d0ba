"""System failures: a worker that dies mid-training is retried by Ray; past max_retries it is a failed result."""

import dataclasses
import os
import sys
from pathlib import Path

import numpy as np
import pytest

from aiea_service.control.ppo import PPOSettings
from aiea_service.evolution.evaluator import RealRequest

pytestmark = pytest.mark.slow  # Ray session, killed workers


@dataclasses.dataclass(frozen=True)
class CrashingSettings(PPOSettings):
    """PPO settings whose validation kills the worker process (os._exit: a system failure, not an
    exception) until ``marker`` exists; it creates the marker first, so only one attempt dies."""

    marker: str = ""
    always: bool = False

    def validate(self) -> None:
        if self.always or not os.path.exists(self.marker):
            Path(self.marker).touch()
            os._exit(1)
        super().validate()


@pytest.fixture(scope="module", autouse=True)
def by_value(ray_session):
    ray_session.cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers need not import tests/
    yield
    ray_session.cloudpickle.unregister_pickle_by_value(sys.modules[__name__])


def request(eval_id, settings):
    from aiea_service.body import random_body

    return RealRequest(eval_id, "Walker-v0", random_body(np.random.default_rng(eval_id)), eval_id, settings)


def test_dead_worker_is_retried(tmp_path):
    from workers.evaluator import RayEvaluator

    s = CrashingSettings(updates=1, n_steps=16, eval_every=1, marker=str(tmp_path / "crashed"))
    ev = RayEvaluator(max_retries=2)
    (res,) = ev.evaluate([request(21, s)])
    assert (tmp_path / "crashed").exists()  # the first attempt died ...
    assert res.status == "ok" and np.isfinite(res.fitness) and res.node_id and res.task_id  # ... the retry trained
    assert ev.stats["system_failures"] == 0


def test_past_max_retries_is_a_failed_result(tmp_path):
    from workers.evaluator import RayEvaluator

    s = CrashingSettings(updates=1, n_steps=16, eval_every=1, marker=str(tmp_path / "m"), always=True)
    ev = RayEvaluator(max_retries=0)
    seen = []
    (res,) = ev.evaluate([request(22, s)], progress=seen.append)
    assert res.status == "failed" and res.eval_id == 22 and "WorkerCrashedError" in res.error
    assert res.task_id and seen == [res] and ev.stats["system_failures"] == 1
