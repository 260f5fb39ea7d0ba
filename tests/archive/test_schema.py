"""Schema and round trip: every column comes back as written, matrices as 2-D arrays."""

from datetime import UTC, datetime, timedelta

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from aiea_service.archive import COLUMN_NAMES, EVALUATION_SCHEMA, SCHEMA_VERSION, as_matrix, build_table
from aiea_service.archive.schema import matrices_from_arrow, matrices_to_arrow
from aiea_service.body import actuator_count
from tests.archive.helpers import BODIES, actions_for, real_row, surrogate_row

CONTRACT = ("run_id eval_id generation kind origin parent_eval_id body body_hash candidate_id matched_eval_id "
            "inherited_columns filled_columns surrogate_reward error_estimate selected real_reward status error "
            "actions ppo_timesteps wall_s ppo_env_steps ppo_cpu_s record_cpu_s surrogate_env_steps surrogate_cpu_s "
            "error_env_steps error_cpu_s worker node_id task_id created_at").split()


def full_rows() -> list[dict]:
    """One row per shape of use, together setting every column to a non-null value somewhere."""
    t0 = datetime(2025, 1, 2, 3, 4, 5, 678901, tzinfo=UTC)
    real = real_row(0, generation=2, origin="crossover", parent_eval_id=10, parent2_eval_id=11,
                    wall_s=12.5, ppo_env_steps=64_000, ppo_cpu_s=11.0, record_env_steps=500, record_cpu_s=0.25,
                    worker="w-3", node_id="node-a", task_id="task-9", reset_seed=123, created_at=t0)
    n = actuator_count(real["body"])
    sur = surrogate_row(1, generation=2, selected=True, surrogate_env_steps=500, surrogate_cpu_s=0.1,
                        error_env_steps=5000, error_cpu_s=1.0, seed=-5, wall_s=0.0, rf_score=0.25, error_column=0.5,
                        error_additive=0.125,
                        created_at=t0 + timedelta(seconds=1))
    failed = real_row(2, generation=2, kind="audit", status="failed", error="RuntimeError: boom", real_reward=None,
                      actions=None, origin="local_search", parent_eval_id=0, created_at=t0)
    assert n > 0
    return [real, sur, failed]


def test_schema_has_contract_columns_and_version():
    assert set(CONTRACT) <= set(COLUMN_NAMES)
    assert EVALUATION_SCHEMA.metadata[b"aiea.schema_version"] == str(SCHEMA_VERSION).encode()
    assert EVALUATION_SCHEMA.field("body").type == pa.list_(pa.list_(pa.int8()))
    assert EVALUATION_SCHEMA.field("actions").type == pa.list_(pa.list_(pa.float32()))
    assert EVALUATION_SCHEMA.field("created_at").type == pa.timestamp("us", tz="UTC")


def test_round_trip_every_column(writer):
    rows = full_rows()
    covered = {k for r in rows for k, v in r.items() if v is not None}
    assert covered | {"run_id"} == set(COLUMN_NAMES), set(COLUMN_NAMES) - covered
    res = writer.write_evaluations(rows)
    stored = pq.read_schema(res.path)
    assert stored.equals(EVALUATION_SCHEMA) and stored.metadata == EVALUATION_SCHEMA.metadata
    back = writer.reader().table()
    assert back.schema.equals(EVALUATION_SCHEMA)
    for want, got in zip(rows, back.to_pylist()):
        assert got["run_id"] == "run-1"
        for name in COLUMN_NAMES:
            w, g = want.get(name), got[name]
            if name == "run_id":
                continue
            if name == "body":
                assert np.array_equal(as_matrix(g, np.int8), w) and as_matrix(g, np.int8).shape == w.shape
            elif name == "actions":
                assert (g is None) == (w is None)
                if w is not None:
                    m = as_matrix(g, np.float32)
                    assert m.dtype == np.float32 and np.array_equal(m, w)
            elif name in ("inherited_columns", "filled_columns"):
                assert g == (list(w) if w is not None else None)
            else:
                assert g == w, name


def test_created_at_defaults_to_now_utc(writer):
    before = datetime.now(UTC)
    writer.write_evaluations([real_row(0)])
    got = writer.reader().table(["created_at"]).column("created_at")[0].as_py()
    assert got.tzinfo is not None and before - timedelta(seconds=1) <= got <= datetime.now(UTC)


def test_matrix_helpers_handle_nulls_slices_and_shapes():
    mats = [actions_for(BODIES[0], 1, 7), None, actions_for(BODIES[1], 2, 3), np.zeros((1, 1), np.float32)]
    arr = matrices_to_arrow(mats, pa.list_(pa.list_(pa.float32())))
    assert arr.null_count == 1
    for got, want in zip(matrices_from_arrow(arr), mats):
        assert (got is None and want is None) or np.array_equal(got, want)
    sliced = matrices_from_arrow(pa.chunked_array([arr.slice(2, 2), arr.slice(0, 1)]))
    assert np.array_equal(sliced[0], mats[2]) and np.array_equal(sliced[1], mats[3])
    assert np.array_equal(sliced[2], mats[0])


def test_table_input_round_trips(writer):
    table = build_table(full_rows(), "run-1")
    assert build_table(table, "run-1").equals(table)
    writer.write_evaluations(table)
    assert writer.reader().table().equals(table)
