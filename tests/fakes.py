"""Stand-ins for PPO and Ray in the fast tier (the real ones are tested in the slow tier:
tests/workers/test_evaluator.py, test_groups.py, test_retries.py, tests/control/).

``fake_training`` is a deterministic PPO result (fitness from the body's bytes and the seed, a
valid a* matrix), so what is stored from it is a real archive row. ``FakeRay`` is the few calls
the driver side makes (``ray.wait``, ``ray.get``, ``ray.cancel``, the cluster's resources) and
the group task's submission: a submitted group is trained at once, in this thread, with
``fake_training``; a group can be made to fail as a lost worker does, or to hang until cancelled.
"""

from __future__ import annotations

import hashlib

import numpy as np

from aiea_service.body import actuator_count
from aiea_service.evolution.evaluator import RealRequest, RealResult


def fake_training(req: RealRequest, steps: int = 12) -> RealResult:
    """What a training of ``req`` returns, without PPO: the same request gives the same result."""
    h = int(hashlib.sha1(np.ascontiguousarray(req.body).tobytes()).hexdigest()[:8], 16)
    rng = np.random.default_rng([h, req.seed])
    actions = rng.uniform(0.6, 1.6, (steps, actuator_count(req.body))).astype(np.float32)
    return RealResult(req.eval_id, "ok", (h % 1000) / 100.0 + rng.uniform(), actions, b"fake policy",
                      env_steps=16, timings={"wall_s": 0.01, "group_wall_s": 0.01 * steps}, worker="fake")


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
