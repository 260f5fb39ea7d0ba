"""Which PPO for the paper presets? The batched learner's two flavours on the same bodies and seeds.

    nice -n 5 python benchmarks/ppo_flavors.py [--task Walker-v0] [--bodies 8] [--seeds 3] [--updates 500]
        [--json OUT]

``--bodies`` random valid 5x5 bodies (EvoGym's sampling, ``--body-seed``) x ``--seeds``
training seeds, each body trained by the batched engine with ``PPOSettings(updates=...,
flavor=...)`` (EvoGym 1.0 values otherwise: 1 env, 128 steps, evaluation every 50 updates),
one group of all bodies per (seed, flavour). Under both flavours a body starts from the same
orthogonal draw (the evogym flavour rescales its heads), sees the same exploration-noise stream
and minibatch order; what differs is the loss, the advantage normalisation, the head gains and
the learning-rate schedule (docs/ppo-flavors.md). Fitness = the training's best deterministic
evaluation return, as a real evaluation stores it.

Reported: mean, median, std of the final fitness per flavour, Wilcoxon signed-rank over the
(body, seed) pairs, Mann-Whitney U (two-sample), how many pairs each flavour wins, and the
wall time of each flavour (the machine is shared: compare the two, not the absolute figures).
Results are written to ``--json`` after every group, so a run cut short keeps what it did.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

FLAVORS = ("sb3", "evogym")


def summarise(fit: dict[str, np.ndarray], done: np.ndarray) -> dict:
    """Statistics over the (body, seed) pairs both flavours finished (``done``: (seeds,) bool)."""
    from scipy import stats

    a, b = fit["sb3"][:, done].ravel(), fit["evogym"][:, done].ravel()
    out: dict = {"pairs": int(a.size)}
    for k, v in (("sb3", a), ("evogym", b)):
        out[k] = {"mean": float(v.mean()), "median": float(np.median(v)),
                  "std": float(v.std(ddof=1)) if v.size > 1 else None} if v.size else {}
    if a.size >= 2:
        out["wilcoxon_signed_rank_p"] = float(stats.wilcoxon(b, a).pvalue)
        out["mannwhitney_p"] = float(stats.mannwhitneyu(b, a, alternative="two-sided").pvalue)
        out["evogym_wins"] = int((b > a).sum())
        out["sb3_wins"] = int((a > b).sum())
        out["median_paired_diff_evogym_minus_sb3"] = float(np.median(b - a))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="Walker-v0")
    ap.add_argument("--bodies", type=int, default=8)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--updates", type=int, default=500)
    ap.add_argument("--body-seed", type=int, default=0)
    ap.add_argument("--json", help="write all fitnesses and the summary here (after every group)")
    args = ap.parse_args()

    from aiea_service.body import random_body
    from aiea_service.control.batched import train_bodies
    from aiea_service.control.ppo import PPOSettings

    rng = np.random.default_rng(args.body_seed)
    bodies = [random_body(rng) for _ in range(args.bodies)]
    seeds = list(range(args.seeds))
    fit = {f: np.full((args.bodies, args.seeds), np.nan) for f in FLAVORS}
    wall = {f: 0.0 for f in FLAVORS}
    cpu = {f: 0.0 for f in FLAVORS}
    load0 = os.getloadavg()
    done = np.zeros(args.seeds, dtype=bool)

    def dump() -> dict:
        summary = {"task": args.task, "bodies": args.bodies, "seeds": args.seeds, "updates": args.updates,
                   "body_seed": args.body_seed, "seeds_done": int(done.sum()), "wall_s": wall, "cpu_s": cpu,
                   "loadavg_before": load0, "loadavg_now": os.getloadavg(), **summarise(fit, done)}
        if args.json:
            with open(args.json, "w") as fh:
                json.dump({"summary": summary, "bodies": [b.tolist() for b in bodies],
                           "fitness": {k: [[None if np.isnan(x) else float(x) for x in row] for row in v]
                                       for k, v in fit.items()}}, fh, indent=1)
        return summary

    for j, seed in enumerate(seeds):
        for flavor in FLAVORS:
            settings = PPOSettings(updates=args.updates, engine="batched", flavor=flavor)
            t0, c0 = time.perf_counter(), time.process_time()
            for i, r in enumerate(train_bodies(args.task, bodies, [seed] * args.bodies, settings)):
                fit[flavor][i, j] = r.fitness
            wall[flavor] += time.perf_counter() - t0
            cpu[flavor] += time.process_time() - c0
            print(f"seed {seed} {flavor:6s}: {np.round(fit[flavor][:, j], 3).tolist()} "
                  f"({time.perf_counter() - t0:.0f} s)", flush=True)
            if flavor == FLAVORS[-1]:
                done[j] = True
            dump()
    s = dump()
    print(f"{args.task}: {args.bodies} bodies x {args.seeds} seeds, {args.updates} updates, batched engine "
          f"(load {load0[0]:.2f} -> {os.getloadavg()[0]:.2f} on {os.cpu_count()} CPUs)")
    for k in FLAVORS:
        print(f"  {k:7s} mean {s[k]['mean']:.4f}  median {s[k]['median']:.4f}  std {s[k]['std']:.4f}  "
              f"wall {wall[k]:.0f} s  cpu {cpu[k]:.0f} s")
    print(f"  Wilcoxon signed-rank p = {s['wilcoxon_signed_rank_p']:.4f} over {s['pairs']} (body, seed) pairs; "
          f"Mann-Whitney p = {s['mannwhitney_p']:.4f}; evogym better on {s['evogym_wins']}, sb3 on "
          f"{s['sb3_wins']}; median paired difference (evogym - sb3) {s['median_paired_diff_evogym_minus_sb3']:+.4f}")


if __name__ == "__main__":
    main()
