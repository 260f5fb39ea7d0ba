"""F(s, A): open-loop replays through an injectable batched rollout function.

The surrogate never builds a simulator itself: it hands whole batches to ``rollout_fn`` (by default
``aiea_service.tasks.rollout.rollout``; a test fake, or later a Ray actor pool, fits the same
signature), so a generation costs a couple of batched calls instead of one env per replay.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

#: ``rollout_fn(task, bodies, actions, on_short=..., seeds=...)`` returning an object with
#: ``returns`` (B,) and optionally ``steps`` (B,), like ``aiea_service.tasks.rollout.RolloutResult``.
RolloutFn = Callable[..., object]


@dataclass(frozen=True)
class ReplayBatch:
    """Returns of one batched replay call, with its cost (for the per-phase accounting)."""

    returns: np.ndarray
    env_steps: int
    wall_s: float
    cpu_s: float


def default_rollout() -> RolloutFn:
    from ..tasks.rollout import rollout  # imports Taichi only when a real simulation runs

    return rollout


def replay_batch(rollout_fn: RolloutFn | None, task: str, bodies: Sequence[np.ndarray],
                 actions: Sequence[np.ndarray], on_short: str = "stop", seed: int | None = 0,
                 seeds: Sequence[int | None] | None = None) -> ReplayBatch:
    """One ``rollout_fn`` call over all pairs; ``seed`` (if not None) seeds every instance's reset draws
    the same way, so a replay's return does not depend on its slot in the batch. ``seeds`` gives each
    replay its own reset seed instead (an entry None falls back to ``seed``)."""
    fn = default_rollout() if rollout_fn is None else rollout_fn
    if seeds is not None:
        if len(seeds) != len(bodies):
            raise ValueError(f"{len(bodies)} replays but {len(seeds)} seeds")
        seeds = [int(s) if s is not None else (None if seed is None else int(seed)) for s in seeds]
    else:
        seeds = None if seed is None else [int(seed)] * len(bodies)
    w0, c0 = time.perf_counter(), time.process_time()
    res = fn(task, list(bodies), list(actions), on_short=on_short, seeds=seeds)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    returns = np.asarray(res.returns, dtype=np.float64)
    if returns.shape != (len(bodies),):
        raise ValueError(f"rollout returned {returns.shape} returns for {len(bodies)} replays")
    steps = getattr(res, "steps", None)
    env_steps = int(np.sum(steps)) if steps is not None else 0
    return ReplayBatch(returns, env_steps, wall, cpu)
