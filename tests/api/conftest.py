"""Coordinator fixtures: an archive, a RunManager whose evaluator is instant, a TestClient of the app.

The fake evaluator keeps the Evaluator protocol (aiea_service.evolution.evaluator): valid a*
matrices (T x actuators, float32, in [0.6, 1.6]), a policy zip, deterministic fitness from the
request, honours ``cancel``; its rollouts score an action matrix by its mean. So the archive rows
are real archive rows, only no simulator or PPO ran.
"""

from __future__ import annotations

import io
import threading
import time
import zipfile

import numpy as np
import pytest

from aiea_service.body import actuator_count
from aiea_service.evolution.evaluator import RealResult, RunCancelled
from aiea_service.tasks.rollout import RolloutResult

TOKEN = "test-token-0123456789"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
TINY = {"task": "Walker-v0", "algorithm": "aiea", "pop_size": 2, "max_evals": 6, "ppo_updates": 1}


def policy_zip() -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("policy.txt", "fake policy")
    return buf.getvalue()


class InstantEvaluator:
    """Instant (or ``delay`` seconds per training) stand-in for RayEvaluator."""

    def __init__(self, delay: float = 0.0, steps: int = 8, fail_eval_ids: tuple[int, ...] = ()):
        self.cancel = threading.Event()
        self.delay = delay
        self.steps = steps
        self.fail_eval_ids = set(fail_eval_ids)

    def evaluate(self, requests, progress=None):
        out = []
        for req in requests:
            if self.cancel.wait(self.delay) if self.delay else self.cancel.is_set():
                raise RunCancelled("cancelled")
            if req.eval_id in self.fail_eval_ids:
                res = RealResult(req.eval_id, "failed", error="RuntimeError: fake failure", worker="fake")
            else:
                rng = np.random.default_rng(req.seed)
                actions = rng.uniform(0.6, 1.6, size=(self.steps, actuator_count(req.body))).astype(np.float32)
                fitness = float(np.asarray(req.body).astype(float).mean() + rng.uniform())
                res = RealResult(req.eval_id, "ok", fitness, actions, policy_zip(), env_steps=16,
                                 timings={"wall_s": 0.001}, worker="fake")
            out.append(res)
            if progress is not None:
                progress(res)
        return out

    def rollout(self, task, bodies, actions, on_short="stop", seeds=None):
        if self.cancel.is_set():
            raise RunCancelled("cancelled")
        n = len(bodies)
        returns = np.array([float(np.mean(a)) for a in actions])
        steps = np.array([len(a) for a in actions], dtype=np.int64)
        return RolloutResult(returns, steps, np.zeros(n, bool), np.zeros(n, bool), np.zeros(n, bool))

    def close(self):
        pass


class Factory:
    """evaluator_factory for RunManager; ``delay`` can be changed between runs."""

    def __init__(self, delay: float = 0.0, **kwargs):
        self.delay = delay
        self.kwargs = kwargs

    def __call__(self, manager):
        return InstantEvaluator(self.delay, **self.kwargs)


@pytest.fixture(autouse=True)
def _testclient_host(monkeypatch):
    """TestClient sends ``Host: testserver``: allow that name like a deployment's --allowed-host."""
    monkeypatch.setenv("AIEA_ALLOWED_HOSTS", "testserver")


@pytest.fixture
def archive(tmp_path):
    root = tmp_path / "archive"
    root.mkdir()
    return root


@pytest.fixture
def factory():
    return Factory()


@pytest.fixture
def manager(archive, factory):
    from workers.manager import RunManager

    m = RunManager(archive, evaluator_factory=factory, max_concurrent=2)
    yield m
    m.close(cancel=True, timeout=30)


@pytest.fixture
def client(archive, manager):
    from fastapi.testclient import TestClient

    from api import Settings, create_app

    with TestClient(create_app(Settings(archive=archive, token=TOKEN, poll_s=0.05), manager=manager)) as c:
        yield c


def wait_for(predicate, timeout: float = 30.0, interval: float = 0.02):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = predicate()
        if value:
            return value
        time.sleep(interval)
    raise AssertionError("condition not reached in time")


def launch(client, **overrides) -> str:
    r = client.post("/api/runs", json={**TINY, **overrides}, headers=AUTH)
    assert r.status_code == 201, r.text
    return r.json()["run_id"]
