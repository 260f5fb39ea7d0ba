"""Packed kernel vs lane layout in one process, alternating, so both see the same load.

    python benchmarks/sim_layouts_ab.py [--rounds 7] [--batches 1 16 64 256 1024] [--threads N]

For each batch size: one Walker-v0 TaskBatch per layout over the same random valid 5x5 bodies,
one untimed step each (compile or cache load), then ``rounds`` rounds in which the two layouts
take turns (order swapped every round) for about 1,500 env steps each with uniform random
actions. Prints env-steps per wall second and per CPU second of each layout and their ratios.
``--threads 1`` runs Taichi on one thread: a per-core comparison without the thread pool's cost
(by default Taichi uses every core, which only the lanes can use below 512 instances).
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 16, 64, 256, 1024])
    ap.add_argument("--threads", type=int, default=None, help="Taichi CPU threads (default: every core)")
    args = ap.parse_args()
    from aiea_service.sim import kernels

    kernels.init("cpu", threads=args.threads)
    from aiea_service.body import random_body
    from aiea_service.sim import simulator
    from aiea_service.tasks.runner import TaskBatch

    rng = np.random.default_rng(0)
    for n in args.batches:
        bodies = [random_body(rng) for _ in range(n)]
        sims = {}
        for lay in ("packed", "simd"):
            simulator.DEFAULT_LAYOUT = lay
            sims[lay] = TaskBatch("Walker-v0", bodies).sim
            sims[lay].step(np.ones((n, sims[lay].max_actuators)))
            sims[lay].reset()
        steps = max(1, 1500 // n)
        wall = {lay: 0.0 for lay in sims}
        cpu = {lay: 0.0 for lay in sims}
        for r in range(args.rounds):
            for lay in ("packed", "simd") if r % 2 == 0 else ("simd", "packed"):
                sim = sims[lay]
                acts = rng.uniform(0.6, 1.6, size=(steps, n, sim.max_actuators))
                w, c = time.perf_counter(), time.process_time()
                for s in range(steps):
                    status = sim.step(acts[s])
                    if (status != 0).any():
                        sim.reset(status != 0)
                wall[lay] += time.perf_counter() - w
                cpu[lay] += time.process_time() - c
        total = n * steps * args.rounds
        print(f"batch {n:5d}: packed {total / wall['packed']:7.0f}/s {total / cpu['packed']:7.0f}/cpu-s | "
              f"lanes ({sims['simd'].layout}) {total / wall['simd']:7.0f}/s {total / cpu['simd']:7.0f}/cpu-s | "
              f"lanes/packed wall {wall['packed'] / wall['simd']:5.2f}x cpu {cpu['packed'] / cpu['simd']:5.2f}x  "
              f"load {os.getloadavg()[0]:.1f}", flush=True)


if __name__ == "__main__":
    main()
