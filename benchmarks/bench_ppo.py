"""PPO training throughput, including learning: SB3's stock PPO, today's fast path and the
population-batched learner, side by side in one process.

    python benchmarks/bench_ppo.py [--task Walker-v0] [--envs 1] [--bodies 1 4 12 20] [--updates 20]
                                   [--repeat 3] [--paths stock fast batched kernel] [--threads T]
                                   [--evogym-python PY310] [--json OUT]

"stock" and "fast" are one training as ``train_body`` builds it (EvoGym 1.0 settings: 128
steps per env per update, 4 epochs x 4 minibatches, 64-64 tanh, VecNormalize), body
``demo_body()`` (speed_bot), ``--envs`` envs: "stock" is SB3's PPO + VecNormalize
(``fast_collect`` and ``fused_adam`` off), "fast" the default single-body path (FastPPO's
numpy-policy collection, LeanVecNormalize, fused Adam, SB3's ``train()``). "batched" trains
G copies of the same body with G seeds together (``control.batched``, the numpy rollout
collection), "kernel" the same learner with the whole rollout in one simulator launch
(``PPOSettings.rollout="kernel"``, new runs' default), for each G of ``--bodies``; their rate
is body-steps per second, so it compares per body-step with the
others. One torch thread throughout. Each measurement is a fresh training: one untimed
warm-up update, then ``--updates`` timed updates (collection + learning; no evaluation
episodes). The order of the measurements rotates between repeats. The machine may be shared:
we report the best and the median wall-clock rates, the rate per CPU second (less sensitive
to other jobs), the ratios to "fast" at the same --envs, and where the time went in the
median run: simulator (``BatchSimulator.step``), policy, other (TaskBatch, VecEnv,
normalisation, buffers, Python) and learning (SB3's ``train()`` / the batched update).
With ``--evogym-python`` (a Python 3.10 venv with evogym 2.0 and SB3), each repeat also runs
``evogym_sb3_peer.py``: stock SB3 PPO on EvoGym's own env and the same body, the baseline of
the ``x evogym`` columns. ``--threads``: Taichi's CPU threads (default all; Ray's PPO workers
run 1).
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
    ap.add_argument("--paths", nargs="+", default=["stock", "fast", "batched", "kernel"],
                    choices=["stock", "fast", "batched", "kernel"])
    ap.add_argument("--threads", type=int, default=None, help="Taichi CPU threads (default: all)")
    ap.add_argument("--evogym-python", help="Python of a venv with evogym 2.0 + SB3: the EvoGym + SB3 baseline")
    ap.add_argument("--json", help="write every run and the summary to this file")
    args = ap.parse_args()

    import torch

    from aiea_service.bench import bench_ppo, bench_ppo_batched

    torch.set_num_threads(1)
    if args.threads:
        from aiea_service.sim import kernels as K

        K.init("cpu", args.threads)
    cases = [(p, 1) for p in args.paths if p not in ("batched", "kernel")]
    for p in ("batched", "kernel"):
        if p in args.paths:
            cases += [(p, g) for g in args.bodies]
    if args.evogym_python:
        cases.append(("evogym", 1))

    def measure(path: str, g: int, seed: int) -> dict:
        if path == "evogym":
            return evogym_peer(args.evogym_python, args.task, args.updates, seed)
        if path in ("batched", "kernel"):
            return bench_ppo_batched(args.task, bodies=g, updates=args.updates, seed=seed, envs=args.envs,
                                     rollout="numpy" if path == "batched" else "kernel")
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
            "split_ms_per_env_step": med.get("split_ms_per_env_step", {}),
        })
    fast = next((s for s in summary if s["path"] == "fast"), None)
    peer = next((s for s in summary if s["path"] == "evogym"), None)
    for s in summary:
        if fast is not None:
            s["x_fast_wall"] = s["median_env_steps_per_s"] / fast["median_env_steps_per_s"]
            s["x_fast_cpu"] = s["median_env_steps_per_cpu_s"] / fast["median_env_steps_per_cpu_s"]
        if peer is not None:
            s["x_evogym_wall"] = s["median_env_steps_per_s"] / peer["median_env_steps_per_s"]
            s["x_evogym_cpu"] = s["median_env_steps_per_cpu_s"] / peer["median_env_steps_per_cpu_s"]

    print(f"{args.task}, {args.envs} env(s) per body, {args.updates} timed updates per run (+1 warm-up), "
          f"best/median of {args.repeat}, 1 torch thread; load average {load0[0]:.2f} -> {load1[0]:.2f} "
          f"on {os.cpu_count()} CPUs; rates are body-steps/s")
    print(f"{'path':7s} {'G':>3s} {'best/s':>7s} {'median/s':>8s} {'per cpu-s':>9s} | {'x fast':>6s} {'x fast cpu':>10s} | "
          f"{'x evogym':>8s} {'x evogym cpu':>12s} | ms per body-step: {'sim':>5s} {'policy':>6s} {'other':>5s} {'learn':>5s}")
    nan = float("nan")
    for s in summary:
        ms = s.get("split_ms_per_env_step", {})
        print(f"{s['path']:7s} {s['bodies']:3d} {s['best_env_steps_per_s']:7.0f} {s['median_env_steps_per_s']:8.0f} "
              f"{s['median_env_steps_per_cpu_s']:9.0f} | {s.get('x_fast_wall', nan):6.2f} "
              f"{s.get('x_fast_cpu', nan):10.2f} | {s.get('x_evogym_wall', nan):8.1f} {s.get('x_evogym_cpu', nan):12.1f} | "
              f"{'':17s}{ms.get('simulator', nan):5.3f} {ms.get('policy', nan):6.3f} "
              f"{ms.get('other', nan):5.3f} {ms.get('learner', nan):5.3f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"loadavg_before": load0, "loadavg_after": load1, "summary": summary, "runs": runs}, fh, indent=1)


def evogym_peer(python: str, task: str, updates: int, seed: int) -> dict:
    """evogym_sb3_peer.py in the EvoGym venv, on the demo body; its JSON line."""
    import subprocess
    import tempfile
    from pathlib import Path

    from aiea_service.demo import demo_body

    with tempfile.TemporaryDirectory() as tmp:
        body = Path(tmp) / "body.json"
        body.write_text(json.dumps(demo_body().tolist()))
        script = Path(__file__).with_name("evogym_sb3_peer.py")
        out = subprocess.run([python, str(script), "--task", task, "--updates", str(updates), "--seed", str(seed),
                              "--body", str(body), "--json"], capture_output=True, text=True, check=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    res["bodies"] = 1
    return res


if __name__ == "__main__":
    main()
