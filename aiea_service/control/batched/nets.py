"""G actor-critics with SB3 MlpPolicy's layout, stacked into (G, in, out) tensors.

Every body keeps its own weights; a layer of all G bodies is one ``baddbmm``. Observation
and action widths are padded to a size fixed by the task and the body size (``GroupDims``),
never by the companions, so a body's numbers do not depend on who it trains with. Padded
input columns and output units start at zero and get exactly zero gradients (their inputs
are zero, their log-probability terms are masked out), so Adam never moves them: each body's
live sub-network is the SB3 policy it was initialised from.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Per-body weight blocks are kept a multiple of this many float32 values: torch's elementwise
# CPU kernels run a vector loop and a scalar tail, so an element's rounding could depend on
# where it falls; with whole-vector blocks every weight of every body (Adam, clipping) takes
# the same path for any G. (tests/control/test_batched_independence.py checks the rest.)
ALIGN = 32
VALUE_PAD = ALIGN  # the value head's single output, padded to a whole block


def _round_up(n: int, k: int = ALIGN) -> int:
    return max(k, -(-int(n) // k) * k)


@dataclass(frozen=True)
class GroupDims:
    """Shapes of a group: per-body true sizes and the padded sizes all bodies share."""

    obs_dims: tuple[int, ...]
    n_actions: tuple[int, ...]
    obs_pad: int
    act_pad: int
    hidden: tuple[int, ...]

    @property
    def size(self) -> int:
        return len(self.obs_dims)

    def action_mask(self) -> np.ndarray:
        """(G, act_pad) float32, 1 where a body has that actuator."""
        m = np.zeros((self.size, self.act_pad), dtype=np.float32)
        for g, n in enumerate(self.n_actions):
            m[g, :n] = 1
        return m


def group_dims(spec, bodies: list[np.ndarray], obs_dims, n_actions, hidden) -> GroupDims:
    """Pad to the largest body of the body-size class (5x5 unless a body is larger), so the
    padded widths of a group of 5x5 bodies are the same whoever is in it."""
    from ...tasks.observe import component_width

    side = max([5] + [max(b.shape) for b in bodies])
    max_points = (side + 1) ** 2
    obs_max = sum(component_width(c, max_points) for c in spec.observation)
    return GroupDims(tuple(int(d) for d in obs_dims), tuple(int(n) for n in n_actions),
                     _round_up(obs_max), _round_up(side * side), tuple(int(h) for h in hidden))


def layer_names(n_hidden: int) -> list[str]:
    return ([f"pi{k}" for k in range(n_hidden)] + ["act"] + [f"vf{k}" for k in range(n_hidden)] + ["val"])


class StackedActorCritic:
    """Stacked weights ``w[name]`` (G, in, out), ``b[name]`` (G, 1, out) and ``log_std``
    (G, 1, act_pad), torch leaf tensors on ``device``, copied from SB3 ``ActorCriticPolicy``
    objects (separate actor and critic MLPs with tanh, diagonal Gaussian)."""

    def __init__(self, dims: GroupDims, device="cpu"):
        import torch

        self.dims, self.device = dims, torch.device(device)
        g, h = dims.size, dims.hidden
        self.names = layer_names(len(h))
        shapes = {}
        for branch in ("pi", "vf"):
            widths = [dims.obs_pad, *h]
            for k in range(len(h)):
                shapes[f"{branch}{k}"] = (widths[k], widths[k + 1])
        shapes["act"] = (h[-1], dims.act_pad)
        shapes["val"] = (h[-1], VALUE_PAD)
        self.w = {n: torch.zeros((g, *s), device=self.device) for n, s in shapes.items()}
        self.b = {n: torch.zeros((g, 1, s[1]), device=self.device) for n, s in shapes.items()}
        self.log_std = torch.zeros((g, 1, dims.act_pad), device=self.device)
        for t in self.parameters():
            t.requires_grad_(True)

    def parameters(self) -> list:
        out = []
        for n in self.names:
            out += [self.w[n], self.b[n]]
        return out + [self.log_std]

    # ------------------------------------------------------------------ SB3 <-> stacked
    @staticmethod
    def _sb3_layers(policy) -> dict:
        """name -> nn.Linear of an SB3 MlpPolicy."""
        pi = [m for m in policy.mlp_extractor.policy_net if hasattr(m, "weight")]
        vf = [m for m in policy.mlp_extractor.value_net if hasattr(m, "weight")]
        out = {f"pi{k}": m for k, m in enumerate(pi)}
        out.update({f"vf{k}": m for k, m in enumerate(vf)})
        out["act"], out["val"] = policy.action_net, policy.value_net
        return out

    def load_from(self, g: int, policy) -> None:
        """Copy SB3 policy ``policy``'s weights into slot g (zero padding)."""
        import torch

        with torch.no_grad():
            for n, m in self._sb3_layers(policy).items():
                out_w, in_w = m.weight.shape
                self.w[n][g].zero_()
                self.b[n][g].zero_()
                self.w[n][g, :in_w, :out_w] = m.weight.detach().T.to(self.device)
                self.b[n][g, 0, :out_w] = m.bias.detach().to(self.device)
            self.log_std[g].zero_()
            self.log_std[g, 0, : policy.log_std.shape[0]] = policy.log_std.detach().to(self.device)

    def store_into(self, g: int, policy) -> None:
        """Write slot g's live (unpadded) weights into SB3 policy ``policy``."""
        import torch

        with torch.no_grad():
            for n, m in self._sb3_layers(policy).items():
                out_w, in_w = m.weight.shape
                m.weight.copy_(self.w[n][g, :in_w, :out_w].T.cpu())
                m.bias.copy_(self.b[n][g, 0, :out_w].cpu())
            policy.log_std.copy_(self.log_std[g, 0, : policy.log_std.shape[0]].cpu())

    # ------------------------------------------------------------------ forward passes
    def forward(self, obs):
        """Torch forward (with autograd): obs (G, B, obs_pad) -> mean (G, B, act_pad), value (G, B)."""
        import torch

        n = len(self.dims.hidden)
        x = obs
        for k in range(n):
            x = torch.tanh(torch.baddbmm(self.b[f"pi{k}"], x, self.w[f"pi{k}"]))
        mean = torch.baddbmm(self.b["act"], x, self.w["act"])
        v = obs
        for k in range(n):
            v = torch.tanh(torch.baddbmm(self.b[f"vf{k}"], v, self.w[f"vf{k}"]))
        value = torch.baddbmm(self.b["val"], v, self.w["val"])[..., 0]
        return mean, value

    def numpy_policy(self) -> NumpyStackedPolicy:
        """A float32 numpy copy for rollout collection (weights of this moment)."""
        import torch

        with torch.no_grad():
            w = {n: t.detach().cpu().numpy().copy() for n, t in self.w.items()}
            b = {n: t.detach().cpu().numpy().copy() for n, t in self.b.items()}
            log_std = self.log_std.detach().cpu().numpy()[:, 0].copy()
        return NumpyStackedPolicy(w, b, log_std, self.dims)


_LOG_SQRT_2PI_F32 = np.float32(np.log(np.sqrt(2 * np.pi)))


class NumpyStackedPolicy:
    """Rollout-time forward pass of all bodies in numpy float32, actor and critic fused into
    one MLP (concatenated first layer, block-diagonal after): three stacked matmuls a step."""

    def __init__(self, w: dict, b: dict, log_std: np.ndarray, dims: GroupDims):
        self.dims = dims
        n, a = len(dims.hidden), dims.act_pad
        layers = []
        for k in range(n):
            wp, wv = w[f"pi{k}"], w[f"vf{k}"]
            if k == 0:
                wk = np.concatenate([wp, wv], axis=2)
            else:
                wk = np.zeros((dims.size, wp.shape[1] + wv.shape[1], wp.shape[2] + wv.shape[2]), dtype=np.float32)
                wk[:, : wp.shape[1], : wp.shape[2]] = wp
                wk[:, wp.shape[1]:, wp.shape[2]:] = wv
            layers.append((wk, np.concatenate([b[f"pi{k}"], b[f"vf{k}"]], axis=2)))
        hp, hv = w["act"].shape[1], w["val"].shape[1]
        head = np.zeros((dims.size, hp + hv, a + 1), dtype=np.float32)
        head[:, :hp, :a] = w["act"]
        head[:, hp:, a] = w["val"][:, :, 0]
        hb = np.concatenate([b["act"], b["val"][:, :, :1]], axis=2)
        self.layers, self.head = layers, (head, hb)
        self.mask = dims.action_mask()[:, None, :]  # (G, 1, A)
        self.std = np.exp(log_std)[:, None, :]  # (G, 1, A)
        self._two_var = np.float32(2) * (self.std * self.std)
        self._log_scale = np.log(self.std)

    def mean_value(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """obs (G, E, obs_pad) float32 -> mean actions (G, E, act_pad), values (G, E)."""
        x = obs
        for w, b in self.layers:
            x = np.tanh(np.matmul(x, w) + b)
        w, b = self.head
        x = np.matmul(x, w) + b
        a = self.dims.act_pad
        return x[..., :a], x[..., a]

    def sample(self, obs: np.ndarray, noise: np.ndarray):
        """(actions, values, log_probs) with actions = mean + std * noise (padded dims stay 0:
        their mean and noise are 0); log-probabilities summed over each body's own actuators."""
        mean, values = self.mean_value(obs)
        actions = mean + self.std * noise
        terms = -((actions - mean) ** 2) / self._two_var - self._log_scale - _LOG_SQRT_2PI_F32
        return actions, values, (terms * self.mask).sum(axis=2)
