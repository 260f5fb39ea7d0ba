"""A faster rollout collection for stable-baselines3's PPO (the learner stays SB3's own).

Where the time goes in SB3's PPO at 1 env (Walker-v0, 64-64 tanh): one policy call per env
step through torch (~0.3 ms: tensors, modules, a ``torch.distributions.Normal``), plus the
rollout-buffer bookkeeping and ``VecNormalize``'s copies, against ~0.3 ms of simulation. This
module removes that overhead and changes nothing else:

- :class:`NumpyPolicy`: the actor-critic's weights and ``log_std`` copied out of the torch
  policy once per rollout, and the same forward pass (float32, same formulas as SB3's
  ``DiagGaussianDistribution``: action = mean + std * noise, log-prob of that action, value).
- :class:`FastPPO`: ``PPO`` whose ``collect_rollouts`` runs that numpy policy, draws the
  Gaussian noise from its own seeded ``numpy.random.Generator`` (deterministic per seed; not
  bit-equal to SB3's torch sampling) and fills SB3's ``RolloutBuffer`` directly, with SB3's
  semantics (time-limit bootstrap, episode starts, GAE by the buffer itself). ``train()`` is
  SB3's, untouched: the gradient updates are SB3's. A policy the numpy path does not cover
  (SDE, squashed or non-Gaussian actions, custom feature extractors) falls back to SB3's
  ``collect_rollouts``.
- :class:`LeanVecNormalize`: ``VecNormalize`` whose ``step_wait`` computes bit-identical
  results with fewer copies (tested against SB3's).
"""

from __future__ import annotations

import math

import numpy as np
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

_LOG_SQRT_2PI_F32 = np.float32(math.log(math.sqrt(2 * math.pi)))


class NumpyPolicy:
    """Numpy float32 copy of an SB3 ``ActorCriticPolicy`` (MLP extractor, diagonal Gaussian).

    ``layers_pi`` / ``layers_vf``: ``[(W (in, out), b (out,), activation)]``; ``head_pi`` /
    ``head_vf``: ``(W, b)`` of ``action_net`` / ``value_net``; ``log_std``: (n_actions,).
    """

    ACTIVATIONS = {"Tanh": np.tanh, "ReLU": lambda x: np.maximum(x, np.float32(0))}

    def __init__(self, layers_pi, layers_vf, head_pi, head_vf, log_std):
        self.layers_pi, self.layers_vf = layers_pi, layers_vf
        self.head_pi, self.head_vf = head_pi, head_vf
        self.log_std = np.asarray(log_std, dtype=np.float32)
        self.n_actions = self.log_std.shape[0]
        # the same float32 intermediates as torch's Normal(mean, ones_like(mean) * log_std.exp())
        self.std = np.exp(self.log_std)
        self._two_var = np.float32(2) * (self.std * self.std)
        self._log_scale = np.log(self.std)
        self._fused = self._fuse()

    def _fuse(self):
        """Actor and critic as one MLP (concatenated first layer, block-diagonal after), so one
        step costs three matrix products instead of six. None where their shapes differ."""
        pi, vf = self.layers_pi, self.layers_vf
        if len(pi) != len(vf) or any(a[2] is not b[2] for a, b in zip(pi, vf)):
            return None
        layers = []
        for i, ((wp, bp, act), (wv, bv, _)) in enumerate(zip(pi + [(*self.head_pi, None)], vf + [(*self.head_vf, None)])):
            if i == 0:
                w = np.concatenate([wp, wv], axis=1)
            else:
                w = np.zeros((wp.shape[0] + wv.shape[0], wp.shape[1] + wv.shape[1]), dtype=np.float32)
                w[: wp.shape[0], : wp.shape[1]] = wp
                w[wp.shape[0]:, wp.shape[1]:] = wv
            layers.append((w, np.concatenate([bp, bv]), act))
        return layers

    @staticmethod
    def supports(policy) -> bool:
        """Whether ``policy`` is an SB3 actor-critic this class reproduces."""
        from stable_baselines3.common.distributions import DiagGaussianDistribution
        from stable_baselines3.common.policies import ActorCriticPolicy
        from stable_baselines3.common.torch_layers import FlattenExtractor
        from torch import nn

        if not isinstance(policy, ActorCriticPolicy) or type(policy.action_dist) is not DiagGaussianDistribution:
            return False
        if policy.use_sde or policy.squash_output or len(policy.observation_space.shape or ()) != 1:
            return False
        if not all(type(fe) is FlattenExtractor
                   for fe in (policy.features_extractor, policy.pi_features_extractor, policy.vf_features_extractor)):
            return False
        for seq in (policy.mlp_extractor.policy_net, policy.mlp_extractor.value_net):
            if not isinstance(seq, nn.Sequential):
                return False
            mods = list(seq)
            if len(mods) % 2 or not all(isinstance(m, nn.Linear) for m in mods[0::2]):
                return False
            if not all(type(m).__name__ in NumpyPolicy.ACTIVATIONS for m in mods[1::2]):
                return False
        return isinstance(policy.action_net, nn.Linear) and isinstance(policy.value_net, nn.Linear)

    @classmethod
    def from_sb3(cls, policy) -> NumpyPolicy:
        """Copy the current weights of an SB3 policy (``supports(policy)`` must hold)."""
        import torch

        def lin(m):
            return (m.weight.detach().cpu().numpy().astype(np.float32).T.copy(),
                    m.bias.detach().cpu().numpy().astype(np.float32).copy())

        def seq(s):
            mods = list(s)
            return [(*lin(mods[i]), cls.ACTIVATIONS[type(mods[i + 1]).__name__]) for i in range(0, len(mods), 2)]

        with torch.no_grad():
            return cls(seq(policy.mlp_extractor.policy_net), seq(policy.mlp_extractor.value_net),
                       lin(policy.action_net), lin(policy.value_net),
                       policy.log_std.detach().cpu().numpy().astype(np.float32).copy())

    @staticmethod
    def _mlp(x: np.ndarray, layers) -> np.ndarray:
        for w, b, act in layers:
            x = act(x @ w + b)
        return x

    def mean(self, obs: np.ndarray) -> np.ndarray:
        """(n, n_actions) mean actions (the deterministic action) of float32 observations."""
        w, b = self.head_pi
        return self._mlp(obs, self.layers_pi) @ w + b

    def value(self, obs: np.ndarray) -> np.ndarray:
        """(n,) state values."""
        w, b = self.head_vf
        return (self._mlp(obs, self.layers_vf) @ w + b)[:, 0]

    def mean_value(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(mean actions (n, n_actions), values (n,)) in one pass."""
        if self._fused is None:
            return self.mean(obs), self.value(obs)
        x = obs
        for w, b, act in self._fused:
            x = x @ w + b
            if act is not None:
                x = act(x)
        return x[:, : self.n_actions], x[:, self.n_actions]

    def log_prob(self, actions: np.ndarray, mean: np.ndarray) -> np.ndarray:
        """(n,) log-density of ``actions`` under N(mean, std^2), summed over action dims (torch's
        ``Normal.log_prob`` formula, summed as SB3 does)."""
        return (-((actions - mean) ** 2) / self._two_var - self._log_scale - _LOG_SQRT_2PI_F32).sum(axis=1)

    def sample(self, obs: np.ndarray, noise: np.ndarray):
        """(actions, values, log_probs) for float32 ``obs`` (n, d) and standard-normal ``noise``
        (n, n_actions): actions = mean + std * noise."""
        mean, values = self.mean_value(obs)
        actions = mean + self.std * noise
        return actions, values, self.log_prob(actions, mean)


class FastPPO(PPO):
    """SB3 ``PPO`` with :class:`NumpyPolicy` rollout collection (``train()`` is SB3's).

    The exploration noise comes from ``numpy.random.default_rng(seed)`` (re-seeded by
    ``set_random_seed``), so a fixed seed gives a fixed training.
    """

    _noise_rng: np.random.Generator | None = None

    def set_random_seed(self, seed: int | None = None) -> None:
        super().set_random_seed(seed)
        self._noise_rng = np.random.default_rng(seed)

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_noise_rng"]

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        import torch as th
        from gymnasium import spaces

        if not (isinstance(self.action_space, spaces.Box) and NumpyPolicy.supports(self.policy)):
            return super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
        assert self._last_obs is not None, "No previous observation was provided"
        if self._noise_rng is None:
            self._noise_rng = np.random.default_rng(self.seed)
        self.policy.set_training_mode(False)
        net = NumpyPolicy.from_sb3(self.policy)
        n_envs = env.num_envs
        low, high = self.action_space.low, self.action_space.high
        noise = self._noise_rng.standard_normal((n_rollout_steps, n_envs, net.std.shape[0]), dtype=np.float32)
        gamma = np.float32(self.gamma)
        buf = rollout_buffer
        buf.reset()
        callback.on_rollout_start()
        n_steps = 0
        new_obs = dones = None
        while n_steps < n_rollout_steps:
            actions, values, log_probs = net.sample(np.asarray(self._last_obs, dtype=np.float32), noise[n_steps])
            clipped_actions = np.clip(actions, low, high)
            new_obs, rewards, dones, infos = env.step(clipped_actions)
            self.num_timesteps += n_envs
            callback.update_locals(locals())
            if not callback.on_step():
                return False
            self._update_info_buffer(infos, dones)
            n_steps += 1
            if dones.any():  # time-limit bootstrap with the value of the terminal observation (SB3 #633)
                for idx in np.flatnonzero(dones):
                    term = infos[idx].get("terminal_observation")
                    if term is not None and infos[idx].get("TimeLimit.truncated", False):
                        term = np.asarray(term, dtype=np.float32).reshape(1, -1)
                        rewards[idx] += gamma * net.value(term)[0]
            pos = buf.pos  # RolloutBuffer.add, without its tensor round trips
            buf.observations[pos] = self._last_obs
            buf.actions[pos] = actions.reshape(n_envs, buf.action_dim)
            buf.rewards[pos] = rewards
            buf.episode_starts[pos] = self._last_episode_starts
            buf.values[pos] = values
            buf.log_probs[pos] = log_probs
            buf.pos += 1
            if buf.pos == buf.buffer_size:
                buf.full = True
            self._last_obs = new_obs
            self._last_episode_starts = dones
        last_values = net.value(np.asarray(new_obs, dtype=np.float32))
        buf.compute_returns_and_advantage(last_values=th.from_numpy(last_values), dones=dones)
        callback.update_locals(locals())
        callback.on_rollout_end()
        return True


class LeanVecNormalize(VecNormalize):
    """``VecNormalize`` with a leaner ``step_wait``: the same arithmetic as SB3's (results are
    bit-identical), without the per-step deep copy and with single-env moments taken directly."""

    @staticmethod
    def _update(rms, arr: np.ndarray) -> None:
        if arr.shape[0] == 1 and np.isfinite(arr).all():
            # np.mean/np.var over one row are that row and exactly 0
            rms.update_from_moments(arr[0], np.zeros_like(arr[0]), 1)
        else:
            rms.update(arr)

    def step_wait(self):
        if isinstance(self.obs_rms, dict):  # dict observations: SB3's own path
            return super().step_wait()
        obs, rewards, dones, infos = self.venv.step_wait()
        self.old_obs = obs
        self.old_reward = rewards
        if self.training and self.norm_obs:
            self._update(self.obs_rms, obs)
        obs = self.normalize_obs(obs)
        if self.training:
            self.returns = self.returns * self.gamma + rewards
            self._update(self.ret_rms, self.returns)
        rewards = self.normalize_reward(rewards)
        if dones.any():
            for idx in np.flatnonzero(dones):
                if "terminal_observation" in infos[idx]:
                    infos[idx]["terminal_observation"] = self.normalize_obs(infos[idx]["terminal_observation"])
            self.returns[dones] = 0
        return obs, rewards, dones, infos

    def normalize_obs(self, obs):
        if isinstance(obs, dict) or not self.norm_obs:
            return super().normalize_obs(obs)
        # SB3 deep-copies obs first; the expression below never writes into it
        return self._normalize_obs(obs, self.obs_rms).astype(np.float32)
