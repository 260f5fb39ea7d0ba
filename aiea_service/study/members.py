"""Reading a study: every member run's rows from the archive once, as :class:`Member` (its
best-so-far curve, evaluations used, state and cost) and :class:`Curves` (per task and
algorithm, one row per seed present).

Audit rows (off-budget trainings) never enter curves or finals; their CPU is reported apart.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from ..archive import RunReader
from ..archive.errors import ArchiveError
from ..archive.manifest import TERMINAL, Manifest
from ..archive.schema import columns
from .spec import StudySpec, config_differences
from .stats import best_so_far, final_values

CPU_PHASES = ("ppo_cpu_s", "record_cpu_s", "surrogate_cpu_s", "error_cpu_s")
_COLUMNS = columns("kind", "eval_id", "candidate_id", "generation", "status", "real_reward", "surrogate_reward",
                   "score", "selected", "matched_eval_id", "rf_score", "error_column", "error_additive", *CPU_PHASES, "wall_s", "created_at")

Key = tuple[str, str]  # (task, algorithm)


@dataclass
class Member:
    """One member run as the statistics need it (rows without bodies and a*)."""

    task: str
    algorithm: str
    seed: int
    run_id: str
    status: str
    writer_live: bool
    budget: int
    rows: list[dict]
    manifest: Manifest
    curve: np.ndarray = field(init=False)
    evals_used: int = field(init=False)

    def __post_init__(self) -> None:
        real = sorted((r for r in self.rows if r["kind"] == "real"), key=lambda r: r["eval_id"])
        self.evals_used = len(real)
        self.curve = best_so_far([r["real_reward"] if r["status"] == "ok" else None for r in real], self.budget)

    @property
    def complete(self) -> bool:
        return self.evals_used >= self.budget

    @property
    def final(self) -> float:
        return float(final_values(self.curve)[0])

    @property
    def state(self) -> str:
        """Archive status, with ``running`` split into running (live writer) and interrupted (none)."""
        if self.status == "running" and not self.writer_live:
            return "interrupted"
        return self.status


@dataclass
class StudyData:
    """Every member found in the archive, and what was not usable."""

    spec: StudySpec
    root: Path
    members: list[Member]
    missing: list[str]  # run ids never started
    skipped: dict[str, str]  # run id -> why it was left out (config changed, unreadable)

    def by_key(self) -> dict[Key, list[Member]]:
        """Members per (task, algorithm) in the spec's seed order."""
        out: dict[Key, list[Member]] = {(t, a): [] for t in self.spec.tasks for a in self.spec.algorithms}
        for m in self.members:
            out[(m.task, m.algorithm)].append(m)
        for ms in out.values():
            ms.sort(key=lambda m: self.spec.seeds.index(m.seed))
        return out


def _read_member(spec: StudySpec, root: Path, task: str, algorithm: str, seed: int) -> Member | str:
    cfg = spec.config(task, algorithm, seed)
    reader = RunReader(cfg.run_id, root)
    manifest = reader.manifest()
    differs = config_differences(manifest.config, cfg)
    if differs:
        return f"its stored config differs from the study's ({', '.join(differs)})"
    rows = reader.table(_COLUMNS).to_pylist() if reader.files() else []
    lease = reader.lease()
    live = lease is not None and lease.stale_reason() is None
    return Member(task, algorithm, seed, cfg.run_id, manifest.status, live, cfg.budget(), rows, manifest)


def read_study(spec: StudySpec, root: str | Path) -> StudyData:
    """Read every member of ``spec`` present under ``root`` once (partial studies are fine)."""
    root = Path(root)
    members, missing, skipped = [], [], {}
    for cfg in spec.members():
        if not (root / cfg.run_id / "manifest.json").is_file():
            missing.append(cfg.run_id)
            continue
        try:
            got = _read_member(spec, root, cfg.task, cfg.algorithm, cfg.seed)
        except (ArchiveError, OSError, ValueError) as exc:
            got = f"unreadable: {exc}"
        if isinstance(got, str):
            skipped[cfg.run_id] = got
        else:
            members.append(got)
    return StudyData(spec, root, members, missing, skipped)


class Curves(dict):
    """``{(task, algorithm): (seeds present, budget) array}`` plus which seeds rows are and what is missing."""

    def __init__(self, data: Mapping[Key, np.ndarray], seeds: Mapping[Key, list[int]],
                 incomplete: Mapping[Key, list[int]], missing: Sequence[str]):
        super().__init__(data)
        self.seeds = dict(seeds)
        self.incomplete = dict(incomplete)  # seeds whose run has not used its budget (yet)
        self.missing = list(missing)  # run ids of members not in the archive (or skipped)


def study_budget(spec: StudySpec, task: str) -> int:
    return spec.config(task, spec.algorithms[0], spec.seeds[0]).budget()


def study_curves(spec: StudySpec, root: str | Path | None = None, data: StudyData | None = None) -> Curves:
    """Best-so-far curves of every (task, algorithm), one row per seed present; missing members noted."""
    data = data or read_study(spec, root)
    arrays, seeds, incomplete = {}, {}, {}
    for key, ms in data.by_key().items():
        arrays[key] = np.array([m.curve for m in ms]).reshape(len(ms), study_budget(spec, key[0]))
        seeds[key] = [m.seed for m in ms]
        incomplete[key] = [m.seed for m in ms if not m.complete]
    return Curves(arrays, seeds, incomplete, [*data.missing, *data.skipped])


# --------------------------------------------------------------------------- a member's cost


def _ts(value: Any) -> float:
    if isinstance(value, datetime):
        return (value if value.tzinfo else value.replace(tzinfo=UTC)).timestamp()
    return datetime.fromisoformat(str(value)).timestamp()


def run_wall_seconds(history: Sequence[Mapping[str, Any]], activity: Iterable[Any] = ()) -> float:
    """Seconds a run spent ``running``, summed over its attempts (resumes), from the manifest history.

    An attempt ends at the next terminal entry (completed/failed/cancelled). One that ended in a
    crash (the next entry is another ``running``, or none) ends at its last sign of life: the
    latest ``activity`` time (row ``created_at``, generation log) before the next attempt; the
    time the run lay dead is not counted.
    """
    times = sorted(_ts(t) for t in activity)
    events = [(e.get("status"), _ts(e["at"])) for e in history if "at" in e]
    total = 0.0
    for i, (status, start) in enumerate(events):
        if status != "running":
            continue
        nxt = events[i + 1] if i + 1 < len(events) else None
        if nxt is not None and nxt[0] in TERMINAL:
            end = nxt[1]
        else:
            stop = nxt[1] if nxt is not None else math.inf
            inside = [t for t in times if start <= t < stop]
            end = inside[-1] if inside else start
        total += max(0.0, end - start)
    return total


def member_cost(member: Member) -> dict[str, float]:
    """CPU seconds by phase (budgeted rows), audit CPU (off budget), run and evaluation wall-clock."""
    on = [r for r in member.rows if r["kind"] != "audit"]
    audit = [r for r in member.rows if r["kind"] == "audit"]
    out = {p: float(sum(r[p] or 0.0 for r in on)) for p in CPU_PHASES}
    out["cpu_s"] = sum(out[p] for p in CPU_PHASES)
    out["audit_cpu_s"] = float(sum((r[p] or 0.0) for r in audit for p in CPU_PHASES))
    out["eval_wall_s"] = float(sum(r["wall_s"] or 0.0 for r in on))
    activity = [r["created_at"] for r in member.rows if r["created_at"] is not None]
    activity += [g["at"] for g in member.manifest.generations if "at" in g]
    out["wall_s"] = run_wall_seconds(member.manifest.history, activity)
    return out


COST_FIELDS = (*CPU_PHASES, "cpu_s", "audit_cpu_s", "eval_wall_s", "wall_s")
