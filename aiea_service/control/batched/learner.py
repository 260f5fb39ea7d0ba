"""The PPO update of a group: SB3's ``PPO.train()`` loss for every body at once.

Per body and minibatch, as SB3 2.x computes it: advantages normalised within the minibatch
(unbiased std, + 1e-8), ratio of new to old probabilities, clipped surrogate, value loss on
the clipped value change (``clip_range_vf``), entropy bonus of the diagonal Gaussian, then
the gradient norm of that body's parameters clipped to ``max_grad_norm`` (one norm per body,
as ``clip_grad_norm_`` over one policy's parameters) and an Adam step. The loss of the group
is the sum of the bodies' losses: the bodies share no parameter, so each body's gradient is
exactly its own loss's. Adam is elementwise, so one Adam over the stacked tensors is G
independent Adams (each body's moments and step count are its own slices).

``settings.flavor == "evogym"``: the PPO EvoGym 1.0 trained with (its port of ikostrikov's
pytorch-a2c-ppo-acktr, ``algo/ppo.py``), which differs from SB3's in five places:

1. the value loss is the elementwise max of the clipped and unclipped squared errors
   (``use_clipped_value_loss``), where SB3 takes only the clipped one;
2. and it carries a factor 0.5 (``0.5 * max(...).mean()``, then times ``vf_coef``);
3. advantages are normalised once over the whole rollout batch (std + 1e-5), not per
   minibatch (std + 1e-8);
4. the heads' initial gains: the Gaussian mean head is orthogonal with gain 1 (SB3: 0.01) and
   the value head gain sqrt(2) (SB3: 1); hidden layers are sqrt(2) in both
   (``trainer.template_model`` rescales SB3's orthogonal draw, so a body's init stays its seed's);
5. a linear learning-rate decay, ``lr * (1 - j / H)`` set before update j (``update_linear_schedule``),
   H being EvoGym 1.0's ``num_env_steps`` = 1e7 over the env steps of one update (78,125
   updates with 1 env: at 500 updates the rate has fallen by 0.6 %, as the authors ran it).

What is the same: clip 0.1 of ratio and value, entropy bonus, one gradient norm over the
policy's parameters, Adam eps 1e-5, reward and observation normalisation, GAE. One thing
differs outside the learner and is *not* changed here: EvoGym 1.0 ran without
``use_proper_time_limits``, so a time-limit truncation ended the return without the critic's
bootstrap that this rollout (as SB3) adds.
"""

from __future__ import annotations

import math

import numpy as np

_HALF_LOG_2PI = 0.5 * math.log(2 * math.pi)
EVOGYM_NUM_ENV_STEPS = 10_000_000  # EvoGym 1.0's --num-env-steps: the horizon of its linear LR decay


def lr_decay_horizon(settings) -> int:
    """Updates over which the ``evogym`` flavour's learning rate falls linearly to 0."""
    return max(1, EVOGYM_NUM_ENV_STEPS // (settings.n_steps * settings.n_envs))


def learning_rate(settings, update: int) -> float:
    """The learning rate of 0-based update ``update`` (constant under ``sb3``)."""
    if settings.flavor != "evogym":
        return settings.learning_rate
    return settings.learning_rate - settings.learning_rate * (update / float(lr_decay_horizon(settings)))


def set_learning_rate(optimizer, lr: float) -> None:
    for group in optimizer.param_groups:
        group["lr"] = lr


def make_optimizer(params: list, settings):
    import torch

    kwargs = dict(lr=settings.learning_rate, eps=1e-5)  # SB3 MlpPolicy's Adam eps
    if settings.fused_adam and params[0].device.type == "cpu":
        from .adam import LeanAdam  # torch's fused Adam kernel without torch.optim's per-step Python

        return LeanAdam(params, **kwargs)
    return torch.optim.Adam(params, **kwargs)


def minibatch_loss(net, mask, obs, actions, old_values, old_log_prob, advantages, returns, settings):
    """Per-body loss (G,) of one minibatch (tensors (G, B, ...))."""
    import torch

    mean, values = net.forward(obs)
    log_std = net.log_std  # (G, 1, A)
    # Diagonal-Gaussian log-density with per-body terms computed once per body: padded dims
    # have action 0 and mean exactly 0 (zero head weights), so their z is 0 without a mask;
    # the log-std terms of padded dims are masked out (of log-probability and entropy).
    z = (actions - mean) * torch.exp(-log_std)
    own_log_std = (log_std * mask).sum(dim=2)  # (G, 1)
    n_own = mask.sum(dim=2)
    log_prob = -0.5 * (z * z).sum(dim=2) - own_log_std - n_own * _HALF_LOG_2PI
    entropy = own_log_std + n_own * (0.5 + _HALF_LOG_2PI)  # (G, 1): the same for every sample
    evogym = settings.flavor == "evogym"
    if not evogym and advantages.shape[1] > 1:  # evogym: normalised over the whole batch (ppo_update)
        advantages = (advantages - advantages.mean(dim=1, keepdim=True)) / (advantages.std(dim=1, keepdim=True) + 1e-8)
    ratio = torch.exp(log_prob - old_log_prob)
    clip = settings.clip_range
    policy_loss = -torch.min(advantages * ratio, advantages * torch.clamp(ratio, 1 - clip, 1 + clip)).mean(dim=1)
    if settings.clip_range_vf is None:
        values_pred = values
    else:
        vf = settings.clip_range_vf
        values_pred = old_values + torch.clamp(values - old_values, -vf, vf)
    if evogym:  # a2c-ppo-acktr: 0.5 * max(unclipped, clipped) squared error
        value_loss = 0.5 * torch.max((values - returns) ** 2, (values_pred - returns) ** 2).mean(dim=1)
    else:
        value_loss = ((returns - values_pred) ** 2).mean(dim=1)
    entropy_loss = -entropy[:, 0]
    return policy_loss + settings.ent_coef * entropy_loss + settings.vf_coef * value_loss


def clip_grad_norms(params: list, max_norm: float) -> None:
    """Scale each body's gradients so that body's total norm is at most ``max_norm``."""
    import torch

    grads = [p.grad for p in params]
    g = grads[0].shape[0]
    norms = torch.stack([torch.linalg.vector_norm(x.reshape(g, -1), 2.0, dim=1) for x in grads], dim=1)
    total = torch.linalg.vector_norm(norms, 2.0, dim=1)  # (G,)
    coef = torch.clamp(max_norm / (total + 1e-6), max=1.0)
    for x in grads:
        x.mul_(coef.reshape((g,) + (1,) * (x.dim() - 1)))


def ppo_update(net, optimizer, mask, batch: dict, orders: list[np.ndarray], settings) -> None:
    """n_epochs x n_minibatches gradient steps. ``batch``: name -> (G, N, ...) tensors;
    ``orders``: one (G, N) permutation per epoch (each body's own minibatch order)."""
    import torch

    g, n = batch["advantages"].shape
    size = n // settings.n_minibatches
    rows = torch.arange(g, device=mask.device)[:, None]
    params = net.parameters()
    if settings.flavor == "evogym":  # once over each body's whole batch (a2c-ppo-acktr's PPO.update)
        # contiguous first: a strided (G, N) view would be reduced in another order than one body's row
        adv = batch["advantages"].contiguous()
        batch = {**batch, "advantages": (adv - adv.mean(dim=1, keepdim=True)) / (adv.std(dim=1, keepdim=True) + 1e-5)}
    for order in orders:
        idx_all = torch.as_tensor(order, device=mask.device)
        for start in range(0, n, size):
            idx = idx_all[:, start: start + size]
            mb = {k: v[rows, idx] for k, v in batch.items()}
            loss = minibatch_loss(net, mask, mb["obs"], mb["actions"], mb["values"], mb["log_probs"],
                                  mb["advantages"], mb["returns"], settings)
            optimizer.zero_grad()
            loss.sum().backward()
            clip_grad_norms(params, settings.max_grad_norm)
            optimizer.step()
