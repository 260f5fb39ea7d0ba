"""Does the kernel rollout learn like the numpy collection? Fitness distributions, both ways.

    python benchmarks/kernel_vs_numpy_rollout.py [--task Walker-v0] [--bodies 8] [--seeds 3] [--updates 100]
                                                 [--json OUT]

``--bodies`` random valid 5x5 bodies (``--body-seed``) x ``--seeds`` training seeds, each group
of one seed trained by ``control.batched.train_bodies`` twice: ``PPOSettings(rollout="numpy")``
(the Python step loop, the reference) and ``rollout="kernel"`` (the whole rollout in one
simulator launch). Both start a body from the same weights, noise stream and minibatch order;
the actor's float32 dot products sum in another order, so pairs part after a few updates
through the chaotic simulation, as two seeds would. The question is whether the distributions
agree: mean, std, median per path, Welch's t, Mann-Whitney U, Wilcoxon signed-rank over the
(body, seed) pairs, and each path's wall and CPU time (seeds alternate the order of the paths).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="Walker-v0")
    ap.add_argument("--bodies", type=int, default=8)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--updates", type=int, default=100)
    ap.add_argument("--body-seed", type=int, default=0)
    ap.add_argument("--json", help="write all fitnesses and the summary here")
    args = ap.parse_args()

    from scipy import stats

    from aiea_service.body import random_body
    from aiea_service.control.batched import train_bodies
    from aiea_service.control.ppo import PPOSettings

    rng = np.random.default_rng(args.body_seed)
    bodies = [random_body(rng) for _ in range(args.bodies)]
    paths = ("numpy", "kernel")
    fit = {p: np.zeros((args.bodies, args.seeds)) for p in paths}
    wall = {p: 0.0 for p in paths}
    cpu = {p: 0.0 for p in paths}
    load0 = os.getloadavg()
    for j in range(args.seeds):
        seeds = [1000 * j + i for i in range(args.bodies)]
        for p in (paths if j % 2 == 0 else paths[::-1]):
            w0, c0 = time.perf_counter(), time.process_time()
            res = train_bodies(args.task, bodies, seeds, PPOSettings(updates=args.updates, rollout=p))
            wall[p] += time.perf_counter() - w0
            cpu[p] += time.process_time() - c0
            fit[p][:, j] = [r.fitness for r in res]
            print(f"seed {j} {p:6s}: mean {fit[p][:, j].mean():.3f} ({wall[p]:.0f} s so far)", flush=True)
    a, b = fit["numpy"].ravel(), fit["kernel"].ravel()
    summary = {
        "task": args.task, "bodies": args.bodies, "seeds": args.seeds, "updates": args.updates,
        **{f"{p}_{k}": float(f(fit[p])) for p in paths for k, f in (("mean", np.mean), ("std", np.std),
                                                                      ("median", np.median))},
        "welch_t_p": float(stats.ttest_ind(a, b, equal_var=False).pvalue),
        "mann_whitney_p": float(stats.mannwhitneyu(a, b).pvalue),
        "wilcoxon_pairs_p": float(stats.wilcoxon(a, b).pvalue),
        "wall_s": wall, "cpu_s": cpu, "loadavg_before": load0, "loadavg_after": os.getloadavg(),
    }
    print(json.dumps(summary, indent=1))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"summary": summary, "fitness": {p: fit[p].tolist() for p in paths}}, fh, indent=1)


if __name__ == "__main__":
    main()
