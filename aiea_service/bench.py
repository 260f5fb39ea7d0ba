"""Simulator throughput measurement behind ``aiea bench sim`` (figures, never assertions)."""

from __future__ import annotations

import os
import time

import numpy as np


def bench_sim(task: str = "Walker-v0", batch: int = 64, steps: int = 200, seed: int = 0, arch: str = "cpu",
              threads: int | None = None, layout: str = "auto") -> dict:
    """env-steps/s of the batched simulator on random valid 5x5 bodies with random actions.

    The first step (kernel compile or offline-cache load), with the simulator's kernel_cache
    check (where a cold machine compiles), is timed separately as compile_s.
    Instances that end (goal, instability) are reset so the batch stays full. ``layout``:
    the simulator layout (``packed``, ``simd`` or ``auto``; see BatchSimulator).
    """
    from .body import ACTION_HIGH, ACTION_LOW, random_body
    from .sim import simulator
    from .tasks.runner import TaskBatch

    rng = np.random.default_rng(seed)
    bodies = [random_body(rng) for _ in range(batch)]
    t0 = time.perf_counter()
    saved, simulator.DEFAULT_LAYOUT = simulator.DEFAULT_LAYOUT, layout  # TaskBatch builds the simulator
    try:
        tb = TaskBatch(task, bodies, arch=arch, threads=threads)
    finally:
        simulator.DEFAULT_LAYOUT = saved
    setup_s = time.perf_counter() - t0 - tb.sim.kernel_cache_s
    tb.reset()
    acts = rng.uniform(ACTION_LOW, ACTION_HIGH, size=(steps + 1, batch, int(tb.n_actuators.max())))
    t0 = time.perf_counter()
    tb.sim.step(acts[0])
    compile_s = time.perf_counter() - t0 + tb.sim.kernel_cache_s  # kernel_cache's child compiles, if cold
    tb.sim.reset()
    ended = 0
    w0, c0 = time.perf_counter(), time.process_time()
    for s in range(1, steps + 1):
        status = tb.sim.step(acts[s])
        if (status != 0).any():
            ended += int((status != 0).sum())
            tb.sim.reset(status != 0)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    return {
        "simulator": "aiea-taichi",
        "layout": tb.sim.layout,
        "arch": tb.sim.arch,
        "task": task,
        "batch": batch,
        "steps": steps,
        "env_steps": batch * steps,
        "env_steps_per_s": batch * steps / wall,
        "wall_s": wall,
        "cpu_s": cpu,
        "compile_s": compile_s,
        "setup_s": setup_s,
        "instances_reset": ended,
        "loadavg": list(os.getloadavg()),
        "cpu_count": os.cpu_count(),
        "dtype": "float64",
    }


class _Timer:
    """Accumulates the wall seconds of the calls it wraps (about a microsecond per call)."""

    def __init__(self):
        self.s = 0.0
        self.calls = 0

    def wrap(self, fn):
        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self.s += time.perf_counter() - t0
                self.calls += 1

        return timed


def bench_ppo(task: str = "Walker-v0", envs: int = 1, updates: int = 20, fast: bool = True, seed: int = 0,
              body=None, warmup_updates: int = 1) -> dict:
    """Env-steps/s of PPO training including learning (collection + SB3's ``train()``).

    One training as ``train_body`` builds it (``PPOSettings`` defaults, ``n_envs=envs``;
    ``fast=False``: SB3's stock PPO, ``fast_collect`` and ``fused_adam`` off), on
    ``demo_body()`` unless ``body`` is given. ``warmup_updates`` updates run first, untimed
    (kernel load, first-call caches); then ``updates`` updates are timed, without the periodic
    evaluation episodes. Where the time goes (wall seconds, timers around the calls): collection
    = simulator (``BatchSimulator.step``) + policy (the torch policy call, or the numpy policy
    and its weight copy) + other (TaskBatch, VecEnv, VecNormalize, buffer, Python), and
    training (``PPO.train()``).
    """
    import torch

    from .control.fast_ppo import NumpyPolicy
    from .control.ppo import PPOSettings, build_model
    from .demo import demo_body

    if envs < 1 or updates < 1 or warmup_updates < 0:
        raise ValueError("envs and updates must be >= 1, warmup_updates >= 0")
    settings = PPOSettings(n_envs=envs, fast_collect=fast, fused_adam=fast)
    body = demo_body() if body is None else body
    model, norm = build_model(task, body, settings, seed)
    per_update = envs * settings.n_steps
    if warmup_updates:
        model.learn(warmup_updates * per_update)
    sim, collect, policy, train = _Timer(), _Timer(), _Timer(), _Timer()
    simulator = norm.venv.batch.sim
    simulator.step = sim.wrap(simulator.step)
    model.collect_rollouts = collect.wrap(model.collect_rollouts)
    model.train = train.wrap(model.train)
    saved = {k: NumpyPolicy.__dict__[k] for k in ("sample", "value", "from_sb3")}
    if fast:
        NumpyPolicy.sample = policy.wrap(saved["sample"])
        NumpyPolicy.value = policy.wrap(saved["value"])
        NumpyPolicy.from_sb3 = classmethod(policy.wrap(saved["from_sb3"].__func__))
    else:
        model.policy.forward = policy.wrap(model.policy.forward)
        model.policy.predict_values = policy.wrap(model.policy.predict_values)
    try:
        w0, c0 = time.perf_counter(), time.process_time()
        model.learn(updates * per_update, reset_num_timesteps=not warmup_updates)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    finally:
        for k, v in saved.items():
            setattr(NumpyPolicy, k, v)
    steps = updates * per_update
    other = collect.s - sim.s - policy.s
    split = {"simulator": sim.s, "policy": policy.s, "other": other, "training": train.s}
    return {
        "task": task,
        "path": "fast" if fast else "stock",
        "envs": envs,
        "updates": updates,
        "env_steps": steps,
        "env_steps_per_s": steps / wall,
        "env_steps_per_cpu_s": steps / cpu,
        "wall_s": wall,
        "cpu_s": cpu,
        "collect_s": collect.s,
        "split_s": split,
        "split_ms_per_env_step": {k: 1e3 * v / steps for k, v in split.items()},
        "train_ms_per_update": 1e3 * train.s / updates,
        "torch_threads": torch.get_num_threads(),
        "loadavg": list(os.getloadavg()),
        "cpu_count": os.cpu_count(),
    }


def bench_ppo_batched(task: str = "Walker-v0", bodies: int = 12, updates: int = 20, seed: int = 0, body=None,
                      warmup_updates: int = 1, envs: int = 1, device: str = "cpu", rollout: str = "kernel") -> dict:
    """Body-steps/s of population-batched PPO (``control.batched``) including learning.

    ``bodies`` copies of ``demo_body()`` (unless ``body`` is given) with seeds ``seed``,
    ``seed + 1``, ...: the same per-instance simulation cost as ``bench_ppo``'s single body,
    so the two rates compare per body-step. ``warmup_updates`` updates run first, untimed;
    then ``updates`` updates are timed, without evaluation episodes. Where the time goes
    (wall seconds): simulator (``BatchSimulator.step``; with ``rollout="kernel"`` the rollout
    kernel's launches, which also run the actor, the observations and the normalisation),
    policy (the stacked numpy forward pass and its weight copy; with the kernel, the batched
    critic and log-probability pass), other (TaskBatch, normalisation, buffers, Python) and
    learner (the batched PPO update). ``rollout``: ``kernel`` (the default engine's, where the
    task has it) or ``numpy``.
    """
    import torch

    from .control.batched import GroupTrainer
    from .control.batched import nets as batched_nets
    from .control.ppo import PPOSettings
    from .demo import demo_body

    if bodies < 1 or updates < 1 or warmup_updates < 0 or envs < 1:
        raise ValueError("bodies, envs and updates must be >= 1, warmup_updates >= 0")
    settings = PPOSettings(n_envs=envs, rollout=rollout)
    body = demo_body() if body is None else body
    tr = GroupTrainer(task, [body] * bodies, [seed + i for i in range(bodies)], settings, device=device)
    for _ in range(warmup_updates):
        tr.update()
    sim, copy = _Timer(), _Timer()
    simulator = tr.env.tb.sim
    simulator.step = sim.wrap(simulator.step)
    kernel0 = tr.env.sim_s  # the kernel rollout's launches (the whole rollout: simulator, actor, observation)
    saved = batched_nets.StackedActorCritic.numpy_policy
    batched_nets.StackedActorCritic.numpy_policy = copy.wrap(saved)
    clock0 = dict(tr.clock)
    try:
        w0, c0 = time.perf_counter(), time.process_time()
        for _ in range(updates):
            tr.update()
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    finally:
        batched_nets.StackedActorCritic.numpy_policy = saved
    d = {k: tr.clock[k] - clock0[k] for k in tr.clock}
    steps = updates * bodies * envs * settings.n_steps
    policy = d["policy"] + copy.s
    simulated = sim.s if not tr.kernel else tr.env.sim_s - kernel0
    split = {"simulator": simulated, "policy": policy, "other": d["collect"] - simulated - policy,
             "learner": d["learner"]}
    return {
        "task": task,
        "path": "batched",
        "rollout": "kernel" if tr.kernel else "numpy",
        "bodies": bodies,
        "envs": envs,
        "updates": updates,
        "env_steps": steps,  # body-steps: every body's env steps, summed
        "env_steps_per_s": steps / wall,
        "env_steps_per_cpu_s": steps / cpu,
        "wall_s": wall,
        "cpu_s": cpu,
        "collect_s": d["collect"],
        "split_s": split,
        "split_ms_per_env_step": {k: 1e3 * v / steps for k, v in split.items()},
        "learner_ms_per_update": 1e3 * d["learner"] / updates,
        "device": str(tr.device),
        "torch_threads": torch.get_num_threads(),
        "loadavg": list(os.getloadavg()),
        "cpu_count": os.cpu_count(),
    }
