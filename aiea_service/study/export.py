"""A study's committed data: finished shards exported from the archive, the report rebuilt from them.

A shard is a subset of a study's seeds run on its own (``aiea study run NAME --seeds 0-3``). When
its members have completed, ``export_shard`` writes, into the study's data folder (by default
``docs/studies/NAME/data/``):

- ``shard-<seeds>.parquet``: every evaluation row of the shard's members (real, surrogate,
  audit), compact: ``SHARD_COLUMNS`` (scalars, the body and its origin, generation, cost, the
  surrogate's and the audits' numbers), never a* or policies; ``reward`` is the real (PPO)
  reward of real and audit rows;
- ``shard-<seeds>.json``: what the rows need besides: the study's name and settings, the shard's
  seeds, its **engine** (PPO engine and flavour) and **code version** (the members' manifests
  say which code ran them), and each member's manifest (config, status, history and generations,
  which give wall-clock time).

``read_committed`` reads every shard of a folder back into the ``StudyData`` the report uses,
so ``aiea study report NAME --data DIR`` needs no archive; it refuses shards of different
engines or code versions, and shards of another study or settings.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from datetime import UTC, datetime
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from ..archive import RunReader
from ..archive.manifest import Manifest
from ..archive.schema import columns
from .members import Member, StudyData
from .spec import StudySpec, config_differences

FORMAT = "aiea-study-shard/1"
SHARD_COLUMNS = columns(
    "run_id", "kind", "eval_id", "candidate_id", "generation", "status", "origin", "parent_eval_id",
    "parent2_eval_id", "body", "body_hash", "real_reward", "surrogate_reward", "error_estimate", "score", "selected",
    "matched_eval_id", "match_distance", "rf_score", "error_column", "error_additive", "seed", "ppo_timesteps",
    "ppo_env_steps", "ppo_cpu_s", "record_cpu_s", "surrogate_env_steps", "surrogate_cpu_s", "error_env_steps",
    "error_cpu_s", "wall_s", "task_id", "created_at")
RENAMED = {"real_reward": "reward"}  # the committed data's name (docs: "reward")


class ShardError(ValueError):
    """A shard that cannot be exported, or committed shards that cannot be reported together."""


def parse_seeds(text: str) -> tuple[int, ...]:
    """``0-3``, ``0,2,5`` or ``0-3,8`` -> the seeds, in order, once each."""
    out: list[int] = []
    try:
        for part in text.split(","):
            part = part.strip()
            if "-" in part:
                lo, hi = (int(x) for x in part.split("-", 1))
                if hi < lo:
                    raise ValueError
                out += range(lo, hi + 1)
            else:
                out.append(int(part))
    except ValueError:
        raise ShardError(f"--seeds takes seeds like 0-3 or 0,2,5 (non-negative, ranges low-high), not {text!r}") from None
    if any(s < 0 for s in out):
        raise ShardError(f"--seeds: seeds are >= 0, not {text!r}")
    return tuple(dict.fromkeys(out))


def shard_name(seeds: Iterable[int]) -> str:
    seeds = sorted(seeds)
    runs, start = [], seeds[0]
    for a, b in zip(seeds, seeds[1:] + [None]):
        if b != a + 1:
            runs.append(f"{start}" if start == a else f"{start}-{a}")
            start = b
    return "shard-s" + "_".join(runs)


def engine_of(config: dict) -> str:
    """The PPO engine a member ran: learner, flavour and rollout collection, each of which changes
    results (a stored config without the fields: ``config.STORED_DEFAULTS``)."""
    from ..config import STORED_DEFAULTS

    c = {**STORED_DEFAULTS, **config}
    return f"{c['ppo_engine']}/{c['ppo_flavor']}/{c['ppo_rollout']}"


def export_shard(spec: StudySpec, root: str | Path, seeds: tuple[int, ...], out_dir: str | Path) -> tuple[Path, Path]:
    """Write the shard's Parquet and JSON into ``out_dir``; refuses an unfinished shard, members
    whose config differs from the study's, and members of different engines or code versions."""
    members = spec.members(seeds)
    if not members:
        raise ShardError(f"study {spec.name} has no member with seeds {list(seeds)}")
    tables, manifests = [], {}
    for cfg in members:
        if not (Path(root) / cfg.run_id / "manifest.json").is_file():
            raise ShardError(f"member {cfg.run_id} is not in archive {root}: run the shard first")
        reader = RunReader(cfg.run_id, root)
        m = reader.manifest()
        if m.status != "completed":
            raise ShardError(f"member {cfg.run_id} is {m.status}, not completed: only a finished shard is exported")
        if config_differences(m.config, cfg):
            raise ShardError(f"member {cfg.run_id} was run with another config than study {spec.name!r} gives "
                             f"({', '.join(config_differences(m.config, cfg))})")
        tables.append(reader.table(SHARD_COLUMNS))
        manifests[cfg.run_id] = m.to_json()
    engines = {engine_of(m["config"]) for m in manifests.values()}
    versions = {m["code_version"] for m in manifests.values()}
    if len(engines) > 1 or len(versions) > 1:
        raise ShardError(f"shard members ran different engines {sorted(engines)} or code versions "
                         f"{sorted(versions)}: a shard is one engine and one commit")
    table = pa.concat_tables(tables)
    table = table.rename_columns([RENAMED.get(n, n) for n in table.column_names])
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    name = shard_name(seeds)
    pq.write_table(table, out / f"{name}.parquet", compression="zstd")
    meta = {"format": FORMAT, "study": spec.name, "settings": spec.model_dump(mode="json", exclude={"concurrent"}),
            "seeds": sorted(seeds), "engine": engines.pop(), "code_version": versions.pop(),
            "exported_at": datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ"), "rows": table.num_rows,
            "members": manifests}
    (out / f"{name}.json").write_text(json.dumps(meta, indent=1, sort_keys=False) + "\n")
    return out / f"{name}.parquet", out / f"{name}.json"


def _settings_key(settings: dict) -> dict:
    """The settings that must agree between shards (not notes, which a later commit may word better;
    not a field left at None, "RunConfig's default": a shard exported before the field existed
    has no such key and was run with that same default)."""
    return {k: v for k, v in settings.items() if k not in ("notes", "concurrent") and v is not None}


def read_committed(spec: StudySpec, data_dir: str | Path) -> tuple[StudyData, dict]:
    """Every shard under ``data_dir`` as one ``StudyData`` (members in the study's order), and
    provenance: engine, code version, shards and their seeds. Refuses a mixture."""
    data_dir = Path(data_dir)
    metas = sorted(data_dir.glob("shard-*.json"))
    if not metas:
        raise ShardError(f"no committed shard (shard-*.json) in {data_dir}")
    shards = []
    for path in metas:
        try:
            meta = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ShardError(f"{path}: not a shard file ({exc})") from None
        if not isinstance(meta, dict) or meta.get("format") != FORMAT:
            raise ShardError(f"{path}: not a shard file (format != {FORMAT!r})")
        if meta["study"] != spec.name:
            raise ShardError(f"{path}: a shard of study {meta['study']!r}, not {spec.name!r}")
        shards.append((path, meta))
    engines = {m["engine"] for _, m in shards}
    versions = {m["code_version"] for _, m in shards}
    if len(engines) > 1 or len(versions) > 1:
        detail = "; ".join(f"{p.stem}: {m['engine']} at {m['code_version']}" for p, m in shards)
        raise ShardError(f"committed shards of different engines or code versions cannot be reported together ({detail})")
    want = _settings_key(spec.model_dump(mode="json", exclude={"concurrent"}))
    for path, meta in shards:
        if _settings_key(meta["settings"]) != want:
            have = _settings_key(meta["settings"])
            diff = sorted(k for k in want.keys() | have.keys() if have.get(k) != want.get(k))
            raise ShardError(f"{path}: exported with other study settings than {spec.name!r} has now ({', '.join(diff)})")
    by_run: dict[str, tuple[Manifest, list[dict]]] = {}
    for path, meta in shards:
        rows = pq.read_table(path.with_suffix(".parquet")).to_pylist()
        for r in rows:
            r["real_reward"] = r.pop("reward")
        for run_id, mj in meta["members"].items():
            if run_id in by_run:
                raise ShardError(f"member {run_id} is in two shards ({path.stem} and another)")
            by_run[run_id] = (Manifest.from_json(mj, f"{path.name}: {run_id}"), [r for r in rows if r["run_id"] == run_id])
    members, missing = [], []
    for cfg in spec.members():
        got = by_run.get(cfg.run_id)
        if got is None:
            missing.append(cfg.run_id)
            continue
        manifest, rows = got
        members.append(Member(cfg.task, cfg.algorithm, cfg.seed, cfg.run_id, manifest.status, False, cfg.budget(),
                              rows, manifest))
    provenance = {"engine": engines.pop(), "code_version": versions.pop(),
                  "shards": [{"name": p.stem, "seeds": m["seeds"], "rows": m["rows"], "exported_at": m["exported_at"]}
                             for p, m in shards]}
    return StudyData(spec, data_dir, members, missing, {}), provenance
