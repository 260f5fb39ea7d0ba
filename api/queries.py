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
import re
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

from aiea_service.archive import ArchiveError, Manifest, RunReader, check_name, lease_live, progress
from aiea_service.archive.index import run_index
from aiea_service.archive.manifest import TERMINAL, transient_os_error
from aiea_service.archive.names import MANIFEST
from aiea_service.archive.schema import columns
from aiea_service.archive.writer import BATCH_NAME
from aiea_service.body import actuator_count
from aiea_service.config import RunConfig
from aiea_service.evolution.accuracy import kendall_tau
from aiea_service.study.stats import best_so_far

from .models import Evaluation

EVALUATION_FIELDS = tuple(Evaluation.model_fields)  # what models.Evaluation serves, from the archive's row model
SORT_KEYS = tuple(columns("eval_id", "candidate_id", "generation", "real_reward", "surrogate_reward", "score"))
_REAL_COLUMNS = columns("kind", "eval_id", "candidate_id", "generation", "status", "real_reward", "body")


DAMAGED = "damaged"  # the listing status of a run whose folder cannot be read (manifest or a batch file)
_ABS_PATH = re.compile(r"(?<![\w.:])/(?:[^\s'\"/:,()]+/)+([^\s'\"/:,()]+)")
_TRACE_LINE = re.compile(r"^\s*(File \"|Traceback \(most recent call last\)|\^+\s*$|~+)")
CLIENT_ERROR_CHARS = 500


def scrub(message: str, root: Path | None = None) -> str:
    """A message without machine paths: the archive root goes, any other absolute path keeps its file name."""
    if root is not None:
        for r in {str(root.resolve()), str(root)}:
            message = message.replace(r.rstrip("/") + "/", "")
    return _ABS_PATH.sub(lambda m: m.group(1), message)


def client_error(error: str | None, root: Path | None = None) -> str | None:
    """What API clients see of a stored error: no traceback or source lines, no paths, bounded length
    (the full text stays in the manifest / row and the server log)."""
    if not error:
        return error
    lines = [ln for ln in str(error).splitlines() if ln.strip() and not _TRACE_LINE.match(ln)]
    # a traceback's last line is the exception itself; source lines are indented under their File line
    keep = [ln for ln in lines if not ln.startswith((" ", "\t"))] or lines
    text = scrub(keep[-1] if len(keep) > 1 and "Traceback" in str(error) else " ".join(keep), root)
    return text if len(text) <= CLIENT_ERROR_CHARS else text[:CLIENT_ERROR_CHARS - 1] + "…"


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
    # ParquetFile.read, not pq.read_table: the latter goes through the dataset machinery, ~5x slower for
    # these small files, and a cold listing of 2,000 runs reads thousands of them (issue 30)
    t = pq.ParquetFile(path).read(columns=_REAL_COLUMNS)
    t = t.filter(pc.is_in(t.column("kind"), pa.array(["real", "audit"])))
    rows = t.to_pylist()
    for r in rows:
        r["real_reward"] = finite(r["real_reward"])
    return tuple(rows)


@lru_cache(maxsize=65536)
def _file_progress(path: str, mtime_ns: int, size: int) -> progress.Progress:
    return progress.file_progress(path)


def file_progress(path: Path) -> progress.Progress:
    """One committed batch file's share of its run's progress (cached: files never change)."""
    st = path.stat()
    return _file_progress(str(path), st.st_mtime_ns, st.st_size)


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


def best_so_far_curve(reader: RunReader) -> list[float | None]:
    """Best real reward after each real evaluation in eval-id order, None before the first success
    (the running best a study's curves use, study.stats.best_so_far): the run page's curve."""
    rows = sorted((r for _, p in batch_files(reader) for r in real_rows(p) if r["kind"] == "real"),
                  key=lambda r: r["eval_id"])
    curve = best_so_far([r["real_reward"] if r["status"] == "ok" else None for r in rows], len(rows))
    return [finite(v) for v in curve.tolist()]


# --------------------------------------------------------------------------- run summaries

def config_budget(config: dict[str, Any]) -> int | None:
    """The run's budget of real evaluations (cached by the config's content: validating a RunConfig for each
    run of every listed page was a third of a warm page's cost)."""
    try:
        key = json.dumps(config, sort_keys=True)
    except (TypeError, ValueError):
        return _config_budget(config)
    hit = _budget_cache.get(key)
    if hit is None:
        if len(_budget_cache) > 4096:
            _budget_cache.clear()
        hit = _budget_cache[key] = (_config_budget(config),)
    return hit[0]


_budget_cache: dict[str, tuple[int | None]] = {}


def _config_budget(config: dict[str, Any]) -> int | None:
    try:
        return RunConfig(**config).budget()
    except Exception:  # a manifest written by another version: report what it says
        v = config.get("max_evals")
        return v if isinstance(v, int) else None


_progress_cache: dict[str, tuple[tuple, progress.Progress]] = {}


def run_progress(reader: RunReader, manifest: Manifest | None = None) -> progress.Progress:
    """(real evaluations, best reward, its eval id), recomputed only when the evaluations folder changed.

    The manifest's ``progress`` (kept by the run's writer: aiea_service.archive.progress) covers the batch
    files committed when it was written; only later files are read, unless the covered files are not
    exactly those recorded (then all are read, so a damaged file shows). Batches are committed by rename
    into the evaluations folder, which moves its mtime: one stat per run per request while nothing changed.
    """
    d = reader.paths.evaluations
    try:
        key = (d.stat().st_mtime_ns, None if manifest is None else manifest.updated_at)
    except FileNotFoundError:
        return 0, None, None
    hit = _progress_cache.get(str(d))
    if hit is not None and hit[0] == key:
        return hit[1]
    files = batch_files(reader)
    rec = progress.from_record(manifest.progress) if manifest is not None else None
    value = None
    if rec is not None:
        done, batches, count, size = rec
        covered = [p for s, p in files if s < batches]
        try:
            exact = len(covered) == count and sum(p.stat().st_size for p in covered) == size
        except FileNotFoundError:
            exact = False
        if exact:
            value = progress.combine([done, *(file_progress(p) for s, p in files if s >= batches)])
    if value is None:
        value = progress.combine(file_progress(p) for _, p in files)
    if len(_progress_cache) > 8192:
        _progress_cache.clear()
    _progress_cache[str(d)] = (key, value)
    return value


def summarise(reader: RunReader, managed: set[str], manifest: Manifest | None = None,
              detail: bool = False) -> dict[str, Any]:
    """A RunSummary (or RunDetail with ``detail``) from the run's folder."""
    m = manifest or reader.manifest()
    used, best, best_id = run_progress(reader, m)
    cfg = dict(m.config)
    out = {
        "run_id": m.run_id, "task": cfg.get("task"), "algorithm": cfg.get("algorithm"), "seed": cfg.get("seed"),
        "status": m.status, "evals_used": used, "budget": config_budget(cfg),
        "best_reward": best, "best_eval_id": best_id, "generations": len(m.generations),
        "created_at": m.created_at, "updated_at": m.updated_at, "managed": m.run_id in managed,
        "writer_live": lease_live(reader.paths.run_dir), "error": client_error(m.error, reader.paths.root),
        "config": cfg,
    }
    note = getattr(managed, "unrecorded", {}).get(m.run_id)
    if note is not None and m.status not in TERMINAL:  # a final status the disk refused (full): memory's word
        out.update(status=note["status"], error=client_error(note["error"], reader.paths.root))
    if detail:
        history = [{**h, "error": client_error(h["error"], reader.paths.root)} if h.get("error") else h
                   for h in m.history]
        if note is not None and m.status not in TERMINAL:
            history.append({"status": note["status"], "at": note["at"], "error": out["error"]})
        out.update(history=history, summary=m.summary, attempts=m.attempts, started_at=m.started_at,
                   finished_at=m.finished_at, best_so_far=best_so_far_curve(reader))
    return out


def damage_of(reader: RunReader, exc: BaseException | None = None) -> str:
    """Which file of the run is damaged and how, without machine paths: ``<file>: <reason>``.

    A manifest error already names its file; for a Parquet error the committed batch files are
    checked one by one (footer and schema) to name the bad one.
    """
    if isinstance(exc, ArchiveError) and "manifest.json" in str(exc):
        return scrub(str(exc), reader.paths.root)
    try:
        files = [p for _, p in batch_files(reader)]
    except (ArchiveError, OSError) as e:
        return scrub(f"evaluations/: {e}", reader.paths.root)
    for p in files:
        try:
            pq.read_metadata(p)
            pq.read_schema(p)
        except (pa.ArrowException, OSError) as e:
            return f"evaluations/{p.name}: {scrub(str(e), reader.paths.root)}"
    return scrub(f"{type(exc).__name__}: {exc}" if exc is not None else "unreadable", reader.paths.root)


def _folder_time(run_dir: Path) -> datetime:
    try:
        return datetime.fromtimestamp(run_dir.stat().st_mtime, UTC)
    except OSError:
        return datetime.fromtimestamp(0, UTC)


def damaged_summary(run_dir: Path, reason: str, managed: set[str] = frozenset(),
                    detail: bool = False) -> dict[str, Any]:
    """The listing entry of a run whose folder cannot be read: status ``damaged`` and the reason."""
    at = _folder_time(run_dir).isoformat()
    out = {"run_id": run_dir.name, "task": None, "algorithm": None, "seed": None, "status": DAMAGED,
           "evals_used": 0, "budget": None, "best_reward": None, "best_eval_id": None, "generations": 0,
           "created_at": at, "updated_at": at, "managed": run_dir.name in managed,
           "writer_live": lease_live(run_dir), "error": f"run {run_dir.name!r} is damaged: {reason}", "config": {}}
    if detail:
        out.update(history=[], summary=None, attempts=0, started_at=None, finished_at=None, best_so_far=[])
    return out


def summarise_or_damaged(reader: RunReader, managed: set[str], manifest: Manifest | None = None,
                         detail: bool = False) -> dict[str, Any]:
    """:func:`summarise`, or the run's ``damaged`` entry when its folder cannot be read."""
    try:
        return summarise(reader, managed, manifest, detail)
    except Exception as exc:  # noqa: BLE001 - whatever a run's files do, it is that run's damage
        if transient_os_error(exc):
            raise  # no descriptors or space right now: a 503 to retry, not a damaged run
        return damaged_summary(reader.paths.run_dir, damage_of(reader, exc), managed, detail)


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


def scan(root: Path) -> list[Manifest | tuple[Path, str]]:
    """Every run folder, newest first: its manifest, or ``(folder, reason)`` when it is damaged (from the
    archive's index: manifests are parsed again only when they change)."""
    return [e.manifest if e.manifest is not None else (root / e.run_id, scrub(e.damage or "unreadable", root))
            for e in run_index(root).entries()]


_summary_cache: dict[tuple[str, str], tuple[tuple, dict]] = {}


def cached_summary(root: Path, entry: Any, managed: set[str]) -> dict[str, Any]:
    """A run's RunSummary as JSON data, cached while nothing it depends on changed: the manifest (the index
    entry's key), the evaluations folder, whether this coordinator drives it or holds a status it could not
    write. A run with a lease file is summarised afresh (its liveness depends on the time)."""
    from .models import RunSummary

    run_dir = root / entry.run_id
    try:
        evals = (run_dir / "evaluations").stat().st_mtime_ns
    except FileNotFoundError:
        evals = None
    note = getattr(managed, "unrecorded", {}).get(entry.run_id)
    sig = (entry.key, evals, entry.run_id in managed, None if note is None else note.get("at"))
    key = (str(root), entry.run_id)
    hit = _summary_cache.get(key)
    leased = (run_dir / "lease.json").exists()
    if hit is not None and hit[0] == sig and not leased:
        return hit[1]
    try:
        reader = RunReader(entry.run_id, root)
    except ArchiveError:
        return damaged_summary(run_dir, "the run folder vanished", managed)
    data = RunSummary(**summarise_or_damaged(reader, managed, entry.manifest)).model_dump(mode="json")
    if not leased and data["status"] != DAMAGED:
        if len(_summary_cache) > 16384:
            _summary_cache.clear()
        _summary_cache[key] = (sig, data)
    return data


def list_summaries(root: Path, managed: set[str], *, task: str | None = None, algorithm: str | None = None,
                   status: str | None = None, limit: int = 100, offset: int = 0, dump: bool = False) -> dict[str, Any]:
    """Filtered runs, newest first; only the page's runs have their rows read. A run whose manifest
    cannot be read is listed as ``damaged`` (with the reason) and never breaks the listing.

    The runs come from the archive's index (:mod:`aiea_service.archive.index`), already in order, so
    without a filter a page costs its own runs only. ``dump``: each run as RunSummary JSON data, from a cache
    of unchanged runs' summaries (:func:`cached_summary`)."""
    entries = run_index(root).entries()
    if task is None and algorithm is None and status is None:
        found = entries
    else:
        found = [e for e in entries if (e.manifest is None and task is None and algorithm is None
                                        and status in (None, DAMAGED)) or
                 (e.manifest is not None and (task is None or e.manifest.config.get("task") == task) and
                  (algorithm is None or e.manifest.config.get("algorithm") == algorithm) and
                  (status is None or e.manifest.status == status or status == DAMAGED))]
    runs = []
    for e in found[offset: offset + limit] if status != DAMAGED else found:
        if e.manifest is None:
            entry = damaged_summary(root / e.run_id, scrub(e.damage or "unreadable", root), managed)
            if dump:
                from .models import RunSummary

                entry = RunSummary(**entry).model_dump(mode="json")
            runs.append(entry)
            continue
        if dump:
            runs.append(cached_summary(root, e, managed))
            continue
        try:
            reader = RunReader(e.run_id, root)
        except ArchiveError:
            continue  # vanished since the refresh
        runs.append(summarise_or_damaged(reader, managed, e.manifest))
    if status == DAMAGED:  # a batch file's damage shows only once the run's rows are read
        runs = [r for r in runs if r["status"] == DAMAGED]
        return {"total": len(runs), "runs": runs[offset: offset + limit]}
    return {"total": len(found), "runs": runs}


def _sort_time(at: str) -> str:
    """Manifest times are ISO 8601 UTC strings; normalise so damaged entries sort among them."""
    try:
        return datetime.fromisoformat(at).astimezone(UTC).isoformat(timespec="microseconds")
    except (TypeError, ValueError):
        return ""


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
        r["error"] = client_error(r["error"], reader.paths.root)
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
    t = reader.table(columns=columns("candidate_id", "generation", "kind", "status", "real_reward", "score", "selected"))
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
        note = None
        if tau is None:
            note = ("no surrogate scores: every candidate of this generation was trained (generation 0, or an "
                    "algorithm without a surrogate)" if not score else
                    f"only {len(pairs)} selected candidate(s) have both a surrogate score and a real reward "
                    "(tau needs 3; audit the generation to score every candidate)" if len(pairs) < 3 else
                    "tau is undefined (all scores or rewards tie)")
        out.append({"generation": g, "evals_used": entry.get("evals_used"), "budget": entry.get("budget"),
                    "best_reward": finite(entry.get("best_reward")), "mean_real": sum(ok) / len(ok) if ok else None,
                    "max_real": max(ok) if ok else None, "n_candidates": len(cands), "n_real": len(real),
                    "n_selected": len(chosen), "tau": tau, "tau_note": note, "at": entry.get("at")})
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
    t = reader.table(columns=columns("eval_id", "kind", "status", "body", "actions"),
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
    if base.is_symlink() or not base.is_dir():
        return []
    out = []
    for d in base.iterdir():
        try:
            check_name(d.name, "report name")
        except ValueError:
            continue
        if d.is_symlink():
            continue
        for page in REPORT_PAGES:
            try:
                st = (d / page).lstat()  # lstat: a link is not a report page (see report_path)
            except OSError:
                continue
            if stat.S_ISREG(st.st_mode) and st.st_nlink == 1:
                out.append({"name": d.name, "url": f"/reports/{d.name}/{page}",
                            "updated_at": datetime.fromtimestamp(st.st_mtime, UTC)})
                break
    return sorted(out, key=lambda r: r["updated_at"], reverse=True)


def report_path(root: Path, name: str, file: str) -> Path | None:
    """``<archive>/reports/<name>/<file>`` if it is a regular file (no symlink on the way) that resolves
    inside the archive's reports folder and has no other name (a hard link can name any file of the
    filesystem from inside the folder: ``st_nlink`` > 1 is refused); else None."""
    base = root / "reports"
    path = base / name / file
    try:
        if any(p.is_symlink() for p in (base, base / name, path)):
            return None
        st = path.lstat()
        inside = path.resolve(strict=True).is_relative_to(base.resolve(strict=True))
    except (OSError, RuntimeError):
        return None
    return path if stat.S_ISREG(st.st_mode) and st.st_nlink == 1 and inside else None


def dumps(data: Any) -> str:
    """Compact JSON without NaN (event payloads)."""
    return json.dumps(data, separators=(",", ":"), allow_nan=False, default=str)
