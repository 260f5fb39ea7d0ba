"""Batched reward and termination functions of the 32 tasks (docs/evogym-physics.md §9).

Each returns (reward (B,), terminated (B,)) *without* the -3 instability penalty, which the
task runner adds for every task. Thresholds are written as EvoGym writes them (multiples of
the voxel size 0.1, or literals where EvoGym uses literals) so that comparisons at the
boundary behave identically.
"""

from __future__ import annotations

import math

import numpy as np

from ..body import VOXEL_SIZE
from .geometry import hull_areas
from .spec import StepContext


def _x(ctx, name="robot"):
    return ctx.com0[name][:, 0], ctx.com1[name][:, 0]


def _y(ctx, name="robot"):
    return ctx.com0[name][:, 1], ctx.com1[name][:, 1]


def _bonus(r, cond, bonus):
    return r + np.where(cond, bonus, 0.0)


def walk_to(goal_voxels: float, bonus: float = 1.0):
    """Walker-style: robot com x progress; past the goal -> +bonus, done."""

    def reward(ctx: StepContext):
        x0, x1 = _x(ctx)
        goal = x1 > goal_voxels * VOXEL_SIZE
        return _bonus(x1 - x0, goal, bonus), goal

    reward.fused = ("walk_to", goal_voxels * VOXEL_SIZE, bonus)  # the in-kernel rollout's form (sim.policy_rollout)
    return reward


def traverse(goal_voxels: float | None = None, flip_band: tuple[float, float] | None = None,
             fall_y: float | None = None):
    """StairsBase family: x progress; optional goal (+2, done), flip band (-3, done), fall (-3, done)."""

    def reward(ctx: StepContext):
        x0, x1 = _x(ctx)
        r = x1 - x0
        done = np.zeros_like(r, dtype=bool)
        if goal_voxels is not None:
            goal = x1 > goal_voxels * VOXEL_SIZE
            r, done = _bonus(r, goal, 2.0), done | goal
        if fall_y is not None:
            fall = ctx.com1["robot"][:, 1] < fall_y
            r, done = _bonus(r, fall, -3.0), done | fall
        if flip_band is not None:
            lo, hi = flip_band
            flipped = (ctx.ort1 > lo) & (ctx.ort1 < hi)
            r, done = _bonus(r, flipped, -3.0), done | flipped
        return r, done

    return reward


def jump(ctx: StepContext):
    x0, x1 = _x(ctx)
    y0, y1 = _y(ctx)
    return (y1 - y0) * 10 - np.abs(x1 - x0) * 5, np.zeros_like(x0, dtype=bool)


def flip(ctx: StepContext):
    """Unwrapped orientation increase; the flip counter lives in ctx.state (Flipping)."""
    n = ctx.state["num_flips"]
    o1, o2 = ctx.ort0, ctx.ort1
    before = n * 2 * math.pi + o1
    n = n - ((o1 < math.pi / 3) & (o2 > 5 * math.pi / 3)) + ((o1 > 5 * math.pi / 3) & (o2 < math.pi / 3))
    ctx.state["num_flips"] = n
    r = (n * 2 * math.pi + o2) - before
    x1 = ctx.com1["robot"][:, 0]
    return r, x1 < 1 * VOXEL_SIZE


def balance(target_x: float, target_y: float):
    def reward(ctx: StepContext):
        x0, x1 = _x(ctx)
        y0, y1 = _y(ctx)
        r = np.abs(target_x - x0) - np.abs(target_x - x1)
        r = r + (np.abs(target_y - y0) - np.abs(target_y - y1))
        return r, np.zeros_like(r, dtype=bool)

    return reward


def climb(goal_voxels: float | None, x_weight: float = 0.0):
    def reward(ctx: StepContext):
        y0, y1 = _y(ctx)
        r = y1 - y0
        if x_weight:
            x0, x1 = _x(ctx)
            r = r + (x1 - x0) * x_weight
        if goal_voxels is None:
            return r, np.zeros_like(r, dtype=bool)
        goal = y1 > goal_voxels * VOXEL_SIZE
        return _bonus(r, goal, 1.0), goal

    return reward


def carry(thresh_height_voxels: float, goal_voxels: float = 99):
    """CarrySmallRect: half package and half robot progress, drop penalty below a height."""

    def reward(ctx: StepContext):
        b0, b1 = ctx.com0["package"], ctx.com1["package"]
        x0, x1 = _x(ctx)
        r = (b1[:, 0] - b0[:, 0]) * 0.5 + (x1 - x0) * 0.5
        low = b1[:, 1] < thresh_height_voxels * VOXEL_SIZE
        r = r + np.where(low, 10 * (b1[:, 1] - b0[:, 1]), 0.0)
        goal = x1 > goal_voxels * VOXEL_SIZE
        return _bonus(r, goal, 1.0), goal

    return reward


def carry_to_table(ctx: StepContext):
    """CarrySmallRectToTable as coded: the package-distance term is overwritten (spec §9.1)."""
    b0, b1 = ctx.com0["package"], ctx.com1["package"]
    x0, x1 = _x(ctx)
    r = np.abs(40 * VOXEL_SIZE - x0) - np.abs(40 * VOXEL_SIZE - x1)
    thresh = np.where(b1[:, 0] > 20 * VOXEL_SIZE, 4.0 * VOXEL_SIZE, 6.0 * VOXEL_SIZE)
    r = r + np.where(b1[:, 1] < thresh, 10 * (b1[:, 1] - b0[:, 1]), 0.0)
    return r, np.zeros_like(r, dtype=bool)


def push(goal_x: float):
    """PackageBase.get_reward with thresh_height 0, goal robot x > goal_x -> +1, done."""

    def reward(ctx: StepContext):
        b0, b1 = ctx.com0["package"], ctx.com1["package"]
        x0, x1 = _x(ctx)
        r = (b1[:, 0] - b0[:, 0]) * 0.75 + (x1 - x0) * 0.5
        r = r + (np.abs(x0 - b0[:, 0]) - np.abs(x1 - b1[:, 0]))
        r = r + np.where(b1[:, 1] < 0.0 * VOXEL_SIZE, 10 * (b1[:, 1] - b0[:, 1]), 0.0)
        goal = x1 > goal_x
        return _bonus(r, goal, 1.0), goal

    return reward


def throw(ctx: StepContext):
    b0, b1 = ctx.com0["package"], ctx.com1["package"]
    x0, x1 = _x(ctx)
    penalty = (x0 - x1) * 0.25
    penalty = np.where(x1 < 0, -penalty, penalty)
    return b1[:, 0] - b0[:, 0] + penalty, np.zeros_like(x0, dtype=bool)


def catch(ctx: StepContext):
    b0, b1 = ctx.com0["package"], ctx.com1["package"]
    x0, x1 = _x(ctx)
    r = np.abs(x0 - b0[:, 0]) - np.abs(x1 - b1[:, 0])
    r = r + np.where(b1[:, 1] < 5.0 * VOXEL_SIZE, 10 * (b1[:, 1] - b0[:, 1]), 0.0)
    return r, np.zeros_like(r, dtype=bool)


def lift(ctx: StepContext):
    b0, b1 = ctx.com0["package"], ctx.com1["package"]
    y0, y1 = _y(ctx)
    r = (b1[:, 1] - b0[:, 1]) * 10
    goal = 5.5 * VOXEL_SIZE
    r = r + (np.abs(goal - b0[:, 0]) - np.abs(goal - b1[:, 0])) * 10
    r = r + np.where(y1 < 3 * VOXEL_SIZE, 20 * (y1 - y0), 0.0)
    return r, np.zeros_like(r, dtype=bool)


def topple(ctx: StepContext):
    b0, b1 = ctx.com0["beam"], ctx.com1["beam"]
    x0, x1 = _x(ctx)
    r = np.abs(b0[:, 0] - x0) - np.abs(b1[:, 0] - x1)
    r = r + np.abs(b1[:, 0] - b0[:, 0]) * 1.0
    r = r + np.abs(b1[:, 1] - b0[:, 1]) * 3.0
    r = r + (b0[:, 1] - b1[:, 1]) * 10
    done = b1[:, 0] < 2 * VOXEL_SIZE
    return _bonus(r, done, 1.0), done


def slide(ctx: StepContext):
    b0, b1 = ctx.com0["beam"], ctx.com1["beam"]
    x0, x1 = _x(ctx)
    r = np.abs(b0[:, 0] - x0) - np.abs(b1[:, 0] - x1)
    r = r + (b1[:, 0] - b0[:, 0]) * 1.0
    done = b1[:, 0] < 2 * VOXEL_SIZE
    return _bonus(r, done, 1.0), done


def shape_area(sign: float):
    """10 x change of the convex-hull area of the robot's points (sign +1 grow, -1 shrink)."""

    def reward(ctx: StepContext):
        a0 = hull_areas(ctx.points0, ctx.n_points)
        a1 = hull_areas(ctx.points1, ctx.n_points)
        r = (a1 - a0) * 10 * sign
        return r, np.zeros_like(r, dtype=bool)

    return reward


def shape_span(axis: int):
    """Change of the robot's extent along x (0) or y (1)."""

    def reward(ctx: StepContext):
        valid = np.arange(ctx.points0.shape[1])[None, :] < ctx.n_points[:, None]

        def span(p):
            v = p[..., axis]
            return np.where(valid, v, -np.inf).max(axis=1) - np.where(valid, v, np.inf).min(axis=1)

        r = span(ctx.points1) - span(ctx.points0)
        return r, np.zeros_like(r, dtype=bool)

    return reward
