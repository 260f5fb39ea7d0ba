"""Connection policy and the `ray job submit` entrypoint (no Ray needed)."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from aiea_service.archive.location import archive_problem
from workers.cluster import in_ray_job, job_submission_id, resolve_address
from workers.job import main

JOB = {"RAY_JOB_CONFIG_JSON_ENV_VAR": json.dumps({"runtime_env": {}, "metadata": {"job_submission_id": "raysubmit_1"}})}


def test_connection_policy():
    assert resolve_address({}) == "local"  # no RAY_ADDRESS: a private local instance, never attach
    assert resolve_address({"RAY_ADDRESS": ""}) == "local"
    assert resolve_address({"RAY_ADDRESS": "10.0.0.5:6379"}) == "10.0.0.5:6379"
    assert resolve_address({"RAY_ADDRESS": "auto"}) == "auto"
    assert resolve_address(JOB) == "auto"
    with pytest.raises(ValueError, match="dashboard"):
        resolve_address({"RAY_ADDRESS": "http://127.0.0.1:8265"})
    assert in_ray_job(JOB) and not in_ray_job({}) and job_submission_id(JOB) == "raysubmit_1"


def test_archive_rules(tmp_path):
    assert archive_problem("aiea-runs", in_ray_job({})) is None  # outside a job anything goes
    assert "relative" in archive_problem("aiea-runs", in_ray_job(JOB), cwd=tmp_path)
    assert "temporary working directory" in archive_problem(str(tmp_path / "runs"), in_ray_job(JOB), cwd=tmp_path)
    assert archive_problem(str(tmp_path / "runs"), in_ray_job(JOB), cwd=tmp_path / "job") is None


@pytest.mark.parametrize("archive", [[], ["--archive", "runs"]])
def test_job_entrypoint_refuses_relative_archive(monkeypatch, tmp_path, capsys, archive):
    monkeypatch.setenv("RAY_JOB_CONFIG_JSON_ENV_VAR", JOB["RAY_JOB_CONFIG_JSON_ENV_VAR"])
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--task", "Walker-v0", *archive]) == 2
    err = capsys.readouterr().err
    assert err.startswith("aiea: error: --archive") and "Ray job" in err and err.count("\n") == 1
    assert not any(tmp_path.iterdir())  # nothing written into the job's working dir


def test_aiea_cli_refuses_it_too(monkeypatch, tmp_path, capsys):
    from aiea_service.cli import main as aiea

    monkeypatch.setenv("RAY_JOB_CONFIG_JSON_ENV_VAR", JOB["RAY_JOB_CONFIG_JSON_ENV_VAR"])
    monkeypatch.chdir(tmp_path)
    assert aiea(["run", "--task", "Walker-v0", "--local", "--archive", "x"]) == 2
    assert aiea(["resume", "r", "--archive", "x"]) == 2
    assert "relative" in capsys.readouterr().err and not any(tmp_path.iterdir())


def test_domain_does_not_import_ray():
    code = ("import sys; import aiea_service.cli, aiea_service.runs, aiea_service.evolution.run, workers, workers.job; "
            "assert 'ray' not in sys.modules, 'ray imported'; assert 'taichi' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True, cwd=Path(__file__).resolve().parents[2])


def test_job_entrypoint_hands_over_to_the_command_line(tmp_path):
    """workers.job does not import the CLI (the layer above it): it becomes `python -m aiea_service`
    with the same flags, so its errors are the CLI's own."""
    r = subprocess.run([sys.executable, "-m", "workers.job", "run", "--task", "Nope-v0", "--local",
                        "--archive", str(tmp_path)], capture_output=True, text=True,
                       cwd=Path(__file__).resolve().parents[2])
    assert r.returncode == 2 and r.stderr.startswith("aiea: error: task") and "Nope-v0" in r.stderr, r.stderr
    assert r.stderr.count("\n") == 1 and not any(tmp_path.iterdir())
