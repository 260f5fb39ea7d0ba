"""LeanAdam is torch's fused Adam, bit for bit: the same kernel without torch.optim's per-step Python."""

import torch

from aiea_service.control.batched.adam import LeanAdam


def _params(seed: int) -> list:
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(3, 96, 64, generator=g).requires_grad_(True), torch.randn(3, 1, 64, generator=g)
            .requires_grad_(True), torch.randn(3, 1, 32, generator=g).requires_grad_(True)]


def test_lean_adam_matches_torchs_fused_adam_bit_for_bit_over_many_steps():
    a, b = _params(0), _params(0)
    ref = torch.optim.Adam(a, lr=2.5e-4, eps=1e-5, fused=True)
    lean = LeanAdam(b, lr=2.5e-4, eps=1e-5)
    g = torch.Generator().manual_seed(1)
    for step in range(30):
        grads = [torch.randn(p.shape, generator=g) for p in a]
        if step == 20:  # a learning-rate change is read at the next step, as torch reads param_groups
            ref.param_groups[0]["lr"] = 1e-4
            lean.param_groups[0]["lr"] = 1e-4
        for opt, ps in ((ref, a), (lean, b)):
            opt.zero_grad()
            for p, gr in zip(ps, grads):
                p.grad = gr.clone()
            opt.step()
    for x, y in zip(a, b):
        assert torch.equal(x, y)
    for p, m, v in zip(a, lean.exp_avgs, lean.exp_avg_sqs):
        assert torch.equal(ref.state[p]["exp_avg"], m) and torch.equal(ref.state[p]["exp_avg_sq"], v)


def test_zero_grad_clears_the_gradients():
    ps = _params(2)
    opt = LeanAdam(ps, lr=1e-3, eps=1e-5)
    (sum(p.sum() for p in ps)).backward()
    opt.zero_grad()
    assert all(p.grad is None for p in ps)
