"""Task specification: a task is data (world, anchor, horizon, observation layout) plus a
small reward function (docs/evogym-physics.md §8-§9). No Taichi here: safe for fast validation."""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

if TYPE_CHECKING:  # annotations only: the world loader stays unimported until a task builds its world
    from ..sim.world import World

BUDGETS = {"easy": 100, "medium": 150, "hard": 200}  # the paper's real-evaluation budgets
UNSTABLE_PENALTY = -3.0

#: A task's mutable per-instance state (flip counters, goals): arrays of one row per instance, or lists.
TaskState = dict[str, Any]


@dataclass
class StepContext:
    """Batched quantities a reward function sees (simulator units; B instances).

    ``com0``/``com1`` map object names ("robot", "package", ...) to (B, 2) centres of mass
    before and after the step. ``unstable`` marks instances whose step was aborted by the
    self-intersection check (their "after" equals "before").
    """

    com0: dict[str, np.ndarray]
    com1: dict[str, np.ndarray]
    unstable: np.ndarray
    step: np.ndarray  # (B,) step index after this step (1 for the first step)
    state: TaskState = field(default_factory=dict)
    ort0: np.ndarray | None = None  # robot orientation before / after the step (if the task uses it)
    ort1: np.ndarray | None = None
    points0: np.ndarray | None = None  # robot points before / after (B, N_max, 2) (shape tasks)
    points1: np.ndarray | None = None
    n_points: np.ndarray | None = None


#: ctx -> (reward (B,), terminated (B,)), the instability penalty left to the runner.
RewardFn = Callable[[StepContext], tuple[np.ndarray, np.ndarray]]


# The optional hooks of a task with state or randomness (``special.py``), as ``TaskBatch`` calls them.
# Parameters are positional (the names say what each is; implementations may name them their own way).

class SceneFn(Protocol):
    """A fresh world without the robot, drawn from the instance's ``rng`` (None: the default draw)."""

    def __call__(self, rng: random.Random | None, /) -> World: ...


class SceneVariantsFn(Protocol):
    """Every world ``scene`` can return (the simulator reserves room for the largest)."""

    def __call__(self) -> list[World]: ...


class InitStateFn(Protocol):
    """The task's state for ``batch`` instances, before the first reset."""

    def __call__(self, batch: int, /) -> TaskState: ...


class ResetFn(Protocol):
    """Reset the instances ``index`` of ``state`` (in place), drawing from ``rngs[i]``; ``robot_com`` is
    the (B, 2) robot centres of mass after the reset."""

    def __call__(self, state: TaskState, index: np.ndarray, rngs: list[random.Random], robot_com: np.ndarray,
                 /) -> None: ...


class ObsStateFn(Protocol):
    """Update ``state`` (in place) for the coming observation, before the reward sees ``ctx`` (None at a
    reset); ``robot_com`` is the (B, 2) robot centres of mass."""

    def __call__(self, ctx: StepContext | None, state: TaskState, robot_com: np.ndarray, /) -> None: ...


@dataclass(frozen=True)
class TaskSpec:
    """One EvoGym task.

    :param id: EvoGym's id, e.g. ``Walker-v0``.
    :param world: world file shipped in ``aiea_service/sim/worlds``.
    :param anchor: grid cell (x, y) of the body's bottom-left corner.
    :param max_steps: episode length (gymnasium TimeLimit).
    :param difficulty: as the AIEA paper's Tables I-III classify the task.
    :param observation: ordered observation components (see ``observe.COMPONENTS``).
    :param reward: batched reward + termination function (without the instability penalty).
    :param objects: names of non-robot objects whose centre of mass the task tracks.
    :param evogym_class: EvoGym's class name (documentation).
    """

    id: str
    world: str
    anchor: tuple[int, int]
    max_steps: int
    difficulty: str
    observation: tuple[str, ...]
    reward: RewardFn
    objects: tuple[str, ...] = ()
    evogym_class: str = ""
    terrain: tuple[str, ...] = ()  # objects the floor/ceil sight lines look at
    scene: SceneFn | None = None  # Catcher-v0, Traverser-v0
    scene_variants: SceneVariantsFn | None = None
    uses: frozenset[str] = frozenset()  # extra context: "ort", "points"
    init_state: InitStateFn | None = None
    on_reset: ResetFn | None = None
    obs_state: ObsStateFn | None = None
    quirks: str = ""  # where EvoGym's code differs from its docs, matched on purpose

    def base_world(self, rng: random.Random | None = None) -> World:
        from ..sim.world import load_world

        return self.scene(rng) if self.scene is not None else load_world(self.world)

    @property
    def budget(self) -> int:
        return BUDGETS[self.difficulty]

    def obs_dim(self, n_robot_points: int) -> int:
        from .observe import component_width

        return sum(component_width(c, n_robot_points) for c in self.observation)

    def summary(self) -> dict:
        return {
            "id": self.id,
            "difficulty": self.difficulty,
            "max_steps": self.max_steps,
            "budget": self.budget,
            "world": self.world,
            "anchor": list(self.anchor),
            "observation": list(self.observation),
            "evogym_class": self.evogym_class,
        }
