"""The batched learner's ``evogym`` flavour is EvoGym 1.0's PPO (a2c-ppo-acktr), and a stored
run without the setting reads as ``sb3``."""

import math

import numpy as np
import pytest
import torch

from aiea_service.config import RunConfig, stored_config
from aiea_service.control.batched.learner import learning_rate, lr_decay_horizon, minibatch_loss, ppo_update
from aiea_service.control.batched.nets import GroupDims, StackedActorCritic
from aiea_service.control.batched.trainer import template_model
from aiea_service.control.ppo import PPOSettings

EVOGYM = PPOSettings(flavor="evogym", engine="batched")


def _net_and_batch(n=16, d=6, a=3, seed=0):
    rng = np.random.default_rng(seed)
    dims = GroupDims((d,), (a,), 32, 32, (64, 64))
    net = StackedActorCritic(dims)
    with torch.no_grad():
        for p in net.parameters():
            p.copy_(torch.as_tensor(rng.normal(0, 0.2, size=p.shape).astype(np.float32)))
        for name in ("pi0", "vf0"):
            net.w[name][:, d:] = 0
        net.w["act"][:, :, a:] = 0
        net.b["act"][:, :, a:] = 0
        net.log_std[:, :, a:] = 0
    obs = np.zeros((1, n, 32), np.float32)
    obs[..., :d] = rng.normal(size=(1, n, d))
    actions = np.zeros((1, n, 32), np.float32)
    actions[..., :a] = rng.normal(size=(1, n, a))
    batch = {"obs": obs, "actions": actions, "values": rng.normal(size=(1, n)),
             "log_probs": rng.normal(size=(1, n)) - 4, "advantages": rng.normal(1, 2, size=(1, n)),
             "returns": rng.normal(size=(1, n))}
    batch = {k: torch.as_tensor(np.asarray(v, np.float32)) for k, v in batch.items()}
    return net, dims, batch


def _a2c_ppo_acktr_loss(net, dims, b, s):
    """algo/ppo.py of pytorch-a2c-ppo-acktr (use_clipped_value_loss=True), written as it is there,
    with the advantages already normalised by the caller (PPO.update does it before the epochs)."""
    a = dims.n_actions[0]
    mean, values = net.forward(b["obs"])
    dist = torch.distributions.Normal(mean[0, :, :a], net.log_std[0, 0, :a].exp())
    log_probs = dist.log_prob(b["actions"][0, :, :a]).sum(-1)
    entropy = dist.entropy().sum(-1).mean()
    ratio = torch.exp(log_probs - b["log_probs"][0])
    adv = b["advantages"][0]
    surr1 = ratio * adv
    surr2 = torch.clamp(ratio, 1.0 - s.clip_range, 1.0 + s.clip_range) * adv
    action_loss = -torch.min(surr1, surr2).mean()
    value_pred_clipped = b["values"][0] + (values[0] - b["values"][0]).clamp(-s.clip_range, s.clip_range)
    value_losses = (values[0] - b["returns"][0]).pow(2)
    value_losses_clipped = (value_pred_clipped - b["returns"][0]).pow(2)
    value_loss = 0.5 * torch.max(value_losses, value_losses_clipped).mean()
    return value_loss * s.vf_coef + action_loss - entropy * s.ent_coef


def test_evogym_loss_is_a2c_ppo_acktrs_and_differs_from_sb3s():
    net, dims, b = _net_and_batch()
    mask = torch.as_tensor(dims.action_mask()[:, None, :])
    adv = b["advantages"]
    normed = {**b, "advantages": (adv - adv.mean()) / (adv.std() + 1e-5)}
    args = lambda bb: (net, mask, bb["obs"], bb["actions"], bb["values"], bb["log_probs"],  # noqa: E731
                       bb["advantages"], bb["returns"])
    mine = minibatch_loss(*args(normed), EVOGYM)
    ref = _a2c_ppo_acktr_loss(net, dims, normed, EVOGYM)
    assert torch.allclose(mine[0], ref, rtol=1e-5, atol=1e-6)
    sb3 = minibatch_loss(*args(b), PPOSettings())
    assert abs(sb3[0].item() - mine[0].item()) > 1e-3


def test_evogym_normalises_advantages_over_the_whole_batch_not_the_minibatch():
    """Two minibatches whose advantages have different means: per-minibatch normalisation
    (sb3) removes the difference, whole-batch (evogym) keeps it, so the updates differ."""
    def step(settings):
        net, dims, b = _net_and_batch(n=16, seed=3)
        b["advantages"] = torch.cat([torch.full((1, 8), -1.0), torch.full((1, 8), 3.0)], dim=1) + \
            0.1 * torch.as_tensor(np.random.default_rng(5).normal(size=(1, 16)).astype(np.float32))
        opt = torch.optim.Adam(net.parameters(), lr=1e-3, eps=1e-5)
        s = PPOSettings(n_steps=16, n_minibatches=2, n_epochs=1, flavor=settings)
        ppo_update(net, opt, torch.as_tensor(dims.action_mask()[:, None, :]), b, [np.arange(16)[None]], s)
        return net.w["act"].detach().clone()

    # whole batch: the first minibatch's advantages stay negative, so its step pushes the other way
    assert not torch.allclose(step("sb3"), step("evogym"))


def test_evogym_heads_are_gain_1_and_sqrt2_from_the_same_orthogonal_draw():
    sb3 = template_model(20, 5, PPOSettings(), seed=4).policy
    evo = template_model(20, 5, EVOGYM, seed=4).policy
    with torch.no_grad():
        assert torch.allclose(evo.action_net.weight, sb3.action_net.weight / 0.01, rtol=1e-6)
        assert torch.allclose(evo.value_net.weight, sb3.value_net.weight * math.sqrt(2), rtol=1e-6)
        w = evo.action_net.weight  # (5, 64): orthonormal rows, gain 1
        assert torch.allclose(w @ w.T, torch.eye(5), atol=1e-5)
        for name, p in sb3.mlp_extractor.state_dict().items():  # hidden layers: sqrt(2) in both
            assert torch.equal(p, evo.mlp_extractor.state_dict()[name]), name
        assert torch.equal(sb3.log_std, evo.log_std)


def test_evogym_learning_rate_decays_linearly_over_evogym_1s_env_steps():
    assert lr_decay_horizon(EVOGYM) == 10_000_000 // 128  # 78,125 updates with one env
    assert learning_rate(EVOGYM, 0) == EVOGYM.learning_rate
    assert math.isclose(learning_rate(EVOGYM, 500), 2.5e-4 * (1 - 500 / 78125))
    four = PPOSettings(flavor="evogym", n_envs=4)
    assert math.isclose(learning_rate(four, 19531 // 2), 2.5e-4 * (1 - (19531 // 2) / 19531))
    assert learning_rate(PPOSettings(), 499) == 2.5e-4  # sb3: constant


def test_run_setting_is_stored_and_an_old_manifest_reads_as_sb3():
    old = {"task": "Walker-v0", "algorithm": "ga", "seed": 0, "pop_size": 4, "max_evals": 8, "ppo_engine": "batched"}
    assert stored_config(old).ppo_flavor == "sb3" and stored_config(old).error_reading == "column"
    cfg = RunConfig(task="Walker-v0", ppo_flavor="evogym", ppo_engine="batched")
    assert cfg.ppo_settings().flavor == "evogym"
    assert stored_config(cfg.model_dump()).ppo_flavor == "evogym"
    with pytest.raises(ValueError, match="needs ppo_engine 'batched'"):
        RunConfig(task="Walker-v0", ppo_flavor="evogym", ppo_engine="sb3")


def test_the_sb3_engine_refuses_the_evogym_flavour():
    from aiea_service.control.ppo import train_body

    with pytest.raises(ValueError, match="needs the batched engine"):
        train_body("Walker-v0", np.array([[3, 3, 3], [3, 0, 3], [3, 0, 3]]), EVOGYM)
