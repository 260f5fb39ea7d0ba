"""PPO training throughput, including learning: SB3's stock PPO, today's fast path and the
population-batched learner, side by side in one process.

    python benchmarks/bench_ppo.py [--task Walker-v0] [--envs 1] [--bodies 1 4 12 20] [--updates 20]
                                   [--repeat 3] [--paths stock fast batched] [--json OUT]

"stock" and "fast" are one training as ``train_body`` builds it (EvoGym 1.0 settings: 128
steps per env per update, 4 epochs x 4 minibatches, 64-64 tanh, VecNormalize), body
``demo_body()`` (speed_bot), ``--envs`` envs: "stock" is SB3's PPO + VecNormalize
(``fast_collect`` and ``fused_adam`` off), "fast" the default single-body path (FastPPO's
numpy-policy collection, LeanVecNormalize, fused Adam, SB3's ``train()``). "batched" trains
G copies of the same body with G seeds together (``control.batched``), for each G of
``--bodies``; its rate is body-steps per second, so it compares per body-step with the
others. One torch thread throughout. Each measurement is a fresh training: one untimed
warm-up update, then ``--updates`` timed updates (collection + learning; no evaluation
episodes). The order of the measurements rotates between repeats. The machine may be shared:
we report the best and the median wall-clock rates, the rate per CPU second (less sensitive
to other jobs), the ratios to "fast" at the same --envs, and where the time went in the
median run: simulator (``BatchSimulator.step``), policy, other (TaskBatch, VecEnv,
normalisation, buffers, Python) and learning (SB3's ``train()`` / the batched update).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="Walker-v0")
    ap.add_argument("--envs", type=int, default=1)
    ap.add_argument("--bodies", type=int, nargs="+", default=[1, 4, 12, 20])
    ap.add_argument("--updates", type=int, default=20)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--paths", nargs="+", default=["stock", "fast", "batched"], choices=["stock", "fast", "batched"])
    ap.add_argument("--json", help="write every run and the summary to this file")
    args = ap.parse_args()

    import torch

    from aiea_service.bench import bench_ppo, bench_ppo_batched

    torch.set_num_threads(1)
    cases = [(p, 1) for p in args.paths if p != "batched"]
    if "batched" in args.paths:
        cases += [("batched", g) for g in args.bodies]

    def measure(path: str, g: int, seed: int) -> dict:
        if path == "batched":
            return bench_ppo_batched(args.task, bodies=g, updates=args.updates, seed=seed, envs=args.envs)
        res = bench_ppo(args.task, envs=args.envs, updates=args.updates, fast=path == "fast", seed=seed)
        res["split_s"]["learner"] = res["split_s"].pop("training")
        res["split_ms_per_env_step"]["learner"] = res["split_ms_per_env_step"].pop("training")
        res["bodies"] = 1
        return res

    load0 = os.getloadavg()
    got = {c: [] for c in cases}
    runs = []
    for r in range(args.repeat):
        k = r % len(cases)
        for case in cases[k:] + cases[:k]:
            res = measure(*case, args.seed + r)
            got[case].append(res)
            runs.append(res)
            print(f"  {case[0]:7s} G={case[1]:<3d} {res['env_steps_per_s']:7.0f}/s wall, "
                  f"{res['env_steps_per_cpu_s']:7.0f}/cpu-s", flush=True)
    load1 = os.getloadavg()
    summary = []
    for (path, g), rs in got.items():
        rs = sorted(rs, key=lambda x: x["env_steps_per_s"])
        med = rs[len(rs) // 2]
        summary.append({
            "path": path, "bodies": g, "envs": args.envs, "updates": args.updates, "env_steps": med["env_steps"],
            "best_env_steps_per_s": rs[-1]["env_steps_per_s"],
            "median_env_steps_per_s": med["env_steps_per_s"],
            "median_env_steps_per_cpu_s": statistics.median(x["env_steps_per_cpu_s"] for x in rs),
            "median_wall_s": med["wall_s"], "median_cpu_s": med["cpu_s"],
            "split_ms_per_env_step": med["split_ms_per_env_step"],
        })
    fast = next((s for s in summary if s["path"] == "fast"), None)
    for s in summary:
        if fast is not None:
            s["x_fast_wall"] = s["median_env_steps_per_s"] / fast["median_env_steps_per_s"]
            s["x_fast_cpu"] = s["median_env_steps_per_cpu_s"] / fast["median_env_steps_per_cpu_s"]

    print(f"{args.task}, {args.envs} env(s) per body, {args.updates} timed updates per run (+1 warm-up), "
          f"best/median of {args.repeat}, 1 torch thread; load average {load0[0]:.2f} -> {load1[0]:.2f} "
          f"on {os.cpu_count()} CPUs; rates are body-steps/s")
    print(f"{'path':7s} {'G':>3s} {'best/s':>7s} {'median/s':>8s} {'per cpu-s':>9s} | {'x fast':>6s} {'x fast cpu':>10s} | "
          f"ms per body-step: {'sim':>5s} {'policy':>6s} {'other':>5s} {'learn':>5s}")
    for s in summary:
        ms = s["split_ms_per_env_step"]
        print(f"{s['path']:7s} {s['bodies']:3d} {s['best_env_steps_per_s']:7.0f} {s['median_env_steps_per_s']:8.0f} "
              f"{s['median_env_steps_per_cpu_s']:9.0f} | {s.get('x_fast_wall', float('nan')):6.2f} "
              f"{s.get('x_fast_cpu', float('nan')):10.2f} | {'':17s}{ms['simulator']:5.3f} {ms['policy']:6.3f} "
              f"{ms['other']:5.3f} {ms['learner']:5.3f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"loadavg_before": load0, "loadavg_after": load1, "summary": summary, "runs": runs}, fh, indent=1)


if __name__ == "__main__":
    main()
