"""PPO trainings as Ray tasks: one body (:func:`submit`) or a group of bodies (:func:`submit_group`).

- A **group task** trains several requests of one task and one settings through
  :func:`aiea_service.control.engine.train_group` (``sb3``: one after the other; ``batched``: all
  at once) and returns their RealResults together, in request order. It is a pure function of its
  requests, so everything below holds for groups as for single trainings: a retry after a worker
  death gives the same results, written once by the driver.

- One CPU per training by default (``torch`` and Taichi pinned to that many threads inside the
  worker); other resources (``num_gpus``, custom ``resources``, ``memory``) through
  :func:`submit`. With a GPU the simulator runs on it (Taichi ``cuda``); the 64-64 PPO networks
  stay on the CPU, where they are faster.
- **System failures** (the worker process or its node dies) are retried by Ray up to
  ``max_retries`` times; a training is a pure function of its request (body, settings, seed),
  so a retry gives the same result and the driver writes it once.
- **Application errors** are not retried (``retry_exceptions=False``): the task catches them
  and returns a ``failed`` RealResult carrying the message, exactly like ``LocalEvaluator``.
- The result (fitness, a*, policy zip bytes) travels back through the object store; the worker
  writes nothing to disk. Every result records the Ray node and task id that produced it.
"""

from __future__ import annotations

import os
import socket
import time
import traceback

import ray

from aiea_service.evolution.evaluator import RealRequest, RealResult

DEFAULT_MAX_RETRIES = 3


def error_text(exc: BaseException) -> str:
    """``Type: message`` plus the last lines of the traceback (LocalEvaluator's format)."""
    tail = "".join(traceback.format_exc().splitlines(True)[-3:])
    return f"{type(exc).__name__}: {exc}\n{tail}"


def run_training(request: RealRequest, arch: str = "cpu", threads: int = 1) -> RealResult:
    """The body of the task (a plain function: callable without Ray for debugging)."""
    ctx = ray.get_runtime_context() if ray.is_initialized() else None
    node_id = ctx.get_node_id() if ctx else None
    task_id = ctx.get_task_id() if ctx else None
    worker = f"{socket.gethostname()}:{os.getpid()}"
    t0 = time.perf_counter()
    try:
        from aiea_service.control.ppo import train_body
        from aiea_service.sim import kernels

        kernels.init(arch, threads=threads)  # once per worker process; a no-op afterwards
        res = train_body(request.task, request.body, request.settings, seed=request.seed)
        return RealResult(request.eval_id, "ok", res.fitness, res.actions, res.policy,
                          res.env_steps + res.eval_env_steps, res.timings, worker=worker,
                          node_id=node_id, task_id=task_id)
    except Exception as exc:  # an application error: recorded, never retried, never scored 0
        return RealResult(request.eval_id, "failed", error=error_text(exc),
                          timings={"wall_s": time.perf_counter() - t0}, worker=worker,
                          node_id=node_id, task_id=task_id)


train_ppo = ray.remote(num_cpus=1, max_retries=DEFAULT_MAX_RETRIES, retry_exceptions=False)(run_training)


def run_group(requests: list[RealRequest], arch: str = "cpu", threads: int = 1) -> list[RealResult]:
    """The body of a group task (callable without Ray): one RealResult per request, in order.
    With a GPU (``arch="cuda"``) the batched learner's networks go on it too (sb3 keeps its CPU
    networks)."""
    from aiea_service.evolution.evaluator import train_requests

    ctx = ray.get_runtime_context() if ray.is_initialized() else None
    ids = dict(worker=f"{socket.gethostname()}:{os.getpid()}", node_id=ctx.get_node_id() if ctx else None,
               task_id=ctx.get_task_id() if ctx else None)
    t0 = time.perf_counter()
    try:
        from aiea_service.sim import kernels

        kernels.init(arch, threads=threads)  # once per worker process; a no-op afterwards
    except Exception as exc:  # no simulator here: every body of the group fails with the reason
        return [RealResult(r.eval_id, "failed", error=error_text(exc), timings={"wall_s": time.perf_counter() - t0},
                           **ids) for r in requests]
    return train_requests(requests, device="cuda" if arch == "cuda" else "cpu", **ids)


train_ppo_group = ray.remote(num_cpus=1, max_retries=DEFAULT_MAX_RETRIES, retry_exceptions=False)(run_group)


def _task_options(name: str, num_cpus: float, num_gpus: float, resources: dict | None, memory: int | None,
                  max_retries: int) -> dict:
    opts = dict(num_cpus=num_cpus, max_retries=max_retries, retry_exceptions=False, name=name)
    if num_gpus:
        opts["num_gpus"] = num_gpus
        opts["max_calls"] = 1  # a fresh process per GPU training: Taichi's arch is fixed per process
    if resources:
        opts["resources"] = dict(resources)
    if memory:
        opts["memory"] = int(memory)
    return opts


def submit(request: RealRequest, *, num_cpus: float = 1, num_gpus: float = 0, resources: dict | None = None,
           memory: int | None = None, max_retries: int = DEFAULT_MAX_RETRIES, arch: str | None = None):
    """Start one training; returns the ObjectRef of its RealResult."""
    opts = _task_options("train_ppo", num_cpus, num_gpus, resources, memory, max_retries)
    arch = arch or ("cuda" if num_gpus else "cpu")
    return train_ppo.options(**opts).remote(request, arch, max(1, int(num_cpus)))


def submit_group(requests: list[RealRequest], *, num_cpus: float = 1, num_gpus: float = 0,
                 resources: dict | None = None, memory: int | None = None,
                 max_retries: int = DEFAULT_MAX_RETRIES, arch: str | None = None):
    """Start one group task (the resources are the group's, not per body); returns the ObjectRef
    of its list of RealResults."""
    opts = _task_options("train_ppo_group", num_cpus, num_gpus, resources, memory, max_retries)
    arch = arch or ("cuda" if num_gpus else "cpu")
    return train_ppo_group.options(**opts).remote(list(requests), arch, max(1, int(num_cpus)))
