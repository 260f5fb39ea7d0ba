"""Adding an algorithm is a new module plus one registry entry: a toy random search
(tests/toy_algorithm.py), registered here and removed after, is at once in the CLI, the REST API
(and so the dashboard), the cost estimate and the study report."""

from __future__ import annotations

import json

import pytest

from aiea_service.cli import main
from aiea_service.evolution import registry
from tests import toy_algorithm

TINY = dict(task="Walker-v0", pop_size=2, max_evals=5, ppo_updates=1, ppo_steps=16, eval_every=1)


@pytest.fixture
def toy():
    entry = registry.register(toy_algorithm.ENTRY)
    yield entry
    registry.unregister(entry.name)
    assert "random" not in registry.ALGORITHMS


def test_the_cli_offers_and_runs_it(toy, tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    assert "| rfea | random (any case" in " ".join(capsys.readouterr().out.split())
    flags = ["run", "--task", "Walker-v0", "--pop-size", "2", "--max-evals", "4", "--ppo-updates", "1",
             "--ppo-steps", "16", "--eval-every", "1", "--local", "--archive", str(tmp_path), "--quiet", "--json"]
    assert main([*flags, "--algorithm", "randm"]) == 2  # a typo gets the registered name as its hint
    assert "did you mean random?" in capsys.readouterr().err
    assert main([*flags, "--algorithm", "Random", "--run-id", "toy"]) == 0  # real PPO, 4 trainings of 1 update
    summary = capsys.readouterr().out.strip().splitlines()[-1]  # (Taichi's banner above it when it starts here)
    assert json.loads(summary)["evals_used"] == 4
    manifest = json.loads((tmp_path / "toy" / "manifest.json").read_text())
    assert manifest["config"]["algorithm"] == "random"


def test_the_api_lists_and_runs_it(toy, tmp_path, monkeypatch):
    from fastapi.testclient import TestClient

    from api import Settings, create_app
    from tests.api.conftest import AUTH, TOKEN, Factory
    from workers.manager import RunManager

    monkeypatch.setenv("AIEA_ALLOWED_HOSTS", "testserver")
    manager = RunManager(tmp_path, evaluator_factory=Factory(), max_concurrent=1)
    try:
        with TestClient(create_app(Settings(archive=tmp_path, token=TOKEN, poll_s=0.05), manager=manager)) as client:
            listed = {a["name"]: a for a in client.get("/api/algorithms").json()}
            assert listed["random"] == {"name": "random", "label": "Random search", "summary": toy.summary,
                                        "uses_surrogate": False, "audit_scores": None, "variants": ["paper"],
                                        "colour": "#4b5563"}
            schema = client.get("/openapi.json").json()["components"]["schemas"]["RunConfig"]
            assert "random" in schema["properties"]["algorithm"]["enum"]  # the launch form's schema
            r = client.post("/api/runs", json=TINY | {"algorithm": "random", "variant": "code"}, headers=AUTH)
            assert r.status_code == 422 and "algorithm 'random' has no variant 'code' (it has paper)" in r.text
            r = client.post("/api/runs", json=TINY | {"algorithm": "random"}, headers=AUTH)
            assert r.status_code == 201, r.text
            run_id = r.json()["run_id"]
            assert manager.wait([run_id], timeout=60)
            run = client.get(f"/api/runs/{run_id}").json()
            assert run["status"] == "completed" and run["algorithm"] == "random" and run["evals_used"] == 5
            assert [x["run_id"] for x in client.get("/api/runs?algorithm=random").json()["runs"]] == [run_id]
    finally:
        manager.close(cancel=True, timeout=30)


def test_an_unregistered_algorithm_is_refused_not_guessed():
    from pydantic import ValidationError

    from aiea_service.config import RunConfig
    from aiea_service.study.estimate import generation_groups

    with pytest.raises(ValidationError, match="unknown algorithm 'random'; one of aiea"):
        RunConfig(**TINY, algorithm="random")
    with pytest.raises(ValueError, match="unknown algorithm 'random'"):  # once it got GA's rule, silently
        generation_groups("random", 4, 10)


def test_the_estimate_uses_its_own_plan(toy, tmp_path, capsys):
    from aiea_service.study.estimate import UpdateCost, estimate_study, generation_groups
    from aiea_service.study.spec import StudySpec

    assert generation_groups("random", 4, 10, audit=(1,)) == [(4, False), (4, False), (2, False)]  # no model: no audit
    assert [n for n, _ in generation_groups("ga", 4, 10)] == [4, 2, 2, 2]  # the rule it would have got before
    spec = StudySpec(name="toy", tasks=("Walker-v0",), algorithms=("random", "ga"), seeds=(0,), pop_size=4,
                     max_evals=10, ppo_updates=10, eval_every=10, baseline="random", target="ga")
    cost = UpdateCost(0.01, 0.1)
    per = 10 + 500 / 128  # updates + one evaluation episode of 500 steps, in updates of 128 steps
    est = estimate_study(spec, cost, overhead_s=2.0)
    want = sum(g * (cost.per_body(g) * per + 2.0) for g in (4, 4, 2))
    assert est["per_algorithm"]["random"]["trainings"] == 10
    assert est["per_algorithm"]["random"]["cpu_h"] * 3600 == pytest.approx(want)
    path = tmp_path / "toy.json"
    path.write_text(spec.model_dump_json())
    assert main(["study", "estimate", str(path), "--update-cost", "0.01,0.1", "--json"]) == 0
    printed = json.loads(capsys.readouterr().out)["per_algorithm"]
    assert set(printed) == {"random", "ga"} and printed["random"]["trainings"] == 10


def test_the_report_labels_it(toy, tmp_path):
    from aiea_service.study.report import write_report
    from aiea_service.study.runner import run_study
    from aiea_service.study.spec import StudySpec
    from tests.api.conftest import Factory
    from workers.manager import RunManager

    spec = StudySpec(name="toy", tasks=("Walker-v0",), algorithms=("random", "ga"), seeds=(0, 1), pop_size=2,
                     max_evals=4, ppo_updates=1, ppo_steps=16, eval_every=1, baseline="random", target="ga",
                     concurrent=1)
    manager = RunManager(tmp_path / "archive", evaluator_factory=Factory(), max_concurrent=1)
    try:
        statuses = run_study(spec, tmp_path / "archive", manager, poll_s=0.05)
    finally:
        manager.close(cancel=True, timeout=30)
    assert [s.status for s in statuses] == ["completed"] * 4
    md = write_report(spec, tmp_path / "archive", tmp_path / "report").read_text()
    assert "| algorithms | Random search, GA |" in md
    assert "Wilcoxon signed-rank tests, Random search vs each algorithm" in md
