"""The single writer of a run folder: evaluation batches, policies and manifest status.

Each :meth:`RunWriter.write_evaluations` call is one Parquet file,
``evaluations/batch-<seq:06d>-g<generation:05d>.parquet`` (``seq`` counts the run's files,
``generation`` is the batch's lowest), written and fsynced under a hidden temp name in
``<run>/.staging/`` and renamed into place: the rename is the commit. There is no other
record to keep in step with it, so a crash at any moment leaves each batch either fully
there or absent.

Dedupe strategy (write side): the row key is the idempotency key: ``eval_id`` for real and
audit rows, ``candidate_id`` for surrogate rows (``schema.row_key``). The writer loads the
keys already committed when it opens the run, and a batch that repeats them (a resumed run
redoing the batch it was writing when it died) has those rows dropped, provided they agree
on kind, ids, generation and body hash; a disagreeing repeat, or a candidate id seen before
with another body or generation, is a bug and raises DuplicateEvaluationError before
anything is written. Rows therefore never repeat on disk, and readers (pyarrow, DuckDB,
pandas, polars) need no dedupe of their own.
"""

from __future__ import annotations

import dataclasses
import io
import re
import threading
import time
import zipfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from . import progress as progress_
from .atomic import fsync_path, make_dir, remove_temp_files, write_atomic, write_bytes_atomic
from .errors import (
    ArchiveCorruptError,
    DuplicateEvaluationError,
    RunExistsError,
    RunNotFoundError,
    SchemaError,
)
from .lease import DEFAULT_DURATION_S, Lease
from .manifest import Manifest, code_version, normalise_seeds, read_manifest, to_json_object, utc_now, write_manifest
from .names import MANIFEST, RunPaths, committed_files, default_root
from .rows import EvaluationRow
from .schema import build_table, check_file_schema, columns, row_key

BATCH_NAME = re.compile(r"batch-(\d{6,})-g(\d+)\.parquet")
PARQUET_COMPRESSION = "zstd"
_KEY_COLUMNS = columns("kind", "eval_id", "candidate_id", "generation", "body_hash")
Key = tuple[str, int]  # schema.row_key
Fact = tuple  # the _KEY_COLUMNS values of a stored row


def _facts(table: pa.Table) -> list[Fact]:
    return list(zip(*(table.column(c).to_pylist() for c in _KEY_COLUMNS)))


class _Index:
    """What the archive holds already: row keys, and each candidate's generation and body."""

    def __init__(self) -> None:
        self.rows: dict[Key, Fact] = {}
        self.candidates: dict[int, tuple[int, str]] = {}

    def conflict(self, fact: Fact) -> str | None:
        """Why a row cannot be stored next to the index (None: it is new or an exact repeat)."""
        kind, eval_id, cand, gen, body_hash = fact
        key = row_key(kind, eval_id, cand)
        stored = self.rows.get(key)
        if stored is not None and stored != fact:
            return (f"{key[0]} {key[1]} is already stored as (kind, eval_id, candidate_id, generation, "
                    f"body_hash) {stored}, this batch has {fact}")
        known = self.candidates.get(cand)
        if known is not None and known != (gen, body_hash):
            return (f"candidate {cand} is already stored in generation {known[0]} with body {known[1]}, "
                    f"this batch has generation {gen} with body {body_hash}")
        return None

    def add(self, fact: Fact) -> None:
        kind, eval_id, cand, gen, body_hash = fact
        self.rows[row_key(kind, eval_id, cand)] = fact
        self.candidates[cand] = (gen, body_hash)


@dataclass(frozen=True)
class WriteResult:
    """What one write did: the file committed (None if every row was already stored)."""

    path: Path | None
    written: int
    skipped: int  # rows already stored under the same eval id (idempotent re-write)


def _load_index(files: list[Path]) -> _Index:
    index, where = _Index(), {}
    for path in files:
        try:
            pf = pq.ParquetFile(path)
            check_file_schema(path, pf.schema_arrow)
            facts = _facts(pf.read(columns=_KEY_COLUMNS))
        except ArchiveCorruptError:
            raise
        except (OSError, pa.ArrowException) as e:
            raise ArchiveCorruptError(f"cannot read committed evaluation file {path}: {e}") from None
        for fact in facts:
            key = row_key(fact[0], fact[1], fact[2])
            if key in index.rows or index.conflict(fact):
                raise ArchiveCorruptError(f"{key[0]} {key[1]} in {path.name} clashes with {where[fact[2]].name}; "
                                          "was the run written without its lease?")
            index.add(fact)
            where[fact[2]] = path
    return index


def _clean(paths: RunPaths) -> list[Path]:
    """Remove what interrupted writes left (staging, plus temp names next to targets, for safety)."""
    return (remove_temp_files(paths.staging) + remove_temp_files(paths.evaluations)
            + remove_temp_files(paths.policies) + remove_temp_files(paths.run_dir, MANIFEST))


class RunWriter:
    """Holds a run's lease and writes its folder; get one with :meth:`create` or :meth:`open`."""

    def __init__(self, paths: RunPaths, manifest: Manifest, lease: Lease, index: _Index,
                 next_seq: int, cleaned: list[Path], progress: progress_.Progress = progress_.NONE,
                 files: int = 0, size: int = 0):
        self.paths = paths
        self.lease = lease
        self.cleaned = cleaned  # temp files of interrupted writes removed on open
        self._manifest = manifest
        self._index = index
        self._seq = next_seq
        # what every manifest written records as the run's progress (archive.progress)
        self._progress, self._files, self._bytes = progress, files, size
        self._closed = False
        self._lock = threading.RLock()  # the run loop and e.g. a REST cancel may share one writer

    # ------------------------------------------------------------------ opening

    @classmethod
    def create(cls, run_id: str, config: Any, *, root: str | Path | None = None,
               seeds: int | Mapping[str, int] | None = None, version: str | None = None,
               lease_s: float = DEFAULT_DURATION_S, heartbeat_thread: bool = True) -> RunWriter:
        """Make a new run folder (status ``pending``) and hold its lease.

        ``config`` is the run config (mapping, pydantic model or dataclass) stored as a JSON
        object; ``seeds`` an int or ``{name: int}`` (default: ``config["seed"]``). Raises
        RunExistsError if the run already has a manifest; bad input raises before any folder
        is made.
        """
        paths = RunPaths(Path(root) if root is not None else default_root(), run_id)
        config = to_json_object(config)
        manifest = Manifest(run_id=run_id, config=config, seeds=normalise_seeds(seeds, config),
                            code_version=version or code_version())
        if paths.manifest.exists():
            raise RunExistsError(f"run {run_id!r} already exists in {paths.root}; resume it or pick another id")
        make_dir(paths.root)
        try:
            paths.run_dir.mkdir()
            fsync_path(paths.root)
        except FileExistsError:
            pass  # a folder without manifest: an earlier create died half-way; adopt it under the lease
        lease = Lease.acquire(paths.run_dir, run_id, lease_s, heartbeat_thread)
        try:
            if paths.manifest.exists():
                raise RunExistsError(f"run {run_id!r} already exists in {paths.root}; resume it or pick another id")
            if committed_files(paths.evaluations):
                raise RunExistsError(f"{paths.run_dir} has evaluations but no manifest; refusing to adopt it")
            for d in (paths.evaluations, paths.policies, paths.staging):
                make_dir(d)
            cleaned = _clean(paths)
            write_manifest(paths.manifest, manifest, paths.staging)
        except BaseException:
            lease.release()
            raise
        return cls(paths, manifest, lease, _Index(), 0, cleaned)

    @classmethod
    def open(cls, run_id: str, *, root: str | Path | None = None, lease_s: float = DEFAULT_DURATION_S,
             heartbeat_thread: bool = True) -> RunWriter:
        """Open an existing run for writing (to resume it): take its lease, clean temp files, load its ids.

        Raises RunNotFoundError, LeaseHeldError while another writer is live, and
        ArchiveCorruptError if a committed file is unreadable (nothing is deleted then).
        """
        paths = RunPaths(Path(root) if root is not None else default_root(), run_id)
        if not paths.manifest.is_file():
            raise RunNotFoundError(f"no run {run_id!r} in {paths.root} (no {paths.manifest.name})")
        lease = Lease.acquire(paths.run_dir, run_id, lease_s, heartbeat_thread)
        try:
            manifest = read_manifest(paths.manifest)
            if manifest.run_id != run_id:
                raise ArchiveCorruptError(f"{paths.manifest} belongs to run {manifest.run_id!r}, not {run_id!r}")
            for d in (paths.evaluations, paths.policies, paths.staging):
                make_dir(d)
            cleaned = _clean(paths)
            files = committed_files(paths.evaluations)
            index = _load_index(files)
            seqs = [int(m.group(1)) for p in files if (m := BATCH_NAME.fullmatch(p.name))]
            done = progress_.combine(progress_.file_progress(p) for p in files)
            size = sum(p.stat().st_size for p in files)
        except BaseException:
            lease.release()
            raise
        return cls(paths, manifest, lease, index, max(seqs, default=-1) + 1, cleaned, done, len(files), size)

    # ------------------------------------------------------------------ state

    @property
    def run_id(self) -> str:
        return self.paths.run_id

    @property
    def manifest(self) -> Manifest:
        """The manifest as last written by this writer."""
        return self._manifest

    @property
    def done_eval_ids(self) -> frozenset[int]:
        """Eval ids of the real and audit evaluations committed so far (what a resume must not redo)."""
        return frozenset(k[1] for k in self._index.rows if k[0] == "eval_id")

    def audited_ids(self) -> frozenset[int]:
        """Eval ids of committed audit evaluations (off budget: ``eval_id >= AUDIT_IDS``)."""
        return frozenset(k[1] for k, f in self._index.rows.items() if k[0] == "eval_id" and f[0] == "audit")

    @property
    def done_candidate_ids(self) -> frozenset[int]:
        """Candidate ids with a committed surrogate row."""
        return frozenset(k[1] for k in self._index.rows if k[0] == "candidate_id")

    def written_generations(self, kind: str) -> frozenset[int]:
        """Generations with at least one committed row of ``kind`` (real | surrogate | audit)."""
        return frozenset(f[3] for f in self._index.rows.values() if f[0] == kind)

    def _guard(self) -> None:
        if self._closed:
            raise RuntimeError(f"writer of run {self.run_id!r} is closed")
        self.lease.check()
        if time.time() - self.lease.info.heartbeat_at > self.lease.info.duration_s / 2:
            self.lease.heartbeat()

    # ------------------------------------------------------------------ writing

    def write_evaluations(self, rows: Iterable[EvaluationRow | Mapping[str, Any]] | pa.Table) -> WriteResult:
        """Commit one batch of rows (row models, dicts of their fields, or a table) as one new Parquet file
        (see the module docstring for dedupe)."""
        table = build_table(rows, self.run_id)  # every check before the folder is touched
        with self._lock:
            return self._commit(table)

    def _commit(self, table: pa.Table) -> WriteResult:
        """Drop rows already stored (same key), then publish the rest as the next batch file."""
        keep, facts, batch = [], _facts(table), _Index()
        for i, fact in enumerate(facts):
            problem = self._index.conflict(fact) or batch.conflict(fact)
            if problem:
                raise DuplicateEvaluationError(f"{problem}; ids must be unique in a run")
            batch.add(fact)
            if row_key(fact[0], fact[1], fact[2]) not in self._index.rows:
                keep.append(i)
        self._guard()
        skipped = table.num_rows - len(keep)
        if not keep:
            return WriteResult(None, 0, skipped)
        if skipped:
            table = table.take(pa.array(keep, pa.int64()))
        generation = int(pc.min(table.column("generation")).as_py())
        path = self.paths.evaluations / f"batch-{self._seq:06d}-g{generation:05d}.parquet"
        write_atomic(path, lambda p: pq.write_table(table, p, compression=PARQUET_COMPRESSION), self.paths.staging)
        self._seq += 1
        for i in keep:
            self._index.add(facts[i])
        self._progress = progress_.combine([self._progress, progress_.table_progress(table)])
        self._files += 1
        self._bytes += path.stat().st_size
        return WriteResult(path, table.num_rows, skipped)

    def write_policy(self, eval_id: int, policy: bytes | str | Path) -> Path:
        """Store an SB3 policy zip (bytes, or the path of a saved one) as ``policies/<eval_id>.zip``.

        Write the policy before the evaluation row that refers to it: a crash in between leaves
        an unreferenced policy that the redone evaluation overwrites, never a row without one.
        """
        target = self.paths.policy(eval_id)
        data = Path(policy).read_bytes() if isinstance(policy, str | Path) else policy
        if not isinstance(data, bytes | bytearray | memoryview):
            raise SchemaError(f"policy must be bytes or a file path, got {type(policy).__name__}")
        data = bytes(data)
        if not zipfile.is_zipfile(io.BytesIO(data)):
            raise SchemaError(f"policy for {eval_id!r} is not a zip archive (SB3 saves policies as zip)")
        with self._lock:
            self._guard()
            return write_bytes_atomic(target, data, self.paths.staging)

    def set_status(self, status: str, *, error: str | None = None,
                   summary: Mapping[str, Any] | None = None) -> Manifest:
        """Move the run to ``status`` (manifest rewritten atomically); StatusTransitionError if illegal."""
        with self._lock:
            manifest = dataclasses.replace(self._manifest.transition(status, error=error, summary=summary),
                                           progress=self._progress_record())
            self._guard()
            write_manifest(self.paths.manifest, manifest, self.paths.staging)
            self._manifest = manifest
            return manifest

    def record_generation(self, entry: Mapping[str, Any]) -> Manifest:
        """Log a finished generation in the manifest (a generation redone after a resume replaces its entry)."""
        with self._lock:
            item = to_json_object(entry, "generation entry") | {"at": utc_now(), "batches": self._seq}
            gens = [g for g in self._manifest.generations if g.get("generation") != item.get("generation")]
            manifest = dataclasses.replace(self._manifest, generations=[*gens, item], updated_at=item["at"],
                                           progress=self._progress_record())
            self._guard()
            write_manifest(self.paths.manifest, manifest, self.paths.staging)
            self._manifest = manifest
            return manifest

    def _progress_record(self) -> dict:
        return progress_.record(self._progress, self._seq, self._files, self._bytes)

    def heartbeat(self) -> None:
        """Renew the lease (needed only with ``heartbeat_thread=False``)."""
        self.lease.heartbeat()

    def reader(self) -> Any:
        """A reader of this run (see :class:`aiea_service.archive.reader.RunReader`)."""
        from .reader import RunReader

        return RunReader(self.run_id, root=self.paths.root)

    def close(self) -> None:
        """Release the lease; the writer cannot write afterwards. Safe to call twice."""
        with self._lock:
            if not self._closed:
                self._closed = True
                self.lease.release()

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
