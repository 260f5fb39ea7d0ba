"""Archive reads behind the REST API: run summaries, evaluation pages, generation statistics, the best design.

Everything is read from the run folders (manifest + committed Parquet batches), never from the
run manager's memory, so runs launched by ``aiea run`` or a Ray job on the same archive look exactly
like the coordinator's own; the manager only contributes which runs it drives (``managed``).

Committed batch files never change (they appear by atomic rename), so the few columns summaries and
event streams need are read once per file and kept in a small process-wide cache.
"""

from __future__ import annotations

import io
import json
import math
import stat
from collections.abc import Iterable
from datetime import UTC, datetime
from functools import lru_cache
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from aiea_service.archive import ArchiveError, Manifest, RunReader, check_name, lease_live, read_manifest
from aiea_service.archive.names import MANIFEST
from aiea_service.archive.writer import BATCH_NAME
from aiea_service.config import RunConfig
from aiea_service.evolution.accuracy import kendall_tau
from aiea_service.sim.voxels import actuator_count

EVALUATION_FIELDS = ("eval_id", "candidate_id", "generation", "kind", "origin", "parent_eval_id", "body", "status",
                     "real_reward", "surrogate_reward", "error_estimate", "score", "selected", "matched_eval_id",
                     "ppo_timesteps", "wall_s", "worker", "error", "created_at")
SORT_KEYS = ("eval_id", "candidate_id", "generation", "real_reward", "surrogate_reward", "score")
_REAL_COLUMNS = ["kind", "eval_id", "candidate_id", "generation", "status", "real_reward", "body"]


def finite(x: float | None) -> float | None:
    """JSON has no NaN or infinity: such values are reported as null."""
    return None if x is None or not math.isfinite(x) else float(x)


# --------------------------------------------------------------------------- batch files and their real rows

def batch_files(reader: RunReader) -> list[tuple[float, Path]]:
    """Committed evaluation files as ``(sequence number, path)`` in the writer's sequence order.

    The sequence number comes from the name (``batch-NNNNNN-gGGGGG.parquet``), not from sorting
    names, so a run past a million batches still orders correctly. A file not named like a batch
    (no writer of ours makes one) sorts after all batches.
    """
    out = []
    for p in reader.files():
        m = BATCH_NAME.fullmatch(p.name)
        out.append((int(m.group(1)) if m else math.inf, p))
    return sorted(out, key=lambda sp: (sp[0], sp[1].name))


@lru_cache(maxsize=16384)
def _file_real_rows(path: str, mtime_ns: int, size: int) -> tuple[dict, ...]:
    t = pq.read_table(path, columns=_REAL_COLUMNS)
    t = t.filter(pc.field("kind").isin(["real", "audit"]))
    rows = t.to_pylist()
    for r in rows:
        r["real_reward"] = finite(r["real_reward"])
    return tuple(rows)


def real_rows(path: Path) -> tuple[dict, ...]:
    """The real and audit rows of one committed batch file, in file order (cached: files never change)."""
    st = path.stat()
    return _file_real_rows(str(path), st.st_mtime_ns, st.st_size)


def best_of(rows: Iterable[dict]) -> tuple[float | None, int | None]:
    """Highest reward among successful real (not audit) rows, the earliest eval id on ties."""
    best: tuple[float, int] | None = None
    for r in rows:
        if r["kind"] == "real" and r["status"] == "ok" and r["real_reward"] is not None:
            key = (r["real_reward"], -r["eval_id"])
            if best is None or key > (best[0], -best[1]):
                best = (r["real_reward"], r["eval_id"])
    return (best[0], best[1]) if best else (None, None)


# --------------------------------------------------------------------------- run summaries

def config_budget(config: dict[str, Any]) -> int | None:
    try:
        return RunConfig(**config).budget()
    except Exception:  # a manifest written by another version: report what it says
        v = config.get("max_evals")
        return v if isinstance(v, int) else None


_progress_cache: dict[str, tuple[int, tuple[int, float | None, int | None]]] = {}


def run_progress(reader: RunReader) -> tuple[int, float | None, int | None]:
    """(real evaluations, best reward, its eval id), recomputed only when the evaluations folder changed.

    Batches are committed by rename into that folder, which moves its mtime: one stat per run
    per request instead of listing and stat-ing every batch file (the runs list is polled hard).
    """
    d = reader.paths.evaluations
    try:
        key = d.stat().st_mtime_ns
    except FileNotFoundError:
        return 0, None, None
    hit = _progress_cache.get(str(d))
    if hit is not None and hit[0] == key:
        return hit[1]
    rows = [r for _, p in batch_files(reader) for r in real_rows(p)]
    value = (sum(r["kind"] == "real" for r in rows), *best_of(rows))
    if len(_progress_cache) > 4096:
        _progress_cache.clear()
    _progress_cache[str(d)] = (key, value)
    return value


def summarise(reader: RunReader, managed: set[str], manifest: Manifest | None = None,
              detail: bool = False) -> dict[str, Any]:
    """A RunSummary (or RunDetail with ``detail``) from the run's folder."""
    m = manifest or reader.manifest()
    used, best, best_id = run_progress(reader)
    cfg = dict(m.config)
    out = {
        "run_id": m.run_id, "task": cfg.get("task"), "algorithm": cfg.get("algorithm"), "seed": cfg.get("seed"),
        "status": m.status, "evals_used": used, "budget": config_budget(cfg),
        "best_reward": best, "best_eval_id": best_id, "generations": len(m.generations),
        "created_at": m.created_at, "updated_at": m.updated_at, "managed": m.run_id in managed,
        "writer_live": lease_live(reader.paths.run_dir), "error": m.error, "config": cfg,
    }
    if detail:
        out.update(history=list(m.history), summary=m.summary, attempts=m.attempts, started_at=m.started_at,
                   finished_at=m.finished_at)
    return out


def run_dirs(root: Path) -> list[Path]:
    """Run folders under the archive root: a valid run id with a manifest (temp and other folders skipped)."""
    if not root.is_dir():
        return []
    out = []
    for d in root.iterdir():
        if d.name.startswith(".") or not (d / MANIFEST).is_file():
            continue
        try:
            check_name(d.name)
        except ValueError:
            continue
        out.append(d)
    return out


def scan_manifests(root: Path) -> list[Manifest]:
    """Every readable run manifest under the archive root (unreadable runs are left out of listings)."""
    out = []
    for d in run_dirs(root):
        try:
            out.append(read_manifest(d / MANIFEST))
        except (ArchiveError, ValueError, OSError):
            continue
    return out


def list_summaries(root: Path, managed: set[str], *, task: str | None = None, algorithm: str | None = None,
                   status: str | None = None, limit: int = 100, offset: int = 0) -> dict[str, Any]:
    """Filtered runs, newest first; only the page's runs have their rows read."""
    found = [m for m in scan_manifests(root)
             if (task is None or m.config.get("task") == task)
             and (algorithm is None or m.config.get("algorithm") == algorithm)
             and (status is None or m.status == status)]
    found.sort(key=lambda m: (m.created_at, m.run_id), reverse=True)
    runs = []
    for m in found[offset: offset + limit]:
        try:
            runs.append(summarise(RunReader(m.run_id, root), managed, m))
        except (ArchiveError, OSError, pa.ArrowException):
            continue  # vanished or damaged since the scan
    return {"total": len(found), "runs": runs}


# --------------------------------------------------------------------------- evaluations, generations, best

def evaluation_page(reader: RunReader, *, kind: str | None, generation: int | None, offset: int, limit: int,
                    sort: str, order: str) -> dict[str, Any]:
    filt = None
    if kind is not None:
        filt = ds.field("kind") == kind
    if generation is not None:
        g = ds.field("generation") == generation
        filt = g if filt is None else filt & g
    t = reader.table(columns=list(EVALUATION_FIELDS), filter=filt)
    direction = "ascending" if order == "asc" else "descending"
    # Ties (and the many null eval ids of surrogate rows) fall back to candidate order, a surrogate row
    # before the real/audit rows of the same candidate.
    keys = [(sort, direction), ("candidate_id", "ascending"), ("kind", "descending"), ("eval_id", "ascending")]
    idx = _sort_indices(t, keys)
    offset = min(offset, t.num_rows)
    page = t.take(idx[offset: offset + limit]).to_pylist()
    for r in page:
        for k in ("real_reward", "surrogate_reward", "error_estimate", "score", "wall_s"):
            r[k] = finite(r[k])
    return {"total": t.num_rows, "offset": offset, "limit": limit, "items": page}


def _sort_indices(t: pa.Table, keys: list[tuple[str, str]]) -> pa.Array:
    """Sort order with nulls last (per key since pyarrow 25; one global option before)."""
    try:
        return pc.sort_indices(t, sort_keys=[(k, o, "at_end") for k, o in keys])
    except (TypeError, ValueError, pa.ArrowInvalid):
        return pc.sort_indices(t, sort_keys=keys, null_placement="at_end")


def generation_stats(reader: RunReader) -> list[dict[str, Any]]:
    """One entry per finished generation (the manifest's log) with statistics of its rows."""
    m = reader.manifest()
    t = reader.table(columns=["candidate_id", "generation", "kind", "status", "real_reward", "score", "selected"])
    by_gen: dict[int, list[dict]] = {}
    for r in t.to_pylist():
        by_gen.setdefault(r["generation"], []).append(r)
    out = []
    for entry in sorted(m.generations, key=lambda e: e.get("generation", -1)):
        g = int(entry.get("generation", -1))
        rows = by_gen.get(g, [])
        real = [r for r in rows if r["kind"] == "real"]
        ok = [f for r in real if r["status"] == "ok" and (f := finite(r["real_reward"])) is not None]
        cands = {r["candidate_id"] for r in rows if r["kind"] in ("surrogate", "real")}
        chosen = {r["candidate_id"] for r in rows if r["kind"] in ("surrogate", "real") and r["selected"]}
        score = {r["candidate_id"]: r["score"] for r in rows
                 if r["kind"] == "surrogate" and finite(r["score"]) is not None}
        reward = {r["candidate_id"]: r["real_reward"] for r in real
                  if r["status"] == "ok" and finite(r["real_reward"]) is not None}
        pairs = [(score[c], reward[c]) for c in sorted(chosen) if c in score and c in reward]
        tau = finite(kendall_tau(*zip(*pairs))) if len(pairs) >= 3 else None
        out.append({"generation": g, "evals_used": entry.get("evals_used"), "budget": entry.get("budget"),
                    "best_reward": finite(entry.get("best_reward")), "mean_real": sum(ok) / len(ok) if ok else None,
                    "max_real": max(ok) if ok else None, "n_candidates": len(cands), "n_real": len(real),
                    "n_selected": len(chosen), "tau": tau, "at": entry.get("at")})
    return out


def best_design(reader: RunReader) -> dict[str, Any] | None:
    b = reader.best_real()
    if b is None:
        return None
    body, actions = b["body"], b["actions"]
    return {"eval_id": b["eval_id"], "generation": b["generation"], "real_reward": b["real_reward"],
            "body": body.tolist(), "actuators": actuator_count(body), "steps": int(actions.shape[0]),
            "actions": actions.tolist()}


def design(reader: RunReader, eval_id: int) -> dict[str, Any] | None:
    """The real or audit row of ``eval_id`` with its body and a* (None if there is no such row)."""
    t = reader.table(columns=["eval_id", "kind", "status", "body", "actions"],
                     filter=(ds.field("eval_id") == eval_id) & ds.field("kind").isin(["real", "audit"]))
    return t.slice(0, 1).to_pylist()[0] if t.num_rows else None


def archive_parquet(reader: RunReader) -> bytes:
    """Every evaluation row of the run as one Parquet file, in memory."""
    buf = io.BytesIO()
    pq.write_table(reader.table(), buf, compression="zstd")
    return buf.getvalue()


# --------------------------------------------------------------------------- study reports

REPORT_PAGES = ("report.html", "report.md")  # what a report's url points at, the browser page first


def reports(root: Path) -> list[dict[str, Any]]:
    """Study reports: ``<archive>/reports/<name>/report.html`` (else ``report.md``), newest first."""
    base = root / "reports"
    if not base.is_dir():
        return []
    out = []
    for d in base.iterdir():
        try:
            check_name(d.name, "report name")
        except ValueError:
            continue
        for page in REPORT_PAGES:
            try:
                st = (d / page).stat()
            except OSError:
                continue
            if stat.S_ISREG(st.st_mode):
                out.append({"name": d.name, "url": f"/reports/{d.name}/{page}",
                            "updated_at": datetime.fromtimestamp(st.st_mtime, UTC)})
                break
    return sorted(out, key=lambda r: r["updated_at"], reverse=True)


def dumps(data: Any) -> str:
    """Compact JSON without NaN (event payloads)."""
    return json.dumps(data, separators=(",", ":"), allow_nan=False, default=str)
