"""VecEnv throughput: BatchedVecEnv against SB3's DummyVecEnv over the gymnasium env.

    python benchmarks/bench_vecenv.py [--task Walker-v0] [--n 1 8] [--steps 2000] [--json OUT.json]

Same body (EvoGym's speed_bot), same uniform random actions (float32, as PPO sends them),
autoreset at the task's time limit, CPU, float64. ``--steps`` is env-steps per measurement
(``steps / n`` VecEnv steps). Figures are env-steps/s (VecEnv steps x n per second), the best
of ``--repeat`` interleaved runs (the machine is shared and noisy).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np


def measure(venv, steps: int, seed: int = 0) -> float:
    n = venv.num_envs
    calls = max(1, steps // n)
    acts = np.random.default_rng(seed).uniform(0.6, 1.6, size=(calls, n, venv.action_space.shape[0]))
    acts = acts.astype(np.float32)
    venv.reset()
    for a in acts[: max(1, calls // 20)]:  # warm-up (first-call work, caches)
        venv.step(a)
    t0 = time.perf_counter()
    for a in acts:
        venv.step(a)
    return calls * n / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="Walker-v0")
    ap.add_argument("--n", type=int, nargs="+", default=[1, 8])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", help="write the figures to this file")
    args = ap.parse_args()

    import gymnasium
    from stable_baselines3.common.vec_env import DummyVecEnv

    import aiea_service.envs  # noqa: F401  (registers aiea/*)
    from aiea_service.demo import demo_body
    from aiea_service.envs import BatchedVecEnv

    body = demo_body("speed_bot")
    rows = []
    for n in args.n:
        bv = BatchedVecEnv(args.task, body, n)
        dv = DummyVecEnv([lambda: gymnasium.make(f"aiea/{args.task}", body=body) for _ in range(n)])
        batched = dummy = 0.0
        for r in range(args.repeat):  # alternate the order: neither side always runs first
            for which in ((0, 1) if r % 2 == 0 else (1, 0)):
                if which == 0:
                    batched = max(batched, measure(bv, args.steps, seed=r))
                else:
                    dummy = max(dummy, measure(dv, args.steps, seed=r))
        rows.append({"task": args.task, "n": n, "batched_steps_s": round(batched, 1), "dummy_steps_s": round(dummy, 1),
                     "speedup": round(batched / dummy, 2)})
        print(f"n={n:3d}  BatchedVecEnv {batched:8.0f} env-steps/s   DummyVecEnv {dummy:8.0f} env-steps/s   "
              f"x{batched / dummy:.2f}")
    print(f"load average {os.getloadavg()[0]:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
