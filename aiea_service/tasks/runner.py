"""TaskBatch: many bodies of one task stepped together, with EvoGym's observations, rewards
and endings (the batched form of an EvoGym env; evogym-spec.md §8)."""

from __future__ import annotations

import random
from dataclasses import dataclass

import numpy as np

from ..sim.voxels import ACTION_HIGH, ACTION_LOW, as_body
from ..sim.world import load_world, place_robot
from .catalogue import get_task
from .observe import build_index, wide_features
from .spec import UNSTABLE_PENALTY, StepContext, TaskSpec


@dataclass
class StepResult:
    obs: np.ndarray  # (B, D_max), zero beyond each instance's obs_dim
    reward: np.ndarray  # (B,), 0 for instances not stepped
    terminated: np.ndarray  # (B,) bool
    truncated: np.ndarray  # (B,) bool: time limit reached (gymnasium TimeLimit semantics)
    unstable: np.ndarray  # (B,) bool: EvoGym's self-intersection abort (-3, terminated)
    failed: np.ndarray  # (B,) bool: numerically exploded instance (flagged, -3, terminated)
    stepped: np.ndarray  # (B,) bool: instances that were live for this step


class TaskBatch:
    """B bodies (may all differ) in one task, stepped in one kernel launch per env step.

    :param task: task id or TaskSpec.
    :param bodies: list of 2-D voxel arrays (validated; row 0 = top).
    :param arch: simulator arch (``cpu``, ``cuda``, ``auto``).
    """

    def __init__(self, task: str | TaskSpec, bodies: list, arch: str = "cpu", threads: int | None = None):
        from ..sim.simulator import BatchSimulator  # Taichi only once a simulation is really needed

        self.spec = get_task(task) if isinstance(task, str) else task
        self.bodies = [as_body(b) for b in bodies]
        base = load_world(self.spec.world)
        worlds = [place_robot(base, b, *self.spec.anchor) for b in self.bodies]
        self.sim = BatchSimulator(worlds, arch=arch, threads=threads)
        self.batch = len(self.bodies)
        self.n_actuators = self.sim.n_actuators
        n_points = self.sim.n_robot_points
        self.n_max = int(n_points.max())
        self._masks = {"robot": self.sim.object_mask("robot")}
        for name in self.spec.objects:
            self._masks[name] = self.sim.object_mask(name)
        self._index, self.obs_dims = build_index(self.spec.observation, n_points, self.n_max)
        self._valid = np.arange(self._index.shape[1])[None, :] < self.obs_dims[:, None]
        self.t = np.zeros(self.batch, dtype=np.int64)
        self.active = np.zeros(self.batch, dtype=bool)
        self.rngs = [random.Random(i) for i in range(self.batch)]  # per-instance reset-time draws

    # ------------------------------------------------------------------
    def reset(self, mask: np.ndarray | None = None, seeds: list[int | None] | None = None) -> np.ndarray:
        """Reset the chosen instances (default all); return the observation of every instance.

        ``seeds[i]`` (optional) reseeds instance i's reset-time draws (Catcher-v0's drop,
        BidirectionalWalker-v0's goals) exactly as ``random.seed(seed)`` before an EvoGym
        reset would; instances without a seed continue their own random stream.
        """
        m = np.ones(self.batch, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        if seeds is not None:
            if len(seeds) != self.batch:
                raise ValueError(f"seeds must have one entry per instance ({self.batch}), got {len(seeds)}")
            for i, s in enumerate(seeds):
                if s is not None and m[i]:
                    self.rngs[i] = random.Random(s)
        self.sim.reset(m)
        self.t[m] = 0
        self.active[m] = True
        return self.observe()

    def observe(self) -> np.ndarray:
        st = self.sim.state()
        wide = wide_features(self.spec.observation, st.pos, st.vel, self._masks, self.n_max)
        obs = np.take_along_axis(wide, self._index, axis=1)
        return np.where(self._valid, obs, 0.0)

    def coms(self) -> dict[str, np.ndarray]:
        pos = self.sim.snapshot_pos()
        return {name: (pos * m[..., None]).sum(axis=1) / np.maximum(m.sum(axis=1), 1)[:, None]
                for name, m in self._masks.items()}

    def step(self, actions: np.ndarray) -> StepResult:
        """One env step for every active instance. ``actions``: (B, >= max actuators)."""
        acts = np.asarray(actions, dtype=np.float64)
        if acts.ndim != 2 or acts.shape[0] != self.batch:
            raise ValueError(f"actions must have shape ({self.batch}, n_actuators), got {acts.shape}")
        acts = np.clip(acts, ACTION_LOW, ACTION_HIGH)
        stepped = self.active.copy()
        com0 = self.coms()
        status = self.sim.step(acts, live=stepped)
        com1 = self.coms()
        unstable = stepped & (status == 1)
        failed = stepped & (status == 2)
        self.t[stepped] += 1
        ctx = StepContext(com0=com0, com1=com1, unstable=unstable, step=self.t.copy())
        reward, goal = self.spec.reward(ctx)
        reward = reward + np.where(unstable | failed, UNSTABLE_PENALTY, 0.0)
        terminated = stepped & (goal | unstable | failed)
        truncated = stepped & (self.t >= self.spec.max_steps)
        reward = np.where(stepped, reward, 0.0)
        self.active &= ~(terminated | truncated)
        return StepResult(self.observe(), reward, terminated, truncated, unstable, failed, stepped)
