"""Run a study's members and report where they stand.

A member is an ordinary run with a derived id (see :mod:`.spec`). ``run_study`` looks at the
archive first: a ``completed`` member is skipped, an unfinished one whose writer is gone is
resumed (its stored trainings are reused, not repeated), a member with a live writer elsewhere
is left alone and waited for, a missing one is created. The actual driving is done by a run
manager (``workers.manager.RunManager``: threads on one Ray connection, ``concurrent`` at once),
passed in so this module needs no Ray.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..archive import RunReader, list_runs
from ..config import RunConfig
from .spec import StudySpec, config_differences


class StudyConfigMismatch(ValueError):
    """A member exists in the archive with a different config than the study file now gives."""


@dataclass
class MemberStatus:
    run_id: str
    task: str
    algorithm: str
    seed: int
    status: str  # missing | pending | running | completed | failed | cancelled
    evals_used: int
    budget: int
    best_reward: float | None
    writer_live: bool

    def to_json(self) -> dict:
        return self.__dict__.copy()


def member_status(config: RunConfig, info, root: str | Path, study: str) -> MemberStatus:
    """One member's line; ``info`` is its ``list_runs`` entry (None: never started)."""
    used, best = 0, None
    if info is not None and info.status is not None:
        reader = RunReader(config.run_id, root)
        if config_differences(reader.manifest().config, config):
            raise StudyConfigMismatch(
                f"run {config.run_id} exists with another config than study {study!r} gives now; "
                "rename the study or restore its settings")
        if info.rows:  # only the columns a status needs (not bodies and a* matrices)
            rows = reader.table(["kind", "status", "real_reward"]).to_pylist()
            real = [r for r in rows if r["kind"] == "real"]
            used = len(real)
            rewards = [r["real_reward"] for r in real if r["status"] == "ok" and r["real_reward"] is not None]
            best = max(rewards, default=None)
    return MemberStatus(config.run_id, config.task, config.algorithm, config.seed,
                        info.status if info and info.status else "missing", used, config.budget(), best,
                        bool(info and info.writer_live))


def study_status(spec: StudySpec, root: str | Path, seeds: tuple[int, ...] | None = None) -> list[MemberStatus]:
    """One line per member (``seeds``: of those seeds only, a shard): its status in the archive
    (``missing`` if never started)."""
    infos = {i.run_id: i for i in list_runs(root)}
    return [member_status(cfg, infos.get(cfg.run_id), root, spec.name) for cfg in spec.members(seeds)]


def run_study(spec: StudySpec, root: str | Path, manager, on_member: Callable[[MemberStatus], None] | None = None,
              poll_s: float = 2.0, seeds: tuple[int, ...] | None = None) -> list[MemberStatus]:
    """Drive every unfinished member (``seeds``: of a shard) to its end with ``manager``
    (launch/resume/wait/handle)."""
    statuses = study_status(spec, root, seeds)  # refuses a changed study before anything starts
    configs = {c.run_id: c for c in spec.members(seeds)}
    mine, elsewhere = [], []
    for st in statuses:
        if st.status == "completed":
            continue
        if st.writer_live:
            elsewhere.append(st.run_id)  # another process drives it: wait for it, do not touch it
        elif st.status == "missing":
            mine.append(manager.launch(configs[st.run_id]))
        else:
            mine.append(manager.resume(st.run_id))
    done: set[str] = set()
    while len(done) < len(mine) + len(elsewhere):
        for rid in mine:
            h = manager.handle(rid)
            if rid not in done and (h is None or h.state == "done"):
                done.add(rid)
                if on_member:
                    info = next((i for i in list_runs(root) if i.run_id == rid), None)
                    on_member(member_status(configs[rid], info, root, spec.name))
        if elsewhere:
            live = {i.run_id for i in list_runs(root) if i.writer_live}
            for rid in elsewhere:
                if rid not in done and rid not in live:
                    done.add(rid)
        if len(done) < len(mine) + len(elsewhere):
            manager.wait([r for r in mine if r not in done][:1], timeout=poll_s) if mine else time.sleep(poll_s)
    return study_status(spec, root, seeds)


def estimate_cpu_hours(spec: StudySpec, seconds_per_update, overhead_s: float = 2.0, cores: int = 1,
                       slots: int = 1, **kwargs) -> dict:
    """CPU-hours (and wall-clock over ``cores``) of a study's trainings; see :mod:`.estimate`.

    ``seconds_per_update``: flat seconds of one PPO update of one body, or an
    ``estimate.UpdateCost`` (the batched engine's cost per body falling with group size).
    """
    from .estimate import estimate_study

    return estimate_study(spec, seconds_per_update, overhead_s=overhead_s, cores=cores, slots=slots, **kwargs)
