"""Widen EvoGym's own noise envelope for chaotic fixture cases (more +-1e-6 noisy replays).

    <python3.10 venv with evogym==2.0.0>/bin/python benchmarks/evogym_envelope_extra.py \\
        Carrier-v1__rand_a__sine.npz --replays 23

Four noisy replays (record_evogym_tasks.py) under-sample the spread of the most chaotic
cases; this replays one case more times in EvoGym itself and stores the returns in
tests/fixtures/evogym_tasks/envelope_extra.json, which the fidelity test merges in.
Standalone: imports only evogym, gymnasium, numpy and the standard library.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import gymnasium as gym
import numpy as np

DIR = Path(__file__).resolve().parents[1] / "tests" / "fixtures" / "evogym_tasks"


def actions_of(d) -> np.ndarray:
    T, n = int(d["max_episode_steps"]), int(d["act_dim"])
    t, j = np.arange(T)[:, None], np.arange(n)[None, :]
    kind = str(d["kind"])
    if kind == "sine":
        return np.clip(1.1 + 0.5 * np.sin(2 * np.pi * t / 20 + j), 0.6, 1.6)
    if kind == "random":
        return np.random.RandomState(int(d["random_seed"])).uniform(0.6, 1.6, size=(T, n))
    c, A, P, phi = (float(d[k]) for k in ("c", "A", "P", "phi"))
    return np.clip(c + A * np.sin(2 * np.pi * t / P + j * phi), 0.6, 1.6)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("case")
    ap.add_argument("--replays", type=int, default=23)
    ap.add_argument("--eps", type=float, default=1e-6)
    args = ap.parse_args()
    import evogym.envs  # noqa: F401  (registers the tasks)

    d = dict(np.load(DIR / args.case))
    acts = actions_of(d)
    devnull, saved = os.open(os.devnull, os.O_WRONLY), os.dup(1)
    os.dup2(devnull, 1)  # EvoGym prints from C++ and Python
    try:
        env = gym.make(str(d["task"]), body=d["body"])
        returns = []
        for k in range(args.replays):
            env.reset()
            noisy = np.clip(acts + np.random.RandomState(1000 + k).uniform(-args.eps, args.eps, acts.shape), 0.6, 1.6)
            total = 0.0
            for a in noisy:
                _, r, term, trunc, _ = env.step(a)
                total += r
                if term or trunc:
                    break
            returns.append(total)
    finally:
        os.dup2(saved, 1)
    out = DIR / "envelope_extra.json"
    data = json.loads(out.read_text()) if out.exists() else {}
    data[args.case] = {"generator": "benchmarks/evogym_envelope_extra.py", "evogym": "2.0.0", "eps": args.eps,
                       "seeds": f"RandomState(1000 + k), k < {args.replays}", "returns": returns}
    out.write_text(json.dumps(data, indent=1))
    print(json.dumps({"case": args.case, "min": min(returns), "max": max(returns), "replays": len(returns)}))


if __name__ == "__main__":
    main()
