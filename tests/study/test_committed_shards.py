"""A study run in shards whose compact data is committed (issue 28, items 1-2), end to end on a tiny
study: `aiea study run --seeds`, `aiea study export`, and `aiea study report --data` from the
committed files alone (a fresh folder, no archive), refusing shards of different engines or code."""

import json
import shutil

import pyarrow.parquet as pq
import pytest

from aiea_service.cli import main
from aiea_service.study.export import parse_seeds, shard_name
from aiea_service.study.spec import load_study

pytestmark = pytest.mark.slow  # real (tiny) PPO trainings of 5 member runs, one audited

TINY = """name: tinyshards
tasks: [Walker-v0]
algorithms: [aiea, ga, aiea-noe]
seeds: [0, 1]
algorithm_seeds: {aiea-noe: [0]}
audit: [1]
audit_seeds: {aiea: [0]}
pop_size: 3
max_evals: 4
ppo_updates: 1
ppo_steps: 16
eval_every: 1
ppo_engine: batched
concurrent: 1
"""


def test_seed_lists_and_shard_names():
    assert parse_seeds("0-3") == (0, 1, 2, 3) and parse_seeds("0,2,5") == (0, 2, 5)
    assert parse_seeds("4-7,1") == (4, 5, 6, 7, 1)
    assert shard_name([0, 1, 2, 3]) == "shard-s0-3" and shard_name([0, 2, 3, 7]) == "shard-s0_2-3_7"


def test_paper_walker16_preset_members():
    spec = load_study("paper-walker16")
    members = spec.members()
    by_alg = {a: sorted(c.seed for c in members if c.algorithm == a) for a in spec.algorithms}
    assert by_alg == {"aiea": list(range(16)), "ga": list(range(16)), "aiea-noe": list(range(8))}
    audited = sorted((c.algorithm, c.seed) for c in members if c.audit)
    assert audited == [("aiea", s) for s in range(4)] and all(c.audit == (1, 6) for c in members if c.audit)
    c = members[0]
    assert (c.pop_size, c.budget(), c.updates(), c.eval_every, c.ppo_engine) == (20, 100, 500, 50, "batched")
    assert len(spec.members((0, 1, 2, 3))) == 12  # a shard of four seeds: AIEA, GA and AIEA-noE each


def test_shards_run_export_and_report_from_committed_data_alone(tmp_path, capsys):
    study = tmp_path / "tiny.yaml"
    study.write_text(TINY)
    archive, data = tmp_path / "archive", tmp_path / "repo" / "docs" / "studies" / "tinyshards" / "data"
    # shard 0 runs and is exported; exporting the unrun shard 1 is refused in one line
    assert main(["study", "run", str(study), "--seeds", "0", "--local", "--archive", str(archive),
                 "--update-cost", "0.01,0.01"]) == 0
    assert {p.name for p in archive.iterdir()} == {"tinyshards--walker-v0--aiea--s0", "tinyshards--walker-v0--ga--s0",
                                                   "tinyshards--walker-v0--aiea-noe--s0"}
    capsys.readouterr()
    assert main(["study", "export", str(study), "--seeds", "1", "--archive", str(archive), "--out", str(data)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not in archive" in err[0]
    assert main(["study", "export", str(study), "--seeds", "0", "--archive", str(archive), "--out", str(data)]) == 0
    assert main(["study", "run", str(study), "--seeds", "1", "--local", "--archive", str(archive),
                 "--update-cost", "0.01,0.01"]) == 0
    assert main(["study", "export", str(study), "--seeds", "1", "--archive", str(archive), "--out", str(data)]) == 0

    # the committed data: compact rows, no a* or policies; provenance beside them
    t = pq.read_table(data / "shard-s0.parquet")
    assert {"run_id", "kind", "eval_id", "generation", "reward", "body", "origin", "ppo_cpu_s", "rf_score",
            "error_column", "error_additive"} <= set(t.column_names)
    assert "actions" not in t.column_names
    rows = t.to_pylist()
    assert sorted({r["kind"] for r in rows}) == ["audit", "real", "surrogate"]
    assert sum(r["kind"] == "real" for r in rows) == 3 * 4  # three members of seed 0, budget 4 each
    meta = json.loads((data / "shard-s0.json").read_text())
    assert meta["seeds"] == [0] and meta["engine"] == "batched/sb3/kernel" and meta["code_version"].startswith("aiea-service")
    assert set(meta["members"]) == {r["run_id"] for r in rows}

    # a fresh folder holding only the committed data: the report builds from it, no archive
    fresh = tmp_path / "clone"
    shutil.copytree(data, fresh / "data")
    capsys.readouterr()
    assert main(["study", "report", str(study), "--data", str(fresh / "data")]) == 0
    rep = json.loads((fresh / "report.json").read_text())
    assert rep["committed"]["seeds_in"] == {"aiea": [0, 1], "ga": [0, 1], "aiea-noe": [0]}
    assert len(rep["members"]["completed"]) == 5 and not rep["members"]["missing"]
    md = (fresh / "report.md").read_text()
    assert "Built from the committed data alone (2 shard(s)" in md and "Seeds in: AIEA 2 of 2" in md
    (acc,) = rep["accuracy"]["per_task"]["Walker-v0"]["aiea"]
    assert acc["seeds"] == [0] and acc["tau_r_hat"][0] is not None and acc["tau_error_additive"][0] is not None
    assert "Eq. 7's two readings on the same candidates" in md
    # the same numbers as the report from the archive itself
    assert main(["study", "report", str(study), "--archive", str(archive), "--out", str(tmp_path / "from-archive")]) == 0
    direct = json.loads((tmp_path / "from-archive" / "report.json").read_text())
    assert direct["finals"] == rep["finals"] and direct["accuracy"] == rep["accuracy"]

    # one seed in: the report says so
    (fresh / "data" / "shard-s1.json").unlink()
    assert main(["study", "report", str(study), "--data", str(fresh / "data")]) == 0
    md = (fresh / "report.md").read_text()
    assert "Seeds in: AIEA 1 of 2, GA 1 of 2, AIEA-noE 1 of 1" in md
    assert "Not in the committed data yet: `tinyshards--walker-v0--aiea--s1`, `tinyshards--walker-v0--ga--s1`" in md
    # a shard of another code version (or engine) is not mixed in
    shutil.copy(data / "shard-s1.json", fresh / "data")
    other = json.loads((fresh / "data" / "shard-s1.json").read_text()) | {"code_version": "aiea-service 0+gdeadbeef"}
    (fresh / "data" / "shard-s1.json").write_text(json.dumps(other))
    capsys.readouterr()
    assert main(["study", "report", str(study), "--data", str(fresh / "data")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "different engines or code versions" in err[0]
