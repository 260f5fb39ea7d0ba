"""Rollout collection for a group of bodies: one TaskBatch step for every body's envs, each
body with its own VecNormalize statistics, noise stream and rollout buffer.

The arithmetic is SB3's, per body (stable-baselines3 2.x ``VecNormalize``,
``RunningMeanStd``, ``RolloutBuffer`` and our ``FastPPO.collect_rollouts``): observations are
normalised with running statistics updated from the raw observations the env returns (after
the autoreset), rewards are scaled by the running std of the discounted return and clipped,
a time-limit truncation bootstraps with the critic's value of the terminal observation, and
GAE runs backwards over the buffer. Arrays are laid out (..., G, E, ...) and every operation
is elementwise or reduces within one body, so a body's numbers never mix with another's.
"""

from __future__ import annotations

import time

import numpy as np

EPS = 1e-8  # VecNormalize's epsilon
CLIP_REWARD = 10.0  # VecNormalize's clip_reward default


class StackedRunningMeanStd:
    """G independent ``RunningMeanStd`` (count starts at 1e-4), updated with (G, E, *shape)."""

    def __init__(self, g: int, shape: tuple[int, ...] = ()):
        self.mean = np.zeros((g, *shape), np.float64)
        self.var = np.ones((g, *shape), np.float64)
        self.count = np.full((g,) + (1,) * len(shape), 1e-4)

    def update(self, arr: np.ndarray) -> None:
        if arr.shape[1] == 1:  # one row: its mean is the row and its variance exactly 0
            batch_mean, batch_var = arr[:, 0], np.zeros_like(arr[:, 0])
        else:
            batch_mean, batch_var = np.mean(arr, axis=1), np.var(arr, axis=1)
        batch_count = arr.shape[1]
        # RunningMeanStd.update_from_moments, operation for operation
        delta = batch_mean - self.mean
        tot_count = self.count + batch_count
        new_mean = self.mean + delta * batch_count / tot_count
        m_a = self.var * self.count
        m_b = batch_var * batch_count
        m_2 = m_a + m_b + np.square(delta) * self.count * batch_count / (self.count + batch_count)
        self.var = m_2 / (self.count + batch_count)
        self.mean = new_mean
        self.count = batch_count + self.count


class GroupEnv:
    """G bodies x E envs in one TaskBatch, with per-body VecNormalize semantics.

    Instance g*E + e is env e of body g (seeded ``seeds[g] + e`` at the first reset, as
    ``BatchedVecEnv.seed`` does). Observations come back padded to ``obs_pad`` columns.
    """

    def __init__(self, task: str, bodies: list[np.ndarray], seeds: list[int], settings, arch: str = "cpu",
                 layout: str | None = None):
        from ...tasks.runner import TaskBatch
        from ..ppo import ACTION_OFFSET

        self.g, self.e = len(bodies), settings.n_envs
        self.settings = settings
        self.tb = TaskBatch(task, [b for b in bodies for _ in range(self.e)], arch=arch, layout=layout)
        self.obs_dims = np.asarray(self.tb.obs_dims).reshape(self.g, self.e)[:, 0]
        self.n_actions = np.asarray(self.tb.n_actuators).reshape(self.g, self.e)[:, 0]
        self.offset = ACTION_OFFSET
        self.low, self.high = np.float32(0.6 - ACTION_OFFSET), np.float32(1.6 - ACTION_OFFSET)
        self.returns = np.zeros((self.g, self.e))
        self.gamma = settings.gamma
        self._seeds = [int(s) + e for s in seeds for e in range(self.e)]
        self.sim_s = 0.0

    def set_padding(self, obs_pad: int, act_pad: int) -> None:
        """Fix the padded widths (before ``reset``)."""
        self.obs_pad, self.act_pad = obs_pad, act_pad
        self.obs_rms = StackedRunningMeanStd(self.g, (obs_pad,))
        self.ret_rms = StackedRunningMeanStd(self.g)

    def _pad(self, obs: np.ndarray) -> np.ndarray:
        out = np.zeros((self.g * self.e, self.obs_pad))
        w = min(obs.shape[1], self.obs_pad)
        out[:, :w] = obs[:, :w]  # TaskBatch zero-fills beyond each instance's own width
        return out.reshape(self.g, self.e, self.obs_pad)

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        if not self.settings.normalize_obs:
            return obs.astype(np.float32)
        rms = self.obs_rms
        clip = self.settings.clip_obs
        return np.clip((obs - rms.mean[:, None]) / np.sqrt(rms.var[:, None] + EPS), -clip, clip).astype(np.float32)

    def reset(self) -> np.ndarray:
        obs = self._pad(self.tb.reset(seeds=self._seeds))
        self.returns = np.zeros((self.g, self.e))
        if self.settings.normalize_obs:
            self.obs_rms.update(obs)
        return self.normalize_obs(obs)

    def step(self, actions: np.ndarray):
        """actions (G, E, act_pad) float32 in policy space (already clipped) ->
        (normalised obs, normalised rewards (G, E) float32, dones (G, E), time-limit mask,
        normalised terminal observations (valid where done))."""
        acts = actions.reshape(self.g * self.e, self.act_pad).astype(np.float64) + self.offset
        t0 = time.perf_counter()
        res = self.tb.step(acts)
        self.sim_s += time.perf_counter() - t0
        obs = self._pad(res.obs)
        rewards = res.reward.astype(np.float32).reshape(self.g, self.e)
        dones = (res.terminated | res.truncated).reshape(self.g, self.e)
        time_limit = (res.truncated & ~res.terminated).reshape(self.g, self.e)
        terminal = None
        if dones.any():
            terminal = obs.copy()
            flat = dones.reshape(-1)
            fresh = self._pad(self.tb.reset(mask=flat))
            obs[dones] = fresh[dones]
        if self.settings.normalize_obs:
            self.obs_rms.update(obs)
        nobs = self.normalize_obs(obs)
        if self.settings.normalize_reward:
            self.returns = self.returns * self.gamma + rewards
            self.ret_rms.update(self.returns)
            scale = np.sqrt(self.ret_rms.var + EPS)[:, None]
            rewards = np.clip(rewards / scale, -CLIP_REWARD, CLIP_REWARD).astype(np.float32)
        nterm = self.normalize_obs(terminal) if terminal is not None else None
        self.returns[dones] = 0
        return nobs, rewards, dones, time_limit, nterm


class GroupBuffer:
    """Per-body rollout buffers, (n_steps, G, E, ...) float32, and GAE as SB3 computes it."""

    def __init__(self, n_steps: int, g: int, e: int, obs_pad: int, act_pad: int, gamma: float, lam: float):
        self.n = n_steps
        self.obs = np.zeros((n_steps, g, e, obs_pad), np.float32)
        self.actions = np.zeros((n_steps, g, e, act_pad), np.float32)
        self.rewards = np.zeros((n_steps, g, e), np.float32)
        self.episode_starts = np.zeros((n_steps, g, e), np.float32)
        self.values = np.zeros((n_steps, g, e), np.float32)
        self.log_probs = np.zeros((n_steps, g, e), np.float32)
        self.advantages = np.zeros((n_steps, g, e), np.float32)
        self.returns = np.zeros((n_steps, g, e), np.float32)
        self.gamma, self.lam = gamma, lam

    def compute_gae(self, last_values: np.ndarray, dones: np.ndarray) -> None:
        last_gae_lam = 0
        for step in reversed(range(self.n)):
            if step == self.n - 1:
                next_non_terminal = 1.0 - dones.astype(np.float32)
                next_values = last_values
            else:
                next_non_terminal = 1.0 - self.episode_starts[step + 1]
                next_values = self.values[step + 1]
            delta = self.rewards[step] + self.gamma * next_values * next_non_terminal - self.values[step]
            last_gae_lam = delta + self.gamma * self.lam * next_non_terminal * last_gae_lam
            self.advantages[step] = last_gae_lam
        self.returns = self.advantages + self.values

    def flat(self, name: str) -> np.ndarray:
        """(G, E * n_steps, ...) in SB3's order (env-major, as its swap_and_flatten)."""
        arr = getattr(self, name)
        arr = np.moveaxis(arr, 0, 2)  # (G, E, n, ...)
        return arr.reshape(arr.shape[0], -1, *arr.shape[3:])


def collect(env: GroupEnv, policy, buf: GroupBuffer, last_obs: np.ndarray, last_starts: np.ndarray,
            noise: np.ndarray, clock: dict):
    """One rollout of ``buf.n`` steps for every body; returns (last_obs, last_episode_starts).

    ``noise``: (n_steps, G, E, act_pad) standard normal, zero in padded dims. ``clock`` gets
    the seconds spent in the policy ("policy") added.
    """
    gamma = np.float32(env.gamma)
    new_obs = dones = None
    for t in range(buf.n):
        t0 = time.perf_counter()
        actions, values, log_probs = policy.sample(last_obs, noise[t])
        clock["policy"] += time.perf_counter() - t0
        new_obs, rewards, dones, time_limit, term = env.step(np.clip(actions, env.low, env.high))
        if term is not None:
            boot = dones & time_limit
            if boot.any():  # time-limit bootstrap with the value of the terminal observation
                t0 = time.perf_counter()
                _, term_values = policy.mean_value(term)
                clock["policy"] += time.perf_counter() - t0
                rewards[boot] += gamma * term_values[boot]
        buf.obs[t] = last_obs
        buf.actions[t] = actions
        buf.rewards[t] = rewards
        buf.episode_starts[t] = last_starts
        buf.values[t] = values
        buf.log_probs[t] = log_probs
        last_obs, last_starts = new_obs, dones
    t0 = time.perf_counter()
    _, last_values = policy.mean_value(new_obs)
    clock["policy"] += time.perf_counter() - t0
    buf.compute_gae(last_values, dones)
    return last_obs, last_starts
