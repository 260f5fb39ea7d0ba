"""Reading runs: tables and DataFrames of evaluations, numpy views for the algorithms, run listings.

Readers take no lease and never write, so they can run beside the writer (the dashboard,
``aiea verify``, a notebook): they see every batch committed so far and never a partial
one, because batches only appear by atomic rename.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds
import pyarrow.parquet as pq

from .errors import ArchiveCorruptError, ArchiveError, RunNotFoundError
from .lease import LeaseInfo, read_lease
from .manifest import Manifest, read_manifest
from .names import TMP_PREFIX, RunPaths, check_name, committed_files, default_root
from .schema import EVALUATION_SCHEMA, REAL_KINDS, check_file_schema, columns, matrices_from_arrow, row_key


@dataclass
class RealEvaluations:
    """Successful real evaluations as numpy, in write order: what structure matching needs."""

    eval_ids: list[int]
    generations: np.ndarray  # (N,) int32
    bodies: np.ndarray  # (N, H, W) int8
    rewards: np.ndarray  # (N,) float64
    actions: list[np.ndarray]  # N matrices (t x actuators of body i) float32
    reset_seeds: list[int | None] | None = None  # a* episode's reset seed (None: not stored, version-1 rows)

    def __len__(self) -> int:
        return len(self.eval_ids)


@dataclass(frozen=True)
class RunInfo:
    """One line of :func:`list_runs`."""

    run_id: str
    status: str | None  # None when the manifest cannot be read (see ``problem``)
    created_at: str | None
    updated_at: str | None
    attempts: int
    rows: int  # evaluation rows committed (from the file footers)
    writer_live: bool  # a live lease: some writer is working on it now
    problem: str | None = None


class RunReader:
    """Read-only access to one run folder."""

    def __init__(self, run_id: str, root: str | Path | None = None):
        self.paths = RunPaths(Path(root) if root is not None else default_root(), run_id)
        if not self.paths.manifest.is_file():
            raise RunNotFoundError(f"no run {run_id!r} in {self.paths.root} (no {self.paths.manifest.name})")

    @property
    def run_id(self) -> str:
        return self.paths.run_id

    def manifest(self) -> Manifest:
        """The manifest as it is on disk now (ArchiveCorruptError if it names another run: a copied folder)."""
        m = read_manifest(self.paths.manifest)
        if m.run_id != self.run_id:
            raise ArchiveCorruptError(f"{self.run_id}/manifest.json names run {m.run_id!r}, not {self.run_id!r} "
                                      "(a copied run folder? give the copy its own run id, or remove it)")
        return m

    def lease(self) -> LeaseInfo | None:
        """The writer's lease, if any (check ``stale_reason()`` to see whether it is live)."""
        return read_lease(self.paths.run_dir)

    def files(self) -> list[Path]:
        """Committed evaluation files in write order."""
        return committed_files(self.paths.evaluations)

    def dataset(self) -> ds.Dataset:
        """A pyarrow dataset over the committed files, with the evaluation schema.

        Each file's own schema is checked first (once per file version: cached), so a file of a foreign
        schema is an ArchiveCorruptError naming it, not rows of nulls read through the evaluation schema."""
        files = self.files()
        for p in files:
            st = p.stat()
            _checked_schema(str(p), st.st_mtime_ns, st.st_size)
        return ds.dataset([str(p) for p in files], schema=EVALUATION_SCHEMA, format="parquet")

    def table(self, columns: Sequence[str] | None = None, filter: ds.Expression | None = None) -> pa.Table:
        """All evaluation rows (or some columns / a filter) in write order."""
        return self.dataset().to_table(columns=list(columns) if columns is not None else None, filter=filter)

    def to_pandas(self, columns: Sequence[str] | None = None) -> Any:
        """Evaluation rows as a pandas DataFrame (body / actions cells: see ``schema.as_matrix``)."""
        return self.table(columns).to_pandas()

    def eval_ids(self) -> set[int]:
        """Eval ids of the real and audit evaluations stored so far (the resume point)."""
        return {e for e in self.table(columns("eval_id")).column("eval_id").to_pylist() if e is not None}

    def _real_ok(self, include_audit: bool) -> ds.Expression:
        kinds = list(REAL_KINDS) if include_audit else ["real"]
        return ds.field("kind").isin(kinds) & (ds.field("status") == "ok")

    def real_evaluations(self, include_audit: bool = False) -> RealEvaluations:
        """Successful real evaluations (audit rows too if asked) as numpy arrays.

        Failed trainings are left out: they have no reward and are never parents or matches.
        """
        t = self.table(columns("eval_id", "generation", "body", "real_reward", "actions", "reset_seed"),
                       self._real_ok(include_audit))
        bodies = matrices_from_arrow(t.column("body"), np.int8)
        return RealEvaluations(
            eval_ids=t.column("eval_id").to_pylist(),
            generations=t.column("generation").to_numpy().astype(np.int32),
            bodies=np.stack(bodies) if bodies else np.zeros((0, 5, 5), np.int8),
            rewards=t.column("real_reward").to_numpy().astype(np.float64),
            actions=matrices_from_arrow(t.column("actions"), np.float32),
            reset_seeds=t.column("reset_seed").to_pylist(),
        )

    def best_real(self, include_audit: bool = False) -> dict[str, Any] | None:
        """The successful real evaluation with the highest reward (earliest on ties), or None.

        Returned as a dict of its columns with ``body`` and ``actions`` as numpy arrays.
        """
        t = self.table(filter=self._real_ok(include_audit))
        if t.num_rows == 0:
            return None
        i = int(pc.index(t.column("real_reward"), pc.max(t.column("real_reward"))).as_py())
        row = t.slice(i, 1)
        out = {name: row.column(name)[0].as_py() for name in row.column_names if name not in ("body", "actions")}
        out["body"] = matrices_from_arrow(row.column("body"), np.int8)[0]
        out["actions"] = matrices_from_arrow(row.column("actions"), np.float32)[0]
        return out

    def policy_path(self, eval_id: int) -> Path | None:
        """Where the SB3 policy of ``eval_id`` is, or None if none was stored."""
        p = self.paths.policy(eval_id)
        return p if p.is_file() else None

    def read_policy(self, eval_id: int) -> bytes:
        """The stored policy zip of ``eval_id``: the SB3 model as ``model.zip`` with ``obs_norm.npz`` and
        ``settings.json`` beside it (``control.ppo.load_policy`` reads it; ``aiea export`` writes a plain
        SB3 zip that ``stable_baselines3.PPO.load`` reads)."""
        p = self.policy_path(eval_id)
        if p is None:
            raise ArchiveError(f"run {self.run_id!r} has no policy for eval id {eval_id!r}")
        return p.read_bytes()

    def check(self) -> list[str]:
        """Problems a writer would refuse or a reader should know about (empty = consistent)."""
        problems = []
        seen: dict[tuple, str] = {}
        for path in self.files():
            try:
                pf = pq.ParquetFile(path)
                check_file_schema(path, pf.schema_arrow)
                t = pf.read(columns=columns("kind", "eval_id", "candidate_id"))
                keys = [row_key(*k) for k in zip(*(t.column(c).to_pylist() for c in t.column_names))]
            except ArchiveError as e:
                problems.append(str(e))
                continue
            except (OSError, pa.ArrowException) as e:
                problems.append(f"cannot read {path}: {e}")
                continue
            for key in keys:
                if key in seen:
                    problems.append(f"{key[0]} {key[1]} in both {seen[key]} and {path.name}")
                seen[key] = path.name
        pending = [p.name for d in (self.paths.staging, self.paths.evaluations) if d.is_dir()
                   for p in d.glob(f"{TMP_PREFIX}*")]
        if pending:
            problems.append(f"{len(pending)} interrupted write(s) left as temp files (ignored; the next writer "
                            "removes them)")
        return problems


@lru_cache(maxsize=65536)
def _checked_schema(path: str, mtime_ns: int, size: int) -> None:
    """Refuse a committed file whose schema is not the evaluation schema (cached by the file's version)."""
    try:
        schema = pq.read_schema(path)
    except (OSError, pa.ArrowException):
        return  # unreadable: the dataset read says so, naming the file
    check_file_schema(Path(path), schema)


def open_run(run_id: str, root: str | Path | None = None) -> RunReader:
    """A reader of one run; RunNotFoundError if it does not exist."""
    return RunReader(run_id, root)


def read_evaluations(run_id: str, root: str | Path | None = None,
                     columns: Sequence[str] | None = None) -> pa.Table:
    """Every evaluation row of a run as one pyarrow Table."""
    return RunReader(run_id, root).table(columns)


def list_runs(root: str | Path | None = None) -> list[RunInfo]:
    """Every run folder under ``root`` with its status; unreadable runs are listed with a problem."""
    root = Path(root) if root is not None else default_root()
    if not root.is_dir():
        return []
    out = []
    for d in sorted(root.iterdir()):
        if not d.is_dir() or d.name.startswith(".") or not (d / "manifest.json").is_file():
            continue
        try:
            check_name(d.name)
        except ValueError:
            continue
        paths = RunPaths(root, d.name)
        lease = read_lease(d)
        live = lease is not None and lease.stale_reason() is None
        try:
            m = read_manifest(paths.manifest)
            rows = sum(pq.read_metadata(p).num_rows for p in committed_files(paths.evaluations))
        except (ArchiveError, OSError, pa.ArrowException) as e:
            out.append(RunInfo(d.name, None, None, None, 0, 0, live, problem=str(e)))
            continue
        out.append(RunInfo(d.name, m.status, m.created_at, m.updated_at, m.attempts, rows, live))
    return out
