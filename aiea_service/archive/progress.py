"""A run's progress (real evaluations so far, the best reward and its eval id), kept in its manifest.

Listings of the archive need three numbers per run. Reading them off the batch files costs a Parquet
read per file (a cold listing of 2,000 runs read ~10,000 files); so the writer keeps them: every
manifest it writes carries ``progress``, covering the batch files committed by then::

    {"batches": next sequence number, "files": how many, "bytes": their total size,
     "real": real evaluations, "best_reward": float | null, "best_eval_id": int | null}

A reader adds what the files after ``batches`` hold (the trainings of the generation under way), and
reads everything again when the covered files are not exactly those recorded (count and total size:
a truncated, removed or replaced file), so damage still shows.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from .schema import columns

COLUMNS = columns("kind", "eval_id", "status", "real_reward")
Progress = tuple[int, float | None, int | None]  # real evaluations, best reward, its eval id
NONE: Progress = (0, None, None)


def table_progress(t: pa.Table) -> Progress:
    """The progress one table of rows adds (real rows; best among successful ones, earliest id on ties)."""
    real = pc.fill_null(pc.equal(t.column("kind"), "real"), False)
    n = int(pc.sum(real).as_py() or 0)
    ok = t.filter(pc.and_kleene(real, pc.and_kleene(pc.equal(t.column("status"), "ok"),
                                                    pc.is_finite(t.column("real_reward")))))
    if ok.num_rows == 0:
        return n, None, None
    best = pc.max(ok.column("real_reward")).as_py()
    at = pc.min(ok.filter(pc.equal(ok.column("real_reward"), best)).column("eval_id")).as_py()
    return n, float(best), int(at)


def file_progress(path: str | Path) -> Progress:
    """What one committed batch file adds (ParquetFile.read: the dataset reader is ~5x slower on small files)."""
    return table_progress(pq.ParquetFile(path).read(columns=COLUMNS))


def combine(parts: Iterable[Progress]) -> Progress:
    """Counts added, the best of the bests (earliest id on ties)."""
    n, best, best_id = 0, None, None
    for k, b, i in parts:
        n += k
        if b is not None and (best is None or (b, -i) > (best, -best_id)):
            best, best_id = b, i
    return n, best, best_id


def record(progress: Progress, batches: int, files: int, size: int) -> dict:
    n, best, best_id = progress
    return {"batches": batches, "files": files, "bytes": size, "real": n,
            "best_reward": best if best is not None and math.isfinite(best) else None, "best_eval_id": best_id}


def from_record(rec: object) -> tuple[Progress, int, int, int] | None:
    """(progress, batches, files, bytes) of a manifest's ``progress``, or None if it has none usable."""
    if not isinstance(rec, dict):
        return None
    try:
        batches, files, size, n = (int(rec[k]) for k in ("batches", "files", "bytes", "real"))
        best = rec.get("best_reward")
        best_id = rec.get("best_eval_id")
        best = None if best is None else float(best)
        best_id = None if best_id is None else int(best_id)
    except (KeyError, TypeError, ValueError):
        return None
    if (best is None) != (best_id is None):
        return None
    return (n, best, best_id), batches, files, size
