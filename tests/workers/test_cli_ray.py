"""`aiea run` with the (default) Ray evaluator: the archive's real rows name the Ray node and task."""

import json

import pyarrow.dataset as ds
import pytest

pytestmark = pytest.mark.slow  # Ray session, real PPO run

TINY = ["--task", "Walker-v0", "--pop-size", "2", "--max-evals", "3", "--ppo-updates", "1", "--ppo-steps", "16",
        "--eval-every", "1"]


@pytest.mark.parametrize("engine", ["sb3", "batched"])
def test_aiea_run_on_ray(ray_session, tmp_path, capsys, engine):
    from aiea_service.cli import main

    assert main(["run", *TINY, "--archive", str(tmp_path), "--run-id", "ray1", "--pool-size", "1", "--json",
                 "--quiet", "--ppo-engine", engine]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["status"] == "completed" and out["evals_used"] == 3
    rows = ds.dataset(tmp_path / "ray1" / "evaluations").to_table().to_pylist()
    real = sorted((r for r in rows if r["kind"] == "real"), key=lambda r: r["eval_id"])
    assert [r["eval_id"] for r in real] == [0, 1, 2] and all(r["status"] == "ok" for r in real)
    nodes = {n["NodeID"] for n in ray_session.nodes()}
    assert all(r["node_id"] in nodes and r["task_id"] for r in real)
    if engine == "sb3":
        assert len({r["task_id"] for r in real}) == 3  # a task per training
    else:  # generation 0's two bodies in one group task (one PPO slot here), its cost split evenly
        assert real[0]["task_id"] == real[1]["task_id"] != real[2]["task_id"]
        assert real[0]["wall_s"] == real[1]["wall_s"] and real[0]["ppo_cpu_s"] == real[1]["ppo_cpu_s"]
    assert json.loads((tmp_path / "ray1" / "manifest.json").read_text())["config"]["ppo_engine"] == engine
    assert any(r["kind"] == "surrogate" for r in rows)  # generation 1 was scored through the pool
    assert sorted(p.name for p in (tmp_path / "ray1" / "policies").iterdir()) == ["0.zip", "1.zip", "2.zip"]
    assert ray_session.is_initialized()
    assert main(["verify", "ray1", "--archive", str(tmp_path), "--json"]) == 0  # a* replays to the stored reward
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["mismatches"] == []
