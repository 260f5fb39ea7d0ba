"""`aiea study ...`: one-line errors, status of an empty archive, the estimate."""

import json

import pytest

from aiea_service.cli import main


def test_bad_study_file_is_one_line_error(tmp_path, capsys):
    f = tmp_path / "s.yaml"
    f.write_text("name: x\ntasks: [Nope-v0]\nalgorithms: [aiea]\nseeds: [0]\n")
    assert main(["study", "status", str(f), "--archive", str(tmp_path / "a")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("aiea: error:") and "Nope-v0" in err[0]
    assert main(["study", "status", str(tmp_path / "missing.yaml")]) == 2
    assert "no study file" in capsys.readouterr().err


def test_status_of_a_study_never_run(tmp_path, capsys):
    assert main(["study", "status", "small", "--archive", str(tmp_path), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 24 and {r["status"] for r in rows} == {"missing"}


def test_estimate_json_and_seconds_per_training(capsys):
    assert main(["study", "estimate", "paper", "--seconds-per-update", "0.078", "--json"]) == 0
    est = json.loads(capsys.readouterr().out)
    assert est["trainings"] == 113750 and est["seconds_per_update"] == 0.078
    walker = est["per_task"]["Walker-v0"]
    assert walker["updates"] == 500 and walker["cpu_h"] * 3600 / walker["trainings"] == pytest.approx(
        0.078 * (500 + 10 * 500 / 128) + 0.25)  # updates, 10 evaluation episodes of 500 steps, batched overhead
    assert main(["study", "estimate", "paper", "--seconds-per-update", "0.078"]) == 0
    assert "42 s (500 updates)" in capsys.readouterr().err


def test_dry_run_runs_nothing(tmp_path, capsys):
    assert main(["study", "run", "small", "--archive", str(tmp_path), "--dry-run", "--seconds-per-update", "0.1"]) == 0
    assert "0 of 24 members already completed" in capsys.readouterr().err
    assert not any(tmp_path.iterdir())
