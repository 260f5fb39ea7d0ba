"""Batched open-loop rollouts: many (body, action matrix) pairs of one task in one simulator.

This is the surrogate's workhorse (action inheritance replays a* matrices on new bodies):
one kernel launch per env step for the whole batch, episodes ending per instance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body import actuator_count, as_body

SHORT_MODES = ("stop", "hold")


@dataclass
class RolloutResult:
    returns: np.ndarray  # (B,) undiscounted episode returns
    steps: np.ndarray  # (B,) env steps taken
    terminated: np.ndarray  # (B,) bool (goal, instability or failure)
    truncated: np.ndarray  # (B,) bool (time limit)
    unstable: np.ndarray  # (B,) bool (EvoGym's self-intersection abort)


def check_inputs(bodies: list, actions: list, on_short: str) -> list[np.ndarray]:
    """Validated bodies for a batched rollout; ValueError naming the first bad input."""
    if on_short not in SHORT_MODES:
        raise ValueError(f"on_short must be one of {SHORT_MODES}, got {on_short!r}")
    if len(bodies) != len(actions):
        raise ValueError(f"{len(bodies)} bodies but {len(actions)} action matrices")
    bodies = [as_body(b) for b in bodies]
    for i, (a, b) in enumerate(zip(actions, bodies)):
        n = actuator_count(b)
        a = np.asarray(a)
        if a.ndim != 2 or a.shape[1] != n or len(a) == 0:
            raise ValueError(f"action matrix {i} has shape {a.shape}, its body needs (T >= 1, {n})")
    return bodies


def rollout(task: str, bodies: list, actions: list[np.ndarray], on_short: str = "stop",
            seeds: list[int | None] | None = None, arch: str = "cpu") -> RolloutResult:
    """Replay ``actions[i]`` (T_i x n_actuators_i) open loop on ``bodies[i]``.

    :param on_short: what happens when a matrix is shorter than the episode: ``stop`` ends the
        rollout after its last row (the paper's behaviour), ``hold`` keeps applying the last row.
    """
    from .runner import TaskBatch

    bodies = check_inputs(bodies, actions, on_short)
    tb = TaskBatch(task, bodies, arch=arch, seeds=seeds)
    B = tb.batch
    lengths = np.array([len(a) for a in actions])
    horizon = tb.spec.max_steps if on_short == "hold" else int(min(lengths.max(), tb.spec.max_steps))
    width = int(tb.n_actuators.max())
    padded = np.ones((B, int(lengths.max()), width))
    for i, a in enumerate(actions):
        padded[i, : len(a), : a.shape[1]] = a
    rows = np.arange(B)
    tb.reset()
    out = RolloutResult(np.zeros(B), np.zeros(B, dtype=np.int64), np.zeros(B, bool), np.zeros(B, bool),
                        np.zeros(B, bool))
    for t in range(horizon):
        if on_short == "stop":
            tb.active &= t < lengths
        if not tb.active.any():
            break
        r = tb.step(padded[rows, np.minimum(t, lengths - 1)], need_obs=False)
        out.returns += r.reward
        out.steps += r.stepped
        out.terminated |= r.terminated
        out.truncated |= r.truncated
        out.unstable |= r.unstable
    return out
