"""Runs in the archive: start, resume and verify an evolutionary run (``aiea run`` and friends).

``ArchiveStore`` adapts the Parquet archive (aiea_service/archive) to the run loop's Store:
surrogate rows for every scored candidate, one real row (plus its policy zip) as soon as each
training ends, and the search state rebuilt from those rows on resume.
"""

from __future__ import annotations

import dataclasses
import secrets
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from .archive import AuditRow, RealRow, RunReader, RunWriter, SurrogateRow
from .archive.schema import actions_array, body_array
from .config import RunConfig, stored_config
from .evolution.run import RunOutcome, run_search
from .evolution.state import Candidate, RealDesign
from .evolution.structures import body_hash


def _ids(x) -> list[int]:
    return [int(v) for v in np.asarray(x).ravel()]


class ArchiveStore:
    """The run loop's Store on top of a RunWriter."""

    def __init__(self, writer: RunWriter, config: RunConfig):
        self.writer = writer
        self.config = config

    def candidates_written(self, generation: int) -> bool:
        return generation in self.writer.written_generations("surrogate")

    def _base(self, c: Candidate) -> dict:
        """The candidate's columns (row model fields), shared by its surrogate, real and audit rows."""
        row = {"run_id": self.writer.run_id, "candidate_id": c.candidate_id, "generation": c.generation,
               "origin": c.origin, "parent_eval_id": c.parent_eval_id, "parent2_eval_id": c.parent2_eval_id, "body": c.body,
               "body_hash": body_hash(c.body), "selected": bool(c.selected)}
        s = c.score
        if s is not None:
            row.update(matched_eval_id=s.matched_eval_id, match_distance=s.distance,
                       inherited_columns=_ids(s.inherited_columns), filled_columns=_ids(s.filled_columns),
                       surrogate_reward=s.r_hat, error_estimate=s.error, score=s.score, rf_score=c.rf_score,
                       error_column=c.error_column, error_additive=c.error_additive)
        elif c.predicted is not None:
            row.update(surrogate_reward=c.predicted, score=c.predicted)
        return row

    def write_candidates(self, generation: int, candidates: list[Candidate], costs: dict) -> None:
        scored = [c for c in candidates if c.score is not None or c.predicted is not None]
        if not scored:
            return  # GA and BO train every candidate: their real rows say it all
        share = {k: v / len(scored) for k, v in costs.items()}
        rows = []
        for c in scored:
            row = self._base(c) | {"status": "ok"}
            for key in ("surrogate_env_steps", "error_env_steps"):
                if key in share:
                    row[key] = int(round(share[key]))
            for key in ("surrogate_cpu_s", "error_cpu_s"):
                if key in share:
                    row[key] = float(share[key])
            rows.append(SurrogateRow.of(**row))
        self.writer.write_evaluations(rows)

    def write_real(self, c: Candidate, result, seconds: dict) -> None:
        row = RealRow.of(**self._trained(c, result))
        if result.status == "ok" and result.policy:
            self.writer.write_policy(result.eval_id, result.policy)  # before the row: a row implies its policy
        self.writer.write_evaluations([row])

    def _trained(self, c: Candidate, result) -> dict:
        """The columns of a real or audit row: the candidate's and its training's."""
        t = result.timings or {}
        return self._base(c) | {
            "eval_id": result.eval_id, "status": result.status, "selected": True,
            "real_reward": result.fitness if result.status == "ok" else None,
            "actions": result.actions if result.status == "ok" else None,
            "error": result.error, "ppo_timesteps": int(result.env_steps), "ppo_env_steps": int(result.env_steps),
            "reset_seed": getattr(result, "reset_seed", None) if result.status == "ok" else None,
            "ppo_cpu_s": float(t.get("train_cpu_s", 0.0)), "record_cpu_s": float(t.get("eval_cpu_s", 0.0)),
            "wall_s": float(t.get("wall_s", 0.0)), "worker": result.worker, "node_id": result.node_id,
            "task_id": result.task_id,
        }

    def write_audit(self, c: Candidate, result) -> None:
        row = AuditRow.of(**self._trained(c, result) | {"selected": bool(c.selected)})
        self.writer.write_evaluations([row])

    def audited(self) -> set[int]:
        return self.writer.audited_ids()

    def load(self) -> tuple[list[Candidate], list[RealDesign]]:
        table = self.writer.reader().table() if self.writer.written_generations("real") or \
            self.writer.written_generations("surrogate") else None
        if table is None or table.num_rows == 0:
            return [], []
        rows = table.to_pylist()
        cands: dict[int, Candidate] = {}
        reals = []
        for r in sorted(rows, key=lambda r: (r["candidate_id"], r["kind"] != "surrogate")):
            if r["kind"] == "audit":
                continue
            cid = r["candidate_id"]
            if cid not in cands:
                cands[cid] = Candidate(cid, r["generation"], body_array(r["body"]), r["origin"], r["parent_eval_id"],
                                       selected=bool(r["selected"]), parent2_eval_id=r.get("parent2_eval_id"))
            if r["kind"] == "real":
                ok = r["status"] == "ok"
                reals.append(RealDesign(r["eval_id"], cid, r["generation"], body_array(r["body"]), r["origin"],
                                        r["status"], r["real_reward"] if ok else None,
                                        actions_array(r["actions"]) if ok else None,
                                        r.get("reset_seed") if ok else None))  # None in version-1 rows
        return list(cands.values()), sorted(reals, key=lambda d: d.eval_id)


def new_run_id(config: RunConfig) -> str:
    return f"{config.task.lower().replace('-', '')}-{config.algorithm}-s{config.seed}-{time.strftime('%Y%m%d-%H%M%S')}-" \
           f"{secrets.token_hex(2)}"


def create_run(config: RunConfig, root: str | Path | None = None, heartbeat_thread: bool = True) -> RunWriter:
    """A new run folder (status ``pending``) whose lease the caller now holds; drive it with :func:`drive_run`.

    ``heartbeat_thread=False``: the caller renews the lease (a queue of waiting runs renews all its
    leases from one thread).
    """
    run_id = config.run_id or new_run_id(config)
    # The whole tree, resolved: a resume trains from this and nothing else (config.stored_config)
    return RunWriter.create(run_id, config.resolved().model_dump(), root=root, seeds={"run": config.seed},
                            heartbeat_thread=heartbeat_thread)


def start_run(config: RunConfig, root: str | Path | None = None, evaluator=None, on_progress=None,
              should_stop=None) -> RunOutcome:
    return drive_run(create_run(config, root), evaluator, on_progress, should_stop)


def resume_run(run_id: str, root: str | Path | None = None, evaluator=None, on_progress=None,
               should_stop=None) -> RunOutcome:
    writer = RunWriter.open(run_id, root=root)
    if writer.manifest.status == "completed":
        writer.close()
        return completed_summary(run_id, root)
    return drive_run(writer, evaluator, on_progress, should_stop)


def completed_summary(run_id: str, root: str | Path | None = None) -> RunOutcome:
    reader = RunReader(run_id, root=root)
    return archived_outcome(run_id, reader, "completed", len(reader.real_evaluations()),
                            stored_config(reader.manifest().config))


def archived_outcome(run_id: str, reader: RunReader | None, status: str, evals_used: int,
                     config: RunConfig) -> RunOutcome:
    """A RunOutcome read off the archive (``generations`` -1: the loop's counter is not stored;
    ``reader`` None: no real row yet, no best)."""
    best = reader.best_real() if reader is not None else None
    return RunOutcome(run_id, status, evals_used, config.budget(), -1,
                      best["real_reward"] if best else None, best["eval_id"] if best else None)


def drive_run(writer: RunWriter, evaluator=None, on_progress=None, should_stop=None, detached=None) -> RunOutcome:
    """Run (or resume) the run ``writer`` holds to its end; the writer is closed afterwards.

    ``detached()`` true when the run stops (cancel event or ``should_stop``) means its driver is
    going away, not that the user cancelled: the status stays ``running`` and the next driver
    (e.g. the restarted coordinator) resumes it.
    """
    return _drive(writer, stored_config(writer.manifest.config), evaluator, on_progress, should_stop, detached)


def _drive(writer: RunWriter, config: RunConfig, evaluator, on_progress, should_stop, detached=None) -> RunOutcome:
    from .evolution.evaluator import LocalEvaluator, RunCancelled

    evaluator = evaluator or LocalEvaluator()

    def progress(event: dict) -> None:
        if event.get("event") == "generation":  # in the manifest, so every reader (and event stream) sees it
            writer.record_generation({k: v for k, v in event.items() if k != "event"})
        if on_progress:
            on_progress(event)

    try:
        writer.set_status("running")
        try:
            summary = run_search(config, ArchiveStore(writer, config), evaluator, writer.run_id, progress,
                                 should_stop)
        except RunCancelled:  # stopped mid-generation: what is stored stands, a resume redoes the rest
            summary = archived_outcome(writer.run_id, writer.reader() if writer.written_generations("real") else None,
                                       "cancelled", len(writer.done_eval_ids - writer.audited_ids()), config)
        if summary.status == "cancelled" and detached is not None and detached():
            return dataclasses.replace(summary, status="running")  # left as it is on disk for the next driver
        writer.set_status(summary.status, summary=asdict(summary))
        return summary
    except KeyboardInterrupt:
        writer.set_status("cancelled", summary={"reason": "interrupted"})
        raise
    except BaseException as exc:
        if detached is not None and detached():
            raise  # the driver went away under it (e.g. Ray shut down): not the run's failure, left for the next
        try:
            writer.set_status("failed", error=f"{type(exc).__name__}: {exc}")
        finally:
            raise
    finally:
        writer.close()


def verify_run(run_id: str, root: str | Path | None = None) -> list[dict]:
    """Replay every stored a* open loop and compare with its recorded reward.

    Each replay resets with the row's ``reset_seed`` (the seed of the episode a* was recorded in),
    so Catcher-v0 and BidirectionalWalker-v0 meet the same drop or goals. Rows without one (archives
    of schema version 1) are replayed as version 1 recorded them: reset seed = the row's slot in the batch.
    """
    from .tasks.rollout import rollout

    reader = RunReader(run_id, root=root)
    task = reader.manifest().config["task"]
    real = reader.real_evaluations()
    if len(real) == 0:
        return []
    res = rollout(task, list(real.bodies), [a.astype(np.float64) for a in real.actions], seeds=real.reset_seeds)
    return [{"eval_id": int(e), "recorded": float(f), "replayed": float(r), "ok": bool(r == f)}
            for e, f, r in zip(real.eval_ids, real.rewards, res.returns)]


def run_report(run_id: str, root: str | Path | None = None, checkpoints=(10, 20, 30)) -> dict:
    """Where a run's time went (CPU seconds by phase) and the best reward after N real evaluations."""
    reader = RunReader(run_id, root=root)
    rows = reader.table().to_pylist()
    real = sorted((r for r in rows if r["kind"] == "real"), key=lambda r: r["eval_id"])
    phases = {k: float(sum((r.get(k) or 0.0) for r in rows)) for k in
              ("ppo_cpu_s", "record_cpu_s", "surrogate_cpu_s", "error_cpu_s")}
    steps = {k: int(sum((r.get(k) or 0) for r in rows)) for k in
             ("ppo_env_steps", "surrogate_env_steps", "error_env_steps")}
    best, curve = None, {}
    for i, r in enumerate(real, 1):
        if r["status"] == "ok" and (best is None or r["real_reward"] > best):
            best = r["real_reward"]
        if i in checkpoints:
            curve[i] = best
    m = reader.manifest()
    history = m.history if hasattr(m, "history") else []
    return {"run_id": run_id, "status": m.status, "real_evaluations": len(real), "best_reward": best,
            "best_after": curve, "cpu_s_by_phase": phases, "env_steps_by_phase": steps,
            "training_wall_s": float(sum(r.get("wall_s") or 0.0 for r in real)), "history": history}
