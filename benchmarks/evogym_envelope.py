"""EvoGym chaos envelope: how far real EvoGym moves when the recorded actions are barely perturbed.

Standalone script, never imported by ``aiea_service``. It needs only evogym, gymnasium, numpy
and the standard library, and runs under a separate Python 3.10 environment::

    python3.10 -m venv .venv-evogym && .venv-evogym/bin/pip install evogym==2.0.0 "numpy<2"
    <python3.10 venv with evogym==2.0.0>/bin/python benchmarks/evogym_envelope.py
    <python3.10 venv with evogym==2.0.0>/bin/python benchmarks/evogym_envelope.py \\
        --replays 8 --cases Walker-v0__fixed__sine.npz --out /tmp/envelope.json

Purpose: the fidelity tests compare our simulator with trajectories recorded from EvoGym
(``tests/fixtures/evogym/*.npz``). EvoGym is itself chaotic, so "how close is close enough"
is measured here on EvoGym alone. For every fixture case the script

1. makes ``gymnasium.make(task, body=body)``, resets it and replays the recorded actions open
   loop (until terminated or truncated), checking that the return equals the fixture's
   ``reward.sum()`` (to 1e-12) and that the robot centre of mass matches the fixture's ``com``;
2. replays ``--replays`` times per noise level ``eps`` in ``--noise`` (default 1e-9 and 1e-6)
   with ``actions + uniform(-eps, eps)``, clipped to [0.6, 1.6]; the noise comes from a
   ``numpy.random.RandomState`` seeded from (case file, eps, replay index), so runs repeat.

Each replay records its episode return, number of steps, whether it terminated, the final
robot centre of mass (mean of the robot's point positions, simulator units, read as EvoGym's
tasks do: ``env.unwrapped.object_pos_at_time(env.unwrapped.get_time(), "robot")``, already
scaled by ``BenchmarkBase`` to simulator units) and the first step ``t`` (env steps taken,
i.e. the row of ``com (T+1, 2)``) at which its centre of mass is more than 1e-3 (Euclidean)
from the exact replay's, or ``null`` if it never is over the steps both replays have.

If the exact episode terminated early (Carrier-v0 fixed/sine: the "unstable" check at step
314) a noisy replay may outlive it; the recorded actions are then continued with the case's
own action rule (``index.json`` -> ``action_kinds``; the rule is checked to reproduce the
recorded actions bit for bit) up to ``max_episode_steps``.

Results go to ``tests/fixtures/evogym/envelope.json`` (``--out``); progress goes to stderr.
EvoGym's own prints (version banner, "SIMULATION UNSTABLE") are kept off stdout.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import json
import os
import sys
import time
import warnings
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
FIXTURES = ROOT / "tests" / "fixtures" / "evogym"
LOW, HIGH = 0.6, 1.6
RETURN_TOL = 1e-12
DIVERGENCE_TOL = 1e-3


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


def dumps(obj: Any, indent: int = 0) -> str:
    """JSON with one key per line but every list on a single line (keeps the file compact)."""
    if isinstance(obj, dict):
        pad = " " * (indent + 1)
        items = [f"{pad}{json.dumps(k)}: {dumps(v, indent + 1)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + " " * indent + "}" if items else "{}"
    return json.dumps(obj)


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def action_rule(kind: str, steps: int, n: int) -> np.ndarray:
    """The fixture generator's open-loop actions (index.json -> action_kinds)."""
    if kind == "ones":
        return np.ones((steps, n))
    if kind == "sine":
        t = np.arange(steps)[:, None]
        j = np.arange(n)[None, :]
        return np.clip(1.1 + 0.5 * np.sin(2 * np.pi * t / 20 + j), LOW, HIGH)
    if kind == "random":
        return np.random.RandomState(0).uniform(LOW, HIGH, size=(steps, n))
    raise ValueError(f"unknown action kind {kind!r}")


def full_actions(recorded: np.ndarray, kind: str, max_steps: int) -> np.ndarray:
    """Recorded actions, continued by the action rule up to max_steps if the episode ended early."""
    if len(recorded) >= max_steps:
        return recorded
    rule = action_rule(kind, max_steps, recorded.shape[1])
    if not np.array_equal(rule[: len(recorded)], recorded):
        log(f"  action rule {kind!r} does not reproduce the recorded actions; not extending")
        return recorded
    return rule


def robot_com(env: gym.Env) -> np.ndarray:
    base = env.unwrapped
    return np.mean(base.object_pos_at_time(base.get_time(), "robot"), axis=1)


def replay(env: gym.Env, actions: np.ndarray) -> dict[str, Any]:
    """Reset and step open loop until terminated/truncated or the actions run out."""
    env.reset()
    coms = [robot_com(env)]
    total = 0.0
    terminated = truncated = False
    steps = 0
    for action in actions:
        _obs, reward, terminated, truncated, _info = env.step(action)
        total += float(reward)
        steps += 1
        coms.append(robot_com(env))
        if terminated or truncated:
            break
    return {
        "return": total,
        "steps": steps,
        "terminated": bool(terminated),
        "truncated": bool(truncated),
        "com": np.array(coms),
    }


def first_divergence(com: np.ndarray, ref: np.ndarray) -> int | None:
    m = min(len(com), len(ref))
    dist = np.linalg.norm(com[:m] - ref[:m], axis=1)
    over = np.nonzero(dist > DIVERGENCE_TOL)[0]
    return int(over[0]) if over.size else None


def noise_seed(case: str, eps: float, k: int) -> int:
    return zlib.crc32(f"{case}|{eps!r}|{k}".encode())


def run_case(path: Path, max_steps: int, noises: list[float], replays: int) -> dict[str, Any]:
    data = np.load(path)
    task = str(data["task"])
    body = np.asarray(data["body"])
    kind = str(data["action_kind"])
    recorded = np.asarray(data["actions"], dtype=float)
    fixture_return = float(np.sum(data["reward"]))
    with quiet_stdout():
        env = gym.make(task, body=body)
        exact = replay(env, recorded)
    com_err = (
        float(np.max(np.abs(exact["com"] - data["com"])))
        if exact["com"].shape == data["com"].shape
        else float("inf")
    )
    return_err = abs(exact["return"] - fixture_return)
    log(
        f"{path.name}: exact return {exact['return']:.12g} (fixture {fixture_return:.12g}, "
        f"|diff| {return_err:.3g}{' OK' if return_err <= RETURN_TOL else ' MISMATCH'}), "
        f"{exact['steps']} steps, com vs fixture max|diff| {com_err:.3g}"
    )
    actions = full_actions(recorded, kind, max_steps)
    result: dict[str, Any] = {
        "exact_return": exact["return"],
        "exact_steps": exact["steps"],
        "exact_terminated": exact["terminated"],
        "exact_final_com": exact["com"][-1].tolist(),
        "fixture_return": fixture_return,
        "exact_return_abs_diff": return_err,
        "exact_com_max_abs_diff_vs_fixture": com_err,
        "noisy_actions_extended_to": len(actions) if len(actions) > len(recorded) else None,
        "noise": {},
    }
    for eps in noises:
        rows: dict[str, list[Any]] = {
            "returns": [], "steps": [], "terminated": [], "final_com": [], "first_divergence_step": []
        }
        for k in range(replays):
            rng = np.random.RandomState(noise_seed(path.name, eps, k))
            noisy = np.clip(actions + rng.uniform(-eps, eps, size=actions.shape), LOW, HIGH)
            with quiet_stdout():
                r = replay(env, noisy)
            rows["returns"].append(r["return"])
            rows["steps"].append(r["steps"])
            rows["terminated"].append(r["terminated"])
            rows["final_com"].append(r["com"][-1].tolist())
            rows["first_divergence_step"].append(first_divergence(r["com"], exact["com"]))
        rets = rows["returns"]
        spread = max(np.linalg.norm(np.array(c) - exact["com"][-1]) for c in rows["final_com"])
        log(
            f"  eps {eps:g}: returns [{min(rets):.6g}, {max(rets):.6g}], final com spread "
            f"{spread:.3g}, first divergence {rows['first_divergence_step']}"
        )
        result["noise"][f"{eps:.0e}"] = rows
    env.close()
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replays", type=int, default=8, help="noisy replays per noise level (K)")
    parser.add_argument("--noise", type=float, nargs="+", default=[1e-9, 1e-6])
    parser.add_argument("--cases", nargs="*", help="fixture file names (default: all *.npz)")
    parser.add_argument("--fixtures", type=Path, default=FIXTURES)
    parser.add_argument("--out", type=Path, default=FIXTURES / "envelope.json")
    args = parser.parse_args(argv)
    if args.replays < 1:
        parser.error("--replays must be >= 1")

    warnings.filterwarnings("ignore", message=".*is out of date.*")
    with quiet_stdout():
        import evogym.envs  # noqa: F401  (registers the EvoGym tasks with gymnasium)

    index = json.loads((args.fixtures / "index.json").read_text())
    max_steps = {run["file"]: int(run["max_episode_steps"]) for run in index["runs"]}
    names = args.cases or sorted(p.name for p in args.fixtures.glob("*.npz"))
    t0 = time.perf_counter()
    cases = {}
    for name in names:
        cases[name] = run_case(args.fixtures / name, max_steps.get(name, 500), args.noise, args.replays)
    out = {
        "generator": "benchmarks/evogym_envelope.py",
        "evogym": importlib.metadata.version("evogym"),
        "replays_per_noise": args.replays,
        "noise_levels": [f"{eps:.0e}" for eps in args.noise],
        "divergence_tol": DIVERGENCE_TOL,
        "cases": cases,
    }
    args.out.write_text(dumps(out) + "\n")
    log(f"wrote {args.out} ({len(cases)} cases, {time.perf_counter() - t0:.0f} s)")
    bad = [n for n, c in cases.items() if c["exact_return_abs_diff"] > RETURN_TOL]
    if bad:
        log(f"exact replay return mismatch: {bad}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
