"""Runs in the Parquet archive: aiea run / resume / verify, and resume after kill -9."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.dataset as ds
import pytest

from aiea_service.cli import main
from aiea_service.config import RunConfig
from aiea_service.runs import resume_run, start_run

ROOT = Path(__file__).resolve().parents[1]
TINY = ["--task", "Walker-v0", "--pop-size", "2", "--max-evals", "3", "--ppo-updates", "1", "--ppo-steps", "16",
        "--eval-every", "1"]


def rows(root, run_id):
    t = ds.dataset(Path(root) / run_id / "evaluations").to_table().to_pylist()
    for r in t:
        r.pop("created_at")
        r.pop("wall_s")
        # Costs, like timestamps, are measurements: a resumed run recomputes the error estimates
        # it had cached (same values, more error-estimation env steps).
        for k in [k for k in r if k.endswith("_cpu_s") or k in ("surrogate_env_steps", "error_env_steps")]:
            r.pop(k)
        r.pop("worker")
    key = {"real": 0, "surrogate": 1}
    return sorted(t, key=lambda r: (key[r["kind"]], r["candidate_id"]))


@pytest.mark.slow  # real PPO through the CLI
def test_cli_run_verify_resume(tmp_path, capsys):
    assert main(["run", *TINY, "--local", "--archive", str(tmp_path), "--run-id", "r1", "--json", "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["run_id"] == "r1" and out["status"] == "completed" and out["evals_used"] == 3
    manifest = json.loads((tmp_path / "r1" / "manifest.json").read_text())
    assert manifest["status"] == "completed" and manifest["config"]["pop_size"] == 2
    assert sorted(p.name for p in (tmp_path / "r1" / "policies").iterdir()) == ["0.zip", "1.zip", "2.zip"]
    real = [r for r in rows(tmp_path, "r1") if r["kind"] == "real"]
    assert [r["eval_id"] for r in real] == [0, 1, 2] and all(r["status"] == "ok" for r in real)
    assert main(["verify", "r1", "--archive", str(tmp_path), "--json"]) == 0
    v = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert v["checked"] == 3 and v["mismatches"] == []
    assert main(["resume", "r1", "--local", "--archive", str(tmp_path), "--json", "--quiet"]) == 0  # already complete
    assert main(["run", *TINY, "--local", "--archive", str(tmp_path), "--run-id", "r1", "--quiet"]) == 2  # exists


def test_bad_run_config_is_one_line(capsys):
    assert main(["run", "--task", "Walker-v0", "--pop-size", "9", "--max-evals", "3"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "must be at least pop_size" in err
    assert main(["run", "--task", "Nope-v0"]) == 2
    assert main(["run", "--task", "Walker-v0", "--run-id", "../x", "--max-evals", "30"]) == 2


KILL_SCRIPT = r"""
import sys
from aiea_service.config import RunConfig
from aiea_service.runs import start_run
from tests.fakes import FakeEvaluator
cfg = RunConfig(task="Walker-v0", algorithm=sys.argv[2], seed=4, pop_size=4, max_evals=14, ppo_updates=1,
                ppo_steps=16, eval_every=1, run_id="k")

class Slow(FakeEvaluator):
    def evaluate(self, requests, progress=None):
        import time
        def slow(r):
            progress(r)
            time.sleep(0.15)
        return super().evaluate(requests, progress=slow)

start_run(cfg, sys.argv[1], evaluator=Slow())
"""


@pytest.mark.slow  # a run subprocess killed -9, four times
@pytest.mark.parametrize("algorithm, kill_at", [("aiea", 3), ("aiea", 8), ("aiea", 12), ("ga", 8)])
def test_resume_after_kill_9_equals_uninterrupted(tmp_path, algorithm, kill_at):
    """kill -9 after ``kill_at`` committed files: during trainings, surrogate scoring or a write."""
    from tests.fakes import FakeEvaluator

    cfg = RunConfig(task="Walker-v0", algorithm=algorithm, seed=4, pop_size=4, max_evals=14, ppo_updates=1,
                    ppo_steps=16, eval_every=1, run_id="k")
    start_run(cfg, tmp_path / "ref", evaluator=FakeEvaluator())
    root = tmp_path / "crash"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(root), algorithm], env=env, cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    evals = root / "k" / "evaluations"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(evals.glob("*.parquet")) if evals.exists() else []) < kill_at:
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert json.loads((root / "k" / "manifest.json").read_text())["status"] == "running"
    again = FakeEvaluator()
    summary = resume_run("k", root, evaluator=again)
    assert summary.status == "completed" and summary.evals_used == 14
    got, want = rows(root, "k"), rows(tmp_path / "ref", "k")
    diff = sorted({k for a, b in zip(got, want) for k in a if a[k] != b[k]})
    assert len(got) == len(want) and diff == [], diff  # same archive, timestamps and costs aside
    assert len(again.trained) < 14  # stored trainings were not repeated


def test_failed_training_row(tmp_path):
    from tests.fakes import FakeEvaluator

    cfg = RunConfig(task="Walker-v0", seed=1, pop_size=3, max_evals=5, ppo_updates=1, ppo_steps=16, eval_every=1,
                    run_id="f")
    s = start_run(cfg, tmp_path, evaluator=FakeEvaluator(fail={0}))
    assert s.evals_used == 5
    r0 = next(r for r in rows(tmp_path, "f") if r["kind"] == "real" and r["eval_id"] == 0)
    assert r0["status"] == "failed" and r0["real_reward"] is None and "boom" in r0["error"]
    assert not (tmp_path / "f" / "policies" / "0.zip").exists()
    assert np.isfinite(s.best_reward)
