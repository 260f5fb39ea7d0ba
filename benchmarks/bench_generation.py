"""One generation's trainings through an evaluator, each PPO engine side by side in one process.

    python benchmarks/bench_generation.py [--bodies 8] [--updates 20] [--ray] [--json OUT]

k random Walker-v0 bodies (seeded), ``--updates`` PPO updates of 128 steps each with one
evaluation episode at the end (EvoGym 1.0 settings otherwise): what one generation of a run
costs. ``LocalEvaluator`` (or, with ``--ray``, ``RayEvaluator`` on a private 2-CPU Ray, default
group sizes) trains them with ``sb3`` (one body after the other) and with ``batched`` (the
group together); engines alternate, ``--repeat`` times. Prints wall and CPU seconds per engine,
the sb3 / batched ratios, and checks that both engines produced a result for every body.
Absolute numbers depend on the machine's load; compare the ratios.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time

import numpy as np


def requests(k: int, updates: int, engine: str):
    from aiea_service.body import random_body
    from aiea_service.control.ppo import PPOSettings
    from aiea_service.evolution.evaluator import RealRequest

    rng = np.random.default_rng(12)
    s = PPOSettings(updates=updates, eval_every=updates, engine=engine)
    return [RealRequest(i, "Walker-v0", random_body(rng), 1000 + i, s) for i in range(k)]


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--bodies", type=int, default=8)
    p.add_argument("--updates", type=int, default=20)
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--ray", action="store_true")
    p.add_argument("--json", default=None)
    a = p.parse_args()
    if a.ray:
        from workers.evaluator import RayEvaluator

        ev = RayEvaluator(local_cpus=2, pool_size=1)
    else:
        from aiea_service.evolution.evaluator import LocalEvaluator

        ev = LocalEvaluator()
    for engine in ("sb3", "batched"):  # warm-up: Taichi compile, imports, Ray workers
        ev.evaluate(requests(1, 1, engine))
    runs: dict[str, list[dict]] = {"sb3": [], "batched": []}
    try:
        for r in range(a.repeat):
            for engine in (["sb3", "batched"] if r % 2 == 0 else ["batched", "sb3"]):
                w0, c0 = time.perf_counter(), time.process_time()
                res = ev.evaluate(requests(a.bodies, a.updates, engine))
                wall, cpu = time.perf_counter() - w0, time.process_time() - c0
                ok = sum(x.status == "ok" for x in res)
                runs[engine].append({"wall_s": wall, "driver_cpu_s": cpu, "ok": ok,
                                     "body_cost_cpu_s": sum(x.timings.get("cpu_s", 0.0) for x in res),
                                     "mean_fitness": float(np.mean([x.fitness for x in res if x.status == "ok"]))})
                print(f"{engine:8s} repeat {r}: wall {wall:7.2f} s, body CPU {runs[engine][-1]['body_cost_cpu_s']:7.2f} s, "
                      f"{ok}/{a.bodies} ok", flush=True)
    finally:
        if hasattr(ev, "close"):
            ev.close()
    med = {e: {k: statistics.median(x[k] for x in v) for k in ("wall_s", "body_cost_cpu_s")} for e, v in runs.items()}
    out = {"evaluator": "ray" if a.ray else "local", "bodies": a.bodies, "updates": a.updates, "repeat": a.repeat,
           "median": med, "sb3_over_batched_wall": med["sb3"]["wall_s"] / med["batched"]["wall_s"],
           "sb3_over_batched_body_cpu": med["sb3"]["body_cost_cpu_s"] / max(1e-9, med["batched"]["body_cost_cpu_s"]),
           "loadavg": os.getloadavg(), "runs": runs}
    print(f"sb3 / batched: wall x{out['sb3_over_batched_wall']:.2f}, recorded body CPU "
          f"x{out['sb3_over_batched_body_cpu']:.2f} (load {out['loadavg'][0]:.1f})")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
