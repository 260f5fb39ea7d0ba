"""The Evaluator protocol: how an algorithm gets real (PPO) evaluations and batched rollouts.

Batch-oriented so that a Ray implementation (workers/) can run the trainings of one
generation in parallel and split rollouts across a pool of simulator actors; the local
implementation here runs everything in this process, one training after the other.
"""

from __future__ import annotations

import os
import socket
import threading
import time
import traceback
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


class RunCancelled(Exception):
    """Raised by an evaluator whose ``cancel`` event is set: in-flight work was stopped."""


@dataclass(frozen=True)
class RealRequest:
    eval_id: int
    task: str
    body: np.ndarray
    seed: int
    settings: object  # control.ppo.PPOSettings


@dataclass
class RealResult:
    eval_id: int
    status: str  # "ok" | "failed"
    fitness: float | None = None
    actions: np.ndarray | None = None  # a* (T, l) float32
    policy: bytes | None = None
    env_steps: int = 0
    timings: dict[str, float] = field(default_factory=dict)
    error: str | None = None
    worker: str = ""
    node_id: str | None = None
    task_id: str | None = None
    reset_seed: int | None = None  # seed of the a* episode's reset (None: the request's seed, train_body's rule)


class Evaluator(Protocol):
    """``cancel`` (optional attribute, a threading.Event): when set, ``evaluate`` stops what is
    still running and raises RunCancelled; results already reported through ``progress`` stand."""

    def evaluate(self, requests: list[RealRequest], progress=None) -> list[RealResult]:
        """Train every request's body; results in request order. A training that raises is a
        ``failed`` result carrying the error, never an exception of this call."""

    def rollout(self, task: str, bodies: list, actions: list[np.ndarray], on_short: str = "stop",
                seeds: list[int | None] | None = None):
        """Batched open-loop rollouts (``tasks.rollout.rollout`` semantics)."""


class LocalEvaluator:
    """Everything in this process: PPO trainings one by one, rollouts in one batch."""

    def __init__(self, arch: str = "cpu"):
        self.arch = arch
        self.worker = f"{socket.gethostname()}:{os.getpid()}"
        self.cancel = threading.Event()

    def evaluate(self, requests: list[RealRequest], progress=None) -> list[RealResult]:
        from ..control.ppo import train_body

        out = []
        for req in requests:
            if self.cancel.is_set():  # between trainings: one in progress runs to its end here
                raise RunCancelled("cancelled")
            t0 = time.perf_counter()
            try:
                res = train_body(req.task, req.body, req.settings, seed=req.seed)
                out.append(RealResult(req.eval_id, "ok", res.fitness, res.actions, res.policy,
                                      res.env_steps + res.eval_env_steps, res.timings, worker=self.worker,
                                      reset_seed=req.seed))  # train_body resets its evaluation episodes with it
            except Exception as exc:  # a failed training is recorded, never scored 0
                tail = "".join(traceback.format_exc().splitlines(True)[-3:])
                out.append(RealResult(req.eval_id, "failed", error=f"{type(exc).__name__}: {exc}\n{tail}",
                                      timings={"wall_s": time.perf_counter() - t0}, worker=self.worker))
            if progress is not None:
                progress(out[-1])
        return out

    def rollout(self, task: str, bodies: list, actions: list[np.ndarray], on_short: str = "stop",
                seeds: list[int | None] | None = None):
        from ..tasks.rollout import rollout

        return rollout(task, bodies, actions, on_short=on_short, seeds=seeds, arch=self.arch)


def eval_seed(run_seed: int, eval_id: int) -> int:
    """Each evaluation's own seed, derived from the run seed and its id (stable across resumes)."""
    return int(np.random.SeedSequence([run_seed, eval_id, 0x5EED]).generate_state(1)[0] & 0x7FFFFFFF)
