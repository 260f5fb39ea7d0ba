"""Does the batched learner learn like today's SB3 path? Fitness distributions, both ways.

    python benchmarks/ppo_batched_vs_sb3.py [--task Walker-v0] [--bodies 8] [--seeds 3] [--updates 100] [--json OUT]

``--bodies`` random valid 5x5 bodies (EvoGym's sampling, ``--body-seed``) x ``--seeds``
training seeds, each trained with ``PPOSettings(updates=...)`` (EvoGym 1.0 values otherwise)
two ways: ``ppo.train_body`` one at a time (today's path: FastPPO collection + SB3's
``train()``) and ``control.batched.train_bodies`` with all bodies of one seed in one group. Both
give a body the same initial weights, noise stream and minibatch order, so the pairs differ
only by float rounding, which the chaotic simulation amplifies; the question is whether the
distributions agree. Reported: mean, std, median per engine, Welch's t-test and Mann-Whitney
U (two-sample), Wilcoxon signed-rank on the (body, seed) pairs, and the wall time of each
engine (the machine may be shared: compare the two, not the absolute figures).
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
    from aiea_service.control.ppo import PPOSettings, train_body

    rng = np.random.default_rng(args.body_seed)
    bodies = [random_body(rng) for _ in range(args.bodies)]
    settings = PPOSettings(updates=args.updates, rollout="numpy")  # the batched learner's reference collection
    seeds = list(range(args.seeds))
    load0 = os.getloadavg()
    fit = {"sb3": np.zeros((args.bodies, args.seeds)), "batched": np.zeros((args.bodies, args.seeds))}
    wall = {"sb3": 0.0, "batched": 0.0}
    for j, seed in enumerate(seeds):
        t0 = time.perf_counter()
        for i, r in enumerate(train_bodies(args.task, bodies, [seed] * args.bodies, settings)):
            fit["batched"][i, j] = r.fitness
        wall["batched"] += time.perf_counter() - t0
        for i, body in enumerate(bodies):
            t0 = time.perf_counter()
            fit["sb3"][i, j] = train_body(args.task, body, settings, seed=seed).fitness
            wall["sb3"] += time.perf_counter() - t0
        print(f"seed {seed}: batched {np.round(fit['batched'][:, j], 3).tolist()}", flush=True)
        print(f"seed {seed}: sb3     {np.round(fit['sb3'][:, j], 3).tolist()}", flush=True)
    a, b = fit["batched"].ravel(), fit["sb3"].ravel()
    welch = stats.ttest_ind(a, b, equal_var=False)
    mwu = stats.mannwhitneyu(a, b, alternative="two-sided")
    wil = stats.wilcoxon(a, b)
    summary = {
        "task": args.task, "bodies": args.bodies, "seeds": args.seeds, "updates": args.updates, "n": int(a.size),
        "batched": {"mean": float(a.mean()), "std": float(a.std(ddof=1)), "median": float(np.median(a)),
                    "wall_s": wall["batched"]},
        "sb3": {"mean": float(b.mean()), "std": float(b.std(ddof=1)), "median": float(np.median(b)),
                "wall_s": wall["sb3"]},
        "welch_t": float(welch.statistic), "welch_p": float(welch.pvalue),
        "mannwhitney_u": float(mwu.statistic), "mannwhitney_p": float(mwu.pvalue),
        "wilcoxon_paired_p": float(wil.pvalue),
        "paired_mean_diff": float((a - b).mean()),
        "per_body_mean": {"batched": fit["batched"].mean(axis=1).tolist(), "sb3": fit["sb3"].mean(axis=1).tolist()},
        "loadavg_before": load0, "loadavg_after": os.getloadavg(),
    }
    print(f"{args.task}: {args.bodies} bodies x {args.seeds} seeds, {args.updates} updates "
          f"(load {load0[0]:.2f} -> {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs)")
    for k in ("batched", "sb3"):
        s = summary[k]
        print(f"  {k:8s} mean {s['mean']:.4f}  std {s['std']:.4f}  median {s['median']:.4f}  wall {s['wall_s']:.0f} s")
    print(f"  Welch t = {summary['welch_t']:.3f} (p = {summary['welch_p']:.3f}); Mann-Whitney p = "
          f"{summary['mannwhitney_p']:.3f}; paired Wilcoxon p = {summary['wilcoxon_paired_p']:.3f}; "
          f"mean paired difference {summary['paired_mean_diff']:+.4f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"summary": summary, "fitness": {k: v.tolist() for k, v in fit.items()}}, fh, indent=1)


if __name__ == "__main__":
    main()
