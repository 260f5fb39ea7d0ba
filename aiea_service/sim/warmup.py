"""Fill Taichi's offline cache with the simulator's kernels (kernel_cache's child, and a command).

``python -m aiea_service.sim.warmup [--arch cpu] [--threads 1 2] [--layout packed simd]`` makes
sure the cache holds both layouts for each thread count (default: 1, as Ray workers run, and
all CPUs), one process per thread count in parallel; a warm machine returns in about a second.
With ``--child`` it is the process kernel_cache starts: it launches every kernel a simulator of
one layout uses, then exits cleanly, which is when Taichi writes its cache.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

from . import kernel_cache


def _compile_here(arch: str, threads: int, layout: str) -> None:
    """Launch every kernel a simulator of this layout uses (the child's job), on Walker-v0."""
    import numpy as np

    from ..body import random_body
    from . import kernels as K
    from .simulator import BatchSimulator
    from .world import load_world, place_robot

    K.init(arch, threads)
    rng = np.random.default_rng(0)
    n = 8 if layout == "simd" else 1  # the lanes need a full block (simulator.auto_layout)
    worlds = [place_robot(load_world("Walker-v0.json"), random_body(rng), 1, 1) for _ in range(n)]
    sim = BatchSimulator(worlds, arch=arch, threads=threads, layout=layout, reserve=worlds[:1])
    if sim.layout != layout:
        raise RuntimeError(f"asked for the {layout} layout, got {sim.layout}")
    sim.step(np.ones((n, sim.max_actuators)))
    sim.replace([0], worlds[:1])  # set_rows_kernel, and reset
    compile_rollout(sim)  # the PPO rollout kernel of this layout (policy_rollout, policy_rollout_lanes)


def compile_rollout(sim) -> None:
    """Launch the rollout kernel of ``sim``'s layout once, for two steps of a 64-64 policy with
    the argument types the PPO learner passes, so Taichi compiles it (``warmup``'s child fills
    the offline cache with it)."""
    import numpy as np

    from .policy_rollout import N_R
    from .simulator import SUBSTEPS

    b, op, ap, h, n = sim.batch, 8 * 12, 32, 64, 2
    n_w = op * h + h + h * h + h + h * ap + ap + ap
    rest = (np.zeros((b, n_w), np.float32), np.zeros((b, 2), np.int32), np.zeros((n, b, ap), np.float32),
            np.zeros((b, N_R)), np.zeros((b, 2 * op + 4)), np.zeros((b, 2 * op)), np.zeros((b, 2 * h + ap), np.float32),
            np.zeros((n + 1, b, op), np.float32), np.zeros((n, b, ap), np.float32), np.zeros((n, b, ap), np.float32),
            np.zeros((n, b), np.float32), np.zeros((n, b), np.int32), np.zeros((n, b, op), np.float32),
            np.array([-1.0, 1.0, 0.6, 0.99, 10.0, 1e9, 1.0]), np.array([op, ap, h, h, 1000, 1, 1], np.int32))
    sim.backend.rollout(n, 1, SUBSTEPS, rest)
    sim.reset()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m aiea_service.sim.warmup",
                                description="Compile the simulator's kernels into Taichi's offline cache.")
    p.add_argument("--arch", default="cpu")
    p.add_argument("--threads", type=int, nargs="+", default=[1, os.cpu_count() or 1],
                   help="Taichi thread counts to compile for (default: 1, as Ray workers use, and all CPUs)")
    p.add_argument("--layout", nargs="+", choices=("packed", "simd"), default=["packed", "simd"])
    p.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    threads = sorted(set(args.threads))
    if args.child:
        _compile_here(args.arch, threads[0], args.layout[0])
        return 0
    if len(threads) > 1:  # Taichi's thread count is fixed per process: one process each, in parallel
        t0 = time.monotonic()
        base = [sys.executable, "-m", "aiea_service.sim.warmup", "--arch", args.arch, "--layout", *args.layout]
        procs = [subprocess.Popen(base + ["--threads", str(t)]) for t in threads]
        codes = [pr.wait() for pr in procs]
        print(f"kernels ready in {time.monotonic() - t0:.0f} s")
        return max(codes)
    from . import kernels as K

    K.init(args.arch, threads[0])
    results = {layout: kernel_cache.ensure_compiled(args.arch, layout) for layout in args.layout}
    print(f"threads {threads[0]}: " + ", ".join(f"{k} {v}" for k, v in results.items()) + f" ({kernel_cache.cache_dir()})")
    return 1 if any(v.startswith("failed") for v in results.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
