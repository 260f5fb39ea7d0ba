"""Bad input is refused with a clear message before anything in the archive changes."""

from datetime import datetime

import numpy as np
import pyarrow as pa
import pytest

from aiea_service.archive import (
    DuplicateEvaluationError,
    InvalidNameError,
    RunReader,
    RunWriter,
    SchemaError,
    build_table,
)
from tests.archive.helpers import BODIES, real_row, snapshot, surrogate_row


@pytest.mark.parametrize("run_id", ["../escape", "a/b", "a\\b", "..", ".hidden", "", "x" * 129, "a..b", "tab\t",
                                    "/abs", 7])
def test_unsafe_run_ids_are_refused(root, run_id):
    with pytest.raises(InvalidNameError, match="invalid run id|run id must be a string"):
        RunWriter.create(run_id, {}, root=root)
    with pytest.raises(InvalidNameError):
        RunReader(run_id, root=root)
    assert not root.exists()


BAD_ROWS = {
    "unknown column": ([{**real_row(0), "reward": 1.0}], r"unknown column\(s\) 'reward'"),
    "typo gets a hint": ([{**real_row(0), "genration": 1}], "did you mean 'generation'"),
    "float generation": ([real_row(0, generation=1.5)], "'generation' must be an integer"),
    "negative generation": ([real_row(0, generation=-1)], ">= 0"),
    "bool as int": ([real_row(0, seed=True)], "'seed' must be an integer"),
    "unknown kind": ([real_row(0, kind="fake")], "real|surrogate|audit"),
    "unknown origin": ([real_row(0, origin="magic")], "init|mutation|local_search|crossover"),
    "missing required": ([{k: v for k, v in real_row(0).items() if k != "body_hash"}], "'body_hash' is required"),
    "string eval id": ([real_row(0, eval_id="../x")], "non-negative integer id"),
    "negative eval id": ([real_row(0, eval_id=-1)], "non-negative integer id"),
    "real row without eval id": ([real_row(0, eval_id=None)], "'eval_id' is required on a real row"),
    "surrogate row with eval id": ([surrogate_row(0, eval_id=3)], "'eval_id' must be null on a surrogate"),
    "repeated candidate": ([surrogate_row(0), surrogate_row(0)], "'candidate_id' repeats row 0"),
    "bad voxel code": ([real_row(0, body=np.full((5, 5), 7))], "not a valid body"),
    "1-D body": ([real_row(0, body=[3, 3, 3])], "not a valid body"),
    "disconnected body": ([real_row(0, body=np.array([[3, 0, 3]] * 3))], "not a valid body"),
    "actions of wrong width": ([real_row(0, actions=np.ones((4, 30)))], "actuators"),
    "1-D actions": ([real_row(0, actions=np.ones(4))], "2-D"),
    "ragged actions": ([real_row(0, actions=[[1.0, 1.0], [1.0]])], "rectangular"),
    "NaN actions": ([real_row(0, actions=np.full((4, int(np.isin(BODIES[0], (3, 4)).sum())), np.nan))], "NaN"),
    "NaN reward": ([real_row(0, real_reward=float("nan"))], "finite number"),
    "real row without reward": ([real_row(0, real_reward=None)], "'real_reward' is required"),
    "real row without a*": ([real_row(0, actions=None)], "'actions'"),
    "failed row scored": ([real_row(0, status="failed", error="x")], "never scored"),
    "failed row without error": ([real_row(0, status="failed", real_reward=None)], "error message"),
    "surrogate row with a*": ([surrogate_row(0, actions=real_row(0)["actions"])], "surrogate row"),
    "index out of range": ([surrogate_row(0, inherited_columns=[99])], "index >= the body"),
    "negative seconds": ([real_row(0, wall_s=-1.0)], ">= 0"),
    "naive timestamp": ([real_row(0, created_at=datetime(2025, 1, 1))], "timezone-aware"),
    "repeated eval id": ([real_row(0), real_row(0)], "repeats row 0"),
    "other run": ([real_row(0, run_id="run-2")], "this archive writes run 'run-1'"),
    "init with parent": ([real_row(0, parent_eval_id=1)], "origin 'init'"),
    "not a mapping": ([("eval_id", "x")], "must be a mapping"),
    "empty batch": ([], "no rows"),
}


@pytest.mark.parametrize("name", list(BAD_ROWS))
def test_bad_rows_are_refused_before_touching_the_folder(writer, name):
    rows, match = BAD_ROWS[name]
    writer.write_evaluations([real_row(5)])
    before = snapshot(writer.paths.run_dir)
    with pytest.raises(SchemaError, match=match):
        writer.write_evaluations(rows)
    assert snapshot(writer.paths.run_dir) == before
    assert writer.reader().eval_ids() == {5}


def test_table_with_wrong_schema_is_refused(writer):
    good = build_table([real_row(0)], "run-1")
    wrong_type = good.set_column(good.schema.get_field_index("generation"), "generation",
                                 pa.array([0], pa.float64()))
    for table, match in [(good.drop_columns(["wall_s"]), "missing column 'wall_s'"),
                         (good.append_column("extra", pa.array([1])), "unknown column 'extra'"),
                         (wrong_type, "'generation' has type double")]:
        with pytest.raises(SchemaError, match=match):
            writer.write_evaluations(table)
    assert not list(writer.paths.evaluations.iterdir())


def test_reused_eval_id_with_other_content_is_refused(writer):
    writer.write_evaluations([real_row(0)])
    before = snapshot(writer.paths.run_dir)
    with pytest.raises(DuplicateEvaluationError, match="eval_id 0 is already stored"):
        writer.write_evaluations([real_row(1, eval_id=0), real_row(2)])
    with pytest.raises(DuplicateEvaluationError, match="candidate 0 is already stored"):
        writer.write_evaluations([surrogate_row(1, candidate_id=0)])  # same candidate, other body
    with pytest.raises(DuplicateEvaluationError, match="candidate 3 is already stored"):
        writer.write_evaluations([surrogate_row(3, generation=0), real_row(4, candidate_id=3)])  # within a batch
    assert snapshot(writer.paths.run_dir) == before


def test_bad_policies_are_refused(writer):
    for bad in ("../../etc/x", -1, 1.0, True):
        with pytest.raises(InvalidNameError):
            writer.write_policy(bad, b"PK\x03\x04")
    with pytest.raises(SchemaError, match="not a zip"):
        writer.write_policy(0, b"not a zip")
    with pytest.raises(SchemaError, match="bytes or a file path"):
        writer.write_policy(0, 12)
    assert not list(writer.paths.policies.iterdir())
