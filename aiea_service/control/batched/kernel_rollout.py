"""Rollout collection in one kernel launch (``PPOSettings.rollout == "kernel"``).

The same rollout as ``rollout.collect`` (SB3's arithmetic per body: VecNormalize's running
statistics, the time-limit bootstrap, GAE), but the env steps, the actor's forward pass, the
noise, the clip and the normalisation run inside ``sim.policy_rollout.rollout_kernel`` (or its lane
form, ``policy_rollout_lanes``, whichever layout the simulator's backend runs): no
Python per env step. What needs the critic (values, the bootstrap of truncated episodes, the
last value) and the log-probabilities is computed afterwards, in one batched pass over the
whole rollout. The float32 forward pass sums in another order than numpy's matmul, so the
random stream differs from the numpy collection's while the algorithm is the same
(tests/control/test_kernel_rollout.py compares the two; docs/kernel-rollout.md).
"""

from __future__ import annotations

import time

import numpy as np

from .nets import _LOG_SQRT_2PI_F32  # the numpy policy's own constant: the same log-densities
from .rollout import GroupBuffer, GroupEnv


def kernel_supported(task: str, settings, arch: str) -> bool:
    """Whether ``task`` has an in-kernel rollout (its observation and reward) on ``arch``."""
    from ...sim.policy_rollout import fused_task
    from ...tasks import get_task

    return (settings.rollout == "kernel" and arch == "cpu" and len(settings.hidden) == 2
            and fused_task(get_task(task)) is not None)


class KernelRollout:
    """The kernel's arrays for one group; ``collect`` fills a ``GroupBuffer`` like ``rollout.collect``."""

    def __init__(self, env: GroupEnv, dims, settings):
        from ...sim.policy_rollout import N_R, R_CX, R_CY, fused_task

        self.env, self.dims, self.settings = env, dims, settings
        self.task = fused_task(env.tb.spec)
        g, e, n = env.g, env.e, settings.n_steps
        b = g * e
        op, ap = dims.obs_pad, dims.act_pad
        self.h1, self.h2 = (int(h) for h in settings.hidden)
        self.n_w = op * self.h1 + self.h1 + self.h1 * self.h2 + self.h2 + self.h2 * ap + ap + ap
        self.W = np.zeros((g, self.n_w), np.float32)
        self.dims_arr = np.stack([np.asarray(dims.obs_dims), np.asarray(dims.n_actions)], axis=1).astype(np.int32)
        self.R = np.zeros((b, N_R))
        com = env.tb.coms()["robot"]
        self.R[:, R_CX], self.R[:, R_CY] = com[:, 0], com[:, 1]
        self.S = np.zeros((g, 2 * op + 4))
        self.X = np.zeros((b, 2 * op))
        self.Z = np.zeros((b, self.h1 + self.h2 + ap), np.float32)
        self.obs = np.zeros((n + 1, b, op), np.float32)
        self.act = np.zeros((n, b, ap), np.float32)
        self.mean = np.zeros((n, b, ap), np.float32)
        self.rew = np.zeros((n, b), np.float32)
        self.flags = np.zeros((n, b), np.int32)
        self.term = np.zeros((n, b, op), np.float32)
        t = self.task
        self.fcfg = np.array([env.low, env.high, env.offset, settings.gamma, settings.clip_obs, t.goal_x, t.bonus])
        self.icfg = np.array([op, ap, self.h1, self.h2, t.max_steps, int(settings.normalize_obs),
                              int(settings.normalize_reward)], np.int32)

    def _load_weights(self, policy_net) -> None:
        """The actor's live weights of every body, flat in the kernel's order (policy_mean)."""
        import torch

        with torch.no_grad():
            parts = [policy_net.w["pi0"], policy_net.b["pi0"], policy_net.w["pi1"], policy_net.b["pi1"],
                     policy_net.w["act"], policy_net.b["act"], torch.exp(policy_net.log_std)]
            flat = torch.cat([p.detach().reshape(p.shape[0], -1).to(torch.float32).cpu() for p in parts], dim=1)
        self.W[:] = flat.numpy()

    def _stats_in(self) -> None:
        env, op = self.env, self.dims.obs_pad
        self.S[:, :op] = env.obs_rms.mean
        self.S[:, op: 2 * op] = env.obs_rms.var
        self.S[:, 2 * op] = env.obs_rms.count.reshape(-1)
        self.S[:, 2 * op + 1] = env.ret_rms.mean
        self.S[:, 2 * op + 2] = env.ret_rms.var
        self.S[:, 2 * op + 3] = env.ret_rms.count.reshape(-1)
        from ...sim.policy_rollout import R_RET  # after Taichi's start (the module defines kernels)

        self.R[:, R_RET] = env.returns.reshape(-1)

    def _stats_out(self) -> None:
        from ...sim.policy_rollout import R_RET

        env, op = self.env, self.dims.obs_pad
        env.obs_rms.mean = self.S[:, :op].copy()
        env.obs_rms.var = self.S[:, op: 2 * op].copy()
        env.obs_rms.count = self.S[:, 2 * op].reshape(env.obs_rms.count.shape).copy()
        env.ret_rms.mean = self.S[:, 2 * op + 1].copy()
        env.ret_rms.var = self.S[:, 2 * op + 2].copy()
        env.ret_rms.count = self.S[:, 2 * op + 3].reshape(env.ret_rms.count.shape).copy()
        env.returns = self.R[:, R_RET].reshape(env.g, env.e).copy()

    def collect(self, net, buf: GroupBuffer, last_obs: np.ndarray, last_starts: np.ndarray,
                noise: np.ndarray, clock: dict):
        """One rollout of ``buf.n`` steps for every body; returns (last_obs, last_episode_starts).

        ``net``: the group's ``StackedActorCritic`` (weights of this moment); ``noise``:
        (n_steps, G, E, act_pad) standard normal, zero in padded dims. ``clock`` gets the seconds
        of the batched critic and log-probability pass added ("policy")."""
        from ...sim.simulator import SUBSTEPS

        env, n = self.env, buf.n
        g, e = env.g, env.e
        sim = env.tb.sim
        self._load_weights(net)
        self._stats_in()
        self.obs[0] = last_obs.reshape(g * e, -1)
        noise = np.ascontiguousarray(noise.reshape(n, g * e, -1))
        rest = (self.W, self.dims_arr, noise, self.R, self.S, self.X, self.Z, self.obs, self.act, self.mean,
                self.rew, self.flags, self.term, self.fcfg, self.icfg)
        t0 = time.perf_counter()
        sim.backend.rollout(n, e, SUBSTEPS, rest)  # the layout's rollout kernel (packed or lanes)
        env.sim_s += time.perf_counter() - t0
        self._stats_out()

        t0 = time.perf_counter()
        policy = net.numpy_policy()

        def per_body(a: np.ndarray) -> np.ndarray:  # (n, G*E, ...) -> (n, G, E, ...)
            return a.reshape(a.shape[0], g, e, *a.shape[2:])

        def body_major(a: np.ndarray) -> np.ndarray:  # (n, G*E, w) -> (G, n*E, w)
            return np.ascontiguousarray(per_body(a).transpose(1, 0, 2, 3).reshape(g, -1, a.shape[-1]))

        def step_major(a: np.ndarray) -> np.ndarray:  # (G, n*E) -> (n, G, E)
            return a.reshape(g, -1, e).transpose(1, 0, 2)

        _, values = policy.mean_value(body_major(self.obs[:n]))
        diff = self.act - self.mean
        terms = -(per_body(diff) ** 2) / policy._two_var[None, :, :, :] - policy._log_scale[None] - _LOG_SQRT_2PI_F32
        log_probs = (terms * policy.mask[None]).sum(axis=3)
        rewards = per_body(self.rew).copy()
        flags = per_body(self.flags)
        boot = (flags & 2) != 0
        if boot.any():  # time-limit bootstrap with the value of the terminal observation
            _, term_values = policy.mean_value(body_major(self.term))
            rewards[boot] += np.float32(env.gamma) * step_major(term_values)[boot]
        dones = (flags & 1) != 0
        buf.obs[:] = per_body(self.obs[:n])
        buf.actions[:] = per_body(self.act)
        buf.rewards[:] = rewards
        buf.episode_starts[0] = last_starts
        buf.episode_starts[1:] = dones[:-1]
        buf.values[:] = step_major(values)
        buf.log_probs[:] = log_probs
        last = self.obs[n].reshape(g, e, -1).copy()
        _, last_values = policy.mean_value(last)
        buf.compute_gae(last_values, dones[-1])
        clock["policy"] += time.perf_counter() - t0
        return last, dones[-1].copy()

