"""Run an exported aiea-service policy in EvoGym's own environment (evogym 2.0, gymnasium).

``aiea export`` copies this file into the export folder as ``run_in_evogym.py``; aiea-service
itself never runs or imports it. Needs only evogym, stable-baselines3 and numpy (1 or 2)::

    pip install evogym==2.0.0 stable-baselines3    # Python 3.10, as EvoGym's wheels are
    python run_in_evogym.py [EXPORT_DIR] [--json]

It loads ``policy.zip`` with plain ``PPO.load``, normalises each observation with the statistics
in ``vecnormalize.json`` (as VecNormalize did in training), adds the action offset (the policy
acts in [-0.4, 0.6]; EvoGym's actuators take [0.6, 1.6]) and plays one deterministic episode.
The return should land within EvoGym's own run-to-run spread of the fitness recorded in
``export.json`` (our simulator re-implements EvoGym's physics; a few chaotic bodies diverge).
"""

from __future__ import annotations

import argparse
import json
import random
from pathlib import Path

import numpy as np


def main() -> int:
    p = argparse.ArgumentParser(description="Play an exported policy in EvoGym's own env.")
    p.add_argument("folder", nargs="?", default=str(Path(__file__).resolve().parent),
                   help="the export folder (default: this script's)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    args = p.parse_args()
    folder = Path(args.folder)
    meta = json.loads((folder / "export.json").read_text())
    body = np.array(json.loads((folder / "body.json").read_text()), dtype=np.int64)
    norm = json.loads((folder / "vecnormalize.json").read_text())

    import evogym.envs  # noqa: F401  (registers EvoGym's tasks with gymnasium)
    import gymnasium as gym
    from stable_baselines3 import PPO

    model = PPO.load(folder / "policy.zip", device="cpu")
    env = gym.make(meta["task"], body=body)
    mean, var = np.asarray(norm["mean"], np.float64), np.asarray(norm["var"], np.float64)
    low, high = meta.get("action_clip", [0.6, 1.6])
    if meta.get("reset_seed") is not None:  # tasks that draw at reset (Catcher-v0 ...) draw with `random`
        random.seed(int(meta["reset_seed"]))
    obs, _ = env.reset()
    total, steps = 0.0, 0
    while True:
        x = np.asarray(obs, np.float64)
        if norm.get("normalize", True):
            x = np.clip((x - mean) / np.sqrt(var + norm["epsilon"]), -norm["clip_obs"], norm["clip_obs"])
        action, _ = model.predict(x.astype(np.float32)[None], deterministic=True)
        env_action = np.clip(np.asarray(action[0], np.float64) + meta["action_offset"], low, high)
        obs, reward, terminated, truncated, _ = env.step(env_action.astype(np.float32).astype(np.float64))
        total += float(reward)
        steps += 1
        if terminated or truncated:
            break
    env.close()
    out = {"task": meta["task"], "run_id": meta["run_id"], "eval_id": meta["eval_id"], "evogym_return": total,
           "steps": steps, "recorded_fitness": meta["fitness"]}
    if args.json:
        print(json.dumps(out))
    else:
        print(f"{meta['task']}: EvoGym return {total:.4f} over {steps} steps "
              f"(aiea-service recorded {meta['fitness']:.4f} for eval {meta['eval_id']} of {meta['run_id']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
