"""EvoGymEnv: one body in one EvoGym task as a ``gymnasium.Env`` (a TaskBatch of batch 1).

Spaces are EvoGym's: observations ``Box(-100, 100, (obs_dim,), float64)`` (values are not
clipped to it, as in EvoGym), actions ``Box(0.6, 1.6, (n_actuators,), float64)`` in EvoGym's
actuator order (row-major over the body). Actions outside the box are clipped to [0.6, 1.6].

Time limit. As in EvoGym, the environment itself never truncates: ``gymnasium.make("aiea/<id>")``
wraps it in gymnasium's ``TimeLimit`` with ``max_episode_steps`` = the task's ``max_steps``,
and that wrapper is the only source of ``truncated``. (The TaskBatch underneath is built
with an unbounded horizon, so ``make(..., max_episode_steps=N)`` with N above the task's
horizon also works.) Constructing ``EvoGymEnv`` directly therefore gives episodes that end
only by termination (goal reached or instability).

``action_offset``. EvoGym 1.0, the release used by the AIEA paper, added +1 to every action
before clipping to [0.6, 1.6], so policies there act in [-0.4, 0.6]. ``action_offset=1.0``
reproduces that: the action space becomes ``Box(-0.4, 0.6)`` (to float rounding: the bounds are
0.6 - 1.0 and 1.6 - 1.0) and ``a + 1`` is simulated. In
general the space is ``Box(0.6 - offset, 1.6 - offset)``.

Seeding. ``reset(seed=s)`` seeds gymnasium's ``np_random`` and re-seeds the task's reset-time
draws (Catcher-v0's drop, BidirectionalWalker-v0's goals) exactly as ``random.seed(s)``
before an EvoGym reset would. ``reset()`` without a seed continues the draw stream; an env
that was never seeded uses TaskBatch's default stream of instance 0 (deterministic).

Infos: ``reset`` returns ``{}``; ``step`` returns ``{"unstable": bool, "failed": bool}``
(EvoGym's self-intersection abort, and a numerically exploded state; both terminate with -3).
"""

from __future__ import annotations

import sys
from dataclasses import replace
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from ..body import ACTION_HIGH, ACTION_LOW
from ..tasks import TaskSpec, get_task

OBS_LIMIT = 100.0
RENDER_SIZE = (480, 240)
RENDER_FPS = 50  # EvoGym's viewer default; one env step is 30 x 1e-4 s of simulated time


def make_spaces(obs_dim: int, n_actuators: int, action_offset: float = 0.0) -> tuple[spaces.Box, spaces.Box]:
    """EvoGym's observation and action spaces for a body (action box shifted by ``-action_offset``)."""
    obs = spaces.Box(-OBS_LIMIT, OBS_LIMIT, (int(obs_dim),), dtype=np.float64)
    act = spaces.Box(ACTION_LOW - action_offset, ACTION_HIGH - action_offset, (int(n_actuators),), dtype=np.float64)
    return obs, act


def resolve_task(task: str | TaskSpec) -> TaskSpec:
    return get_task(task) if isinstance(task, str) else task


def render_frame(tb, b: int, size=RENDER_SIZE) -> np.ndarray:
    """(H, W, 3) uint8 frame of instance ``b`` of a TaskBatch, camera as in ``render_rollout``."""
    from ..render import draw, frame_polygons

    com = tb.coms()["robot"][b]
    img = draw(frame_polygons(tb.sim, b), (float(com[0]), float(com[1]) + 0.4), size)
    return np.array(img, dtype=np.uint8)


class EvoGymEnv(gymnasium.Env):
    """One body in one EvoGym task.

    :param task: task id (``Walker-v0``) or a TaskSpec.
    :param body: 2-D voxel array (0 empty, 1 rigid, 2 soft, 3 h-actuator, 4 v-actuator; row 0 on top).
    :param render_mode: ``None`` or ``"rgb_array"``.
    :param action_offset: added to every action before clipping (1.0 = EvoGym 1.0's convention).
    :param arch: simulator arch (``cpu``; Taichi is initialised once per process).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": RENDER_FPS}

    def __init__(self, task: str | TaskSpec, body, render_mode: str | None = None, action_offset: float = 0.0,
                 arch: str = "cpu", render_size: tuple[int, int] = RENDER_SIZE):
        from ..tasks.runner import TaskBatch

        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.task_spec = resolve_task(task)
        self.max_steps = self.task_spec.max_steps  # the registered TimeLimit's horizon
        # No truncation inside: the TimeLimit wrapper is the one place an episode is cut.
        self.batch = TaskBatch(replace(self.task_spec, max_steps=sys.maxsize), [body], arch=arch)
        self.body = self.batch.bodies[0]
        self.obs_dim = int(self.batch.obs_dims[0])
        self.n_actuators = int(self.batch.n_actuators[0])
        self.action_offset = float(action_offset)
        self.render_mode = render_mode
        self.render_size = tuple(render_size)
        self.observation_space, self.action_space = make_spaces(self.obs_dim, self.n_actuators, self.action_offset)
        self._needs_reset = True  # no episode yet
        self._terminated = False

    # ------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        obs = self.batch.reset(seeds=None if seed is None else [int(seed)])
        self._needs_reset = False
        self._terminated = False
        return np.array(obs[0, : self.obs_dim], dtype=np.float64), {}

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (self.n_actuators,):
            raise ValueError(f"action must have shape ({self.n_actuators},), got {a.shape}")
        if self._needs_reset:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        if self._terminated:  # stepping a finished episode: nothing moves, no reward
            obs = self.batch.observe()
            return np.array(obs[0, : self.obs_dim]), 0.0, True, False, {"unstable": False, "failed": False}
        res = self.batch.step((a + self.action_offset)[None, :])
        terminated = bool(res.terminated[0])
        self._terminated = terminated
        info = {"unstable": bool(res.unstable[0]), "failed": bool(res.failed[0])}
        return np.array(res.obs[0, : self.obs_dim], dtype=np.float64), float(res.reward[0]), terminated, False, info

    def render(self):
        if self.render_mode is None:
            gymnasium.logger.warn("render() called without a render_mode; construct the env with render_mode='rgb_array'")
            return None
        return render_frame(self.batch, 0, self.render_size)

    def close(self) -> None:
        pass
