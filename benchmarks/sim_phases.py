"""Where the lane layout's time goes: each physics phase of simd_kernels on its own.

    python benchmarks/sim_phases.py [--batch 64] [--reps 30] [--warm-steps 50] [--phases contacts rk4 ...]

Builds a Walker-v0 batch of random valid 5x5 bodies in the lane layout, then runs
``simd_kernels.profile_kernel`` for one phase at a time (``reps`` times in every block, all
lanes on, one thread) and prints CPU microseconds per block and substep. ``--warm-steps`` first
steps the batch that many env steps with uniform random actions, so the phases see bodies that
have settled on the ground (the placed state lines every voxel up with the terrain grid, where
the contact tests pass their box tests far more often than in a running simulation). The ``c:`` phases
split the contact phase, each after the box pass: voxel boxes only, + robot voxel pairs,
+ terrain cells, + pair box tests only.
Figures, not assertions; on a shared machine compare phases within one run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def main() -> None:
    from aiea_service.sim import kernels as K

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--reps", type=int, default=30)
    ap.add_argument("--phases", nargs="+", default=None)
    ap.add_argument("--warm-steps", type=int, default=50)
    args = ap.parse_args()
    K.init("cpu", threads=1)
    import taichi as ti

    from aiea_service.body import random_body
    from aiea_service.sim import simd_kernels as SK
    from aiea_service.sim.simulator import BatchSimulator
    from aiea_service.sim.world import load_world, place_robot

    rng = np.random.default_rng(0)
    base = load_world("Walker-v0.json")
    sim = BatchSimulator([place_robot(base, random_body(rng), 1, 1) for _ in range(args.batch)], layout="simd")
    lanes, rows = sim.backend, sim.backend.rows
    nb = lanes.n_blocks
    sim.reset()
    for _ in range(args.warm_steps):
        sim.step(rng.uniform(0.6, 1.6, size=(args.batch, sim.max_actuators)))
    for name in args.phases or [p for p in SK.PHASES if not p.startswith("(")]:  # "(...)": folded into another
        ph = SK.PHASES.index(name)
        t0 = time.perf_counter()
        SK.profile_kernel(ph, 1, lanes.F, lanes.I, lanes.S, rows.st_i, rows.st_f, lanes.st_r, nb)
        ti.sync()
        compile_s = time.perf_counter() - t0
        c0 = time.process_time()
        SK.profile_kernel(ph, args.reps, lanes.F, lanes.I, lanes.S, rows.st_i, rows.st_f, lanes.st_r, nb)
        ti.sync()
        us = 1e6 * (time.process_time() - c0) / args.reps / nb
        print(f"{name:12s} {us:8.2f} us per block-substep (cpu)   first call {compile_s:6.1f} s", flush=True)


if __name__ == "__main__":
    main()
