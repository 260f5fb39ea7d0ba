"""Task specification: a task is data (world, anchor, horizon, observation layout) plus a
small reward function (docs/evogym-physics.md §8-§9). No Taichi here: safe for fast validation."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

BUDGETS = {"easy": 100, "medium": 150, "hard": 200}  # the paper's real-evaluation budgets
UNSTABLE_PENALTY = -3.0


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
    state: dict = field(default_factory=dict)  # per-task state (flip counters, goals), mutable
    ort0: np.ndarray | None = None  # robot orientation before / after the step (if the task uses it)
    ort1: np.ndarray | None = None
    points0: np.ndarray | None = None  # robot points before / after (B, N_max, 2) (shape tasks)
    points1: np.ndarray | None = None
    n_points: np.ndarray | None = None


RewardFn = Callable[[StepContext], tuple[np.ndarray, np.ndarray]]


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
    scene: Callable | None = None  # rng -> World without robot (Catcher-v0, Traverser-v0)
    scene_variants: Callable | None = None  # () -> every World ``scene`` can return
    uses: frozenset[str] = frozenset()  # extra context: "ort", "points"
    init_state: Callable | None = None  # (batch) -> state dict
    on_reset: Callable | None = None  # (state, index, rngs, robot com) -> None
    obs_state: Callable | None = None  # (ctx or None, state, robot com) -> None (before observing)
    quirks: str = ""  # where EvoGym's code differs from its docs, matched on purpose

    def base_world(self, rng=None):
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
