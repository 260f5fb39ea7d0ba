"""The Evaluator protocol: how an algorithm gets real (PPO) evaluations and batched rollouts.

Batch-oriented so that a Ray implementation (workers/) can run the trainings of one
generation in parallel and split rollouts across a pool of simulator actors; the local
implementation here runs everything in this process, one group of trainings after the other.

Trainings go in groups (:func:`group_requests`: requests of one task and one PPO settings, in
request order) through :func:`aiea_service.control.engine.train_group`, which picks the engine
(``settings.engine``): ``sb3`` trains a group's bodies one by one, ``batched`` all at once.
"""

from __future__ import annotations

import os
import socket
import threading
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
    """Everything in this process: PPO trainings group by group, rollouts in one batch.

    :param group_size: bodies trained together (default :func:`default_group_size` with one
        slot: the whole batch under ``batched``, one body at a time under ``sb3``).
    """

    def __init__(self, arch: str = "cpu", group_size: int | None = None):
        if group_size is not None and group_size < 1:
            raise ValueError("group_size must be >= 1")
        self.arch = arch
        self.group_size = group_size
        self.worker = f"{socket.gethostname()}:{os.getpid()}"
        self.cancel = threading.Event()

    def evaluate(self, requests: list[RealRequest], progress=None) -> list[RealResult]:
        out = []
        for group in group_requests(requests, lambda reqs: self.group_size or default_group_size(reqs, slots=1)):
            if self.cancel.is_set():  # between groups, and at a group's evaluation checkpoints (below)
                raise RunCancelled("cancelled")
            for res in train_requests(group, worker=self.worker, progress=self._check_cancel):
                out.append(res)
                if progress is not None:
                    progress(res)
        order = {r.eval_id: i for i, r in enumerate(requests)}
        return sorted(out, key=lambda r: order[r.eval_id])

    def _check_cancel(self, *_) -> None:
        """The trainings' progress hook (every ``eval_every`` updates): a cancel stops the group
        there; its bodies are not reported and a resume trains them again, with the same results."""
        if self.cancel.is_set():
            raise RunCancelled("cancelled during a training group")

    def close(self) -> None:
        pass  # nothing held (the CLI closes whichever evaluator it made)

    def rollout(self, task: str, bodies: list, actions: list[np.ndarray], on_short: str = "stop",
                seeds: list[int | None] | None = None):
        from ..tasks.rollout import rollout

        return rollout(task, bodies, actions, on_short=on_short, seeds=seeds, arch=self.arch)


def group_requests(requests: list[RealRequest], size) -> list[list[RealRequest]]:
    """Requests split into training groups: same task and same PPO settings, in request order,
    at most ``size`` each (an int, or ``size(requests_of_one_kind) -> int``)."""
    kinds: dict[tuple, list[RealRequest]] = {}
    for r in requests:
        kinds.setdefault((r.task, r.settings), []).append(r)
    out = []
    for reqs in kinds.values():
        n = max(1, int(size(reqs) if callable(size) else size))
        out += [reqs[i:i + n] for i in range(0, len(reqs), n)]
    return out


def default_group_size(requests: list[RealRequest], slots: int = 1) -> int:
    """Bodies per training group when none is set: ``sb3`` one (groups gain it nothing; each
    training its own task runs in parallel); ``batched`` the requests spread evenly over ``slots``
    concurrent trainings (all of them on a machine with one PPO slot, fewer per group on a
    cluster with more: ceil(n / slots))."""
    if not requests or getattr(requests[0].settings, "engine", "sb3") != "batched":
        return 1
    return max(1, -(-len(requests) // max(1, int(slots))))


def train_requests(requests: list[RealRequest], *, device: str = "cpu", worker: str = "",
                   node_id: str | None = None, task_id: str | None = None, progress=None) -> list[RealResult]:
    """Train one group (one task, one settings) with its engine; a RealResult per request, in order.
    ``progress`` is the trainings' hook (``train_group``); what it raises propagates."""
    from ..control.engine import TrainingFailure, check_engine, error_text, train_group

    if not requests:
        return []
    ids = dict(worker=worker, node_id=node_id, task_id=task_id)
    first = requests[0]
    if any(r.task != first.task or r.settings != first.settings for r in requests):
        raise ValueError("a training group holds requests of one task and one settings")
    try:
        check_engine(getattr(first.settings, "engine", "sb3"))
    except ValueError as exc:  # an unknown engine: every body of the group fails with it
        return [RealResult(r.eval_id, "failed", error=error_text(exc), **ids) for r in requests]
    # A body's error is its TrainingFailure; what ``progress`` raises (a cancel) propagates.
    outcomes = train_group(first.task, [r.body for r in requests], [r.seed for r in requests], first.settings,
                           device=device, progress=progress)
    out = []
    for req, res in zip(requests, outcomes):
        if isinstance(res, TrainingFailure):  # a failed training is recorded, never scored 0
            out.append(RealResult(req.eval_id, "failed", error=res.error, timings=res.timings, **ids))
        else:
            out.append(RealResult(req.eval_id, "ok", res.fitness, res.actions, res.policy,
                                  res.env_steps + res.eval_env_steps, res.timings, **ids))
    return out


def eval_seed(run_seed: int, eval_id: int) -> int:
    """Each evaluation's own seed, derived from the run seed and its id (stable across resumes)."""
    return int(np.random.SeedSequence([run_seed, eval_id, 0x5EED]).generate_state(1)[0] & 0x7FFFFFFF)
