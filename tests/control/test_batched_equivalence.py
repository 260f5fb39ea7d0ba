"""The batched learner is SB3's PPO: from an SB3 model's initial weights and one SB3 rollout
buffer, one batched update with the same minibatch order gives SB3's updated weights; and
its own first rollout is the one FastPPO collects for the same body and seed."""

import copy

import numpy as np
import pytest
import torch

from aiea_service.control.batched.learner import make_optimizer, ppo_update
from aiea_service.control.batched.nets import StackedActorCritic, group_dims
from aiea_service.control.batched.trainer import GroupTrainer, template_model
from aiea_service.control.ppo import PPOSettings, build_model
from aiea_service.tasks import get_task

BODY = np.array([[3, 3, 3], [3, 0, 3], [4, 0, 4]])
OTHER = np.array([[4, 3, 3, 1, 3], [3, 3, 0, 3, 4], [1, 0, 0, 0, 3], [3, 0, 0, 0, 3], [3, 0, 0, 0, 4]])
SETTINGS = PPOSettings(n_steps=64, n_minibatches=4, n_epochs=2, rollout="numpy")


def _sb3_update(settings):
    model, _ = build_model("Walker-v0", BODY, settings, seed=3)
    for group in model.policy.optimizer.param_groups:
        group["eps"] = 1e-5  # SB3 MlpPolicy's Adam eps (build_model's fused Adam currently drops it)
    seen = {}
    train = model.train

    def capture():
        seen["before"] = copy.deepcopy(model.policy)
        seen["buffer"] = copy.deepcopy(model.rollout_buffer)
        np.random.seed(99)  # the minibatch permutations SB3's buffer draws
        train()

    model.train = capture
    model.learn(total_timesteps=settings.n_steps * settings.n_envs)
    return seen["before"], seen["buffer"], model.policy


@pytest.fixture(scope="module")
def sb3_update():
    """(initial policy, rollout buffer, updated policy) of one SB3 update, orders from seed 99."""
    return _sb3_update(SETTINGS)


def _batch(buf, dims, g):
    def pad(arr, width):
        out = np.zeros((g, arr.shape[0], width), np.float32)
        out[:, :, : arr.shape[1]] = arr
        return torch.as_tensor(out)

    flat = {k: getattr(buf, k)[:, 0] for k in ("observations", "actions", "values", "log_probs", "advantages", "returns")}
    return {"obs": pad(flat["observations"], dims.obs_pad), "actions": pad(flat["actions"], dims.act_pad),
            **{k: torch.as_tensor(np.repeat(flat[k][None, :], g, axis=0))
               for k in ("values", "log_probs", "advantages", "returns")}}


def test_one_update_matches_sb3(sb3_update):
    before, buf, after = sb3_update
    spec = get_task("Walker-v0")
    other = template_model(2 + 2 * 36, 25, SETTINGS, seed=5).policy  # a companion in slot 1
    d, a = before.observation_space.shape[0], before.action_space.shape[0]
    dims = group_dims(spec, [BODY, OTHER], [d, 2 + 2 * 36], [a, 25], SETTINGS.hidden)
    net = StackedActorCritic(dims)
    net.load_from(0, before)
    net.load_from(1, other)
    opt = make_optimizer(net.parameters(), SETTINGS)
    batch = _batch(buf, dims, 2)
    n = SETTINGS.n_steps
    rs = np.random.RandomState(99)
    orders = [np.stack([p, np.random.default_rng(e).permutation(n)]) for e, p in
              enumerate(rs.permutation(n) for _ in range(SETTINGS.n_epochs))]
    ppo_update(net, opt, torch.as_tensor(dims.action_mask()[:, None, :]), batch, orders, SETTINGS)
    mine = copy.deepcopy(before)
    net.store_into(0, mine)
    moved = 0.0
    for (name, p_sb3), p_mine, p0 in zip(after.named_parameters(), mine.parameters(), before.parameters()):
        assert torch.allclose(p_mine, p_sb3, rtol=0, atol=1e-6), (name, (p_mine - p_sb3).abs().max())
        moved = max(moved, float((p_sb3 - p0).detach().abs().max()))
    assert moved > 1e-4  # the update really moved the weights


@pytest.mark.parametrize("n_envs", [1, 2])
def test_first_rollout_is_fastppos(sb3_update, n_envs):
    settings = SETTINGS if n_envs == 1 else PPOSettings(n_steps=32, n_minibatches=4, n_epochs=1, n_envs=n_envs,
                                                        rollout="numpy")
    buf = sb3_update[1] if n_envs == 1 else _sb3_update(settings)[1]
    tr = GroupTrainer("Walker-v0", [OTHER, BODY], [5, 3], settings)
    tr.update()
    g, d, a = 1, buf.observations.shape[-1], buf.actions.shape[-1]
    assert np.array_equal(tr.buf.obs[0, g, :, :d], buf.observations[0])  # the first (reset) observation
    for name, mine, theirs, tol in (("obs", tr.buf.obs[:, g, :, :d], buf.observations, 1e-4),
                                    ("actions", tr.buf.actions[:, g, :, :a], buf.actions, 1e-4),
                                    ("rewards", tr.buf.rewards[:, g], buf.rewards, 1e-4),
                                    ("values", tr.buf.values[:, g], buf.values, 1e-5),
                                    ("log_probs", tr.buf.log_probs[:, g], buf.log_probs, 1e-4),
                                    ("advantages", tr.buf.advantages[:, g], buf.advantages, 1e-4)):
        assert np.allclose(mine, theirs, rtol=0, atol=tol), (name, np.abs(mine - theirs).max())
    assert not tr.buf.actions[:, g, :, a:].any()  # padded action dims stay zero
