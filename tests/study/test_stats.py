"""Study statistics against known answers: hand-made arrays and tiny hand-made archives (no PPO, no Ray)."""

from __future__ import annotations

import json
from datetime import UTC, datetime, timedelta

import numpy as np
import pytest
from scipy.stats import wilcoxon

from aiea_service.archive import RunWriter
from aiea_service.evolution.run import AUDIT_IDS
from aiea_service.study.members import read_study, run_wall_seconds, study_curves
from aiea_service.study.spec import StudySpec
from aiea_service.study.stats import (
    average_ranks,
    best_so_far,
    confidence_band,
    evaluations_to_reach,
    mean_curve,
    min_attainable_p,
    min_max_normalise,
    signed_rank_test,
    task_ranks,
)
from aiea_service.study.tables import (
    cost_table,
    evaluations_to_target,
    final_table,
    study_stats,
    surrogate_accuracy,
    wilcoxon_table,
)

# --------------------------------------------------------------------------- archive builders (shared with test_report)

BODY = np.array([[3, 3, 3, 3, 3], [1, 1, 1, 1, 1], [1, 1, 1, 1, 1], [1, 0, 0, 0, 1], [4, 0, 0, 0, 4]], np.int8)
ACTIONS = np.full((3, 7), 1.0, np.float32)
T0 = datetime(2024, 1, 1, tzinfo=UTC)


def small_spec(**over) -> StudySpec:
    base = dict(name="t", tasks=("Walker-v0", "Carrier-v0"), algorithms=("aiea", "ga"), seeds=(0, 1, 2),
                pop_size=2, max_evals=6, ppo_updates=2, eval_every=2, notes="tiny test study")
    return StudySpec(**(base | over))


def real_rows(rewards: list[float | None], cpu: float = 1.0) -> list[dict]:
    """One real row per reward (None = a failed training), eval ids 0.., two per generation."""
    rows = []
    for i, r in enumerate(rewards):
        ok = r is not None
        rows.append(dict(eval_id=i, candidate_id=i, generation=i // 2, kind="real", origin="init", body=BODY,
                         body_hash="h", status="ok" if ok else "failed", real_reward=r,
                         actions=ACTIONS if ok else None, error=None if ok else "boom", selected=True,
                         ppo_cpu_s=cpu, record_cpu_s=cpu / 10, wall_s=2 * cpu,
                         created_at=T0 + timedelta(seconds=10 * (i + 1))))
    return rows


def audit_rows(scores: list[float], truth: list[float], selected: list[bool], generation: int = 1,
               cid0: int = 500, rf: list[float] | None = None) -> list[dict]:
    """A surrogate-scored, fully audited generation: candidate k has score[k] and audited reward truth[k]
    (and, given ``rf``, the RFEA forest's score rf[k] of the same candidate)."""
    rows = []
    for k, (s, t, sel) in enumerate(zip(scores, truth, selected)):
        cid = cid0 + k
        common = dict(candidate_id=cid, generation=generation, origin="mutation", parent_eval_id=0, body=BODY,
                      body_hash="h", selected=sel)
        rows.append(common | dict(kind="surrogate", status="ok", surrogate_reward=s, score=s, surrogate_cpu_s=0.5,
                                  error_cpu_s=0.25, rf_score=None if rf is None else rf[k]))
        rows.append(common | dict(kind="audit", eval_id=AUDIT_IDS + cid, status="ok", real_reward=t,
                                  actions=ACTIONS, ppo_cpu_s=3.0, record_cpu_s=0.5))
    return rows


def make_member(root, spec: StudySpec, task: str, alg: str, seed: int, rewards: list[float | None],
                status: str = "completed", extra: list[dict] | None = None, cpu: float = 1.0) -> str:
    cfg = spec.config(task, alg, seed)
    w = RunWriter.create(cfg.run_id, cfg.model_dump(), root=root, seeds={"run": seed}, version="test 1.0",
                         heartbeat_thread=False)
    try:
        if status != "pending":
            w.set_status("running")
        rows = real_rows(rewards, cpu) + (extra or [])
        if rows:
            w.write_evaluations(rows)
        if status in ("completed", "failed", "cancelled"):
            w.set_status(status, error="x" if status == "failed" else None)
    finally:
        w.close()
    return cfg.run_id


def make_study(root, spec: StudySpec, rewards, skip=(), running=(), extra=None) -> None:
    """``rewards[(task, alg, seed)]`` -> list; members in ``skip`` are not created, in ``running`` left running."""
    for cfg in spec.members():
        key = (cfg.task, cfg.algorithm, cfg.seed)
        if key in skip:
            continue
        make_member(root, spec, *key, rewards[key], status="running" if key in running else "completed",
                    extra=(extra or {}).get(key))


def grid_rewards(spec: StudySpec, per_alg: dict[str, float]) -> dict:
    """Six rewards per member rising to per_alg[alg] + seed/10 + task offset (distinct, known finals)."""
    out = {}
    for ti, t in enumerate(spec.tasks):
        for a in spec.algorithms:
            for s in spec.seeds:
                top = per_alg[a] + s / 10 + 10 * ti
                out[(t, a, s)] = [top - 5, None, top - 3, top - 4, top, top - 1]
    return out


# --------------------------------------------------------------------------- curves


def test_best_so_far_failures_spend_budget_but_never_improve():
    c = best_so_far([None, 1.0, None, 0.5, 3.0], 7)
    np.testing.assert_array_equal(c, [np.nan, 1, 1, 1, 3, np.nan, np.nan])
    np.testing.assert_array_equal(best_so_far([1, 5, 9], 2), [1, 5])  # past the budget: ignored
    np.testing.assert_array_equal(best_so_far([float("nan"), 2.0], 2), [np.nan, 2])
    assert np.isnan(best_so_far([], 3)).all()


def test_mean_curve_and_band():
    curves = np.array([[np.nan, 1.0, 3.0], [2.0, 2.0, 5.0]])
    np.testing.assert_array_equal(mean_curve(curves), [np.nan, 1.5, 4.0])
    m, lo, hi = confidence_band(curves)
    # t(0.975, 1) = 12.7062, std of (3, 5) = sqrt(2), n = 2 -> half-width 12.7062
    assert hi[2] - m[2] == pytest.approx(12.7062, abs=1e-3) and m[2] - lo[2] == pytest.approx(12.7062, abs=1e-3)
    m1, lo1, hi1 = confidence_band(curves[1:])
    np.testing.assert_array_equal(lo1, m1)
    np.testing.assert_array_equal(hi1, m1)


def test_study_curves_and_missing_members(tmp_path):
    spec = small_spec()
    r = grid_rewards(spec, {"aiea": 10, "ga": 5})
    r[("Walker-v0", "ga", 1)] = [1.0, 2.0]  # still running after 2 of 6
    make_study(tmp_path, spec, r, skip={("Carrier-v0", "aiea", 2)}, running={("Walker-v0", "ga", 1)})
    curves = study_curves(spec, tmp_path)
    assert curves[("Walker-v0", "aiea")].shape == (3, 6)
    assert curves[("Carrier-v0", "aiea")].shape == (2, 6)
    assert curves.seeds[("Carrier-v0", "aiea")] == [0, 1]
    assert curves.missing == ["t--carrier-v0--aiea--s2"]
    assert curves.incomplete[("Walker-v0", "ga")] == [1]
    np.testing.assert_array_equal(curves[("Walker-v0", "ga")][1], [1, 2, np.nan, np.nan, np.nan, np.nan])
    np.testing.assert_array_equal(curves[("Walker-v0", "aiea")][0], [5, 5, 7, 7, 10, 10])


def test_audit_rows_never_enter_curves(tmp_path):
    spec = small_spec(algorithms=("aiea",), seeds=(0,), tasks=("Walker-v0",))
    extra = audit_rows([1, 2], [100.0, 200.0], [True, False])
    make_member(tmp_path, spec, "Walker-v0", "aiea", 0, [1.0, 2.0, 3.0, None, None, None], extra=extra)
    c = study_curves(spec, tmp_path)[("Walker-v0", "aiea")][0]
    np.testing.assert_array_equal(c, [1, 2, 3, 3, 3, 3])


# --------------------------------------------------------------------------- ranks and finals


def test_ranks_with_ties():
    assert task_ranks({"a": 2.0, "b": 2.0, "c": 1.0, "d": None}) == {"a": 1.5, "b": 1.5, "c": 3.0}
    ranks = average_ranks({"t1": {"a": 2.0, "b": 2.0, "c": 1.0}, "t2": {"a": 0.0, "b": 1.0, "c": 3.0}})
    assert ranks == {"a": 2.25, "b": 1.75, "c": 2.0}


def test_final_table_marks_incomplete_and_ranks(tmp_path):
    spec = small_spec(algorithms=("aiea", "ga", "rfea"))
    r = grid_rewards(spec, {"aiea": 10, "ga": 5, "rfea": 5})
    r[("Walker-v0", "ga", 0)] = [7.0, None, 9.0]
    make_study(tmp_path, spec, r, running={("Walker-v0", "ga", 0)})
    ft = final_table(spec, study_curves(spec, tmp_path))
    cell = ft["cells"][("Walker-v0", "ga")]
    assert cell.finals == [9.0, 5.1, 5.2] and cell.incomplete_seeds == [0] and cell.incomplete
    assert cell.mean == pytest.approx(np.mean([9.0, 5.1, 5.2]))
    assert cell.std == pytest.approx(np.std([9.0, 5.1, 5.2], ddof=1))
    assert not ft["cells"][("Walker-v0", "aiea")].incomplete
    assert ft["ranks"]["Carrier-v0"] == {"aiea": 1.0, "ga": 2.5, "rfea": 2.5}  # ga and rfea tie on Carrier-v0
    assert ft["ranks"]["Walker-v0"] == {"aiea": 1.0, "ga": 2.0, "rfea": 3.0}
    assert ft["average_rank"] == {"aiea": 1.0, "ga": 2.25, "rfea": 2.75}
    assert ft["best"] == {"Walker-v0": ["aiea"], "Carrier-v0": ["aiea"]}


# --------------------------------------------------------------------------- Wilcoxon


def test_min_attainable_p():
    assert min_attainable_p(3) == 0.25 and min_attainable_p(5) == 0.0625 and min_attainable_p(6) == 0.03125
    assert min_attainable_p(0) == 1.0 and min_attainable_p(1) == 1.0


def test_signed_rank_known_answers():
    up = signed_rank_test([2, 3, 4, 5, 6, 7], [1, 1, 1, 1, 1, 1])  # d = 1..6, all positive
    assert up.p == pytest.approx(0.03125) and up.p == pytest.approx(wilcoxon([1, 2, 3, 4, 5, 6]).pvalue)
    assert up.sign == "+" and up.method == "exact" and up.n == 6 and up.statistic == 0.0
    down = signed_rank_test([1] * 6, [2, 3, 4, 5, 6, 7])
    assert down.sign == "−" and down.p == pytest.approx(0.03125)
    # d = 1, 2, 3, 4, 5, -6: W- = 6; subsets of {1..6} with rank sum <= 6: 14 of 64 -> two-sided 28/64
    mixed = signed_rank_test([1, 2, 3, 4, 5, 0], [0, 0, 0, 0, 0, 6])
    assert mixed.p == pytest.approx(28 / 64) and mixed.p == pytest.approx(wilcoxon([1, 2, 3, 4, 5, -6]).pvalue)
    assert mixed.sign == "≈"


def test_signed_rank_small_and_degenerate():
    three = signed_rank_test([5, 6, 7], [1, 2, 3])
    assert three.p == pytest.approx(0.25) and three.min_p == 0.25 and three.sign == "≈"
    zero = signed_rank_test([1.0, 2.0, 3.0], [1.0, 2.0, 3.0])
    assert zero.p == 1.0 and zero.sign == "≈" and zero.n_nonzero == 0 and zero.method == "none"
    # zero differences are dropped: 6 pairs, 5 non-zero -> the same p as those 5
    some = signed_rank_test([1, 2, 3, 4, 5, 6], [0, 0, 0, 0, 0, 6])
    assert some.n == 6 and some.n_nonzero == 5 and some.p == pytest.approx(0.0625)
    nan = signed_rank_test([1, np.nan, 3], [0, 0, 0])
    assert nan.n == 2


def test_wilcoxon_table_and_pooled(tmp_path):
    spec = small_spec(algorithms=("aiea", "ga", "rfea"))
    r = grid_rewards(spec, {"aiea": 10, "ga": 5, "rfea": 10})
    for s in spec.seeds:  # rfea: identical to aiea on Walker-v0 (all-zero differences)
        r[("Walker-v0", "rfea", s)] = list(r[("Walker-v0", "aiea", s)])
    make_study(tmp_path, spec, r)
    w = wilcoxon_table(spec, study_curves(spec, tmp_path))
    ga = w["per_task"][("Walker-v0", "ga")]
    assert ga.p == pytest.approx(0.25) and ga.sign == "≈" and ga.min_p == 0.25
    assert w["per_task"][("Walker-v0", "rfea")].p == 1.0
    assert w["counts"]["ga"] == {"+": 0, "≈": 2, "−": 0}
    pooled = w["pooled"]["ga"]  # 2 tasks x 3 seeds, aiea always higher after normalising
    assert pooled.n == 6 and pooled.p == pytest.approx(0.03125) and pooled.sign == "+"


def test_min_max_normalise():
    np.testing.assert_allclose(min_max_normalise(np.array([1.0, 3.0, np.nan, 2.0])), [0, 1, np.nan, 0.5])
    np.testing.assert_array_equal(min_max_normalise(np.array([4.0, 4.0])), [0, 0])


# --------------------------------------------------------------------------- evaluations to target


def test_evaluations_to_reach():
    assert evaluations_to_reach([np.nan, 1.0, 2.0, 3.0], 2.0) == 3
    assert evaluations_to_reach([1.0, 2.0], 5.0) is None
    assert evaluations_to_reach([1.0, 2.0], None) is None
    assert evaluations_to_reach([0.1 + 0.2], 0.3) == 1  # rounding does not hide the target's own final


def test_evaluations_to_target_study(tmp_path):
    spec = small_spec(algorithms=("aiea", "ga", "rfea"), tasks=("Walker-v0",), seeds=(0, 1))
    r = {("Walker-v0", "ga", 0): [1, 2, 3, 4, 5, 6], ("Walker-v0", "ga", 1): [1, 2, 3, 4, 5, 8],  # final mean 7
         ("Walker-v0", "aiea", 0): [1, 7, 9, 9, 9, 9], ("Walker-v0", "aiea", 1): [1, 8, 8, 8, 8, 8],  # 7.5 at 2
         ("Walker-v0", "rfea", 0): [1, 1, 1, 1, 1, 1], ("Walker-v0", "rfea", 1): [2, 2, 2, 2, 2, 2]}  # never
    make_study(tmp_path, spec, r)
    e = evaluations_to_target(spec, study_curves(spec, tmp_path))["Walker-v0"]
    assert e["target"] == pytest.approx(7.0) and e["budget"] == 6
    assert e["evaluations"] == {"aiea": 2, "ga": 6, "rfea": None}
    assert e["ratio"]["aiea"] == pytest.approx(2 / 6) and e["ratio"]["ga"] == 1.0 and e["ratio"]["rfea"] is None


# --------------------------------------------------------------------------- cost and wall-clock


def _iso(s: float) -> str:
    return (T0 + timedelta(seconds=s)).isoformat()


def test_run_wall_seconds_sums_attempts_and_skips_crash_downtime():
    history = [{"status": "pending", "at": _iso(0)}, {"status": "running", "at": _iso(1)},
               {"status": "running", "at": _iso(100)}, {"status": "completed", "at": _iso(150)}]
    activity = [T0 + timedelta(seconds=s) for s in (5, 31, 120)]  # the first attempt's last row at 31 s
    assert run_wall_seconds(history, activity) == pytest.approx(30 + 50)
    assert run_wall_seconds(history[:2], activity[:2]) == pytest.approx(30)  # still running / crashed
    assert run_wall_seconds(history[:1]) == 0.0


def test_cost_table(tmp_path):
    spec = small_spec(algorithms=("aiea", "ga"), tasks=("Walker-v0",), seeds=(0,))
    extra = audit_rows([1, 2], [1.0, 2.0], [True, False])
    make_member(tmp_path, spec, "Walker-v0", "aiea", 0, [1, 2, 3, 4, 5, 6], extra=extra, cpu=2.0)
    rid = make_member(tmp_path, spec, "Walker-v0", "ga", 0, [1, None, 3], status="running", cpu=1.0)
    cost = cost_table(read_study(spec, tmp_path))
    aiea = cost["per_algorithm"]["aiea"]["mean_per_run"]
    assert aiea["ppo_cpu_s"] == pytest.approx(12.0) and aiea["record_cpu_s"] == pytest.approx(1.2)
    assert aiea["surrogate_cpu_s"] == pytest.approx(1.0) and aiea["error_cpu_s"] == pytest.approx(0.5)
    assert aiea["cpu_s"] == pytest.approx(14.7) and aiea["audit_cpu_s"] == pytest.approx(7.0)
    assert aiea["eval_wall_s"] == pytest.approx(24.0) and aiea["wall_s"] > 0
    ga = cost["per_algorithm"]["ga"]
    assert ga["mean_per_run"] is None and ga["incomplete_runs"] == 1  # unfinished: no per-run mean
    assert ga["cpu_s_per_evaluation"] == pytest.approx(1.1)
    assert cost["members"][rid]["ppo_cpu_s"] == pytest.approx(3.0)


# --------------------------------------------------------------------------- surrogate accuracy


def test_surrogate_accuracy_perfect_and_reversed(tmp_path):
    spec = small_spec(algorithms=("aiea", "rfea", "ga"), tasks=("Walker-v0",), seeds=(0, 1), audit=(1,))
    perfect = audit_rows([4, 3, 2, 1], [40, 30, 20, 10], [True, True, False, False])
    reverse = audit_rows([4, 3, 2, 1], [10, 20, 30, 40], [True, True, False, False])
    six = [1, 2, 3, 4, 5, 6]
    for s in spec.seeds:
        make_member(tmp_path, spec, "Walker-v0", "aiea", s, six, extra=perfect)
        make_member(tmp_path, spec, "Walker-v0", "rfea", s, six, extra=reverse)
        make_member(tmp_path, spec, "Walker-v0", "ga", s, six)
    acc = surrogate_accuracy(read_study(spec, tmp_path))
    assert acc["audited_members"] == 4 and set(acc["per_task"]["Walker-v0"]) == {"aiea", "rfea"}
    (a,) = acc["per_task"]["Walker-v0"]["aiea"]
    assert a["generation"] == 1 and a["tau"] == [1.0, 1.0] and a["tau_mean"] == 1.0
    assert a["survivor_rank_mean"] == 1.5 and a["candidates"] == [4, 4] and a["seeds"] == [0, 1]
    (r,) = acc["per_task"]["Walker-v0"]["rfea"]
    assert r["tau_mean"] == -1.0 and r["survivor_rank_mean"] == 3.5


# --------------------------------------------------------------------------- whole study


def test_changed_config_member_is_skipped(tmp_path):
    spec = small_spec(tasks=("Walker-v0",), seeds=(0,))
    make_member(tmp_path, spec, "Walker-v0", "ga", 0, [1, 2, 3, 4, 5, 6])
    changed = small_spec(tasks=("Walker-v0",), seeds=(0,), ppo_updates=3)
    data = read_study(changed, tmp_path)
    assert data.members == [] and "ppo_updates" in data.skipped["t--walker-v0--ga--s0"]
    assert data.missing == ["t--walker-v0--aiea--s0"]


def test_study_stats_is_json(tmp_path):
    spec = small_spec()
    make_study(tmp_path, spec, grid_rewards(spec, {"aiea": 10, "ga": 5}), skip={("Walker-v0", "ga", 2)})
    st = study_stats(spec, tmp_path)
    json.dumps(st, allow_nan=False)
    assert st["finals"]["cells"]["Walker-v0|ga"]["n"] == 2
    assert st["members"]["missing"] == ["t--walker-v0--ga--s2"] and len(st["members"]["completed"]) == 11
    assert st["curves"]["Walker-v0"]["aiea"]["mean"][4] == pytest.approx(10.1)
