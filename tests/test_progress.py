"""The run/resume status line: a resumed run shows its own budget and best, not 0 and the new rows' best."""

from __future__ import annotations

from aiea_service.cli.progress import Progress


def test_resumed_run_shows_its_budget_and_stored_best(capsys):
    p = Progress(0)  # resume: the budget is not known when the display starts
    p({"event": "evaluation", "generation": 19, "eval_id": 95, "status": "ok", "fitness": 10.57})
    p({"event": "generation", "generation": 19, "evals_used": 96, "budget": 100, "best_reward": 10.594})
    line = capsys.readouterr().err.strip().splitlines()[-1]
    assert "96/100 real evals" in line and "best 10.5940" in line, line


def test_new_run_best_tracks_evaluations(capsys):
    p = Progress(8)
    p({"event": "evaluation", "generation": 0, "eval_id": 0, "status": "ok", "fitness": 1.5})
    p({"event": "evaluation", "generation": 0, "eval_id": 1, "status": "failed", "fitness": None})
    p({"event": "generation", "generation": 0, "evals_used": 2, "budget": 8, "best_reward": 1.5})
    assert "2/8 real evals, best 1.5000" in capsys.readouterr().err
