"""TaskBatch: many bodies of one task stepped together, with EvoGym's observations, rewards
and endings (the batched form of an EvoGym env; docs/evogym-physics.md §8)."""

from __future__ import annotations

import random
from dataclasses import dataclass

import numpy as np

from ..body import ACTION_HIGH, ACTION_LOW, as_body
from ..sim.world import place_robot
from .catalogue import get_task
from .observe import Observer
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
    :param seeds: optional per-instance seeds of the reset-time draws (see ``reset``).
    :param layout: the simulator layout (``BatchSimulator``; None: its default).
    """

    def __init__(self, task: str | TaskSpec, bodies: list, arch: str = "cpu", threads: int | None = None,
                 seeds: list[int | None] | None = None, layout: str | None = None):
        from ..sim.simulator import BatchSimulator  # Taichi only once a simulation is really needed

        self.spec = get_task(task) if isinstance(task, str) else task
        self.bodies = [as_body(b) for b in bodies]
        self.batch = len(self.bodies)
        seeds = seeds if seeds is not None else [None] * self.batch
        self.rngs = [random.Random(s if s is not None else i) for i, s in enumerate(seeds)]
        worlds = [place_robot(self.spec.base_world(r), b, *self.spec.anchor) for b, r in zip(self.bodies, self.rngs)]
        reserve = []
        if self.spec.scene_variants is not None:  # worlds a reset may draw (Catcher-v0)
            reserve = [place_robot(w, self.bodies[0], *self.spec.anchor) for w in self.spec.scene_variants()]
        self.sim = BatchSimulator(worlds, arch=arch, threads=threads, reserve=reserve, layout=layout)
        self._fresh = True  # the worlds above are the first episode's: no redraw at the first reset
        self.n_actuators = self.sim.n_actuators
        self.observer = Observer(self.spec, self.sim)
        self.obs_dims = self.observer.dims
        self.state = self.spec.init_state(self.batch) if self.spec.init_state else {}
        self.t = np.zeros(self.batch, dtype=np.int64)
        self.active = np.zeros(self.batch, dtype=bool)
        self._ort = np.zeros(self.batch)
        self._coms: dict[str, np.ndarray] | None = None  # centres of mass of the current snapshot

    # ------------------------------------------------------------------
    def reset(self, mask: np.ndarray | None = None, seeds: list[int | None] | None = None) -> np.ndarray:
        """Reset the chosen instances (default all); return the observation of every instance.

        ``seeds[i]`` (optional) reseeds instance i's reset-time draws (Catcher-v0's drop,
        BidirectionalWalker-v0's goals) exactly as ``random.seed(seed)`` before an EvoGym
        reset would; instances without a seed continue their own random stream.
        """
        m = np.ones(self.batch, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        reseeded = np.zeros(self.batch, dtype=bool)
        if seeds is not None:
            if len(seeds) != self.batch:
                raise ValueError(f"seeds must have one entry per instance ({self.batch}), got {len(seeds)}")
            for i, s in enumerate(seeds):
                if s is not None and m[i]:
                    self.rngs[i] = random.Random(s)
                    reseeded[i] = True
        idx = np.nonzero(m)[0]
        if self.spec.scene_variants is not None and len(idx):
            redraw = idx if not self._fresh else idx[reseeded[idx]]
            if len(redraw):
                worlds = [place_robot(self.spec.scene(self.rngs[i]), self.bodies[i], *self.spec.anchor)
                          for i in redraw]
                self.sim.replace(list(redraw), worlds)
                self.observer = Observer(self.spec, self.sim)
        self._fresh = False
        self.sim.reset(m)
        self._coms = None
        self.t[m] = 0
        self.active[m] = True
        st = self.sim.state()
        if "ort" in self.spec.uses:
            self._ort = np.where(m, self.observer.robot_orientation(st.pos), self._ort)
        if self.spec.on_reset is not None:
            self.spec.on_reset(self.state, idx, self.rngs, self._com(st.pos, "robot"))
        return self.observer.observe(st.pos, st.vel, self.state)

    def _com(self, pos: np.ndarray, name: str) -> np.ndarray:
        m = self.observer.masks[name]
        return (pos * m[..., None]).sum(axis=1) / np.maximum(m.sum(axis=1), 1)[:, None]

    def coms(self) -> dict[str, np.ndarray]:
        """Centres of mass of the current snapshot (the last step's "after" is the next "before")."""
        if self._coms is None:
            pos = self.sim.snapshot_pos()
            self._coms = {name: self._com(pos, name) for name in self.observer.masks}
        return {k: v.copy() for k, v in self._coms.items()}

    def observe(self) -> np.ndarray:
        st = self.sim.state()
        return self.observer.observe(st.pos, st.vel, self.state)

    def step(self, actions: np.ndarray, need_obs: bool = True) -> StepResult:
        """One env step for every active instance. ``actions``: (B, >= max actuators).

        ``need_obs=False`` skips building observations (open-loop rollouts); ``obs`` is then None.
        """
        acts = np.asarray(actions, dtype=np.float64)
        if acts.ndim != 2 or acts.shape[0] != self.batch:
            raise ValueError(f"actions must have shape ({self.batch}, n_actuators), got {acts.shape}")
        acts = np.clip(acts, ACTION_LOW, ACTION_HIGH)
        stepped = self.active.copy()
        pos0 = self.sim.snapshot_pos().copy() if "points" in self.spec.uses else None
        com0 = self.coms()
        status = self.sim.step(acts, live=stepped)
        st = self.sim.state()
        com1 = {name: self._com(st.pos, name) for name in self.observer.masks}
        self._coms = {k: v.copy() for k, v in com1.items()}
        unstable = stepped & (status == 1)
        failed = stepped & (status == 2)
        self.t[stepped] += 1
        ctx = StepContext(com0=com0, com1=com1, unstable=unstable, step=self.t.copy(), state=self.state)
        if "ort" in self.spec.uses:
            ctx.ort0 = self._ort
            ctx.ort1 = self.observer.robot_orientation(st.pos)
            self._ort = np.where(stepped, ctx.ort1, self._ort)
        if pos0 is not None:
            n = self.observer.n_max
            ctx.points0, ctx.points1, ctx.n_points = pos0[:, :n], st.pos[:, :n], self.observer.n_points
        if self.spec.obs_state is not None:  # e.g. the goal shown is the one before this step's update
            self.spec.obs_state(ctx, self.state, com1["robot"])
        obs = self.observer.observe(st.pos, st.vel, self.state) if need_obs else None
        frozen = {k: v.copy() for k, v in self.state.items() if isinstance(v, np.ndarray)}
        reward, goal = self.spec.reward(ctx)
        for k, v in frozen.items():  # instances not stepped keep their task state
            self.state[k] = np.where(stepped.reshape((-1,) + (1,) * (v.ndim - 1)), self.state[k], v)
        reward = reward + np.where(unstable | failed, UNSTABLE_PENALTY, 0.0)
        terminated = stepped & (goal | unstable | failed)
        truncated = stepped & (self.t >= self.spec.max_steps)
        reward = np.where(stepped, reward, 0.0)
        self.active &= ~(terminated | truncated)
        return StepResult(obs, reward, terminated, truncated, unstable, failed, stepped)
