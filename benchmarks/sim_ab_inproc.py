"""Two checkouts' simulators A/B in one process: alternating timed runs on the same bodies.

    python benchmarks/sim_ab_inproc.py TREE_A TREE_B [--batches 1 64] [--layout packed]
                                       [--rounds 25] [--work 1000] [--task Walker-v0]

This machine's speed swings up to 1.5x within minutes, so figures from separate runs (even
bench_sim.py's rounds) can differ by more than a change's effect. Here both checkouts'
``aiea_service`` packages are copied under other names (``aiea_ab0``, ``aiea_ab1``) and
imported into one process with one Taichi runtime (one thread); each round times A and B back
to back (order alternating) on the same bodies and actions, and the summary is the median of
the per-round ratios B/A, with their quartiles. Against an identical copy it reads 1.00 ± 0.03
(2026-12-21). CPU seconds, Taichi's normal kernels of each tree (TREE's own simulator.py).
Figures, not assertions.
"""

from __future__ import annotations

import argparse
import importlib
import os
import shutil
import sys
import tempfile
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("tree_a")
    ap.add_argument("tree_b")
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 64])
    ap.add_argument("--layout", default="packed", choices=["packed", "simd", "auto"])
    ap.add_argument("--rounds", type=int, default=25)
    ap.add_argument("--work", type=int, default=1000, help="env steps x instances per timed run")
    ap.add_argument("--task", default="Walker-v0")
    args = ap.parse_args()
    os.environ["AIEA_KERNEL_WARMUP"] = "0"  # each copy's key differs from the installed tree's
    tmp = tempfile.mkdtemp(prefix="aiea-ab-")
    for k, tree in enumerate((args.tree_a, args.tree_b)):
        src = os.path.join(tree, "aiea_service")
        if not os.path.isdir(src):
            sys.exit(f"sim_ab_inproc: {tree} has no aiea_service package")
        shutil.copytree(src, os.path.join(tmp, f"pkg{k}", f"aiea_ab{k}"),
                        ignore=shutil.ignore_patterns("__pycache__"))
        sys.path.insert(0, os.path.join(tmp, f"pkg{k}"))
    from aiea_service.body import random_body

    sims_mod, worlds_mod = [], []
    first = None
    for k in range(2):
        kern = importlib.import_module(f"aiea_ab{k}.sim.kernels")
        if first is None:
            kern.init("cpu", threads=1)
            first = kern
        else:  # one Taichi runtime: B's init would be a second ti.init
            kern._arch_name = first._arch_name
            if hasattr(first, "_init_thread"):
                kern._init_thread = first._init_thread
        sims_mod.append(importlib.import_module(f"aiea_ab{k}.sim.simulator"))
        worlds_mod.append(importlib.import_module(f"aiea_ab{k}.sim.world"))
    for batch in args.batches:
        rng = np.random.default_rng(1)
        bodies = [random_body(rng) for _ in range(batch)]
        sims = []
        for k in range(2):
            base = worlds_mod[k].load_world(f"{args.task}.json")
            params = sims_mod[k].BatchSimulator.__init__.__code__.co_varnames
            kw = {"layout": args.layout} if "layout" in params else {}
            sims.append(sims_mod[k].BatchSimulator([worlds_mod[k].place_robot(base, b, 1, 1) for b in bodies], **kw))
        acts = np.random.default_rng(2).uniform(0.6, 1.6, size=(200, batch, sims[0].max_actuators))
        for s in sims:
            s.reset()
            s.step(acts[0])
        steps = max(10, args.work // batch)
        res: list[list[float]] = [[], []]
        for r in range(args.rounds):
            for k in (0, 1) if r % 2 == 0 else (1, 0):
                s = sims[k]
                s.reset()
                c0 = time.process_time()
                for t in range(steps):
                    s.step(acts[t % 200])
                res[k].append(steps * batch / (time.process_time() - c0))
        a, b = np.array(res[0]), np.array(res[1])
        q = b / a
        print(f"batch {batch:5d} ({getattr(sims[1], 'layout', 'packed')}): A {np.median(a):7.0f}  B {np.median(b):7.0f} env-steps per "
              f"CPU second; B/A median {np.median(q):.3f} (quartiles {np.percentile(q, 25):.2f}-"
              f"{np.percentile(q, 75):.2f}, best-of {b.max() / a.max():.3f})", flush=True)
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
