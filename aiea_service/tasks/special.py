"""Tasks with state or randomness: BidirectionalWalker-v0's goals, Flipper-v0's flip counter,
Catcher-v0's random drop and Traverser-v0's block soup (docs/evogym-physics.md §9.1).

Reset-time draws use one ``random.Random`` per instance. EvoGym draws from Python's global
``random`` module; seeding an instance with ``s`` gives exactly the draws EvoGym makes after
``random.seed(s)`` immediately before ``env.reset()``.
"""

from __future__ import annotations

import random
from functools import lru_cache

import numpy as np

from ..body import VOXEL_SIZE
from ..sim.world import World, load_world, make_object
from .spec import StepContext, TaskState


# --------------------------------------------------------------------- BidirectionalWalker-v0
def draw_goals(rng: random.Random, lower: int = 20, upper: int = 50, total: int = 100) -> list[int]:
    """BiWalk.set_random_goals: start at 35, draw randrange(20, 50) until the path is >= 100."""
    cur, dist, goals = 35, 0, []
    while dist < total:
        nxt = rng.randrange(lower, upper)
        dist += abs(cur - nxt)
        cur = nxt
        goals.append(nxt)
    return goals


def biwalk_state(batch: int) -> TaskState:
    return {"goals": [[35] for _ in range(batch)], "current": np.zeros(batch, dtype=np.int64),
            "goal_obs": np.zeros((batch, 3))}


def biwalk_reset(state: TaskState, index: np.ndarray, rngs: list[random.Random], com: np.ndarray) -> None:
    for i in index:
        state["goals"][i] = draw_goals(rngs[i])
        state["current"][i] = 0
    biwalk_obs(None, state, com)


def biwalk_obs(ctx: StepContext | None, state: TaskState, com: np.ndarray) -> None:
    """Goal observation uses the goal current *before* this step's reward update (as EvoGym)."""
    for i, goals in enumerate(state["goals"]):
        j = min(int(state["current"][i]), len(goals) - 1)
        gx = goals[j] * VOXEL_SIZE
        state["goal_obs"][i] = (state["current"][i], gx, gx - com[i, 0])


def biwalk_reward(ctx: StepContext):
    st = ctx.state
    x0, x1 = ctx.com0["robot"][:, 0], ctx.com1["robot"][:, 0]
    r = np.zeros(len(x0))
    done = np.zeros(len(x0), dtype=bool)
    for i, goals in enumerate(st["goals"]):
        j = int(st["current"][i])
        reached = True
        while reached and j != len(goals):
            g = goals[j] * VOXEL_SIZE
            r[i] = abs(g - x0[i]) - abs(g - x1[i])
            reached = abs(g - x1[i]) < 2 * VOXEL_SIZE
            if reached:
                j += 1
        st["current"][i] = j
        done[i] = j == len(goals)
    return r + np.where(done, 1.0, 0.0), done


# --------------------------------------------------------------------- Flipper-v0
def flip_state(batch: int) -> TaskState:
    return {"num_flips": np.zeros(batch, dtype=np.int64)}


def flip_reset(state: TaskState, index: np.ndarray, rngs: list[random.Random], com: np.ndarray) -> None:
    state["num_flips"][index] = 0


# --------------------------------------------------------------------- Catcher-v0
CATCH_OX = range(-6, 5)  # randint(-6, 4)
CATCH_OY = range(0, 6)  # randint(0, 5)


def catch_offsets(rng: random.Random) -> tuple[int, int]:
    ox = rng.randint(-6, 4)
    oy = rng.randint(0, 5)
    return ox, oy


@lru_cache(maxsize=128)
def catch_world(ox: int, oy: int) -> World:
    """Walker-v0's ground plus a soft package and two fixed pegs shifted by (ox, oy)."""
    world = load_world("Walker-v0.json")
    package = load_world("package.json").objects[0]
    peg = load_world("peg.json").objects[0]
    for name, obj, x, y in (("package", package, 21 + ox, 41 + oy), ("peg1", peg, 17 + ox, 39 + oy),
                            ("peg2", peg, 19 + ox, 25 + oy)):
        placed = make_object(name, obj.structure, x, y)
        world = World(world.width, world.height, world.objects).with_object(placed)
    return world


def catch_scene(rng: random.Random | None) -> World:
    ox, oy = catch_offsets(rng if rng is not None else random.Random(0))
    return catch_world(ox, oy)


def catch_variants() -> list[World]:
    return [catch_world(ox, oy) for ox in CATCH_OX for oy in CATCH_OY]


# --------------------------------------------------------------------- Traverser-v0
TRAVERSER_BLOCKS = [
    (20, 1, 3), (24, 1, 3), (27, 1, 2), (31, 1, 3), (34, 1, 3), (38, 1, 2), (41, 1, 3), (45, 1, 3),
    (21, 4, 3), (24, 4, 2), (26, 4, 1), (29, 4, 2), (31, 4, 3), (34, 4, 2), (36, 4, 2), (40, 4, 3),
    (43, 4, 2), (46, 4, 3),
] + [(x, 7, 2) for x in range(20, 45, 3)]
TRAVERSER_TERRAIN = ("ground",) + tuple(f"block_{i}" for i in range(len(TRAVERSER_BLOCKS)))


@lru_cache(maxsize=1)
def traverser_world() -> World:
    """Traverser-v0.json plus 27 rigid blocks block_0 ... block_26 (BlockSoup)."""
    world = load_world("Traverser-v0.json")
    for i, (x, y, size) in enumerate(TRAVERSER_BLOCKS):
        block = load_world(f"rigid_{size}x{size}.json").objects[0]
        world = world.with_object(make_object(f"block_{i}", block.structure, x, y))
    return world


def traverser_scene(rng: random.Random | None) -> World:
    return traverser_world()
