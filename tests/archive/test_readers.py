"""The archive as other tools see it: pyarrow, DuckDB, pandas and polars read every row, 2-D matrices included."""

import io
import zipfile

import duckdb
import numpy as np
import pandas as pd
import polars as pl
import pyarrow.dataset as ds
import pytest

from aiea_service.archive import SCHEMA_VERSION, RunWriter, as_matrix, list_runs, open_run, read_evaluations
from tests.archive.helpers import real_row, surrogate_row


@pytest.fixture
def filled(writer):
    """Three batches (two generations, real + surrogate + a failed training) and a torn temp file."""
    rows = [real_row(i) for i in range(4)]
    writer.write_evaluations(rows)
    sur = [surrogate_row(i, selected=i == 5) for i in range(4, 7)]
    writer.write_evaluations(sur)
    later = [real_row(5, generation=1, origin="mutation", parent_eval_id=0),
             real_row(7, generation=1, real_reward=9.0, origin="mutation", parent_eval_id=1),
             real_row(8, generation=1, status="failed", error="ValueError: x", real_reward=None, actions=None,
                      origin="mutation", parent_eval_id=1)]
    writer.write_evaluations(later)
    (writer.paths.staging / ".inprogress-batch-000003-g00001.parquet.abc.tmp").write_bytes(b"PAR1 torn")
    return {(r["kind"], r["candidate_id"]): r for r in rows + sur + later}


def check_matrices(kinds, candidate_ids, bodies, actions, expected):
    keys = list(zip(kinds, candidate_ids))
    assert sorted(keys) == sorted(expected)
    for key, b, a in zip(keys, bodies, actions):
        want = expected[key]
        assert np.array_equal(as_matrix(b, np.int8), want["body"])
        if want.get("actions") is None:
            assert a is None
        else:
            assert np.array_equal(as_matrix(a, np.float32), want["actions"])


def test_pyarrow_dataset_reads_every_row(filled, writer):
    t = ds.dataset(writer.paths.evaluations).to_table()  # the contract call, no schema given
    assert t.num_rows == len(filled)
    assert t.schema.metadata[b"aiea.schema_version"] == str(SCHEMA_VERSION).encode()
    check_matrices(t.column("kind").to_pylist(), t.column("candidate_id").to_pylist(), t.column("body").to_pylist(), t.column("actions").to_pylist(),
                   filled)


def test_duckdb_reads_every_row(filled, writer):
    glob = str(writer.paths.evaluations / "*.parquet")
    con = duckdb.connect()
    rows = con.execute(f"SELECT body, actions, created_at, kind, candidate_id FROM read_parquet('{glob}')").fetchall()
    assert len(rows) == len(filled)
    check_matrices([r[3] for r in rows], [r[4] for r in rows], [r[0] for r in rows], [r[1] for r in rows], filled)
    assert rows[0][2].tzinfo is not None
    best = con.execute(f"SELECT eval_id FROM read_parquet('{glob}') WHERE kind = 'real' AND status = 'ok' "
                       "ORDER BY real_reward DESC LIMIT 1").fetchone()[0]
    assert best == 7
    joined = con.execute(f"SELECT s.candidate_id, r.eval_id, s.selected FROM read_parquet('{glob}') s "
                         f"JOIN read_parquet('{glob}') r USING (candidate_id) "
                         "WHERE s.kind = 'surrogate' AND r.kind = 'real'").fetchall()
    assert joined == [(5, 5, True)]  # the selected surrogate candidate and its real evaluation


def test_pandas_reads_every_row(filled, writer):
    df = pd.read_parquet(writer.paths.evaluations)
    assert len(df) == len(filled)
    check_matrices(list(df["kind"]), list(df["candidate_id"]), list(df["body"]), [None if a is None else a for a in df["actions"]], filled)
    assert str(df["created_at"].dtype).endswith("UTC]")
    df2 = open_run("run-1", writer.paths.root).to_pandas()
    assert list(zip(df2["kind"], df2["candidate_id"])) == list(filled)  # write order


def test_polars_reads_every_row(filled, writer):
    df = pl.read_parquet(writer.paths.evaluations / "*.parquet")
    assert df.height == len(filled)
    assert df.schema["body"] == pl.List(pl.List(pl.Int8))
    check_matrices(df["kind"].to_list(), df["candidate_id"].to_list(), list(df["body"]), list(df["actions"]), filled)
    lazy = pl.scan_parquet(writer.paths.evaluations).filter(pl.col("kind") == "surrogate").collect()
    assert lazy.height == 3


def test_reader_helpers(filled, writer):
    r = open_run("run-1", writer.paths.root)
    assert r.eval_ids() == {0, 1, 2, 3, 5, 7, 8}
    assert read_evaluations("run-1", writer.paths.root).num_rows == len(filled)
    best = r.best_real()
    assert best["eval_id"] == 7 and best["real_reward"] == 9.0
    assert best["body"].dtype == np.int8 and np.array_equal(best["actions"], filled["real", 7]["actions"])
    real = r.real_evaluations()
    assert real.eval_ids == [0, 1, 2, 3, 5, 7]  # the failed one left out
    assert real.bodies.shape == (6, 5, 5) and real.bodies.dtype == np.int8
    assert np.array_equal(real.rewards, [filled["real", e]["real_reward"] for e in real.eval_ids])
    assert all(np.array_equal(a, filled["real", e]["actions"]) for a, e in zip(real.actions, real.eval_ids))
    assert r.check() == ["1 interrupted write(s) left as temp files (ignored; the next writer removes them)"]


def test_empty_run_reads_as_empty_table(writer):
    r = writer.reader()
    assert r.table().num_rows == 0 and r.best_real() is None and len(r.real_evaluations()) == 0
    assert ds.dataset(writer.paths.evaluations).to_table().num_rows == 0


def test_policies_round_trip(writer):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        z.writestr("policy.pth", b"weights")
    path = writer.write_policy(0, buf.getvalue())
    assert path == writer.paths.policies / "0.zip"
    assert writer.reader().read_policy(0) == buf.getvalue()
    assert writer.reader().policy_path(1) is None
    assert not [p for p in writer.paths.policies.iterdir() if p.name.startswith(".")]


def test_list_runs_reports_status_rows_and_live_writer(root, writer):
    writer.write_evaluations([real_row(0), real_row(1)])
    writer.set_status("running")
    other = RunWriter.create("run-2", {"task": "Carrier-v0"}, root=root, version="test", heartbeat_thread=False)
    other.close()
    (root / "not-a-run").mkdir()
    runs = {r.run_id: r for r in list_runs(root)}
    assert set(runs) == {"run-1", "run-2"}
    assert (runs["run-1"].status, runs["run-1"].rows, runs["run-1"].writer_live) == ("running", 2, True)
    assert (runs["run-2"].status, runs["run-2"].rows, runs["run-2"].writer_live) == ("pending", 0, False)
    (root / "run-2" / "manifest.json").write_text("{ torn")
    assert list_runs(root)[1].problem and list_runs(root)[1].status is None
    assert list_runs(root / "missing") == []
