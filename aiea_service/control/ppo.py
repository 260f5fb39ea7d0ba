"""PPO training of one body (stable-baselines3 on the batched VecEnv).

Defaults (``control/ppo_config.py``, the one place they are defined) follow the EvoGym 1.0 release
the AIEA paper used (docs/evogym-physics.md §11): separate 64-64 tanh actor and critic, lr 2.5e-4,
clip 0.1 (value loss clipped too), 4 epochs, 4 minibatches, 128 steps per env, 1 env, gamma 0.99,
GAE lambda 0.95, entropy 0.01, value 0.5, grad norm 0.5, observation and reward normalisation. The policy acts in Box(-0.4, 0.6) and the
env adds 1 before clipping to [0.6, 1.6] (EvoGym 1.0's offset), so SB3's own clipping to the
action space never saturates the actuators. Training runs for ``updates`` PPO updates (the
authors use the task's episode length); a deterministic evaluation episode is run every
``eval_every`` updates and after the last one; fitness is the best evaluation return and a*
is that episode's action matrix.

Evaluation episodes apply float32-rounded actions, and a* is stored in float32: replaying a*
open loop therefore reproduces the recorded fitness exactly (the simulator is deterministic).

Speed (``PPOSettings.fast_collect``, ``fused_adam``, both on by default): rollouts are
collected by :class:`~aiea_service.control.fast_ppo.FastPPO` (the policy run in numpy, noise
from a seeded numpy generator, a leaner VecNormalize) and Adam uses torch's fused CPU kernel;
the gradient updates stay SB3's own ``PPO.train()``. With both off this is SB3's stock PPO.
Either way a fixed seed gives a fixed training (benchmarks/bench_ppo.py measures both).
"""

from __future__ import annotations

import io
import time
import zipfile
from dataclasses import asdict, dataclass, field

import numpy as np

from .ppo_config import DEFAULT_ENGINE, DEFAULT_FLAVOR, DEFAULT_ROLLOUT, PPO_FLAVORS, PPO_ROLLOUTS, PPOHyper

ACTION_OFFSET = 1.0
_H = PPOHyper()  # the hyperparameters' defaults, defined once (control/ppo_config.py)


@dataclass(frozen=True)
class PPOSettings:
    """What one training's learner reads: the run's PPO settings (``RunConfig.ppo_settings()``).

    The hyperparameters' defaults are :class:`~aiea_service.control.ppo_config.PPOHyper`'s and
    the engine's, rollout's and flavour's are RunConfig's (``ppo_config.DEFAULT_*``), so a
    PPOSettings made by hand trains what a new run trains. Tests and benchmarks that need the
    reference paths say so (``engine="sb3"``, ``rollout="numpy"``).
    """

    updates: int | None = None  # PPO updates; None = the task's episode length (authors' setting)
    n_envs: int = 1  # parallel copies of the body per training (authors' default 1)
    n_steps: int = 128  # steps per env per update
    n_epochs: int = _H.n_epochs
    n_minibatches: int = _H.n_minibatches
    learning_rate: float = _H.learning_rate
    clip_range: float = _H.clip_range
    clip_range_vf: float | None = _H.clip_range_vf
    gamma: float = _H.gamma
    gae_lambda: float = _H.gae_lambda
    ent_coef: float = _H.ent_coef
    vf_coef: float = _H.vf_coef
    max_grad_norm: float = _H.max_grad_norm
    hidden: tuple[int, ...] = _H.hidden
    normalize_obs: bool = _H.normalize_obs
    normalize_reward: bool = _H.normalize_reward
    clip_obs: float = _H.clip_obs
    eval_every: int = 50  # updates between deterministic evaluation episodes
    torch_threads: int = _H.torch_threads
    fast_collect: bool = _H.fast_collect  # sb3 engine: numpy-policy rollout collection (FastPPO) + LeanVecNormalize
    fused_adam: bool = _H.fused_adam  # torch's fused CPU Adam (same update rule, one kernel)
    engine: str = DEFAULT_ENGINE  # who trains: "sb3" (train_body, one body at a time) | "batched" (control.engine)
    # batched engine's rollout collection: "numpy" (a Python step loop, the reference) | "kernel" (the
    # whole rollout in one Taichi launch where the task has an in-kernel form, numpy elsewhere)
    rollout: str = DEFAULT_ROLLOUT
    # The batched learner's PPO: "sb3" (SB3 2.x's loss and init) or "evogym" (EvoGym 1.0's port of
    # pytorch-a2c-ppo-acktr: control/batched/learner.py lists the differences). Only the batched
    # engine has both; train_body is SB3's own.
    flavor: str = DEFAULT_FLAVOR

    def updates_for(self, task_max_steps: int) -> int:
        return int(self.updates) if self.updates else int(task_max_steps)

    def validate(self) -> None:
        if self.updates is not None and self.updates < 1:
            raise ValueError("updates must be >= 1")
        if self.n_envs < 1 or self.n_steps < 2 or self.n_epochs < 1 or self.n_minibatches < 1:
            raise ValueError("n_envs, n_epochs and n_minibatches must be >= 1, n_steps >= 2")
        if (self.n_envs * self.n_steps) % self.n_minibatches:
            raise ValueError("n_envs * n_steps must be divisible by n_minibatches")
        if self.eval_every < 1:
            raise ValueError("eval_every must be >= 1")
        if self.rollout not in PPO_ROLLOUTS:
            raise ValueError(f"rollout must be one of {', '.join(PPO_ROLLOUTS)}, not {self.rollout!r}")
        if self.flavor not in PPO_FLAVORS:
            raise ValueError(f"ppo flavor must be one of {', '.join(PPO_FLAVORS)}, not {self.flavor!r}")


@dataclass
class TrainingResult:
    fitness: float  # best deterministic evaluation return
    actions: np.ndarray  # a*: (T, n_actuators) float32, env space, env actuator order
    policy: bytes  # zip: SB3 model of the best checkpoint + its observation normalisation
    env_steps: int  # training env steps
    updates: int
    evaluations: list[tuple[int, float]] = field(default_factory=list)  # (update, return)
    timings: dict[str, float] = field(default_factory=dict)  # wall/cpu seconds by phase
    eval_env_steps: int = 0


def _normalise(obs: np.ndarray, stats, clip: float) -> np.ndarray:
    if stats is None:
        return obs
    return np.clip((obs - stats["mean"]) / np.sqrt(stats["var"] + 1e-8), -clip, clip)


def _deterministic_actor(model):
    """``obs (1, d) float32 -> action (1, n)``, the same numbers as ``model.predict(obs,
    deterministic=True)``: for a diagonal-Gaussian actor-critic the same torch modules on the
    same tensor, without building the action distribution (whose mean is the action)."""
    import torch
    from stable_baselines3.common.policies import BasePolicy

    from .fast_ppo import NumpyPolicy

    policy = model.policy
    if not NumpyPolicy.supports(policy):
        return lambda obs: model.predict(obs, deterministic=True)[0]
    low, high = policy.action_space.low, policy.action_space.high
    policy.set_training_mode(False)  # as predict() does (MlpPolicy has no dropout or batch norm)

    def act(obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            features = BasePolicy.extract_features(policy, torch.as_tensor(obs), policy.pi_features_extractor)
            mean = policy.action_net(policy.mlp_extractor.forward_actor(features))
        return np.clip(mean.numpy().reshape(-1, *policy.action_space.shape), low, high)

    return act


def evaluate(model, task: str, body: np.ndarray, obs_stats, clip_obs: float, seed: int | None = None):
    """One deterministic episode; returns (return, actions float32 (T, n), steps)."""
    from ..tasks.runner import TaskBatch

    tb = TaskBatch(task, [body], seeds=[seed])
    obs = tb.reset()[:, : tb.obs_dims[0]]
    total, acts = 0.0, []
    actor = _deterministic_actor(model)
    for _ in range(tb.spec.max_steps):
        action = actor(_normalise(obs, obs_stats, clip_obs).astype(np.float32))
        env_action = np.clip(np.asarray(action, dtype=np.float64) + ACTION_OFFSET, 0.6, 1.6).astype(np.float32)
        acts.append(env_action[0])
        r = tb.step(env_action.astype(np.float64))
        total += float(r.reward[0])
        obs = r.obs[:, : tb.obs_dims[0]]
        if r.terminated[0] or r.truncated[0]:
            break
    return total, np.asarray(acts, dtype=np.float32).reshape(len(acts), -1), len(acts)


def train_body(task: str, body: np.ndarray, settings: PPOSettings = PPOSettings(), seed: int = 0,
               progress=None) -> TrainingResult:
    """Train a controller for ``body`` with PPO; return its fitness, a* and best policy.

    ``progress(update, updates, best)`` is called after every evaluation (for live progress);
    it may raise to cancel the training.
    """
    from ..tasks import get_task

    settings.validate()
    if settings.flavor != "sb3":  # SB3's own PPO.train() has only SB3's loss
        raise ValueError(f"ppo flavor {settings.flavor!r} needs the batched engine (the sb3 engine is SB3's own PPO)")
    spec = get_task(task)
    updates = settings.updates_for(spec.max_steps)
    w0, c0 = time.perf_counter(), time.process_time()
    model, norm = build_model(task, body, settings, seed)
    best = (-np.inf, None, None)
    history: list[tuple[int, float]] = []
    timings = {"train_wall_s": 0.0, "train_cpu_s": 0.0, "eval_wall_s": 0.0, "eval_cpu_s": 0.0}
    eval_steps, done_updates = 0, 0
    per_update = settings.n_envs * settings.n_steps
    # lazily: every eval_every-th update and the last one (a list of 10^7 targets alone is ~800 MB)
    checkpoints = (min(t, updates) for t in range(settings.eval_every, updates + settings.eval_every, settings.eval_every))
    for target in checkpoints:
        t0, c1 = time.perf_counter(), time.process_time()
        model.learn(total_timesteps=(target - done_updates) * per_update, reset_num_timesteps=False)
        done_updates = target
        timings["train_wall_s"] += time.perf_counter() - t0
        timings["train_cpu_s"] += time.process_time() - c1
        t0, c1 = time.perf_counter(), time.process_time()
        stats = {"mean": norm.obs_rms.mean.copy(), "var": norm.obs_rms.var.copy()} if settings.normalize_obs else None
        ret, acts, steps = evaluate(model, task, body, stats, settings.clip_obs, seed=seed)
        eval_steps += steps
        history.append((target, ret))
        if ret > best[0]:
            best = (ret, acts, _policy_bytes(model, stats, settings))
        timings["eval_wall_s"] += time.perf_counter() - t0
        timings["eval_cpu_s"] += time.process_time() - c1
        if progress is not None:
            progress(target, updates, best[0])
    timings["wall_s"] = time.perf_counter() - w0
    timings["cpu_s"] = time.process_time() - c0
    return TrainingResult(fitness=float(best[0]), actions=best[1], policy=best[2],
                          env_steps=int(model.num_timesteps), updates=updates, evaluations=history,
                          timings=timings, eval_env_steps=eval_steps)


def sb3_kwargs(settings: PPOSettings, seed: int, fused: bool = False) -> dict:
    """SB3 ``PPO``'s constructor arguments for ``settings`` (after the policy name and env): the one
    spelling of them for ``build_model`` (train_body) and the batched learner's template model.
    Adam's eps is 1e-5 as EvoGym's (SB3 sets it only when optimizer_kwargs is None)."""
    import torch

    optimizer = dict(eps=1e-5, fused=True) if fused else dict(eps=1e-5)
    policy_kwargs = dict(net_arch=dict(pi=list(settings.hidden), vf=list(settings.hidden)),
                         activation_fn=torch.nn.Tanh, optimizer_kwargs=optimizer)
    return dict(learning_rate=settings.learning_rate, n_steps=settings.n_steps,
                batch_size=settings.n_envs * settings.n_steps // settings.n_minibatches, n_epochs=settings.n_epochs,
                gamma=settings.gamma, gae_lambda=settings.gae_lambda, clip_range=settings.clip_range,
                clip_range_vf=settings.clip_range_vf, ent_coef=settings.ent_coef, vf_coef=settings.vf_coef,
                max_grad_norm=settings.max_grad_norm, seed=seed, device="cpu", verbose=0, policy_kwargs=policy_kwargs)


def build_model(task: str, body: np.ndarray, settings: PPOSettings = PPOSettings(), seed: int = 0):
    """(SB3 PPO model, its VecNormalize) for one training, as ``train_body`` uses them.

    Sets torch's thread count to ``settings.torch_threads`` (process-wide, as torch has it).
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from ..envs.vec_env import BatchedVecEnv
    from .fast_ppo import FastPPO, LeanVecNormalize

    settings.validate()
    torch.set_num_threads(settings.torch_threads)
    venv = BatchedVecEnv(task, body, settings.n_envs, action_offset=ACTION_OFFSET)
    venv.seed(seed)
    norm_cls, algo = (LeanVecNormalize, FastPPO) if settings.fast_collect else (VecNormalize, PPO)
    norm = norm_cls(venv, norm_obs=settings.normalize_obs, norm_reward=settings.normalize_reward,
                    clip_obs=settings.clip_obs, gamma=settings.gamma)
    model = algo("MlpPolicy", norm, **sb3_kwargs(settings, seed, fused=settings.fused_adam))
    from stable_baselines3.common.logger import Logger

    model.set_logger(Logger(folder=None, output_formats=[]))  # SB3 would otherwise make a /tmp/SB3-* folder per run
    return model, norm


def _policy_bytes(model, stats, settings: PPOSettings) -> bytes:
    """One zip: the SB3 model (``model.zip``), the observation statistics and the settings."""
    import json

    buf = io.BytesIO()
    model.save(buf)
    out = io.BytesIO()
    with zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("model.zip", buf.getvalue())
        if stats is not None:
            nb = io.BytesIO()
            np.savez(nb, mean=stats["mean"], var=stats["var"])
            z.writestr("obs_norm.npz", nb.getvalue())
        z.writestr("settings.json", json.dumps(asdict(settings)))
    return out.getvalue()


def load_policy(blob: bytes):
    """(SB3 PPO model, observation statistics or None) from ``TrainingResult.policy``."""
    from stable_baselines3 import PPO

    with zipfile.ZipFile(io.BytesIO(blob)) as z:
        model = PPO.load(io.BytesIO(z.read("model.zip")), device="cpu")
        stats = None
        if "obs_norm.npz" in z.namelist():
            with np.load(io.BytesIO(z.read("obs_norm.npz"))) as d:
                stats = {"mean": d["mean"], "var": d["var"]}
    return model, stats
