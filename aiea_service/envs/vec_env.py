"""BatchedVecEnv: n copies of one body stepped in one TaskBatch call, as an SB3 ``VecEnv``.

It behaves as ``DummyVecEnv([lambda: gymnasium.make("aiea/<task>", body=body)] * n)`` does
(tested step for step): observations float64 ``(n, obs_dim)``, rewards float32, dones bool,
same-step autoreset with ``infos[i]["terminal_observation"]`` and
``infos[i]["TimeLimit.truncated"] = truncated and not terminated``, ``seed(s)`` giving copy i
the seed ``s + i`` at the next ``reset()``. The time limit is the task's ``max_steps`` (or
``max_episode_steps``), applied as gymnasium's TimeLimit would.

Episode statistics: wrap it in SB3's ``VecMonitor`` (the usual SB3 way for a VecEnv), or pass
``monitor=True`` to get exactly what ``Monitor`` around each gym env would add
(``infos[i]["episode"] = {"r", "l", "t"}`` at episode ends, ``env_is_wrapped(Monitor)`` true,
and the ``get_episode_rewards``/``get_episode_lengths``/``get_episode_times``/
``get_total_steps`` env methods). Use one of the two, not both.

Seeding differs from DummyVecEnv only for copies that were never seeded: copy i then draws
its reset-time randomness (tasks such as Catcher-v0) from TaskBatch's default stream i, so
the copies differ, whereas unseeded gym envs would all use stream 0.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import gymnasium
import numpy as np
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn

from ..tasks import TaskSpec
from .gym_env import RENDER_SIZE, EvoGymEnv, make_spaces, render_frame, resolve_task

# Fixed at construction (the batched simulation depends on them): set_attr refuses these.
FIXED_ATTRS = frozenset({
    "task_spec", "body", "action_offset", "observation_space", "action_space", "render_mode", "max_episode_steps",
    "num_envs", "monitor", "batch", "obs_dim", "n_actuators", "metadata",
})
MONITOR_METHODS = ("get_episode_rewards", "get_episode_lengths", "get_episode_times", "get_total_steps")


class BatchedVecEnv(VecEnv):
    """n copies of one body in one task, stepped in one simulator launch.

    :param task: task id or TaskSpec.
    :param body: 2-D voxel array shared by every copy.
    :param n_envs: number of copies.
    :param action_offset: added to actions before clipping (see ``EvoGymEnv``).
    :param render_mode: ``None`` or ``"rgb_array"`` (``render()`` tiles the copies' frames).
    :param monitor: add SB3 Monitor's ``episode`` info (see the module docstring).
    :param max_episode_steps: time limit (default: the task's ``max_steps``).
    :param arch: simulator arch; ``threads``: Taichi CPU threads (first simulator decides).
    """

    def __init__(self, task: str | TaskSpec, body, n_envs: int = 1, *, action_offset: float = 0.0,
                 render_mode: str | None = None, monitor: bool = False, max_episode_steps: int | None = None,
                 arch: str = "cpu", threads: int | None = None, render_size: tuple[int, int] = RENDER_SIZE):
        from ..tasks.runner import TaskBatch

        if n_envs < 1:
            raise ValueError(f"n_envs must be >= 1, got {n_envs}")
        if render_mode is not None and render_mode not in EvoGymEnv.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {EvoGymEnv.metadata['render_modes']}, got {render_mode!r}")
        self.task_spec = resolve_task(task)
        self.max_episode_steps = int(self.task_spec.max_steps if max_episode_steps is None else max_episode_steps)
        if self.max_episode_steps < 1:
            raise ValueError(f"max_episode_steps must be >= 1, got {self.max_episode_steps}")
        # TaskBatch's own truncation (t >= max_steps, whether or not terminated) is TimeLimit's rule.
        self.batch = TaskBatch(replace(self.task_spec, max_steps=self.max_episode_steps), [body] * n_envs,
                               arch=arch, threads=threads)
        self.body = self.batch.bodies[0]
        self.obs_dim = int(self.batch.obs_dims[0])
        self.n_actuators = int(self.batch.n_actuators[0])
        self.action_offset = float(action_offset)
        self.render_mode = render_mode
        self.render_size = tuple(render_size)
        self.monitor = bool(monitor)
        self._env_attrs: list[dict[str, Any]] = [{} for _ in range(n_envs)]  # set_attr values per copy
        obs_space, act_space = make_spaces(self.obs_dim, self.n_actuators, self.action_offset)
        super().__init__(n_envs, obs_space, act_space)
        self.metadata = dict(EvoGymEnv.metadata)  # as DummyVecEnv, which takes its env's metadata
        self._actions: np.ndarray | None = None
        self._needs_reset = True
        # Monitor bookkeeping (kept always; reported only with monitor=True)
        self._t_start = time.time()
        self._rewards: list[list[float]] = [[] for _ in range(n_envs)]
        self._episode_returns: list[list[float]] = [[] for _ in range(n_envs)]
        self._episode_lengths: list[list[int]] = [[] for _ in range(n_envs)]
        self._episode_times: list[list[float]] = [[] for _ in range(n_envs)]
        self._total_steps = np.zeros(n_envs, dtype=np.int64)

    # ------------------------------------------------------------------ VecEnv API
    def reset(self) -> VecEnvObs:
        seeds = None if all(s is None for s in self._seeds) else [None if s is None else int(s) for s in self._seeds]
        obs = self.batch.reset(seeds=seeds)
        self._reset_seeds()
        self._reset_options()  # options are accepted and ignored, as EvoGymEnv.reset does
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._rewards = [[] for _ in range(self.num_envs)]
        self._needs_reset = False
        return np.array(obs[:, : self.obs_dim], dtype=np.float64)

    def step_async(self, actions: np.ndarray) -> None:
        a = np.asarray(actions, dtype=np.float64)
        if a.shape != (self.num_envs, self.n_actuators):
            raise ValueError(f"actions must have shape ({self.num_envs}, {self.n_actuators}), got {a.shape}")
        self._actions = a

    def step_wait(self) -> VecEnvStepReturn:
        if self._needs_reset:
            raise gymnasium.error.ResetNeeded("call reset() before step()")
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async()")
        acts, self._actions = self._actions, None
        res = self.batch.step(acts + self.action_offset)
        n, d = self.num_envs, self.obs_dim
        obs = np.array(res.obs[:, :d], dtype=np.float64)
        rewards = res.reward.astype(np.float32)
        dones = res.terminated | res.truncated
        # Python scalars in one call per array (this runs once per env step of every training)
        time_limit = (res.truncated & ~res.terminated).tolist()
        step_rewards, ended = res.reward.tolist(), dones.tolist()
        infos: list[dict[str, Any]] = [{"unstable": u, "failed": f}
                                       for u, f in zip(res.unstable.tolist(), res.failed.tolist())]
        now = time.time() if any(ended) else 0.0
        for i in range(n):
            self._rewards[i].append(step_rewards[i])
            if ended[i]:
                ep_rew, ep_len = sum(self._rewards[i]), len(self._rewards[i])
                self._episode_returns[i].append(ep_rew)
                self._episode_lengths[i].append(ep_len)
                self._episode_times[i].append(now - self._t_start)
                if self.monitor:
                    infos[i]["episode"] = {"r": round(ep_rew, 6), "l": ep_len, "t": round(now - self._t_start, 6)}
            infos[i]["TimeLimit.truncated"] = time_limit[i]
        self._total_steps += 1
        if dones.any():
            for i in np.flatnonzero(dones):
                infos[i]["terminal_observation"] = obs[i].copy()
                self.reset_infos[i] = {}
                self._rewards[i] = []
            obs[dones] = self.batch.reset(mask=dones)[dones, :d]
        return obs, rewards, dones.astype(bool), infos

    def close(self) -> None:
        pass

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            gymnasium.logger.warn(f"The render mode is {self.render_mode}, but get_images() needs 'rgb_array'.")
            return [None] * self.num_envs
        return [render_frame(self.batch, i, self.render_size) for i in range(self.num_envs)]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        return super().render(mode=mode)

    # ------------------------------------------------------------------ per-copy access
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """A copy's attribute: its ``set_attr`` value if any, else the value all copies share
        (``task_spec``, ``body``, ``render_mode``, ``observation_space``, ...)."""
        out = []
        for i in self._get_indices(indices):
            if attr_name in self._env_attrs[i]:
                out.append(self._env_attrs[i][attr_name])
            else:
                out.append(getattr(self, attr_name))
        return out

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Store a per-copy attribute (read back by ``get_attr``). Attributes the batched
        simulation depends on are fixed at construction and refused."""
        if attr_name in FIXED_ATTRS:
            raise AttributeError(f"{attr_name!r} is fixed at construction of a BatchedVecEnv; build a new one")
        for i in self._get_indices(indices):
            self._env_attrs[i][attr_name] = value

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        """Per-copy methods: ``render`` (that copy's frame) and, with ``monitor=True``,
        Monitor's ``get_episode_rewards``/``get_episode_lengths``/``get_episode_times``/``get_total_steps``."""
        idx = list(self._get_indices(indices))
        if method_name == "render":
            if self.render_mode != "rgb_array":
                return [None] * len(idx)
            return [render_frame(self.batch, i, self.render_size) for i in idx]
        if self.monitor and method_name in MONITOR_METHODS:
            table = {"get_episode_rewards": self._episode_returns, "get_episode_lengths": self._episode_lengths,
                     "get_episode_times": self._episode_times}
            if method_name == "get_total_steps":
                return [int(self._total_steps[i]) for i in idx]
            return [list(table[method_name][i]) for i in idx]
        raise AttributeError(f"BatchedVecEnv copies have no method {method_name!r} (per-copy methods: render"
                             + (", " + ", ".join(MONITOR_METHODS) if self.monitor else "") + ")")

    def env_is_wrapped(self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Each copy acts as if wrapped in gymnasium's TimeLimit (and SB3's Monitor with ``monitor=True``)."""
        virtual = [TimeLimit] + ([Monitor] if self.monitor else [])
        hit = any(issubclass(w, wrapper_class) for w in virtual)
        return [hit for _ in self._get_indices(indices)]
