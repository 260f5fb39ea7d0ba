"""EvoGym + SB3 PPO peer: training throughput of the real EvoGym env under stock SB3 PPO.

The baseline that ``benchmarks/bench_ppo.py --evogym-python`` divides by. Standalone script,
never imported by ``aiea_service``; runs in a separate Python 3.10 environment with
``evogym==2.0.0`` and ``stable-baselines3`` (``setuptools<81`` for SB3 there)::

    <py310 venv>/bin/python benchmarks/evogym_sb3_peer.py --json

One training as EvoGym 1.0 sets PPO up (128 steps per env per update, 4 epochs x 4
minibatches, lr 2.5e-4, clip 0.1, value clip 0.1, 64-64 tanh, VecNormalize of observations
and rewards, one env, one torch thread), on the same body as ``aiea bench ppo`` (the
speed_bot demo body: ``bench_ppo.py`` passes it as ``--body``). One untimed warm-up update, then ``--updates`` timed
updates (collection + learning, no evaluation episodes): env-steps per wall and CPU second.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np
from evogym_peer import quiet_stdout  # this folder's EvoGym peer: fd 1 to /dev/null around EvoGym's banner


def run(task: str, body: list, updates: int, seed: int) -> dict:
    import torch

    torch.set_num_threads(1)
    with quiet_stdout():
        import evogym.envs  # noqa: F401  (registers the tasks)
        import gymnasium as gym
        from stable_baselines3 import PPO
        from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

        arr = np.asarray(body)
        venv = VecNormalize(DummyVecEnv([lambda: gym.make(task, body=arr)]), norm_obs=True, norm_reward=True)
        model = PPO("MlpPolicy", venv, learning_rate=2.5e-4, n_steps=128, batch_size=32, n_epochs=4,
                    gamma=0.99, gae_lambda=0.95, clip_range=0.1, clip_range_vf=0.1, ent_coef=0.01,
                    vf_coef=0.5, max_grad_norm=0.5, seed=seed, device="cpu", verbose=0,
                    policy_kwargs=dict(net_arch=dict(pi=[64, 64], vf=[64, 64]), activation_fn=torch.nn.Tanh))
        model.learn(128)  # warm-up update
        w0, c0 = time.perf_counter(), time.process_time()
        model.learn(updates * 128, reset_num_timesteps=False)
        wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    steps = updates * 128
    return {"peer": "evogym+sb3", "task": task, "updates": updates, "env_steps": steps,
            "env_steps_per_s": steps / wall, "env_steps_per_cpu_s": steps / cpu, "wall_s": wall, "cpu_s": cpu,
            "loadavg": list(os.getloadavg())}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="Walker-v0")
    ap.add_argument("--updates", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--body", required=True, help="BODY.json: a 2-D list of voxel codes, row 0 on top")
    ap.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    args = ap.parse_args(argv)
    if args.updates < 1:
        ap.error("--updates must be >= 1")
    with open(args.body) as f:
        body = json.load(f)
    res = run(args.task, body, args.updates, args.seed)
    print(json.dumps(res) if args.json else
          f"evogym+sb3 {args.task}: {res['env_steps_per_s']:.1f} env-steps/s wall, "
          f"{res['env_steps_per_cpu_s']:.1f} per CPU s ({res['env_steps']} steps)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
