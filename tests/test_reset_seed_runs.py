"""Tiny real runs on the two tasks that draw at reset pass ``aiea verify`` (issue 11, item 3), and
archives of schema version 1 (no reset_seed column) still read, resume and verify."""

import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from aiea_service.archive import SCHEMA_VERSION, RunReader
from aiea_service.cli import main
from aiea_service.evolution.designs import EvaluatedDesign
from aiea_service.evolution.error_estimation import estimate_errors
from aiea_service.evolution.evaluator import eval_seed


@pytest.mark.slow
@pytest.mark.parametrize("task", ["Catcher-v0", "BidirectionalWalker-v0"])
def test_tiny_run_on_a_task_that_draws_at_reset_verifies(tmp_path, capsys, task):
    args = ["--task", task, "--pop-size", "4", "--max-evals", "8", "--ppo-updates", "2"]
    assert main(["run", *args, "--local", "--archive", str(tmp_path), "--run-id", "r", "--quiet", "--json"]) == 0
    capsys.readouterr()
    real = RunReader("r", root=tmp_path).real_evaluations()
    assert len(real) == 8 and real.reset_seeds == [eval_seed(0, e) for e in real.eval_ids]
    assert main(["verify", "r", "--archive", str(tmp_path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["checked"] == 8 and out["mismatches"] == []
    # the error estimate's replay of each a* (the reference F(s_m, a*_m)) resets with the design's seed too
    designs = [EvaluatedDesign(e, b, a, f, s) for e, b, a, f, s in
               zip(real.eval_ids, real.bodies, real.actions, real.rewards, real.reset_seeds)]
    est = estimate_errors(task, designs, np.random.default_rng(0))
    assert [est.estimates[d.eval_id].reference for d in designs] == [d.fitness for d in designs]


def downgrade_to_schema_1(run_dir):
    """Rewrite a run as the code before reset_seed / rf_score wrote it (schema version 1): every
    column added since dropped."""
    from aiea_service.archive.schema import COLUMNS

    later = [c.name for c in COLUMNS if c.added_in > 1]
    for f in sorted((run_dir / "evaluations").glob("*.parquet")):
        t = pq.read_table(f).drop_columns(later)
        meta = dict(t.schema.metadata) | {b"aiea.schema_version": b"1"}
        pq.write_table(t.replace_schema_metadata(meta), f)
    m = json.loads((run_dir / "manifest.json").read_text())
    (run_dir / "manifest.json").write_text(json.dumps(m | {"schema_version": 1}))


@pytest.mark.slow  # real PPO through the CLI
def test_schema_1_archive_reads_verifies_and_resumes(tmp_path, capsys):
    tiny = ["--task", "Walker-v0", "--pop-size", "2", "--ppo-updates", "1", "--ppo-steps", "16", "--eval-every", "1"]
    assert main(["run", *tiny, "--max-evals", "3", "--local", "--archive", str(tmp_path), "--run-id", "old",
                 "--quiet"]) == 0
    run_dir = tmp_path / "old"
    downgrade_to_schema_1(run_dir)
    # pretend it was interrupted after its stored evaluations, with a larger budget to spend
    m = json.loads((run_dir / "manifest.json").read_text())
    m["status"], m["config"]["max_evals"] = "running", 4
    (run_dir / "manifest.json").write_text(json.dumps(m))
    real = RunReader("old", root=tmp_path).real_evaluations()
    assert len(real) == 3 and real.reset_seeds == [None, None, None]  # missing column reads as null
    assert main(["verify", "old", "--archive", str(tmp_path)]) == 0  # Walker-v0 draws nothing at reset
    assert main(["resume", "old", "--local", "--archive", str(tmp_path), "--quiet"]) == 0
    reader = RunReader("old", root=tmp_path)
    real = reader.real_evaluations()
    assert len(real) == 4 and real.reset_seeds[:3] == [None] * 3 and real.reset_seeds[3] == eval_seed(0, 3)
    versions = {pq.read_schema(f).metadata[b"aiea.schema_version"] for f in reader.files()}
    assert versions == {b"1", str(SCHEMA_VERSION).encode()} and reader.check() == []
    assert main(["verify", "old", "--archive", str(tmp_path)]) == 0
    assert isinstance(reader.table(), pa.Table)
