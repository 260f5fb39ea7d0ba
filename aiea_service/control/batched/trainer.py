"""Train G bodies of one task together (population-batched PPO); ``train_bodies`` is the API.

Each body gets what ``ppo.train_body`` gives it: the same SB3 policy initialisation (an SB3
``PPO`` built with the body's seed, whose weights are copied in), the same exploration-noise
stream (``numpy.random.default_rng(seed)``, FastPPO's), the same minibatch order
(``numpy.random.RandomState(seed).permutation``, what SB3's rollout buffer draws after its
seeding), the same VecNormalize semantics and PPO loss, and the same deterministic
evaluation episodes, fitness and a*. What is shared is only the work: one TaskBatch step for
all bodies' envs, one stacked forward pass, one batched update.
"""

from __future__ import annotations

import functools
import random
import time
from collections.abc import Callable

import numpy as np

from ..ppo import ACTION_OFFSET, PPOSettings, TrainingResult, _normalise, _policy_bytes, sb3_kwargs
from .kernel_rollout import KernelRollout, kernel_supported
from .learner import learning_rate, make_optimizer, ppo_update, set_learning_rate
from .nets import StackedActorCritic, group_dims
from .rollout import GroupBuffer, GroupEnv, collect

# From this many instances on the kernel rollout runs on the lanes, however empty the last block:
# measured CPU seconds per body-update (Walker-v0, random bodies, 2 Taichi threads) lanes against
# packed: 1 instance 0.094 vs 0.067, 3: 0.040 vs 0.054, 5: 0.029 vs 0.054, 10: 0.024 vs 0.051.
# (The numpy collection keeps the simulator's own rule, simulator.auto_layout.)
KERNEL_LANES_FROM = 3


def kernel_layout(g: int, e: int) -> str:
    """The kernel rollout's layout for g bodies of e envs: both give the same bits, so this is speed
    only. The lanes need every block to hold whole bodies (one thread steps and normalises a body)."""
    from ...sim.simd_layout import LANES

    return "simd" if g * e >= KERNEL_LANES_FROM and LANES % e == 0 else "packed"


@functools.cache
def _blas_controller():
    """threadpoolctl's view of the loaded BLAS libraries, made once (it reads /proc/self/maps:
    about 7 ms, a tenth of one body's update)."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


def template_model(obs_dim: int, n_actions: int, settings: PPOSettings, seed: int):
    """An SB3 ``PPO`` for one body, built as ``ppo.build_model`` builds it (so its initial
    weights are that training's) but without an env: it carries the body's spaces, its
    initial weights, and later its best weights to ``PPO.save``. SB3 seeds the global
    random, numpy and torch generators while building; their states are restored."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    from ...envs.gym_env import make_spaces

    obs_space, act_space = make_spaces(obs_dim, n_actions, ACTION_OFFSET)
    py_state, np_state = random.getstate(), np.random.get_state()
    try:
        with torch.random.fork_rng(devices=[]):
            model = PPO("MlpPolicy", None, **sb3_kwargs(settings, seed), _init_setup_model=False)
            model.observation_space, model.action_space, model.n_envs = obs_space, act_space, settings.n_envs
            model._setup_model()
    finally:
        random.setstate(py_state)
        np.random.set_state(np_state)
    model.set_logger(Logger(folder=None, output_formats=[]))
    if settings.flavor == "evogym":
        evogym_head_gains(model.policy)
    return model


def evogym_head_gains(policy) -> None:
    """a2c-ppo-acktr's head gains on SB3's init: SB3 draws each head orthogonal (Q) and scales
    it by 0.01 (action) and 1 (value); EvoGym 1.0 used gain 1 (``DiagGaussian.fc_mean``) and
    sqrt(2) (``MLPBase.critic_linear``). Rescaling keeps the body's own draw (its seed's), so
    the init still depends on nothing but the seed. Biases are 0 in both."""
    import math

    import torch

    with torch.no_grad():
        policy.action_net.weight.div_(0.01)
        policy.value_net.weight.mul_(math.sqrt(2.0))


class GroupTrainer:
    """The state of one group training; ``run`` does the whole schedule."""

    def __init__(self, task: str, bodies: list[np.ndarray], seeds: list[int], settings: PPOSettings,
                 device: str = "cpu", sim_arch: str | None = None):
        import torch

        from ...body import as_body
        from ...tasks import get_task

        settings.validate()
        if len(bodies) != len(seeds):
            raise ValueError(f"one seed per body: {len(bodies)} bodies, {len(seeds)} seeds")
        if not bodies:
            raise ValueError("train_bodies needs at least one body")
        torch.set_num_threads(settings.torch_threads)
        self.task, self.settings = task, settings
        self.spec = get_task(task)
        self.bodies = [as_body(b) for b in bodies]
        self.seeds = [int(s) for s in seeds]
        self.device = torch.device(device)
        arch = sim_arch or ("cuda" if self.device.type == "cuda" else "cpu")
        self.arch = arch
        self.g, self.e = len(bodies), settings.n_envs
        self.kernel = kernel_supported(task, settings, arch)
        self.env = GroupEnv(task, self.bodies, self.seeds, settings, arch=arch,
                            layout=kernel_layout(self.g, self.e) if self.kernel else None)
        self.dims = group_dims(self.spec, self.bodies, self.env.obs_dims, self.env.n_actions, settings.hidden)
        self.env.set_padding(self.dims.obs_pad, self.dims.act_pad)
        self.models = [template_model(d, a, settings, s)
                       for d, a, s in zip(self.dims.obs_dims, self.dims.n_actions, self.seeds)]
        self.net = StackedActorCritic(self.dims, self.device)
        for g, m in enumerate(self.models):
            self.net.load_from(g, m.policy)
        self.optimizer = make_optimizer(self.net.parameters(), settings)
        self.mask = torch.as_tensor(self.dims.action_mask()[:, None, :], device=self.device)
        self.noise_rngs = [np.random.default_rng(s) for s in self.seeds]  # FastPPO's noise stream
        self.order_rngs = [np.random.RandomState(s) for s in self.seeds]  # SB3's minibatch order
        self.buf = GroupBuffer(settings.n_steps, self.g, self.e, self.dims.obs_pad, self.dims.act_pad,
                               settings.gamma, settings.gae_lambda)
        self.last_obs = self.env.reset()
        self.collector = KernelRollout(self.env, self.dims, settings) if self.kernel else None
        self.last_starts = np.ones((self.g, self.e), dtype=bool)
        self.updates_done = 0
        self.clock = {"simulator": 0.0, "policy": 0.0, "collect": 0.0, "learner": 0.0, "eval": 0.0}

    # ------------------------------------------------------------------ training
    def _noise(self) -> np.ndarray:
        n, a = self.settings.n_steps, self.dims.act_pad
        out = np.zeros((n, self.g, self.e, a), np.float32)
        for g, rng in enumerate(self.noise_rngs):
            k = self.dims.n_actions[g]
            out[:, g, :, :k] = rng.standard_normal((n, self.e, k), dtype=np.float32)
        return out

    def update(self) -> None:
        """One PPO update of every body: a rollout, then n_epochs x n_minibatches steps."""
        # numpy's BLAS on one thread: its worker threads, woken for the batched passes, fought
        # Taichi's for the cores (measured: the first matmul after a kernel launch took 10.8 ms
        # instead of 0.2; one body's update 0.24 s wall with BLAS threads, 0.10 s without)
        with _blas_controller().limit(limits=1, user_api="blas"):
            self._update()

    def _update(self) -> None:
        import torch

        t0 = time.perf_counter()
        sim0 = self.env.sim_s
        if self.collector is not None:
            self.last_obs, self.last_starts = self.collector.collect(self.net, self.buf, self.last_obs,
                                                                     self.last_starts, self._noise(), self.clock)
        else:
            policy = self.net.numpy_policy()
            self.last_obs, self.last_starts = collect(self.env, policy, self.buf, self.last_obs, self.last_starts,
                                                      self._noise(), self.clock)
        self.clock["simulator"] += self.env.sim_s - sim0
        t1 = time.perf_counter()
        self.clock["collect"] += t1 - t0
        n = self.e * self.settings.n_steps
        orders = [np.stack([rng.permutation(n) for rng in self.order_rngs]) for _ in range(self.settings.n_epochs)]
        dev = self.device
        batch = {k: torch.as_tensor(self.buf.flat(k), device=dev)
                 for k in ("obs", "actions", "values", "log_probs", "advantages", "returns")}
        if self.settings.flavor == "evogym":  # linear decay, set before each update as a2c-ppo-acktr does
            set_learning_rate(self.optimizer, learning_rate(self.settings, self.updates_done))
        ppo_update(self.net, self.optimizer, self.mask, batch, orders, self.settings)
        self.updates_done += 1
        self.clock["learner"] += time.perf_counter() - t1

    # ------------------------------------------------------------------ evaluation
    def obs_stats(self, g: int):
        if not self.settings.normalize_obs:
            return None
        d = self.dims.obs_dims[g]
        return {"mean": self.env.obs_rms.mean[g, :d].copy(), "var": self.env.obs_rms.var[g, :d].copy()}

    def evaluate(self):
        """One deterministic episode per body (as ``ppo.evaluate``, all bodies in one
        TaskBatch); returns [(return, a* float32 (T, n), steps)] and the stats used."""
        from ...tasks.runner import TaskBatch
        from ..ppo import _deterministic_actor

        t0 = time.perf_counter()
        stats = [self.obs_stats(g) for g in range(self.g)]
        actors = []
        for g, m in enumerate(self.models):
            self.net.store_into(g, m.policy)
            actors.append(_deterministic_actor(m))
        tb = TaskBatch(self.task, self.bodies, seeds=list(self.seeds), arch=self.arch)
        obs = tb.reset()
        width = int(max(1, tb.n_actuators.max()))
        totals = [0.0] * self.g
        acts: list[list[np.ndarray]] = [[] for _ in range(self.g)]
        live = np.ones(self.g, dtype=bool)
        env_actions = np.zeros((self.g, width))
        for _ in range(self.spec.max_steps):
            for g in np.flatnonzero(live):
                d, k = self.dims.obs_dims[g], self.dims.n_actions[g]
                o = _normalise(obs[g: g + 1, :d], stats[g], self.settings.clip_obs).astype(np.float32)
                a = actors[g](o)
                ea = np.clip(np.asarray(a, dtype=np.float64) + ACTION_OFFSET, 0.6, 1.6).astype(np.float32)
                acts[g].append(ea[0])
                env_actions[g, :k] = ea[0].astype(np.float64)
            r = tb.step(env_actions)
            for g in np.flatnonzero(live):
                totals[g] += float(r.reward[g])
            obs = r.obs
            live &= ~(r.terminated | r.truncated)
            if not live.any():
                break
        self.clock["eval"] += time.perf_counter() - t0
        out = [(totals[g], np.asarray(acts[g], dtype=np.float32).reshape(len(acts[g]), -1), len(acts[g]))
               for g in range(self.g)]
        return out, stats

    def best_state(self, g: int) -> dict:
        return {k: v.detach().clone() for k, v in self.models[g].policy.state_dict().items()}

    # ------------------------------------------------------------------ the schedule
    def run(self, progress: Callable | None = None) -> list[TrainingResult]:
        s = self.settings
        updates = s.updates_for(self.spec.max_steps)
        w0, c0 = time.perf_counter(), time.process_time()
        best = [(-np.inf, None, None, None)] * self.g  # (return, a*, policy state, obs stats)
        history: list[list[tuple[int, float]]] = [[] for _ in range(self.g)]
        eval_steps = [0] * self.g
        train_wall = train_cpu = eval_wall = eval_cpu = 0.0
        for u in range(1, updates + 1):  # evaluation points computed as we go, never listed
            t0, c1 = time.perf_counter(), time.process_time()
            self.update()
            train_wall += time.perf_counter() - t0
            train_cpu += time.process_time() - c1
            if u % s.eval_every and u != updates:
                continue
            t0, c1 = time.perf_counter(), time.process_time()
            episodes, stats = self.evaluate()
            for g, (ret, acts, steps) in enumerate(episodes):
                eval_steps[g] += steps
                history[g].append((u, ret))
                if ret > best[g][0]:
                    best[g] = (ret, acts, self.best_state(g), stats[g])
            eval_wall += time.perf_counter() - t0
            eval_cpu += time.process_time() - c1
            if progress is not None:
                progress(u, updates, [float(b[0]) for b in best])
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
        results = []
        per_update = s.n_envs * s.n_steps
        for g, model in enumerate(self.models):
            ret, acts, state, stats = best[g]
            model.policy.load_state_dict(state)
            model.num_timesteps = updates * per_update
            timings = {  # the group's cost split evenly between its bodies
                "train_wall_s": train_wall / self.g, "train_cpu_s": train_cpu / self.g,
                "eval_wall_s": eval_wall / self.g, "eval_cpu_s": eval_cpu / self.g,
                "wall_s": wall / self.g, "cpu_s": cpu / self.g,
                "group_size": float(self.g), "group_wall_s": wall, "group_cpu_s": cpu,
            }
            results.append(TrainingResult(fitness=float(ret), actions=acts, policy=_policy_bytes(model, stats, s),
                                          env_steps=updates * per_update, updates=updates, evaluations=history[g],
                                          timings=timings, eval_env_steps=eval_steps[g]))
        return results


def train_bodies(task: str, bodies: list[np.ndarray], seeds: list[int], settings: PPOSettings = PPOSettings(),
                 device: str = "cpu", progress: Callable | None = None) -> list[TrainingResult]:
    """Train ``bodies`` (one task) together; return their ``TrainingResult`` in input order.

    Each body's result is what it would get training alone with the same seed (bit for bit:
    companions, group size and slot do not enter its arithmetic). ``progress(update,
    updates, best_per_body)`` is called after every evaluation round and may raise to cancel.
    ``device``: the torch device of the learner (the simulator uses Taichi's CUDA arch when
    it is a CUDA device).
    """
    if not bodies:
        return []
    return GroupTrainer(task, bodies, seeds, settings, device).run(progress)
