"""A pool of simulator actors serving batched open-loop rollouts.

Each :class:`SimulatorActor` is a Ray actor process holding a warm Taichi runtime (``ti.init``
and the kernels compiled or loaded from the offline cache once, in ``__init__``). A
:meth:`SimPool.rollout` call (``aiea_service.tasks.rollout.rollout`` semantics) is split into a
few large contiguous chunks, one per actor (never smaller than ``min_chunk`` instances: one
kernel launch steps a whole chunk, so big chunks are what makes a rollout cheap), and the
results are reassembled in input order. Each instance's trajectory does not depend on what else
is in its batch, so the pooled results equal a single local batch bit for bit.

Actors hold a fractional CPU (``num_cpus=0.25`` by default) so that a pool never takes a
whole PPO slot; see :mod:`workers.cluster` for the local instance's headroom.

Fault handling: a chunk whose actor died (``RayActorError``: killed, crashed, node lost) is
resubmitted to a freshly started replacement actor, up to ``max_chunk_retries`` times. An
application error (bad input) is raised to the caller like the local rollout's.
"""

from __future__ import annotations

import math
import os
import time

import numpy as np
import ray
from ray.exceptions import RayActorError

from aiea_service.tasks.rollout import RolloutResult

FIELDS = ("returns", "steps", "terminated", "truncated", "unstable")
WARM_BODY = np.array([[0, 0, 0, 0, 0], [0, 0, 0, 0, 0], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]],
                     dtype=np.int8)


class SimulatorActor:
    """One process, one Taichi runtime, many rollouts (used as a Ray actor)."""

    def __init__(self, arch: str = "cpu", threads: int = 1, warm_task: str | None = "Walker-v0"):
        from aiea_service.sim import kernels

        self.arch = kernels.init(arch, threads=threads)
        self.calls = 0
        if warm_task:  # compile (or load from the offline cache) before the first real batch
            from aiea_service.body import actuator_count
            from aiea_service.tasks.rollout import rollout

            rollout(warm_task, [WARM_BODY], [np.ones((1, actuator_count(WARM_BODY)))], arch=self.arch)

    def info(self) -> dict:
        ctx = ray.get_runtime_context()
        return {"node_id": ctx.get_node_id(), "actor_id": ctx.get_actor_id(), "pid": os.getpid(),
                "arch": self.arch, "calls": self.calls}

    def rollout(self, task, bodies, actions, on_short="stop", seeds=None) -> dict:
        from aiea_service.tasks.rollout import rollout

        self.calls += 1
        res = rollout(task, bodies, actions, on_short=on_short, seeds=seeds, arch=self.arch)
        return {k: getattr(res, k) for k in FIELDS}


def split(n: int, parts: int) -> list[tuple[int, int]]:
    """``parts`` contiguous, balanced [lo, hi) ranges covering ``range(n)``."""
    parts = max(1, min(parts, n))
    edges = np.linspace(0, n, parts + 1).round().astype(int)
    return [(int(a), int(b)) for a, b in zip(edges[:-1], edges[1:]) if b > a]


def validate(task: str, bodies: list, actions: list, on_short: str) -> list[np.ndarray]:
    """The local rollout's input checks, done once in the driver (so errors name global indices)."""
    from aiea_service.tasks import get_task
    from aiea_service.tasks.rollout import check_inputs

    get_task(task)
    return check_inputs(bodies, actions, on_short)


class PendingRollout:
    """A submitted, not yet gathered pool rollout."""

    def __init__(self, task, bodies, actions, on_short, seeds, ranges):
        self.task, self.bodies, self.actions, self.on_short, self.seeds = task, bodies, actions, on_short, seeds
        self.ranges = ranges
        self.refs: dict = {}  # ObjectRef -> (chunk index, actor slot)
        self.attempts = [0] * len(ranges)
        self.t0 = time.perf_counter()


class SimPool:
    """``size`` simulator actors; :meth:`rollout` has ``tasks.rollout.rollout``'s signature."""

    def __init__(self, size: int = 2, num_cpus: float = 0.25, arch: str = "cpu", threads: int = 1,
                 min_chunk: int = 8, max_chunk_retries: int = 3, scheduling_strategy=None,
                 warm_task: str | None = "Walker-v0"):
        if size < 1:
            raise ValueError("a simulator pool needs at least one actor")
        self.num_cpus, self.arch, self.threads, self.warm_task = num_cpus, arch, threads, warm_task
        self.min_chunk, self.max_chunk_retries = max(1, int(min_chunk)), int(max_chunk_retries)
        self.scheduling_strategy = scheduling_strategy
        self._cls = ray.remote(SimulatorActor)
        self.actors = [self._new_actor() for _ in range(size)]
        self.replaced = 0  # actors replaced after dying
        self.retried_chunks = 0
        self.calls = 0

    def _new_actor(self):
        opts = dict(num_cpus=self.num_cpus, max_restarts=0, max_task_retries=0)
        if self.arch in ("cuda", "gpu"):
            opts["num_gpus"] = 1
        if self.scheduling_strategy is not None:
            opts["scheduling_strategy"] = self.scheduling_strategy
        return self._cls.options(**opts).remote(self.arch, self.threads, self.warm_task)

    @property
    def size(self) -> int:
        return len(self.actors)

    def wait_ready(self, timeout: float | None = None) -> list[dict]:
        """Block until every actor has started (and warmed up); returns their info."""
        return ray.get([a.info.remote() for a in self.actors], timeout=timeout)

    # -- the rollout -------------------------------------------------------------------------
    def submit(self, task: str, bodies: list, actions: list, on_short: str = "stop",
               seeds: list[int | None] | None = None) -> PendingRollout:
        bodies = validate(task, bodies, actions, on_short)
        actions = [np.asarray(a, dtype=np.float64) for a in actions]
        if seeds is not None and len(seeds) != len(bodies):
            raise ValueError(f"{len(bodies)} bodies but {len(seeds)} seeds")
        n_chunks = min(self.size, math.ceil(len(bodies) / self.min_chunk))
        pending = PendingRollout(task, bodies, actions, on_short, seeds, split(len(bodies), n_chunks))
        for ci in range(len(pending.ranges)):
            self._send(pending, ci, ci % self.size)
        self.calls += 1
        return pending

    def _send(self, p: PendingRollout, ci: int, slot: int) -> None:
        lo, hi = p.ranges[ci]
        seeds = None if p.seeds is None else list(p.seeds[lo:hi])
        ref = self.actors[slot].rollout.remote(p.task, p.bodies[lo:hi], p.actions[lo:hi], p.on_short, seeds)
        p.refs[ref] = (ci, slot)

    def _replace(self, slot: int, dead) -> None:
        if self.actors[slot] is dead:  # not yet replaced by another chunk's failure
            ray.kill(dead, no_restart=True)
            self.actors[slot] = self._new_actor()
            self.replaced += 1

    def gather(self, p: PendingRollout) -> RolloutResult:
        chunks: list[dict | None] = [None] * len(p.ranges)
        while p.refs:
            ready, _ = ray.wait(list(p.refs), num_returns=1)
            for ref in ready:
                ci, slot = p.refs.pop(ref)
                actor = self.actors[slot]
                try:
                    chunks[ci] = ray.get(ref)
                except RayActorError as exc:  # the actor died with this chunk: replace it, retry the chunk
                    p.attempts[ci] += 1
                    if p.attempts[ci] > self.max_chunk_retries:
                        raise RuntimeError(f"rollout chunk {p.ranges[ci]} lost {p.attempts[ci]} actors; giving up"
                                           ) from exc
                    self._replace(slot, actor)
                    self.retried_chunks += 1
                    self._send(p, ci, slot)
        if not chunks:
            n = 0
            return RolloutResult(np.zeros(n), np.zeros(n, dtype=np.int64), np.zeros(n, bool), np.zeros(n, bool),
                                 np.zeros(n, bool))
        return RolloutResult(*(np.concatenate([np.asarray(c[k]) for c in chunks]) for k in FIELDS))

    def rollout(self, task: str, bodies: list, actions: list, on_short: str = "stop",
                seeds: list[int | None] | None = None) -> RolloutResult:
        return self.gather(self.submit(task, bodies, actions, on_short=on_short, seeds=seeds))

    def close(self) -> None:
        for a in self.actors:
            try:
                ray.kill(a, no_restart=True)
            except Exception:  # already gone
                pass
        self.actors = []
