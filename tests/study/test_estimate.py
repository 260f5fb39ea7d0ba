"""The study cost estimate: group sizes by the algorithms' rules, the batched cost model, presets."""

import json
from pathlib import Path

import pytest

from aiea_service.cli import main
from aiea_service.study.estimate import UpdateCost, estimate_study, generation_groups, split
from aiea_service.study.spec import StudySpec, load_study


def test_aiea_groups_shrink_with_the_budget_and_audit_trains_all_candidates():
    groups = generation_groups("aiea", 20, 100, audit=(1,))
    real = [n for n, audit in groups if not audit]
    assert sum(real) == 100 and real[:4] == [20, 10, 9, 8] and real[-1] == 1
    assert all(a >= b for a, b in zip(real[1:], real[2:]))  # k = ceil(lambda N) falls as N_cur grows
    assert groups[2] == (40, True)  # generation 1's 2N candidates, trained off budget
    assert sum(n for n, audit in generation_groups("aiea-noe", 20, 100) if audit) == 0


def test_ga_trains_its_children_and_rfea_audits_twice_them():
    ga = generation_groups("ga", 20, 100, audit=(1,))
    assert [n for n, _ in ga] == [20, 10, 11, 12, 14, 16, 17]  # GA has no surrogate: no audit
    rfea = generation_groups("rfea", 20, 100, audit=(1,))
    assert rfea[2] == (20, True) and sum(n for n, a in rfea if not a) == 100


def test_split_is_the_evaluators_even_split():
    assert split(10, 1) == [10] and split(10, 3) == [4, 3, 3] and split(1, 4) == [1]


def test_update_cost_fit_recovers_the_model():
    c = UpdateCost(0.02, 0.3)
    fit = UpdateCost.fit({g: c.per_body(g) for g in (1, 4, 12, 20)})
    assert fit.per_body_s == pytest.approx(0.02) and fit.per_group_s == pytest.approx(0.3)
    assert UpdateCost.fit({1: 0.5}) == UpdateCost(0.5)


def _tiny(**kw):
    return StudySpec(**({"name": "t", "tasks": ("Walker-v0",), "algorithms": ("ga",), "seeds": (0,), "pop_size": 4,
                         "max_evals": 6, "ppo_updates": 10, "eval_every": 10} | kw))


def test_batched_estimate_prices_each_group_by_its_size():
    cost = UpdateCost(0.01, 0.1)
    est = estimate_study(_tiny(), cost, overhead_s=2.0)
    per = 10 + 500 / 128  # updates + one evaluation episode of 500 steps, in updates of 128 steps
    want = 4 * (cost.per_body(4) * per + 2) + 2 * (cost.per_body(2) * per + 2)  # generation 0, then 2 children
    assert est["trainings"] == 6 and est["cpu_hours"] * 3600 == pytest.approx(want)
    sb3 = estimate_study(_tiny(ppo_engine="sb3"), cost, overhead_s=2.0)  # sb3: every body alone
    assert sb3["cpu_hours"] * 3600 == pytest.approx(6 * (cost.per_body(1) * per + 2))


def test_wall_clock_over_cores_is_bounded_by_the_longest_member():
    spec = _tiny(seeds=(0, 1, 2, 3), concurrent=4)
    one, four = (estimate_study(spec, UpdateCost(0.01, 0.1), cores=c) for c in (1, 4))
    assert one["wall_hours"] == pytest.approx(one["cpu_hours"])
    assert four["wall_hours"] == pytest.approx(one["cpu_hours"] / 4) == pytest.approx(four["longest_member_h"])


def test_walker6_preset():
    s = load_study("walker6")
    assert s.tasks == ("Walker-v0",) and {"aiea", "ga", "aiea-noe"} <= set(s.algorithms)
    assert len(s.seeds) == 6 and s.pop_size == 20 and s.max_evals == 100 and s.ppo_updates >= 64
    assert s.audit == (1,) and s.baseline == "aiea" and s.target == "ga"
    members = s.members()
    assert len(members) == 6 * len(s.algorithms) and all(m.ppo_engine == "batched" for m in members)
    assert {m.algorithm: m.audit for m in members}["aiea"] == (1,) and {m.algorithm: m.audit for m in members}["ga"] == ()


def test_paper_walker_preset_is_the_papers_settings():
    s = load_study("paper-walker")
    assert s.tasks == ("Walker-v0",) and s.algorithms == ("aiea", "ga") and len(s.seeds) == 6
    assert (s.pop_size, s.max_evals, s.ppo_updates, s.ppo_steps, s.eval_every) == (20, 100, 500, 128, 50)
    assert s.audit == ()


def test_cli_estimate_with_a_cost_model_and_cores(capsys):
    assert main(["study", "estimate", "paper-walker", "--update-cost", "0.02,0.3", "--cores", "24", "--json"]) == 0
    est = json.loads(capsys.readouterr().out)
    assert est["engine"] == "batched" and est["trainings"] == 1200 and est["cores"] == 24
    assert est["update_cost"]["per_group_s"] == 0.3 and est["wall_hours"] == pytest.approx(est["longest_member_h"])
    assert main(["study", "estimate", "walker6", "--update-cost", "0.02,0.3", "--cores", "1"]) == 0
    err = capsys.readouterr().err
    assert "20 ms + 300 ms / G per body" in err and "min wall-clock at 1 member(s) at once on 1 core(s)" in err
    assert "0.0 h" not in err and "CPU-hours" not in err  # minutes, however small (issue 31)


@pytest.mark.parametrize("bad", [["--update-cost", "x"], ["--update-cost", "0,0"], ["--cores", "0"],
                                 ["--seconds-per-update", "-1"]])
def test_cli_estimate_bad_cost_is_one_line(bad, capsys):
    assert main(["study", "estimate", "walker6", *bad]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("aiea: error:")


def test_minutes_never_print_zero_hours():
    from aiea_service.study.estimate import minutes

    assert [minutes(h) for h in (0.0, 0.004, 0.1, 0.5, 1.0, 2.51)] == \
        ["<0.1 min", "0.2 min", "6.0 min", "30 min", "60 min", "2 h 31 min"]


def test_cli_estimate_is_instant_and_uses_the_reference_or_measured_figures(tmp_path, monkeypatch, capsys):
    """No Taichi, no bench by default (it took 26 s): this machine's --measure figures if kept, else the reference."""
    import sys

    from aiea_service.study.estimate import REFERENCE_COST, UpdateCost, store_cost

    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    had_taichi = "taichi" in sys.modules
    assert main(["study", "estimate", "small", "--json"]) == 0
    est = json.loads(capsys.readouterr().out)
    assert est["update_cost"]["per_body_s"] == REFERENCE_COST["batched"].per_body_s
    assert "reference" in est["cost_source"] and est["cpu_minutes"] == pytest.approx(est["cpu_hours"] * 60)
    assert est["rollouts_cpu_hours"] > 0  # AIEA's surrogate replays and error estimates are priced too
    if not had_taichi:
        assert "taichi" not in sys.modules  # nothing was simulated or compiled
    store_cost("batched", UpdateCost(0.05, 0.5))
    assert main(["study", "estimate", "small", "--json"]) == 0
    est = json.loads(capsys.readouterr().out)
    assert est["update_cost"]["per_body_s"] == 0.05 and "this machine's measurement" in est["cost_source"]


def test_run_estimate_is_the_study_estimate_of_one_member():
    from aiea_service.config import RunConfig
    from aiea_service.study.estimate import REFERENCE_COST, estimate_run, rollout_steps

    config = RunConfig(task="Walker-v0", pop_size=8, max_evals=16, ppo_updates=20, audit=(1,))
    est = estimate_run(config, cores=2)
    assert est["trainings"] == 16 + 16 and est["ppo_updates"] == 20  # budget + generation 1's 2N audited
    spec = StudySpec(name="run", tasks=("Walker-v0",), algorithms=("aiea",), seeds=(0,), pop_size=8, max_evals=16,
                     ppo_updates=20, audit=(1,), concurrent=1)
    study = estimate_study(spec, REFERENCE_COST["batched"], overhead_s=0.25, cores=2, rollout_s_per_step=1.4e-4,
                           startup_s=5.0)
    assert est["cpu_minutes"] == pytest.approx(study["cpu_hours"] * 60)
    assert rollout_steps("ga", 8, 16, 500) == 0 and rollout_steps("aiea", 8, 16, 500) > 16 * 500
    paper = estimate_run(RunConfig(task="Walker-v0"))
    assert paper["trainings"] == 100 and 20 < paper["cpu_minutes"] < 120 and "min CPU" in paper["text"]


def test_cost_fitted_to_trainings_that_ran():
    """Rows as a study's committed data holds them: G = rows sharing a run and a Ray task; a training's
    CPU (PPO + a* recording) over its update equivalents recovers the model that made them."""
    from aiea_service.study.estimate import cost_from_rows

    rows, eq = [], {"a": 539.0, "b": 539.0}
    for run, sizes in (("a", (10, 5, 2, 1)), ("b", (8, 3, 1))):
        for t, g in enumerate(sizes):
            per = 0.02 + 0.06 / g  # seconds per body per update
            rows += [{"kind": "real", "status": "ok", "run_id": run, "task_id": f"{run}{t}", "generation": t,
                      "ppo_cpu_s": 0.9 * per * 539, "record_cpu_s": 0.1 * per * 539} for _ in range(g)]
    rows.append({"kind": "real", "status": "failed", "run_id": "a", "task_id": "x", "ppo_cpu_s": 0.0})
    rows.append({"kind": "surrogate", "run_id": "a"})
    rows.append({"kind": "real", "status": "ok", "run_id": "not-a-member", "task_id": "y", "ppo_cpu_s": 99.0})
    cost, n = cost_from_rows(rows, eq)
    assert n == 30 and abs(cost.per_body_s - 0.02) < 1e-9 and abs(cost.per_group_s - 0.06) < 1e-9
    with pytest.raises(ValueError, match="no finished real training of the study's members"):
        cost_from_rows([{"kind": "surrogate"}], eq)


def test_cli_estimate_cost_from_committed_data(tmp_path, capsys):
    from aiea_service.cli import main

    assert main(["study", "estimate", "paper-walker16", "--cost-from", str(tmp_path)]) == 2
    assert "--cost-from: no Parquet files in" in capsys.readouterr().err
    data = Path(__file__).resolve().parents[2] / "docs" / "studies" / "paper-walker16" / "data"
    assert main(["study", "estimate", "paper-walker16", "--seeds", "9", "--cores", "2", "--slots", "2",
                 "--cost-from", str(data), "--json"]) == 0
    est = json.loads(capsys.readouterr().out)
    assert est["cost_source"].startswith("fitted to ") and est["update_cost"]["per_group_s"] > 0
