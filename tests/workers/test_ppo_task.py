"""The PPO task bodies as plain functions, PPO stood in for (tests/fakes.py): a training's result or its
application error, and a group whose worker has no simulator. Run as Ray tasks with real PPO:
tests/workers/test_evaluator.py, test_groups.py, test_retries.py (slow tier)."""

from types import SimpleNamespace

import numpy as np

from aiea_service.body import random_body
from aiea_service.control.ppo import PPOSettings
from aiea_service.evolution.evaluator import RealRequest
from tests.fakes import fake_training
from workers import ppo_task

SETTINGS = PPOSettings(updates=1, n_steps=16, eval_every=1, engine="sb3")


def request(i: int) -> RealRequest:
    return RealRequest(i, "Walker-v0", random_body(np.random.default_rng(i)), 7 + i, SETTINGS)


def test_a_training_returns_the_learners_result(monkeypatch):
    import aiea_service.control.ppo as ppo

    calls = []

    def train_body(task, body, settings, seed):
        calls.append((task, seed))
        r = fake_training(RealRequest(0, task, body, seed, settings))
        return SimpleNamespace(fitness=r.fitness, actions=r.actions, policy=b"zip", env_steps=16, eval_env_steps=5,
                               timings={"wall_s": 0.5})  # what the task reads of a TrainingResult

    monkeypatch.setattr(ppo, "train_body", train_body)
    res = ppo_task.run_training(request(3))
    assert calls == [("Walker-v0", 10)]
    assert res.eval_id == 3 and res.status == "ok" and res.policy == b"zip" and res.env_steps == 21
    assert res.fitness == fake_training(request(3)).fitness and res.timings == {"wall_s": 0.5}
    assert ":" in res.worker  # host:pid of the worker that trained it


def test_an_application_error_is_a_failed_result_with_its_message(monkeypatch):
    import aiea_service.control.ppo as ppo

    def train_body(*a, **k):
        raise ValueError("no actuators")

    monkeypatch.setattr(ppo, "train_body", train_body)
    res = ppo_task.run_training(request(1))
    assert res.status == "failed" and res.fitness is None and res.error.startswith("ValueError: no actuators")
    assert res.timings["wall_s"] >= 0


def test_a_group_without_a_simulator_fails_every_body_with_the_reason(monkeypatch):
    from aiea_service.sim import kernels

    def init(arch, threads=None):
        raise RuntimeError(f"no {arch} here")

    monkeypatch.setattr(kernels, "init", init)
    out = ppo_task.run_group([request(0), request(1)], arch="cuda")
    assert [r.eval_id for r in out] == [0, 1] and {r.status for r in out} == {"failed"}
    assert all(r.error.startswith("RuntimeError: no cuda here") for r in out)


def test_a_group_is_its_requests_trained_in_order(monkeypatch):
    import aiea_service.evolution.evaluator as evaluator

    seen = {}

    def train_requests(requests, *, device="cpu", **ids):
        seen.update(device=device, **ids)
        return [fake_training(r) for r in requests]

    monkeypatch.setattr(evaluator, "train_requests", train_requests)
    out = ppo_task.run_group([request(2), request(0)])
    assert [r.eval_id for r in out] == [2, 0] and seen["device"] == "cpu" and ":" in seen["worker"]
    assert ppo_task._task_options("g", 2, 1, {"ppo": 1}, 10**9, 3) == dict(
        num_cpus=2, max_retries=3, retry_exceptions=False, name="g", num_gpus=1, max_calls=1, resources={"ppo": 1},
        memory=10**9)
