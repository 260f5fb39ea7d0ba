"""Adam for the stacked learner without ``torch.optim``'s per-step Python: the same fused kernel.

``torch.optim.Adam(fused=True)`` ends in ``torch._foreach_add_`` on the step counts and one
``torch._fused_adam_`` call; around them its ``step`` regroups the tensors by device and
dtype, checks state and enters a profiler scope, and ``zero_grad`` walks the parameters:
about 1 ms per minibatch here, a third of a single body's update (16 minibatches of 32
samples). ``LeanAdam`` keeps the state once and makes the same two calls, so the arithmetic
is the fused kernel's, bit for bit (tests/control/test_lean_adam.py).
"""

from __future__ import annotations


class LeanAdam:
    """Adam (betas 0.9/0.999, no weight decay, no amsgrad) over ``params`` with the fused CPU kernel.

    ``param_groups[0]["lr"]`` is read at every step, as torch's optimizers read theirs.
    """

    def __init__(self, params: list, lr: float, eps: float):
        import torch

        self.params = list(params)
        self.param_groups = [{"lr": lr, "eps": eps, "betas": (0.9, 0.999)}]
        self.exp_avgs = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in self.params]
        self.exp_avg_sqs = [torch.zeros_like(p, memory_format=torch.preserve_format) for p in self.params]
        self.steps = [torch.tensor(0.0, dtype=torch.float32) for _ in self.params]

    def zero_grad(self) -> None:
        for p in self.params:
            p.grad = None

    def step(self) -> None:
        import torch

        group = self.param_groups[0]
        beta1, beta2 = group["betas"]
        grads = [p.grad for p in self.params]
        with torch.no_grad():
            torch._foreach_add_(self.steps, 1)
            torch._fused_adam_(self.params, grads, self.exp_avgs, self.exp_avg_sqs, [], self.steps,
                               amsgrad=False, lr=group["lr"], beta1=beta1, beta2=beta2, weight_decay=0.0,
                               eps=group["eps"], maximize=False, grad_scale=None, found_inf=None)
