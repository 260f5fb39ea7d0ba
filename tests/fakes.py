"""Stand-ins for PPO and Ray in the fast tier (the real ones are tested in the slow tier:
tests/workers/test_evaluator.py, test_groups.py, test_retries.py, tests/control/).

``FakeEvaluator`` is the one deterministic PPO: a body's fitness is a fixed function of its bytes
(``body_fitness``, from their sha1), its a* a matrix drawn from the request's seed, so the same
request gives the same result and what is stored from it is a real archive row. Its rollouts are
the real simulator's unless a numpy stand-in is given. ``fake_training`` is its result as a worker
returns it. ``FakeRay`` is the few calls the driver side makes (``ray.wait``, ``ray.get``,
``ray.cancel``, the cluster's resources) and the group task's submission: a submitted group is
trained at once, in this thread, with ``fake_training``; a group can be made to fail as a lost
worker does, or to hang until cancelled.
"""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterable
from dataclasses import replace
from typing import Any

import numpy as np

from aiea_service.body import actuator_count
from aiea_service.evolution.evaluator import LocalEvaluator, RealRequest, RealResult


class Crash(Exception):
    """A killed run: what ``FakeEvaluator(crash_after=n)`` raises by default."""


def body_fitness(body: object) -> float:
    """A fitness that depends on the body alone: its bytes' sha1, first 32 bits, mod 1000, / 100."""
    h = int(hashlib.sha1(np.ascontiguousarray(body).tobytes()).hexdigest()[:8], 16)
    return (h % 1000) / 100.0


class FakeEvaluator:
    """PPO stood in for, protocol and all (``Evaluator``): ``body_fitness``, and an a* of ``steps`` rows
    uniform on the action range from the request's seed.

    :param fail: eval ids whose training comes back failed (``RuntimeError: boom``).
    :param crash_after: raise ``crash("killed")`` after that many trainings (a killed run, for resume tests).
    :param rollouts: a numpy stand-in for ``rollout`` (same arguments); None: the real simulator's.
    """

    def __init__(self, steps: int = 12, fail: Iterable[int] = (), crash_after: int | None = None,
                 crash: type[BaseException] = Crash, rollouts: Callable[..., Any] | None = None):
        self.steps, self.fail, self.crash_after, self.crash = steps, set(fail), crash_after, crash
        self.rollouts = rollouts if rollouts is not None else LocalEvaluator().rollout
        self.trained: list[int] = []

    def train(self, req: RealRequest) -> RealResult:
        """The result of one training (no bookkeeping)."""
        if req.eval_id in self.fail:
            return RealResult(req.eval_id, "failed", error="RuntimeError: boom")
        actions = np.random.default_rng(req.seed).uniform(0.6, 1.6, (self.steps, actuator_count(req.body)))
        return RealResult(req.eval_id, "ok", fitness=body_fitness(req.body), actions=actions.astype(np.float32))

    def evaluate(self, requests: list[RealRequest], progress=None) -> list[RealResult]:
        out = []
        for req in requests:
            if self.crash_after is not None and len(self.trained) >= self.crash_after:
                raise self.crash("killed")
            self.trained.append(req.eval_id)
            res = self.train(req)
            out.append(res)
            if progress:
                progress(res)
        return out

    def rollout(self, task, bodies, actions, on_short="stop", seeds=None):
        return self.rollouts(task, bodies, actions, on_short, seeds)


def fake_training(req: RealRequest, steps: int = 12) -> RealResult:
    """What a worker's training of ``req`` returns, without PPO: ``FakeEvaluator``'s result with what a
    worker adds (a policy, env steps, timings, its name)."""
    res = FakeEvaluator(steps, rollouts=_no_rollouts).train(req)
    return replace(res, policy=b"fake policy", env_steps=16, timings={"wall_s": 0.01, "group_wall_s": 0.01 * steps},
                   worker="fake")


def _no_rollouts(*args):
    raise AssertionError("fake_training makes no rollouts")


class FakeRef:
    """An ObjectRef of a group task: its value (or the error ``ray.get`` raises), ready or not."""

    def __init__(self, eval_ids: list[int], value, ready: bool = True):
        self.eval_ids, self.value, self.ready, self.cancelled = eval_ids, value, ready, False


class FakeRay:
    """The driver's view of a Ray cluster of ``cpus`` CPUs on one node.

    :param lose: eval ids whose group's ``ray.get`` raises ``error`` (a worker lost after its retries).
    :param hang: eval ids whose group never finishes (until cancelled).
    """

    def __init__(self, cpus: int = 4, lose: tuple[int, ...] = (), hang: tuple[int, ...] = (),
                 error: BaseException | None = None):
        self.cpus, self.lose, self.hang, self.error = cpus, set(lose), set(hang), error
        self.submitted: list[tuple[list[int], dict]] = []  # (eval ids of the group, the task's options)
        self.cancelled: list[list[int]] = []

    # the group task (workers.ppo_task.submit_group)
    def submit_group(self, requests: list[RealRequest], **options) -> FakeRef:
        ids = [r.eval_id for r in requests]
        self.submitted.append((ids, options))
        if self.lose & set(ids):
            return FakeRef(ids, self.error)
        return FakeRef(ids, [fake_training(r) for r in requests], ready=not self.hang & set(ids))

    # the ray module's calls
    def wait(self, refs, num_returns=1, timeout=None, fetch_local=True):
        done = [r for r in refs if r.ready and not r.cancelled]
        return done, [r for r in refs if r not in done]

    def get(self, ref: FakeRef):
        if isinstance(ref.value, BaseException):
            raise ref.value
        return ref.value

    def cancel(self, ref: FakeRef, force: bool = False) -> None:
        ref.cancelled = True
        self.cancelled.append(ref.eval_ids)

    def cluster_resources(self) -> dict:
        return {"CPU": float(self.cpus)}

    def nodes(self) -> list[dict]:
        return [{"Alive": True, "Resources": {"CPU": float(self.cpus)}}]

    def install(self, monkeypatch) -> FakeRay:
        """Put this fake in place of Ray's calls, the group task and the connection (a private instance
        that is never started), for one test."""
        import ray

        from workers import cluster, ppo_task

        for name in ("wait", "get", "cancel", "cluster_resources", "nodes"):
            monkeypatch.setattr(ray, name, getattr(self, name))
        monkeypatch.setattr(ppo_task, "submit_group", self.submit_group)
        monkeypatch.setattr(cluster, "connect", lambda **kw: cluster.RayConnection("local", started=False,
                                                                                   private=True))
        return self
