"""Open-loop replay of action matrices, many cases batched per task.

Validation (task, body, action width, finite values) happens here without Taichi, so bad
input is refused before the simulator is imported.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..body import BodyError, actuator_count, as_body
from ..sim.mechanics import build_object
from ..sim.world import WorldError, load_world, make_object, place_robot
from .catalogue import get_task
from .spec import TaskSpec


class InputError(ValueError):
    """Bad user input (a one-line message suitable for the CLI and REST errors)."""


@dataclass
class ReplayCase:
    task: TaskSpec
    body: np.ndarray
    actions: np.ndarray  # (T, n_actuators) float64
    seed: int | None = None


def robot_points(body: np.ndarray) -> int:
    return build_object(make_object("robot", body, 0, 0)).n_points


def check_body_fits(spec: TaskSpec, body: np.ndarray) -> None:
    try:
        place_robot(load_world(spec.world), body, *spec.anchor)
    except WorldError as exc:
        raise InputError(str(exc)) from None


def load_body(source) -> np.ndarray:
    """A body from a JSON file path, a JSON string or a nested list."""
    data = source
    if isinstance(source, (str, Path)):
        path = Path(source)
        try:
            text = path.read_text()
        except FileNotFoundError:
            raise InputError(f"body file not found: {source}") from None
        except OSError as exc:
            raise InputError(f"cannot read body file {source}: {exc.strerror}") from None
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise InputError(f"body file {source} is not valid JSON: {exc.msg} (line {exc.lineno})") from None
        if isinstance(data, dict) and "body" in data:
            data = data["body"]
        elif isinstance(data, dict):
            raise InputError(f"body file {source} must hold a 2-D list of voxel codes (or {{\"body\": [...]}}), "
                             "not an object")
    try:
        return as_body(data)
    except BodyError as exc:
        raise InputError(str(exc)) from None


def load_actions(source) -> np.ndarray:
    if isinstance(source, (str, Path)):
        path = Path(source)
        try:
            arr = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            raise InputError(f"action file not found: {source}") from None
        except (ValueError, OSError) as exc:
            raise InputError(f"action file {source} is not a readable .npy array: {exc}") from None
    else:
        arr = np.asarray(source)
    if not np.issubdtype(arr.dtype, np.number):
        raise InputError("actions must be numbers")
    return arr.astype(np.float64)


def make_case(task: str, body, actions, seed: int | None = None) -> ReplayCase:
    try:
        spec = get_task(task)
    except KeyError as exc:
        raise InputError(str(exc)) from None
    body = load_body(body) if not isinstance(body, np.ndarray) else _checked(body)
    acts = load_actions(actions)
    n_act = actuator_count(body)
    if acts.ndim == 1 and n_act == 1:
        acts = acts[:, None]
    if acts.ndim != 2:
        raise InputError(f"actions must be a 2-D (steps, {n_act}) array, got shape {acts.shape}")
    if acts.shape[1] != n_act:
        raise InputError(f"action matrix has {acts.shape[1]} columns but the body has {n_act} actuators")
    if acts.shape[0] == 0:
        raise InputError("action matrix has no rows")
    if not np.all(np.isfinite(acts)):
        r, c = map(int, np.argwhere(~np.isfinite(acts))[0])
        raise InputError(f"action matrix has a non-finite value ({acts[r, c]}) at row {r}, column {c}")
    check_body_fits(spec, body)
    return ReplayCase(spec, body, acts, seed)


def _checked(body: np.ndarray) -> np.ndarray:
    try:
        return as_body(body)
    except BodyError as exc:
        raise InputError(str(exc)) from None


def load_manifest(path: str | Path) -> list[ReplayCase]:
    path = Path(path)
    try:
        entries = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(f"manifest not found: {path}") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"manifest {path} is not valid JSON: {exc.msg} (line {exc.lineno})") from None
    if not isinstance(entries, list) or not entries:
        raise InputError("a manifest must be a non-empty JSON list of {task, body, actions} objects")
    cases = []
    for i, e in enumerate(entries):
        if not isinstance(e, dict) or not {"task", "body", "actions"} <= set(e):
            raise InputError(f"manifest entry {i} needs the keys task, body and actions")
        body = e["body"]
        if isinstance(body, str):
            body = path.parent / body
        try:
            cases.append(make_case(e["task"], body, path.parent / e["actions"], e.get("seed")))
        except InputError as exc:
            raise InputError(f"manifest entry {i}: {exc}") from None
    return cases


def replay(cases: list[ReplayCase], arch: str = "cpu", keep_obs: bool = False) -> list[dict]:
    """Run every case open loop; cases of one task share one batched simulator.

    ``keep_obs`` adds ``obs`` (T+1, obs_dim) numpy arrays (row 0 after reset) to the results.
    """
    from .runner import TaskBatch

    results: list[dict | None] = [None] * len(cases)
    by_task: dict[str, list[int]] = {}
    for i, c in enumerate(cases):
        by_task.setdefault(c.task.id, []).append(i)
    for task_id, idx in by_task.items():
        group = [cases[i] for i in idx]
        seeds = [c.seed for c in group]
        tb = TaskBatch(task_id, [c.body for c in group], arch=arch, seeds=seeds)
        obs0 = tb.reset()
        lengths = np.array([min(len(c.actions), tb.spec.max_steps) for c in group])
        acts = np.ones((len(group), max(1, int(tb.n_actuators.max()))))
        com = [[row] for row in tb.coms()["robot"]]
        pkg_name = tb.spec.objects[0] if tb.spec.objects else None
        obs_log = [[row[: tb.obs_dims[j]]] for j, row in enumerate(obs0)] if keep_obs else None
        pcom = [[row] for row in tb.coms()[pkg_name]] if pkg_name else None
        rewards = [[] for _ in group]
        term = np.zeros(len(group), bool)
        trunc = np.zeros(len(group), bool)
        unstable = np.zeros(len(group), bool)
        for t in range(int(lengths.max())):
            tb.active &= t < lengths  # a matrix shorter than the episode stops the rollout there
            if not tb.active.any():
                break
            for j, c in enumerate(group):
                if t < len(c.actions):
                    acts[j, : c.actions.shape[1]] = c.actions[t]
            r = tb.step(acts)
            coms = tb.coms()
            for j in np.nonzero(r.stepped)[0]:
                rewards[j].append(float(r.reward[j]))
                if obs_log is not None:
                    obs_log[j].append(r.obs[j, : tb.obs_dims[j]])
                com[j].append(coms["robot"][j])
                if pcom is not None:
                    pcom[j].append(coms[pkg_name][j])
            term |= r.terminated
            trunc |= r.truncated
            unstable |= r.unstable
        for j, i in enumerate(idx):
            results[i] = {
                "task": task_id,
                "return": float(np.sum(rewards[j])),
                "steps": len(rewards[j]),
                "terminated": bool(term[j]),
                "truncated": bool(trunc[j]),
                "unstable": bool(unstable[j]),
                "rewards": rewards[j],
                "com": np.asarray(com[j]).tolist(),
                "package_com": np.asarray(pcom[j]).tolist() if pcom is not None else None,
                "obs0": obs0[j, : tb.obs_dims[j]].tolist(),
            }
            if obs_log is not None:
                results[i]["obs"] = np.asarray(obs_log[j])
    return results  # type: ignore[return-value]
