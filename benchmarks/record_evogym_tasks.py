"""Record reference trajectories from the real EvoGym for all 32 of its registered tasks.

Standalone script, never imported by ``aiea_service``. It needs only evogym, gymnasium, numpy
and the standard library, and runs under a separate Python 3.10 environment::

    python3.10 -m venv .venv-evogym && .venv-evogym/bin/pip install evogym==2.0.0 "numpy<2"
    nice -n 10 <python3.10 venv with evogym==2.0.0>/bin/python benchmarks/record_evogym_tasks.py
    <python3.10 venv with evogym==2.0.0>/bin/python benchmarks/record_evogym_tasks.py \\
        --tasks Catcher-v0 Walker-v0 --out /tmp/evogym_tasks
    <python3.10 venv with evogym==2.0.0>/bin/python benchmarks/record_evogym_tasks.py --index-only

Purpose: the fidelity tests judge our EvoGym re-implementation against EvoGym itself. This
script records, for every task id that evogym registers with gymnasium (entry point in
``evogym.envs``; 32 of them, including the misspelled ``WingspanMazimizer-v0``), two random
5x5 bodies x three open-loop action kinds, each as one exact episode plus a small chaos
envelope (the same episode replayed with +-1e-6 action noise).

Each task is recorded in its own child process (EvoGym's C++ simulator was seen to segfault in
``gymnasium.make`` after many environments had been built in one process; a crashed child is
retried, ``--retries``). The run is resumable: a case whose fixture file already exists is
skipped, and
``index.json`` / ``envelope.json`` are rebuilt from all fixture files at the end
(``--index-only`` does only that). Progress goes to stderr; EvoGym's own prints (version
banner from C++, "SIMULATION UNSTABLE... TERMINATING" from Python) are kept off stdout.

Bodies (``rand_a``, ``rand_b``)
    ``random.seed(s); np.random.seed(s); body = evogym.sample_robot((5, 5))[0]`` with
    ``s = zlib.crc32(f"{task}|{body_name}|{attempt}".encode())`` and ``attempt = 0``; if
    ``gymnasium.make(task, body=body)`` (or its first reset) raises, e.g. because the body's
    bounding box overlaps terrain, or the body equals the task's other body, ``attempt`` is
    increased. The seed and attempt used are recorded (``body_seed``, ``body_attempt``). Bodies
    are passed to gymnasium.make without ``connections`` (full connectivity).

Actions (T = the task's ``max_episode_steps``, n = action dim, float64 numpy)::

    t = np.arange(T)[:, None]; j = np.arange(n)[None, :]
    sine    a = np.clip(1.1 + 0.5 * np.sin(2 * np.pi * t / 20 + j), 0.6, 1.6)
    random  a = np.random.RandomState(random_seed).uniform(0.6, 1.6, size=(T, n))
    gait    a = np.clip(c + A * np.sin(2 * np.pi * t / P + j * phi), 0.6, 1.6)

    random_seed = zlib.crc32(f"{task}|{body_name}|random".encode())
    gait: 16 candidates drawn with rng = np.random.RandomState(zlib.crc32(f"{task}|{body_name}|gait"
    .encode())), per candidate in this order c = rng.uniform(0.9, 1.3), A = rng.uniform(0.2, 0.5),
    P = rng.uniform(8, 40), phi = rng.uniform(0, 2*pi); each is scored by its return over the
    first min(T, 300) steps (an episode may end earlier), the best (first on ties) is recorded
    over the full episode. Candidates and scores are stored too.

Reset randomness (Catcher-v0: package/peg offsets; BidirectionalWalker-v0: goal list): every
reset of these tasks (exact run, gait scoring, noisy replays) is preceded by
``random.seed(reset_seed)`` with ``reset_seed = zlib.crc32(f"{task}|{body_name}|{kind}|reset"
.encode())``; other tasks store ``reset_seed = -1`` (nothing seeded). What was drawn is stored.

Fixture ``<task>__<body_name>__<kind>.npz`` (np.savez_compressed; strings are numpy unicode
scalars, so ``np.load`` needs no pickle):
    task, kind, body_name (str); body (5, 5) int8 (EvoGym voxel codes, row 0 = top);
    body_seed, body_attempt; obs_dim, act_dim, max_episode_steps;
    kind parameters: random -> random_seed, random_shape (2,) = (T, n);
        gait -> c, A, P, phi (float64), gait_candidates (16, 4) columns (c, A, P, phi),
        gait_scores (16,), gait_score_steps, gait_seed; sine -> nothing;
    reset_seed (-1 if unused); Catcher-v0: catcher_offset (2,) = (ox, oy) from
        random.randint(-6, 4), random.randint(0, 5), package_pos (2,) = (21+ox, 41+oy),
        peg1_pos = (17+ox, 39+oy), peg2_pos = (19+ox, 25+oy) (voxel grid positions of the
        objects' lower-left cells); BidirectionalWalker-v0: goals (m,) int (voxel x, target 0.1*g);
    obs0 (d,) from reset; obs_steps (k,) and obs_at (k, d): observations after steps 1, 2, 10,
        50, 100 (those that exist); reward (T',), terminated (T',), truncated (T',) bool;
    com (T'+1, 2): robot centre of mass, mean of
        ``env.unwrapped.object_pos_at_time(env.unwrapped.get_time(), "robot")`` over points
        (simulator units), row 0 after reset;
    object_name + object_com (T'+1, 2) for tasks with a package ("package": Carrier, Pusher,
        Thrower, Catcher, Lifter) or beam ("beam": BeamToppler, BeamSlider);
    noisy_returns, noisy_steps, noisy_terminated (K,), noisy_final_com (K, 2): the envelope
        replays (also collected in envelope.json); record_seconds (wall time of the case).

Envelope: each case is replayed K = 4 times with actions ``np.clip(a + np.random.RandomState(
zlib.crc32(f"{file}|{k}".encode())).uniform(-1e-6, 1e-6, size=(T, n)), 0.6, 1.6)``, k = 0..K-1,
where ``a`` is the kind's action rule over the full T steps (so a noisy replay may outlive an
exact episode that terminated early).
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.metadata
import json
import os
import random
import subprocess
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
OUT = ROOT / "tests" / "fixtures" / "evogym_tasks"
LOW, HIGH = 0.6, 1.6
BODY_NAMES = ("rand_a", "rand_b")
KINDS = ("sine", "random", "gait")
OBS_STEPS = (1, 2, 10, 50, 100)
NOISE_EPS = 1e-6
RESET_RANDOM_TASKS = ("Catcher-v0", "BidirectionalWalker-v0")
FIRST_TASKS = (
    "Catcher-v0",
    "BidirectionalWalker-v0",
    "Flipper-v0",
    "AreaMaximizer-v0",
    "AreaMinimizer-v0",
    "WingspanMazimizer-v0",
    "HeightMaximizer-v0",
    "Traverser-v0",
    "BridgeWalker-v0",
    "CaveCrawler-v0",
)
TRACKED_OBJECTS = ("package", "beam")
MAX_BODY_ATTEMPTS = 50

ACTION_RULES = (
    "t = np.arange(T)[:, None]; j = np.arange(n)[None, :] (T = max_episode_steps, n = act_dim)\n"
    "  sine    np.clip(1.1 + 0.5 * np.sin(2 * np.pi * t / 20 + j), 0.6, 1.6)\n"
    "  random  np.random.RandomState(random_seed).uniform(0.6, 1.6, size=(T, n))\n"
    "  gait    np.clip(c + A * np.sin(2 * np.pi * t / P + j * phi), 0.6, 1.6)"
)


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


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def dumps(obj: Any, indent: int = 0) -> str:
    """JSON with one key per line but every list on a single line (keeps the file compact)."""
    if isinstance(obj, dict):
        pad = " " * (indent + 1)
        items = [f"{pad}{json.dumps(k)}: {dumps(v, indent + 1)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + " " * indent + "}" if items else "{}"
    if isinstance(obj, list) and obj and isinstance(obj[0], dict):
        pad = " " * (indent + 1)
        items = [pad + dumps(v, indent + 1) for v in obj]
        return "[\n" + ",\n".join(items) + "\n" + " " * indent + "]"
    return json.dumps(obj)


def crc(text: str) -> int:
    return zlib.crc32(text.encode())


def case_file(task: str, body_name: str, kind: str) -> str:
    return f"{task}__{body_name}__{kind}.npz"


# --------------------------------------------------------------------------------------------
# action rules


def sine_actions(steps: int, n: int) -> np.ndarray:
    t = np.arange(steps)[:, None]
    j = np.arange(n)[None, :]
    return np.clip(1.1 + 0.5 * np.sin(2 * np.pi * t / 20 + j), LOW, HIGH)


def random_actions(steps: int, n: int, seed: int) -> np.ndarray:
    return np.random.RandomState(seed).uniform(LOW, HIGH, size=(steps, n))


def gait_actions(steps: int, n: int, c: float, A: float, P: float, phi: float) -> np.ndarray:
    t = np.arange(steps)[:, None]
    j = np.arange(n)[None, :]
    return np.clip(c + A * np.sin(2 * np.pi * t / P + j * phi), LOW, HIGH)


def gait_candidates(seed: int, count: int) -> np.ndarray:
    rng = np.random.RandomState(seed)
    rows = []
    for _ in range(count):
        c = rng.uniform(0.9, 1.3)
        A = rng.uniform(0.2, 0.5)
        P = rng.uniform(8, 40)
        phi = rng.uniform(0, 2 * np.pi)
        rows.append((c, A, P, phi))
    return np.array(rows, dtype=np.float64)


# --------------------------------------------------------------------------------------------
# evogym helpers


def evogym_tasks() -> list[str]:
    """Task ids whose gymnasium entry point lives in evogym.envs, in registration order."""
    ids = [
        spec.id
        for spec in gym.registry.values()
        if isinstance(spec.entry_point, str) and spec.entry_point.startswith("evogym.envs")
    ]
    return ids


def ordered_tasks(ids: list[str]) -> list[str]:
    first = [t for t in FIRST_TASKS if t in ids]
    return first + [t for t in ids if t not in first]


def com_of(env: gym.Env, name: str) -> np.ndarray:
    base = env.unwrapped
    return np.mean(base.object_pos_at_time(base.get_time(), name), axis=1)


def tracked_object(task: str, env: gym.Env) -> str | None:
    objects = env.unwrapped.world.objects
    for name in TRACKED_OBJECTS:
        if name in objects:
            return name
    return None


def seeded_reset(env: gym.Env, reset_seed: int) -> np.ndarray:
    if reset_seed >= 0:
        random.seed(reset_seed)
    obs, _info = env.reset()
    return np.asarray(obs, dtype=np.float64)


def reset_draws(task: str, env: gym.Env) -> dict[str, np.ndarray]:
    """What the task drew at reset (call right after reset)."""
    base = env.unwrapped
    if task == "Catcher-v0":
        ox, oy = int(base.offsetx), int(base.offsety)
        objs = base.world.objects
        out = {
            "catcher_offset": np.array([ox, oy], dtype=np.int64),
            "package_pos": np.array(objs["package"].get_pos(), dtype=np.int64),
            "peg1_pos": np.array(objs["peg1"].get_pos(), dtype=np.int64),
            "peg2_pos": np.array(objs["peg2"].get_pos(), dtype=np.int64),
        }
        expect = {"package_pos": (21 + ox, 41 + oy), "peg1_pos": (17 + ox, 39 + oy), "peg2_pos": (19 + ox, 25 + oy)}
        for key, val in expect.items():
            if tuple(out[key]) != val:
                log(f"  WARNING {task}: {key} {tuple(out[key])} != expected {val}")
        return out
    if task == "BidirectionalWalker-v0":
        return {"goals": np.array([int(g.x_goal) for g in base.goals], dtype=np.int64)}
    return {}


def make_env(task: str, body: np.ndarray) -> gym.Env:
    with quiet_stdout():
        env = gym.make(task, body=body)
        env.reset()
    return env


def draw_body(task: str, body_name: str, avoid: np.ndarray | None) -> tuple[np.ndarray, int, int, gym.Env]:
    from evogym import sample_robot

    for attempt in range(MAX_BODY_ATTEMPTS):
        seed = crc(f"{task}|{body_name}|{attempt}")
        random.seed(seed)
        np.random.seed(seed)
        body = sample_robot((5, 5))[0]
        if avoid is not None and np.array_equal(body, avoid):
            log(f"  {task} {body_name}: attempt {attempt} equals the other body, redrawing")
            continue
        try:
            env = make_env(task, body)
        except Exception as exc:  # noqa: BLE001  (e.g. the body overlaps terrain)
            log(f"  {task} {body_name}: attempt {attempt} (seed {seed}) rejected: {exc!r}")
            continue
        return body.astype(np.int8), seed, attempt, env
    raise RuntimeError(f"no usable body for {task} {body_name} in {MAX_BODY_ATTEMPTS} attempts")


def episode(
    env: gym.Env,
    task: str,
    actions: np.ndarray,
    reset_seed: int,
    obj: str | None,
    max_steps: int | None = None,
    full: bool = True,
) -> dict[str, Any]:
    """Reset (seeded where the task draws randomness) and step open loop until done."""
    limit = len(actions) if max_steps is None else min(max_steps, len(actions))
    rewards: list[float] = []
    terms: list[bool] = []
    truncs: list[bool] = []
    coms: list[np.ndarray] = []
    ocoms: list[np.ndarray] = []
    obs_at: list[np.ndarray] = []
    obs_steps: list[int] = []
    with quiet_stdout():
        obs0 = seeded_reset(env, reset_seed)
        draws = reset_draws(task, env) if full else {}
        coms.append(com_of(env, "robot"))
        if full and obj:
            ocoms.append(com_of(env, obj))
        terminated = truncated = False
        for t in range(limit):
            obs, reward, terminated, truncated, _info = env.step(actions[t])
            rewards.append(float(reward))
            terms.append(bool(terminated))
            truncs.append(bool(truncated))
            coms.append(com_of(env, "robot"))
            if full:
                if obj:
                    ocoms.append(com_of(env, obj))
                if t + 1 in OBS_STEPS:
                    obs_steps.append(t + 1)
                    obs_at.append(np.asarray(obs, dtype=np.float64))
            if terminated or truncated:
                break
    out: dict[str, Any] = {
        "return": float(np.sum(rewards)),
        "steps": len(rewards),
        "terminated": bool(terminated),
        "truncated": bool(truncated),
        "final_com": coms[-1],
    }
    if full:
        out.update(
            obs0=obs0,
            obs_steps=np.array(obs_steps, dtype=np.int64),
            obs_at=np.array(obs_at, dtype=np.float64).reshape(len(obs_steps), obs0.shape[0]),
            reward=np.array(rewards, dtype=np.float64),
            terminated_arr=np.array(terms, dtype=bool),
            truncated_arr=np.array(truncs, dtype=bool),
            com=np.array(coms, dtype=np.float64),
            draws=draws,
        )
        if obj:
            out["object_com"] = np.array(ocoms, dtype=np.float64)
    return out


def gait_search(
    env: gym.Env, task: str, T: int, n: int, seed: int, count: int, score_steps: int, reset_seed: int
) -> tuple[np.ndarray, np.ndarray, int]:
    cands = gait_candidates(seed, count)
    steps = min(T, score_steps)
    scores = np.empty(count)
    for i, (c, A, P, phi) in enumerate(cands):
        acts = gait_actions(steps, n, c, A, P, phi)
        scores[i] = episode(env, task, acts, reset_seed, None, full=False)["return"]
    return cands, scores, steps


# --------------------------------------------------------------------------------------------
# recording


def save_npz(path: Path, data: dict[str, Any]) -> None:
    tmp = path.with_name("." + path.name + ".tmp")
    with open(tmp, "wb") as fh:
        np.savez_compressed(fh, **data)
    os.replace(tmp, path)


def record_case(
    out_dir: Path,
    env: gym.Env,
    task: str,
    body_name: str,
    body: np.ndarray,
    body_seed: int,
    body_attempt: int,
    kind: str,
    args: argparse.Namespace,
) -> None:
    t0 = time.perf_counter()
    name = case_file(task, body_name, kind)
    T = int(env.spec.max_episode_steps)
    n = int(env.action_space.shape[0])
    d = int(env.observation_space.shape[0])
    reset_seed = crc(f"{task}|{body_name}|{kind}|reset") if task in RESET_RANDOM_TASKS else -1
    obj = tracked_object(task, env)
    data: dict[str, Any] = {
        "task": np.array(task),
        "kind": np.array(kind),
        "body_name": np.array(body_name),
        "body": body.astype(np.int8),
        "body_seed": np.int64(body_seed),
        "body_attempt": np.int64(body_attempt),
        "obs_dim": np.int64(d),
        "act_dim": np.int64(n),
        "max_episode_steps": np.int64(T),
        "reset_seed": np.int64(reset_seed),
        "evogym_version": np.array(importlib.metadata.version("evogym")),
    }
    if kind == "sine":
        actions = sine_actions(T, n)
    elif kind == "random":
        seed = crc(f"{task}|{body_name}|random")
        actions = random_actions(T, n, seed)
        data["random_seed"] = np.int64(seed)
        data["random_shape"] = np.array([T, n], dtype=np.int64)
    elif kind == "gait":
        gseed = crc(f"{task}|{body_name}|gait")
        cands, scores, score_steps = gait_search(
            env, task, T, n, gseed, args.gait_candidates, args.gait_score_steps, reset_seed
        )
        best = int(np.argmax(scores))
        c, A, P, phi = (float(x) for x in cands[best])
        actions = gait_actions(T, n, c, A, P, phi)
        data.update(
            c=np.float64(c),
            A=np.float64(A),
            P=np.float64(P),
            phi=np.float64(phi),
            gait_seed=np.int64(gseed),
            gait_candidates=cands,
            gait_scores=scores,
            gait_score_steps=np.int64(score_steps),
            gait_best_index=np.int64(best),
        )
    else:
        raise ValueError(kind)

    exact = episode(env, task, actions, reset_seed, obj)
    if exact["obs0"].shape != (d,):
        log(f"  WARNING {name}: obs0 shape {exact['obs0'].shape} != obs_dim {d}")
    if kind == "gait":
        prefix = float(np.sum(exact["reward"][: data["gait_score_steps"]]))
        if prefix != float(data["gait_scores"][best]):
            log(
                f"  WARNING {name}: exact prefix return {prefix!r} != search score {float(data['gait_scores'][best])!r}"
            )
    data.update(
        obs0=exact["obs0"],
        obs_steps=exact["obs_steps"],
        obs_at=exact["obs_at"],
        reward=exact["reward"],
        terminated=exact["terminated_arr"],
        truncated=exact["truncated_arr"],
        com=exact["com"],
    )
    data.update(exact["draws"])
    if obj:
        data["object_name"] = np.array(obj)
        data["object_com"] = exact["object_com"]

    noisy = {"returns": [], "steps": [], "terminated": [], "final_com": []}
    for k in range(args.replays):
        rng = np.random.RandomState(crc(f"{name}|{k}"))
        acts = np.clip(actions + rng.uniform(-NOISE_EPS, NOISE_EPS, size=actions.shape), LOW, HIGH)
        r = episode(env, task, acts, reset_seed, None, full=False)
        noisy["returns"].append(r["return"])
        noisy["steps"].append(r["steps"])
        noisy["terminated"].append(r["terminated"])
        noisy["final_com"].append(r["final_com"])
    data.update(
        noisy_returns=np.array(noisy["returns"], dtype=np.float64),
        noisy_steps=np.array(noisy["steps"], dtype=np.int64),
        noisy_terminated=np.array(noisy["terminated"], dtype=bool),
        noisy_final_com=np.array(noisy["final_com"], dtype=np.float64).reshape(-1, 2),
        noise_eps=np.float64(NOISE_EPS),
    )
    secs = time.perf_counter() - t0
    data["record_seconds"] = np.float64(secs)
    save_npz(out_dir / name, data)
    extra = ""
    if kind == "gait":
        extra = f" gait c={c:.3f} A={A:.3f} P={P:.2f} phi={phi:.3f}"
    if "goals" in data:
        extra += f" goals={data['goals'].tolist()}"
    if "catcher_offset" in data:
        extra += f" offset={data['catcher_offset'].tolist()}"
    log(
        f"  {name}: {exact['steps']} steps, return {exact['return']:.6g}, "
        f"term {exact['terminated']}, noisy [{min(noisy['returns']):.6g}, "
        f"{max(noisy['returns']):.6g}] steps {noisy['steps']}{extra} ({secs:.1f} s)"
    )


def record_task(out_dir: Path, task: str, args: argparse.Namespace) -> None:
    other: np.ndarray | None = None
    for body_name in BODY_NAMES:
        files = [out_dir / case_file(task, body_name, kind) for kind in KINDS]
        if all(f.exists() for f in files):
            other = np.load(files[0])["body"]
            continue
        body, seed, attempt, env = draw_body(task, body_name, other)
        log(
            f"{task} {body_name}: seed {seed} attempt {attempt}, act_dim "
            f"{env.action_space.shape[0]}, obs_dim {env.observation_space.shape[0]}, "
            f"body {body.tolist()}"
        )
        for kind, path in zip(KINDS, files):
            if path.exists():
                stored = np.load(path)["body"]
                if not np.array_equal(stored, body):
                    raise RuntimeError(f"{path.name}: stored body differs from the redrawn one")
                continue
            record_case(out_dir, env, task, body_name, body, seed, attempt, kind, args)
        with quiet_stdout():
            env.close()
        other = body


# --------------------------------------------------------------------------------------------
# index.json / envelope.json


def build_indexes(out_dir: Path, tasks: list[str]) -> tuple[int, float]:
    runs = []
    cases: dict[str, Any] = {}
    total_secs = 0.0
    for task in tasks:
        for body_name in BODY_NAMES:
            for kind in KINDS:
                name = case_file(task, body_name, kind)
                path = out_dir / name
                if not path.exists():
                    continue
                z = np.load(path)
                params: dict[str, Any] = {}
                if kind == "random":
                    params = {"seed": int(z["random_seed"]), "shape": z["random_shape"].tolist()}
                elif kind == "gait":
                    params = {k: float(z[k]) for k in ("c", "A", "P", "phi")}
                    params["search_seed"] = int(z["gait_seed"])
                    params["score_steps"] = int(z["gait_score_steps"])
                run: dict[str, Any] = {
                    "file": name,
                    "task": task,
                    "body_name": body_name,
                    "body": z["body"].tolist(),
                    "body_seed": int(z["body_seed"]),
                    "body_attempt": int(z["body_attempt"]),
                    "kind": kind,
                    "params": params,
                    "reset_seed": int(z["reset_seed"]),
                    "steps": int(len(z["reward"])),
                    "return": float(np.sum(z["reward"])),
                    "terminated": bool(z["terminated"][-1]),
                    "truncated": bool(z["truncated"][-1]),
                    "obs_dim": int(z["obs_dim"]),
                    "act_dim": int(z["act_dim"]),
                    "max_episode_steps": int(z["max_episode_steps"]),
                    "final_com": z["com"][-1].tolist(),
                }
                if "object_name" in z:
                    run["object_name"] = str(z["object_name"])
                for key in ("catcher_offset", "package_pos", "peg1_pos", "peg2_pos", "goals"):
                    if key in z:
                        run[key] = z[key].tolist()
                runs.append(run)
                cases[name] = {
                    "exact_return": run["return"],
                    "exact_steps": run["steps"],
                    "exact_terminated": run["terminated"],
                    "exact_final_com": run["final_com"],
                    "returns": z["noisy_returns"].tolist(),
                    "steps": z["noisy_steps"].tolist(),
                    "terminated": [bool(x) for x in z["noisy_terminated"]],
                    "final_com": z["noisy_final_com"].tolist(),
                }
                total_secs += float(z["record_seconds"])
    versions = {
        "evogym": importlib.metadata.version("evogym"),
        "gymnasium": importlib.metadata.version("gymnasium"),
        "numpy": np.__version__,
        "python": sys.version.split()[0],
    }
    index = {
        "generator": "benchmarks/record_evogym_tasks.py",
        **versions,
        "action_kinds": ACTION_RULES,
        "seeds": {
            "body": "random.seed(s); np.random.seed(s); evogym.sample_robot((5, 5))[0], "
            's = zlib.crc32(f"{task}|{body_name}|{attempt}".encode())',
            "random": 'zlib.crc32(f"{task}|{body_name}|random".encode())',
            "gait_search": 'np.random.RandomState(zlib.crc32(f"{task}|{body_name}|gait".encode())); '
            "per candidate c=U(0.9,1.3), A=U(0.2,0.5), P=U(8,40), phi=U(0,2pi)",
            "reset": 'random.seed(zlib.crc32(f"{task}|{body_name}|{kind}|reset".encode())) before '
            "env.reset() for Catcher-v0 and BidirectionalWalker-v0, else -1",
        },
        "recording_seconds": total_secs,
        "runs": runs,
    }
    envelope = {
        "generator": "benchmarks/record_evogym_tasks.py",
        **versions,
        "noise": NOISE_EPS,
        "noise_rule": 'np.clip(a + np.random.RandomState(zlib.crc32(f"{file}|{k}".encode()))'
        ".uniform(-1e-6, 1e-6, size=(T, n)), 0.6, 1.6), a over the full T steps",
        "cases": cases,
    }
    (out_dir / "index.json").write_text(dumps(index) + "\n")
    (out_dir / "envelope.json").write_text(dumps(envelope) + "\n")
    return len(runs), total_secs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tasks", nargs="*", help="task ids (default: all evogym tasks)")
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--replays", type=int, default=4, help="noisy replays per case")
    parser.add_argument("--gait-candidates", type=int, default=16)
    parser.add_argument("--gait-score-steps", type=int, default=300)
    parser.add_argument("--index-only", action="store_true", help="only rebuild the json files")
    parser.add_argument("--retries", type=int, default=2, help="re-runs of a crashed task child")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)

    warnings.filterwarnings("ignore", message=".*is out of date.*")
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    warnings.filterwarnings("ignore", category=UserWarning, module="gymnasium")
    with quiet_stdout():
        import evogym.envs  # noqa: F401  (registers the EvoGym tasks with gymnasium)

    all_tasks = evogym_tasks()
    if len(all_tasks) != 32:
        log(f"WARNING: expected 32 evogym tasks, found {len(all_tasks)}")
    tasks = ordered_tasks(all_tasks)
    if args.tasks:
        unknown = [t for t in args.tasks if t not in all_tasks]
        if unknown:
            parser.error(f"unknown tasks {unknown}")
        tasks = [t for t in tasks if t in args.tasks]
    args.out.mkdir(parents=True, exist_ok=True)

    t0 = time.perf_counter()
    failed = []
    if args.child:
        for task in tasks:
            try:
                record_task(args.out, task, args)
            except Exception as exc:  # noqa: BLE001  (keep going; report at the end)
                log(f"  FAILED {task}: {exc!r}")
                failed.append(task)
        return 1 if failed else 0
    if not args.index_only:
        for i, task in enumerate(tasks):
            log(
                f"[{i + 1}/{len(tasks)}] {task} (T={gym.spec(task).max_episode_steps}, "
                f"{time.perf_counter() - t0:.0f} s elapsed)"
            )
            # One child process per task: EvoGym's C++ simulator has been seen to segfault in
            # gym.make after many envs were built and closed in one process (never in a fresh
            # one). A crashed child is retried; finished cases are kept (resumable).
            cmd = [
                sys.executable,
                str(Path(__file__).resolve()),
                "--child",
                "--tasks",
                task,
                "--out",
                str(args.out),
                "--replays",
                str(args.replays),
                "--gait-candidates",
                str(args.gait_candidates),
                "--gait-score-steps",
                str(args.gait_score_steps),
            ]
            for attempt in range(1 + args.retries):
                rc = subprocess.call(cmd)
                if rc == 0:
                    break
                log(f"  child for {task} exited with {rc} (try {attempt + 1})")
            else:
                failed.append(task)
    count, secs = build_indexes(args.out, ordered_tasks(all_tasks))
    size = sum(p.stat().st_size for p in args.out.iterdir() if p.is_file())
    log(
        f"{count} cases in {args.out} ({size / 1e6:.2f} MB), this run "
        f"{time.perf_counter() - t0:.0f} s, recording total {secs:.0f} s"
    )
    if failed:
        log(f"failed tasks: {failed}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
