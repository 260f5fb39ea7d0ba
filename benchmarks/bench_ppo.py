"""PPO training throughput, including learning: SB3's stock PPO against the fast path.

    python benchmarks/bench_ppo.py [--task Walker-v0] [--envs 1 4] [--updates 20] [--repeat 3] [--json OUT]

One training as ``train_body`` builds it (EvoGym 1.0 settings: 128 steps per env per update,
4 epochs x 4 minibatches, 64-64 tanh, VecNormalize), body ``demo_body()`` (speed_bot), one
torch thread, CPU. "stock" is SB3's PPO + VecNormalize (``fast_collect`` and ``fused_adam``
off); "fast" is the default (FastPPO's numpy-policy collection, LeanVecNormalize, fused
Adam; SB3's ``PPO.train()`` does the updates either way). Each measurement is a fresh
training: one untimed warm-up update, then ``--updates`` timed updates (collection + SB3
``train()``; the periodic evaluation episodes are not part of it). The two paths alternate
order between repeats; the machine is shared, so we report the best and the median of the
wall-clock rates, the rate per CPU second (less sensitive to other jobs), and where the time
went in the median run: collection = simulator + policy + other (TaskBatch, VecEnv,
VecNormalize, rollout buffer, Python), and training (SB3's ``train()``).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics

PATHS = ("stock", "fast")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="Walker-v0")
    ap.add_argument("--envs", type=int, nargs="+", default=[1, 4])
    ap.add_argument("--updates", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", help="write every run and the summary to this file")
    args = ap.parse_args()

    from aiea_service.bench import bench_ppo

    load0 = os.getloadavg()
    runs, summary = [], []
    for n in args.envs:
        got = {p: [] for p in PATHS}
        for r in range(args.repeat):
            for path in (PATHS if r % 2 == 0 else PATHS[::-1]):
                res = bench_ppo(args.task, envs=n, updates=args.updates, fast=path == "fast", seed=args.seed + r)
                got[path].append(res)
                runs.append(res)
        for path in PATHS:
            rs = sorted(got[path], key=lambda x: x["env_steps_per_s"])
            med = rs[len(rs) // 2]
            summary.append({
                "envs": n, "path": path, "updates": args.updates, "env_steps": med["env_steps"],
                "best_env_steps_per_s": rs[-1]["env_steps_per_s"],
                "median_env_steps_per_s": med["env_steps_per_s"],
                "median_env_steps_per_cpu_s": statistics.median(x["env_steps_per_cpu_s"] for x in rs),
                "median_wall_s": med["wall_s"], "median_cpu_s": med["cpu_s"],
                "split_ms_per_env_step": med["split_ms_per_env_step"],
                "train_ms_per_update": med["train_ms_per_update"],
            })
    load1 = os.getloadavg()

    print(f"{args.task}, {args.updates} timed updates per run (+1 warm-up), best/median of {args.repeat}, "
          f"1 torch thread; load average {load0[0]:.2f} -> {load1[0]:.2f} on {os.cpu_count()} CPUs")
    head = (f"{'envs':>4s} {'path':5s} {'best/s':>7s} {'median/s':>8s} {'per cpu-s':>9s} {'cpu s':>6s} | "
            f"ms per env step: {'sim':>5s} {'policy':>6s} {'other':>5s} {'train':>5s} | {'train ms/upd':>12s}")
    print(head)
    for row in summary:
        ms = row["split_ms_per_env_step"]
        print(f"{row['envs']:4d} {row['path']:5s} {row['best_env_steps_per_s']:7.0f} {row['median_env_steps_per_s']:8.0f} "
              f"{row['median_env_steps_per_cpu_s']:9.0f} {row['median_cpu_s']:6.2f} | "
              f"{'':17s}{ms['simulator']:5.3f} {ms['policy']:6.3f} {ms['other']:5.3f} {ms['training']:5.3f} | "
              f"{row['train_ms_per_update']:12.1f}")
    for n in args.envs:
        s, f = (next(r for r in summary if r["envs"] == n and r["path"] == p) for p in PATHS)
        print(f"{n} env(s): fast / stock = x{f['median_env_steps_per_s'] / s['median_env_steps_per_s']:.2f} (median wall), "
              f"x{f['median_env_steps_per_cpu_s'] / s['median_env_steps_per_cpu_s']:.2f} (per CPU second)")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"loadavg_before": load0, "loadavg_after": load1, "summary": summary, "runs": runs}, fh, indent=1)


if __name__ == "__main__":
    main()
