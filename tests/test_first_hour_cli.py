"""``aiea run``'s estimate and presets, Ctrl-C's resume line, ``aiea runs``' columns (issue 31)."""

from __future__ import annotations

import json

import pytest

from aiea_service.cli import main
from aiea_service.cli.parser import build_parser
from aiea_service.cli.run_commands import _config_from_args


def _config(*flags):
    return _config_from_args(build_parser().parse_args(["run", "--task", "Walker-v0", *flags]))


def test_presets_fill_only_what_is_not_given():
    paper = _config()
    assert (paper.pop_size, paper.max_evals, paper.ppo_updates, paper.audit) == (20, None, None, ())  # the contract
    quick = _config("--preset", "quick")
    assert (quick.pop_size, quick.max_evals, quick.ppo_updates, quick.audit) == (8, 16, 20, (1,))
    mixed = _config("--preset", "quick", "--pop-size", "4", "--audit", "")
    assert (mixed.pop_size, mixed.max_evals, mixed.audit) == (4, 16, ())


def test_algorithm_in_any_case_and_a_near_miss_is_named(capsys):
    assert _config("--algorithm", "AIEA").algorithm == "aiea"
    assert _config("--algorithm", "Aiea-NoE").algorithm == "aiea-noe"
    assert main(["run", "--task", "Walker-v0", "--algorithm", "aiae", "--local"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "did you mean aiea?" in err[0]


def _interrupting_drive(monkeypatch):
    import aiea_service.runs as runs

    def drive(writer, evaluator=None, on_progress=None, *a, **k):
        writer.close()
        raise KeyboardInterrupt

    monkeypatch.setattr(runs, "drive_run", drive)


def test_run_prints_its_estimate_and_ctrl_c_names_the_resume_line(tmp_path, monkeypatch, capsys):
    _interrupting_drive(monkeypatch)
    rc = main(["run", "--task", "Walker-v0", "--preset", "quick", "--local", "--archive", str(tmp_path),
               "--run-id", "r1"])
    err = capsys.readouterr().err
    assert rc == 130
    assert "estimated ~" in err and "min CPU" in err and "32 PPO trainings of 20 updates" in err
    assert f"aiea resume r1 --archive {tmp_path}" in err.strip().splitlines()[-1]
    assert (tmp_path / "r1" / "manifest.json").is_file()  # the run is there to resume


def test_paper_settings_say_what_quick_would_cost(tmp_path, monkeypatch, capsys):
    _interrupting_drive(monkeypatch)
    assert main(["run", "--task", "Walker-v0", "--local", "--archive", str(tmp_path), "--run-id", "r2"]) == 130
    err = capsys.readouterr().err
    assert "100 PPO trainings of 500 updates" in err and "--preset quick would take" in err


def test_runs_lists_task_evaluations_best_and_age(tmp_path, capsys):
    from aiea_service.archive import RunWriter
    from aiea_service.config import RunConfig

    w = RunWriter.create("r3", RunConfig(task="Carrier-v0", algorithm="ga", pop_size=2, max_evals=4).model_dump(),
                         root=tmp_path)
    w.close()
    assert main(["runs", "--archive", str(tmp_path)]) == 0
    line = capsys.readouterr().out.strip()
    assert line.startswith("r3") and "Carrier-v0" in line and " ga " in line and "0/4" in line
    assert "updated " in line and "ago" in line
    assert main(["runs", "--archive", str(tmp_path), "--json"]) == 0
    row = json.loads(capsys.readouterr().out)[0]
    assert row["task"] == "Carrier-v0" and row["budget"] == 4 and row["evals_used"] == 0 and row["best_reward"] is None


@pytest.mark.parametrize("flags", [["--preset", "nope"]])
def test_bad_preset_is_argparse_one_line(flags, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", "--task", "Walker-v0", *flags])
    assert exc.value.code == 2 and "invalid choice: 'nope'" in capsys.readouterr().err


def test_a_mistyped_study_preset_gets_did_you_mean(capsys):
    assert main(["study", "run", "smal", "--dry-run"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].endswith("did you mean small?")
