"""``aiea export``: one real evaluation of a run (default: the best) as files for use elsewhere.

Writes into OUT (docs/first-hour.md, docs/contracts.md):

- ``body.json``          the 5x5 voxel codes (row 0 the top row), as ``aiea render --body`` reads
- ``actions.npy``        a*, float32 (T, n_actuators) in env actuator order, as ``aiea replay --actions``
- ``policy.zip``         a plain SB3 PPO zip: ``stable_baselines3.PPO.load("policy.zip")`` (numpy 1 or 2)
- ``vecnormalize.json``  the observation statistics the policy was trained with: feed it
                         ``clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs)``
- ``robot.gif``          the open-loop replay of a* (``aiea render``'s picture)
- ``run_in_evogym.py``   runs the policy in EvoGym 2.0's own env (``pip install evogym``)
- ``export.json``        where it came from: run, eval id, task, fitness, reset seed, the action offset

The policy acts in Box(-0.4, 0.6); the env action is ``clip(action + 1, 0.6, 1.6)`` (EvoGym 1.0's
offset, :mod:`aiea_service.control.ppo`).
"""

from __future__ import annotations

import io
import json
import zipfile
from pathlib import Path

import numpy as np

from .archive import ArchiveError, RunReader

SCRIPT = Path(__file__).resolve().parent / "export_evogym.py"
FILES = ("body.json", "actions.npy", "policy.zip", "vecnormalize.json", "robot.gif", "run_in_evogym.py", "export.json")


class ExportError(ArchiveError):
    """Nothing to export: no such eval id, no successful evaluation, no stored policy."""


def _row(reader: RunReader, eval_id: int | None) -> dict:
    if eval_id is None:
        row = reader.best_real(include_audit=False)
        if row is None:
            raise ExportError(f"run {reader.run_id!r} has no successful real evaluation yet")
        return row
    t = reader.table()
    rows = [r for r in t.to_pylist() if r.get("eval_id") == eval_id]
    if not rows:
        raise ExportError(f"run {reader.run_id!r} has no eval id {eval_id}")
    row = rows[0]
    if row.get("status") != "ok" or row.get("actions") is None:
        raise ExportError(f"eval {eval_id} of run {reader.run_id!r} did not train successfully ({row.get('status')})")
    row["body"] = np.asarray(row["body"], dtype=np.int8)
    row["actions"] = np.asarray(row["actions"], dtype=np.float32)
    return row


def read_stored_policy(blob: bytes) -> tuple[bytes, dict | None, dict]:
    """(SB3 model zip, observation statistics or None, PPO settings) of a stored policy."""
    with zipfile.ZipFile(io.BytesIO(blob)) as z:
        names = z.namelist()
        if "model.zip" not in names:  # already a plain SB3 zip
            return blob, None, {}
        stats = None
        if "obs_norm.npz" in names:
            with np.load(io.BytesIO(z.read("obs_norm.npz"))) as d:
                stats = {"mean": d["mean"].astype(np.float64), "var": d["var"].astype(np.float64)}
        settings = json.loads(z.read("settings.json")) if "settings.json" in names else {}
        return z.read("model.zip"), stats, settings


def export_run(run_id: str, root: str | Path, out: str | Path, eval_id: int | None = None,
               gif: bool = True) -> dict:
    """Write the files of one real evaluation (default: the run's best) into ``out``; return export.json."""
    reader = RunReader(run_id, root=root)
    task, row, blob = export_inputs(reader, eval_id)
    files = build_export(task, reader.run_id, row, blob, gif=gif)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (out / name).write_bytes(data)
    return json.loads(files["export.json"])


def export_inputs(reader: RunReader, eval_id: int | None = None) -> tuple[str, dict, bytes]:
    """(task, row, stored policy) of one real evaluation (default: the best): what :func:`build_export` needs.
    ExportError when there is nothing to export."""
    row = _row(reader, eval_id)
    eid = int(row["eval_id"])
    if reader.policy_path(eid) is None:
        raise ExportError(f"run {reader.run_id!r} stored no policy for eval id {eid}")
    keep = ("eval_id", "generation", "real_reward", "reset_seed")
    plain = {k: row.get(k) for k in keep} | {"body": np.asarray(row["body"]).tolist(),
                                            "actions": np.asarray(row["actions"], np.float32).tolist()}
    return reader.manifest().config["task"], plain, reader.read_policy(eid)


def build_export(task: str, run_id: str, row: dict, policy_blob: bytes, gif: bool = True) -> dict[str, bytes]:
    """The export's files as bytes, from an evaluation's row (``eval_id``, ``body``, ``actions``,
    ``real_reward``, ``generation``, ``reset_seed``) and its stored policy. Runs the simulator for the GIF."""
    import tempfile

    from stable_baselines3 import PPO

    from .control.ppo import ACTION_OFFSET
    from .sb3_zip import write_plain_ppo_zip

    eid = int(row["eval_id"])
    model_zip, stats, settings = read_stored_policy(policy_blob)
    body = np.asarray(row["body"], dtype=np.int8)
    actions = np.asarray(row["actions"], dtype=np.float32)
    files: dict[str, bytes] = {"body.json": (json.dumps(body.tolist()) + "\n").encode()}
    buf = io.BytesIO()
    np.save(buf, actions)
    files["actions.npy"] = buf.getvalue()
    model = PPO.load(io.BytesIO(model_zip), device="cpu")
    n_obs = int(model.observation_space.shape[0])
    norm = {"mean": (stats["mean"] if stats else np.zeros(n_obs)).tolist(),
            "var": (stats["var"] if stats else np.ones(n_obs)).tolist(),
            "epsilon": 1e-8, "clip_obs": float(settings.get("clip_obs", 10.0)),
            "normalize": stats is not None,
            "formula": "clip((obs - mean) / sqrt(var + epsilon), -clip_obs, clip_obs), then float32"}
    files["vecnormalize.json"] = (json.dumps(norm) + "\n").encode()
    files["run_in_evogym.py"] = SCRIPT.read_bytes()
    meta = {"run_id": run_id, "eval_id": eid, "task": task, "fitness": float(row["real_reward"]),
            "generation": int(row["generation"]), "reset_seed": row.get("reset_seed"),
            "steps": int(actions.shape[0]), "n_actuators": int(actions.shape[1]) if actions.ndim == 2 else 0,
            "action_offset": ACTION_OFFSET, "action_clip": [0.6, 1.6],
            "ppo_updates": settings.get("updates"), "files": [f for f in FILES if gif or f != "robot.gif"]}
    with tempfile.TemporaryDirectory(prefix="aiea-export-") as tmp:
        write_plain_ppo_zip(model, Path(tmp) / "policy.zip", settings)
        files["policy.zip"] = (Path(tmp) / "policy.zip").read_bytes()
        if gif:
            from .render import render_rollout

            render_rollout(task, body, actions.astype(np.float64), Path(tmp) / "robot.gif", seed=row.get("reset_seed"))
            files["robot.gif"] = (Path(tmp) / "robot.gif").read_bytes()
    files["export.json"] = (json.dumps(meta, indent=2) + "\n").encode()
    return {name: files[name] for name in FILES if name in files}


def zip_files(files: dict[str, bytes], folder: str = "") -> bytes:
    """Export files as one zip (the dashboard's "Download best robot"), under ``folder/`` if given."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in files.items():
            z.writestr(f"{folder}/{name}" if folder else name, data)
    return buf.getvalue()
