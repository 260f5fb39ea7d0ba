"""The fast PPO path (FastPPO, NumpyPolicy, LeanVecNormalize): same policy maths as SB3's torch
policy, same rollout-buffer contents as SB3's collect_rollouts for the same noise, bit-identical
normalisation, deterministic per seed. Plumbing only, never learning progress."""

import json

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from aiea_service.control.fast_ppo import FastPPO, LeanVecNormalize, NumpyPolicy
from aiea_service.control.ppo import PPOSettings, _deterministic_actor, build_model, load_policy, train_body
from aiea_service.demo import demo_body
from aiea_service.envs.vec_env import BatchedVecEnv
from aiea_service.tasks.rollout import rollout

BODY = np.array([[3, 3, 3], [3, 0, 3], [4, 0, 4]])
TINY = dict(updates=1, eval_every=1, n_steps=16, n_minibatches=2)


def _perturbed(model, seed=0):
    """Random weights and log_std (not the initialisation's zeros and orthogonal layers)."""
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.policy.parameters():
            p.add_(0.3 * torch.randn(p.shape, generator=g))
    return model


@pytest.mark.parametrize("hidden", [(64, 64), (32,)])
def test_numpy_policy_matches_the_torch_policy(hidden):
    model, _ = build_model("Walker-v0", demo_body(), PPOSettings(hidden=hidden), seed=1)
    policy = _perturbed(model).policy
    assert NumpyPolicy.supports(policy)
    net = NumpyPolicy.from_sb3(policy)
    obs = np.random.default_rng(0).normal(0, 2, (257, policy.observation_space.shape[0])).astype(np.float32)
    noise = np.random.default_rng(1).standard_normal((257, net.n_actions), dtype=np.float32)
    actions, values, log_probs = net.sample(obs, noise)
    with torch.no_grad():
        t_obs = torch.as_tensor(obs)
        dist = policy.get_distribution(t_obs)
        t_mean = dist.distribution.mean.numpy()
        t_values = policy.predict_values(t_obs).numpy()[:, 0]
        t_log_probs = dist.log_prob(torch.as_tensor(actions)).numpy()
        t_values_eval, t_lp_eval, _ = policy.evaluate_actions(t_obs, torch.as_tensor(actions))
    for got in (actions, values, log_probs, *net.mean_value(obs), net.mean(obs), net.value(obs)):
        assert got.dtype == np.float32
    np.testing.assert_allclose(net.mean(obs), t_mean, rtol=0, atol=1e-5)
    np.testing.assert_allclose(net.mean_value(obs)[0], t_mean, rtol=0, atol=1e-5)
    np.testing.assert_allclose(actions, t_mean + np.exp(net.log_std) * noise, rtol=0, atol=1e-5)
    np.testing.assert_allclose(values, t_values, rtol=0, atol=1e-5)
    np.testing.assert_allclose(net.value(obs), t_values, rtol=0, atol=1e-5)
    np.testing.assert_allclose(log_probs, t_log_probs, rtol=1e-6, atol=1e-5)
    np.testing.assert_allclose(log_probs, t_lp_eval.numpy(), rtol=1e-6, atol=1e-5)  # what train() will see
    np.testing.assert_allclose(values, t_values_eval.numpy()[:, 0], rtol=0, atol=1e-5)


def test_unsupported_policies_fall_back_to_sb3():
    venv = BatchedVecEnv("Walker-v0", BODY, 1, action_offset=1.0)
    model = FastPPO("MlpPolicy", venv, n_steps=16, batch_size=16, use_sde=True, seed=0, device="cpu")
    assert not NumpyPolicy.supports(model.policy)
    model.learn(16)  # SB3's own collect_rollouts
    assert model.num_timesteps == 16 and model.rollout_buffer.full


class _FixedNoise:
    """Stands in for FastPPO's generator: hands out a fixed noise array."""

    def __init__(self, noise):
        self.noise = noise

    def standard_normal(self, shape, dtype):
        assert shape == self.noise.shape and dtype == np.float32
        return self.noise


def _forward_with(policy, noise):
    """A policy forward for SB3's collect_rollouts that takes the Gaussian noise from ``noise``
    in turn, and the numbers from NumpyPolicy (whose match with torch is tested above): the
    two collections then see the same actions to the bit, so any difference is plumbing (the
    normalised observations magnify float32 rounding differences in a few steps)."""
    steps, net = iter(noise), NumpyPolicy.from_sb3(policy)

    def forward(obs, deterministic=False):
        out = net.sample(obs.numpy(), next(steps))
        return tuple(torch.as_tensor(x) for x in out)

    return forward


@pytest.mark.parametrize("n_envs", [1, 3])
def test_fast_collection_fills_the_buffer_as_sb3_does(n_envs):
    """Same weights, same noise: FastPPO's buffer equals SB3's collect_rollouts' (time-limit
    bootstraps, episode starts, GAE included; episodes of 10 steps end inside the rollout)."""
    n_steps = 24
    models = []
    for algo, norm_cls in ((PPO, VecNormalize), (FastPPO, LeanVecNormalize)):
        venv = BatchedVecEnv("Walker-v0", BODY, n_envs, action_offset=1.0, max_episode_steps=10)
        venv.seed(4)
        model = algo("MlpPolicy", norm_cls(venv, gamma=0.99), n_steps=n_steps, batch_size=n_steps * n_envs,
                     seed=2, device="cpu", policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[64, 64]),
                                                             activation_fn=torch.nn.Tanh))
        models.append(model)
    ref, fast = models
    fast.policy.load_state_dict(_perturbed(ref).policy.state_dict())
    noise = np.random.default_rng(3).standard_normal((n_steps, n_envs, 7), dtype=np.float32)
    ref.policy.forward = _forward_with(ref.policy, noise)
    fast._noise_rng = _FixedNoise(noise)
    for m in models:
        m.train = lambda: None  # collection only
        m.learn(n_steps * n_envs)
    a, b = ref.rollout_buffer, fast.rollout_buffer
    assert b.full and b.pos == a.pos == n_steps and fast.num_timesteps == ref.num_timesteps
    assert a.episode_starts.sum() == 3 * n_envs  # starts at 0, 10, 20: the rollout crossed episode ends
    for name in ("observations", "actions", "episode_starts", "values", "log_probs"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        np.testing.assert_array_equal(y, x, err_msg=name)
    # rewards carry the time-limit bootstrap gamma * V(terminal obs), SB3's from its torch critic
    for name in ("rewards", "advantages", "returns"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.shape == y.shape, name
        np.testing.assert_allclose(y, x, rtol=1e-5, atol=1e-5, err_msg=name)
    np.testing.assert_array_equal(fast.env.obs_rms.mean, ref.env.obs_rms.mean)


@pytest.mark.parametrize("n_envs", [1, 3])
def test_lean_vec_normalize_is_bit_identical_to_sb3(n_envs):
    envs = []
    for cls in (VecNormalize, LeanVecNormalize):
        venv = BatchedVecEnv("Walker-v0", BODY, n_envs, action_offset=1.0, max_episode_steps=9)
        venv.seed(0)
        envs.append(cls(venv, gamma=0.99, clip_obs=10.0))
    ref, lean = envs
    np.testing.assert_array_equal(ref.reset(), lean.reset())
    acts = np.random.default_rng(0).uniform(-0.4, 0.6, (40, n_envs, 7)).astype(np.float32)
    ends = 0
    for a in acts:
        (o1, r1, d1, i1), (o2, r2, d2, i2) = ref.step(a), lean.step(a)
        for x, y in ((o1, o2), (r1, r2), (d1, d2)):
            assert x.dtype == y.dtype
            np.testing.assert_array_equal(x, y)
        for x, y in zip(i1, i2):
            assert x.keys() == y.keys()
            if "terminal_observation" in x:
                ends += 1
                np.testing.assert_array_equal(x["terminal_observation"], y["terminal_observation"])
                assert y["terminal_observation"].dtype == np.float32
        np.testing.assert_array_equal(ref.get_original_obs(), lean.get_original_obs())
        np.testing.assert_array_equal(ref.returns, lean.returns)
    assert ends == 4 * n_envs
    for x, y in ((ref.obs_rms, lean.obs_rms), (ref.ret_rms, lean.ret_rms)):
        np.testing.assert_array_equal(x.mean, y.mean)
        np.testing.assert_array_equal(x.var, y.var)
        assert x.count == y.count


def test_evaluation_actor_equals_predict():
    model, _ = build_model("Walker-v0", demo_body(), PPOSettings(), seed=0)
    _perturbed(model)
    obs = np.random.default_rng(5).normal(0, 3, (1, model.observation_space.shape[0])).astype(np.float32)
    actor = _deterministic_actor(model)
    for k in range(20):
        o = obs * (k + 1) / 7
        np.testing.assert_array_equal(actor(o), model.predict(o, deterministic=True)[0])


def _params(model):
    return [p.detach().numpy().copy() for p in model.policy.parameters()]


@pytest.mark.slow  # real PPO, twice
@pytest.mark.parametrize("fast", [True, False])
def test_a_fixed_seed_gives_a_fixed_training(fast):
    s = PPOSettings(**TINY, fast_collect=fast, fused_adam=fast)
    a = train_body("Walker-v0", BODY, s, seed=7)
    b = train_body("Walker-v0", BODY, s, seed=7)
    c = train_body("Walker-v0", BODY, s, seed=8)
    assert a.fitness == b.fitness and np.array_equal(a.actions, b.actions)
    (ma, sa), (mb, sb) = load_policy(a.policy), load_policy(b.policy)  # the zips differ by timestamps only
    assert all(np.array_equal(x, y) for x, y in zip(_params(ma), _params(mb)))
    assert np.array_equal(sa["mean"], sb["mean"]) and np.array_equal(sa["var"], sb["var"])
    assert not np.array_equal(a.actions, c.actions)
    res = rollout("Walker-v0", [BODY], [a.actions.astype(np.float64)])
    assert res.returns[0] == a.fitness  # a* replay reproduces the fitness exactly, on either path


def test_fast_path_is_the_default_and_sb3_trains():
    assert PPOSettings().fast_collect and PPOSettings().fused_adam
    model, norm = build_model("Walker-v0", BODY, PPOSettings(n_steps=16, n_minibatches=2), seed=0)
    assert type(model) is FastPPO and type(norm) is LeanVecNormalize
    assert model.policy.optimizer.defaults["fused"] is True
    before = _params(model)
    calls = []
    train = model.train
    model.train = lambda: (calls.append(1), train())[1]
    model.learn(32)
    assert len(calls) == 2 and model.num_timesteps == 32  # SB3's train() after each rollout
    assert any(not np.array_equal(x, y) for x, y in zip(before, _params(model)))
    m2, n2 = build_model("Walker-v0", BODY, PPOSettings(fast_collect=False, fused_adam=False), seed=0)
    assert type(m2) is PPO and type(n2) is VecNormalize and not m2.policy.optimizer.defaults.get("fused")


def test_noise_stream_is_seeded_and_not_saved():
    a, _ = build_model("Walker-v0", BODY, PPOSettings(n_steps=16, n_minibatches=2), seed=3)
    b, _ = build_model("Walker-v0", BODY, PPOSettings(n_steps=16, n_minibatches=2), seed=3)
    assert a._noise_rng.standard_normal(4).tolist() == b._noise_rng.standard_normal(4).tolist()
    assert "_noise_rng" in a._excluded_save_params()


@pytest.mark.slow  # a PPO benchmark through the CLI
def test_bench_ppo_cli_json(capsys):
    from aiea_service.cli import main

    assert main(["bench", "ppo", "--task", "Walker-v0", "--envs", "2", "--updates", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("env_steps_per_s", "updates", "envs", "cpu_s", "split_ms_per_env_step", "path"):
        assert key in out
    assert out["envs"] == 2 and out["updates"] == 1 and out["env_steps"] == 256 and out["path"] == "fast"
    assert out["env_steps_per_s"] > 0 and set(out["split_s"]) == {"simulator", "policy", "other", "training"}
    assert main(["bench", "ppo", "--updates", "1", "--stock", "--json"]) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["path"] == "stock"
