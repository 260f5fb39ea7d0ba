"""Simulator throughput measurement behind ``aiea bench sim`` (figures, never assertions)."""

from __future__ import annotations

import os
import time

import numpy as np


def bench_sim(task: str = "Walker-v0", batch: int = 64, steps: int = 200, seed: int = 0, arch: str = "cpu",
              threads: int | None = None) -> dict:
    """env-steps/s of the batched simulator on random valid 5x5 bodies with random actions.

    The first step (kernel compile or offline-cache load) is timed separately as compile_s.
    Instances that end (goal, instability) are reset so the batch stays full.
    """
    from .sim.voxels import random_body
    from .tasks.runner import TaskBatch

    rng = np.random.default_rng(seed)
    bodies = [random_body(rng) for _ in range(batch)]
    t0 = time.perf_counter()
    tb = TaskBatch(task, bodies, arch=arch, threads=threads)
    setup_s = time.perf_counter() - t0
    tb.reset()
    acts = rng.uniform(0.6, 1.6, size=(steps + 1, batch, int(tb.n_actuators.max())))
    t0 = time.perf_counter()
    tb.sim.step(acts[0])
    compile_s = time.perf_counter() - t0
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
