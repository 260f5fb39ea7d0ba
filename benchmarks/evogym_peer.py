"""EvoGym peer benchmark: throughput of the real EvoGym simulator, for side-by-side comparison.

Standalone script, never imported by ``aiea_service``. It needs only evogym, gymnasium, numpy
and the standard library, and runs under a separate Python 3.10 environment::

    python3.10 -m venv .venv-evogym && .venv-evogym/bin/pip install evogym==2.0.0 "numpy<2"
    <python3.10 venv with evogym==2.0.0>/bin/python benchmarks/evogym_peer.py --json

For each of ``--bodies`` random valid 5x5 bodies (``evogym.sample_robot``) it makes the task env,
resets it and takes ``--steps`` env steps with uniform random actions (resetting on
terminated/truncated). Only the ``env.step`` calls are timed, in wall time (``perf_counter``) and
process CPU time (``process_time``). With ``--json`` the last stdout line is one JSON object;
EvoGym's own prints (its simulator banner) are kept off stdout.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import json
import os
import platform
import random
import sys
import time
from collections.abc import Iterator
from typing import Any

import gymnasium as gym
import numpy as np


@contextlib.contextmanager
def quiet_stdout() -> Iterator[None]:
    """Send fd 1 (Python and C++ prints alike) to /dev/null for the duration."""
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def run(task: str, bodies: int, steps: int, seed: int) -> dict[str, Any]:
    random.seed(seed)
    np.random.seed(seed)
    rng = np.random.RandomState(seed)
    wall = cpu = 0.0
    resets = 0
    with quiet_stdout():
        import evogym
        import evogym.envs  # noqa: F401  (registers the EvoGym tasks with gymnasium)

        for _ in range(bodies):
            body, _connections = evogym.sample_robot((5, 5))
            env = gym.make(task, body=body)
            env.reset(seed=int(rng.randint(2**31 - 1)))
            space = env.action_space
            actions = rng.uniform(space.low, space.high, size=(steps, *space.shape))
            for action in actions:
                w0, c0 = time.perf_counter(), time.process_time()
                _obs, _rew, terminated, truncated, _info = env.step(action)
                wall += time.perf_counter() - w0
                cpu += time.process_time() - c0
                if terminated or truncated:
                    env.reset()
                    resets += 1
            env.close()
    env_steps = bodies * steps
    return {
        "simulator": "evogym",
        "evogym_version": importlib.metadata.version("evogym"),
        "task": task,
        "bodies": bodies,
        "steps_per_body": steps,
        "env_steps": env_steps,
        "resets": resets,
        "seed": seed,
        "wall_s": wall,
        "cpu_s": cpu,
        "env_steps_per_s": env_steps / wall if wall > 0 else float("nan"),
        "loadavg": list(os.getloadavg()),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="Walker-v0")
    parser.add_argument("--bodies", type=int, default=8, help="number of random 5x5 bodies")
    parser.add_argument("--steps", type=int, default=300, help="env steps per body")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", action="store_true", help="print one JSON object as the last line")
    args = parser.parse_args(argv)
    if args.bodies < 1 or args.steps < 1:
        parser.error("--bodies and --steps must be >= 1")
    result = run(args.task, args.bodies, args.steps, args.seed)
    if args.json:
        print(json.dumps(result))
    else:
        load = ", ".join(f"{x:.2f}" for x in result["loadavg"])
        print(
            f"evogym {result['evogym_version']} {result['task']}: {result['env_steps']} env steps "
            f"({result['bodies']} bodies x {result['steps_per_body']}) in {result['wall_s']:.3f} s wall, "
            f"{result['cpu_s']:.3f} s CPU -> {result['env_steps_per_s']:.1f} env steps/s "
            f"(loadavg {load})"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
