"""Batched reward and termination functions of the task families (evogym-spec.md §9).

Each returns (reward (B,), terminated (B,)) *without* the -3 instability penalty, which
the task runner adds for every task. Thresholds are written as EvoGym writes them
(multiples of the voxel size 0.1).
"""

from __future__ import annotations

import numpy as np

from .spec import StepContext

VOXEL = 0.1


def walk_to(goal_voxels: float, bonus: float = 1.0):
    """Walker-style: reward = robot com x progress; com x past the goal -> +bonus, done."""

    def reward(ctx: StepContext) -> tuple[np.ndarray, np.ndarray]:
        x0, x1 = ctx.com0["robot"][:, 0], ctx.com1["robot"][:, 0]
        r = x1 - x0
        goal = x1 > goal_voxels * VOXEL
        return r + np.where(goal, bonus, 0.0), goal

    return reward


def carry(thresh_height_voxels: float, goal_voxels: float = 99):
    """CarrySmallRect: half package and half robot progress, drop penalty below a height."""

    def reward(ctx: StepContext) -> tuple[np.ndarray, np.ndarray]:
        b0, b1 = ctx.com0["package"], ctx.com1["package"]
        r0, r1 = ctx.com0["robot"], ctx.com1["robot"]
        r = (b1[:, 0] - b0[:, 0]) * 0.5 + (r1[:, 0] - r0[:, 0]) * 0.5
        low = b1[:, 1] < thresh_height_voxels * VOXEL
        r = r + np.where(low, 10 * (b1[:, 1] - b0[:, 1]), 0.0)
        goal = r1[:, 0] > goal_voxels * VOXEL
        return r + np.where(goal, 1.0, 0.0), goal

    return reward
