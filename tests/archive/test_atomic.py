"""Crash safety: interrupted writes leave a readable archive with whole batches only, and resume cleanly."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pytest

from aiea_service.archive import ArchiveCorruptError, RunReader, RunWriter
from tests.archive.helpers import batch, real_row, snapshot, surrogate_row

SCRIPT = Path(__file__).with_name("crash_writer.py")
BATCH = 5


def start_writer(root: Path, n: int, *extra: str) -> subprocess.Popen:
    RunWriter.create("crash", {"task": "Walker-v0"}, root=root, version="test", heartbeat_thread=False).close()
    return subprocess.Popen([sys.executable, str(SCRIPT), str(root), "crash", str(n), *extra],
                            stdout=subprocess.PIPE, text=True)


def wait_for(proc: subprocess.Popen, line: str, timeout: float = 30.0) -> list[str]:
    seen, end = [], time.monotonic() + timeout
    while time.monotonic() < end:
        out = proc.stdout.readline().strip()
        if not out and proc.poll() is not None:
            break
        seen.append(out)
        if out == line:
            return seen
    proc.kill()
    raise AssertionError(f"writer never printed {line!r}; got {seen[-5:]}")


def kill9(proc: subprocess.Popen) -> None:
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    proc.stdout.close()


def check_whole_batches(run_dir: Path, at_least: int) -> set[str]:
    """Every reader sees only complete batches with the content that was written."""
    t = ds.dataset(run_dir / "evaluations").to_table()
    ids = t.column("eval_id").to_pylist()
    assert len(ids) == len(set(ids)), "duplicate rows"
    assert len(ids) % BATCH == 0 and len(ids) >= at_least * BATCH
    for f in (run_dir / "evaluations").iterdir():
        assert f.suffix == ".parquet" and pq.read_metadata(f).num_rows == BATCH
    n = len(ids) // BATCH
    want = [r for b in range(n) for r in batch(b, size=BATCH, t=60)]
    got = t.to_pylist()
    assert [r["eval_id"] for r in got] == [r["eval_id"] for r in want]
    for g, w in zip(got, want):
        assert np.array_equal(np.asarray(g["actions"], np.float32), w["actions"]) and g["real_reward"] == w["real_reward"]
    assert pl.scan_parquet(run_dir / "evaluations").collect().height == len(ids)  # polars dir scan: no stray files
    return set(ids)


def resume_and_finish(root: Path, n: int, killed_pid: int, stored: set[str]) -> RunWriter:
    w = RunWriter.open("crash", root=root, heartbeat_thread=False)  # no wait: the holder's pid is dead
    assert w.lease.took_over is not None and w.lease.took_over.pid == killed_pid
    assert w.done_eval_ids == stored
    assert not list(w.paths.staging.iterdir())
    for b in range(n):  # redo everything: stored batches are skipped row by row, none duplicated
        res = w.write_evaluations(batch(b, size=BATCH, t=60))
        assert res.written + res.skipped == BATCH
    t = w.reader().table(["eval_id"])
    assert t.num_rows == n * BATCH and len(set(t.column("eval_id").to_pylist())) == n * BATCH
    return w


@pytest.mark.slow  # kill -9 of a writer subprocess
def test_kill9_while_writing_many_batches(root):
    n = 400
    proc = start_writer(root, n)
    wait_for(proc, "committed 3")
    time.sleep(0.05)  # land somewhere in the middle of a later batch
    kill9(proc)
    run_dir = root / "crash"
    stored = check_whole_batches(run_dir, at_least=4)
    assert len(stored) < n * BATCH, "writer finished before the kill; the test did not test anything"
    w = resume_and_finish(root, n=len(stored) // BATCH + 3, killed_pid=proc.pid, stored=stored)
    w.close()


@pytest.mark.slow  # kill -9 of a writer subprocess
def test_kill9_between_temp_write_and_rename(root):
    proc = start_writer(root, 10, "hang-before-rename", "2")
    wait_for(proc, "temp-written")
    kill9(proc)
    run_dir = root / "crash"
    leftovers = list((run_dir / ".staging").iterdir())
    assert len(leftovers) == 1 and pq.read_metadata(leftovers[0]).num_rows == BATCH  # complete, but not committed
    stored = check_whole_batches(run_dir, at_least=2)
    assert len(stored) == 2 * BATCH
    w = resume_and_finish(root, n=4, killed_pid=proc.pid, stored=stored)
    assert sorted(p.name for p in w.paths.evaluations.iterdir()) == [
        f"batch-{s:06d}-g{s:05d}.parquet" for s in range(4)]
    w.close()


def test_failed_rename_leaves_no_trace(writer, monkeypatch):
    writer.write_evaluations([real_row(0)])
    before = snapshot(writer.paths.run_dir)

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        writer.write_evaluations([real_row(1)])
    monkeypatch.undo()
    assert snapshot(writer.paths.run_dir) == before
    assert writer.done_eval_ids == {0}
    assert writer.write_evaluations([real_row(1)]).written == 1


def test_torn_temp_file_is_ignored_then_cleaned(root, writer):
    writer.write_evaluations([real_row(0), real_row(1)])
    writer.close()
    torn = root / "run-1" / ".staging" / ".inprogress-batch-000001-g00000.parquet.0123456789ab.tmp"
    torn.write_bytes(b"PAR1\x00\x01half a footer")
    assert ds.dataset(root / "run-1" / "evaluations").to_table().num_rows == 2
    w = RunWriter.open("run-1", root=root, heartbeat_thread=False)
    assert torn in w.cleaned and not torn.exists()
    assert w.write_evaluations([real_row(2)]).path.name == "batch-000001-g00000.parquet"
    w.close()


def test_rewriting_a_batch_is_idempotent(writer):
    rows = [real_row(i) for i in range(3)]
    first = writer.write_evaluations(rows)
    assert (first.written, first.skipped) == (3, 0)
    again = writer.write_evaluations(rows)
    assert (again.path, again.written, again.skipped) == (None, 0, 3)
    mixed = writer.write_evaluations(rows + [real_row(3)])
    assert (mixed.written, mixed.skipped) == (1, 3)
    sur = [surrogate_row(i, generation=1) for i in range(4, 6)]
    assert writer.write_evaluations(sur).written == 2 and writer.write_evaluations(sur).skipped == 2
    assert writer.reader().table().num_rows == 6
    assert writer.done_eval_ids == {0, 1, 2, 3} and writer.done_candidate_ids == {4, 5}
    assert writer.written_generations("surrogate") == {1} and writer.written_generations("real") == {0}


def test_unreadable_or_foreign_committed_file_blocks_resume_without_deleting(root, writer):
    writer.write_evaluations([real_row(0)])
    writer.close()
    evals = root / "run-1" / "evaluations"
    for name, content in [("batch-000001-g00000.parquet", b"garbage"), ("foreign.parquet", None)]:
        path = evals / name
        if content is None:
            pq.write_table(pa.table({"x": [1]}), path)
        else:
            path.write_bytes(content)
        with pytest.raises(ArchiveCorruptError, match=name):
            RunWriter.open("run-1", root=root)
        assert path.exists() and not (root / "run-1" / "lease.json").exists()
        assert any(name in p for p in RunReader("run-1", root).check())
        path.unlink()
    RunWriter.open("run-1", root=root, heartbeat_thread=False).close()
