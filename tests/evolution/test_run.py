"""The run loop: budget, selection size, failed trainings, resume equality (with a fake PPO)."""

import numpy as np
import pytest

from aiea_service.config import RunConfig
from aiea_service.evolution.aiea import n_selected, survival_rate
from aiea_service.evolution.evaluator import LocalEvaluator
from aiea_service.evolution.memory_store import MemoryStore
from aiea_service.evolution.registry import names
from aiea_service.evolution.run import run_search
from tests.fakes import Crash, FakeEvaluator


def config(**kw):
    base = dict(task="Walker-v0", algorithm="aiea", seed=3, pop_size=4, max_evals=11, ppo_updates=1, ppo_steps=16,
                eval_every=1)
    return RunConfig(**{**base, **kw})


def test_lambda_schedule_and_k():
    assert survival_rate(20, 100) == pytest.approx(0.48)
    assert n_selected(20, 20, 100) == 10  # ceil(0.48 * 20)
    assert n_selected(20, 95, 100) == 1  # max(1, ceil(0.6*0.05*20)) = 1
    assert n_selected(20, 99, 100) == 1 and n_selected(20, 100, 100) == 0
    assert n_selected(20, 90, 100) == 2


@pytest.mark.parametrize("algorithm", names())
def test_budget_is_used_exactly(algorithm):
    store = MemoryStore()
    s = run_search(config(algorithm=algorithm), store, FakeEvaluator(), "r")
    assert s.status == "completed" and s.evals_used == 11 == len(store.reals)
    bodies = [c.body.tobytes() for c, _ in store.reals.values()]
    assert len(set(bodies)) == len(bodies)  # never the same body trained twice
    assert sorted(store.reals) == list(range(11))


def test_aiea_generation_shape():
    store = MemoryStore()
    run_search(config(), store, FakeEvaluator(), "r")
    g1 = store.candidates[1]
    assert [c.origin for c in g1] == ["mutation"] * 4 + ["local_search"] * 4
    assert sum(c.selected for c in g1) == n_selected(4, 4, 11)
    scores = [c.score.score for c in g1]
    chosen = {c.candidate_id for c in g1 if c.selected}
    top = sorted(range(8), key=lambda i: (-scores[i], i))[: len(chosen)]
    assert chosen == {g1[i].candidate_id for i in top}  # the top k by r_hat + e
    ls_parents = [store.candidates[g][-1].parent_eval_id for g in sorted(store.candidates) if g > 0]
    assert len(set(ls_parents)) == len(ls_parents)  # a different local-search parent every generation


def test_failed_training_uses_budget_and_is_never_a_parent():
    store = MemoryStore()
    s = run_search(config(), store, FakeEvaluator(fail={1}), "r")
    assert s.evals_used == 11 and store.reals[1][1].status == "failed"
    parents = {c.parent_eval_id for g, cs in store.candidates.items() if g > 0 for c in cs}
    assert 1 not in parents and s.best_eval_id != 1


@pytest.mark.parametrize("algorithm, crash_after", [("aiea", 2), ("aiea", 6), ("aiea", 9), ("ga", 2), ("ga", 9),
                                                    # BO's Gaussian process, refitted every step, three runs:
                                                    # ~9 CPU s (BO's rules stay fast in test_budget_is_used_exactly)
                                                    pytest.param("bo", 6, marks=pytest.mark.slow), ("rfea", 6)])
def test_resume_after_a_crash_equals_an_uninterrupted_run(algorithm, crash_after):
    ref = MemoryStore()
    run_search(config(algorithm=algorithm), ref, FakeEvaluator(), "r")
    store = MemoryStore()
    with pytest.raises(Crash):
        run_search(config(algorithm=algorithm), store, FakeEvaluator(crash_after=crash_after), "r")
    assert len(store.reals) == crash_after
    again = FakeEvaluator()
    s = run_search(config(algorithm=algorithm), store, again, "r")
    assert s.evals_used == 11
    assert again.trained == list(range(crash_after, 11))  # nothing trained twice, nothing lost
    assert sorted(store.reals) == sorted(ref.reals)
    for k in ref.reals:
        assert np.array_equal(store.reals[k][0].body, ref.reals[k][0].body)
        assert store.reals[k][1].fitness == ref.reals[k][1].fitness
    for g in ref.candidates:
        a, b = ref.candidates[g], store.candidates[g]
        assert [c.body.tobytes() for c in a] == [c.body.tobytes() for c in b]
        if a[0].score is not None:
            assert [c.score.score for c in a] == [c.score.score for c in b]


@pytest.mark.slow  # real PPO
def test_tiny_real_run():
    store = MemoryStore()
    s = run_search(config(pop_size=2, max_evals=3, ppo_steps=16), store, LocalEvaluator(), "r")
    assert s.status == "completed" and s.evals_used == 3
    assert all(r.status == "ok" and r.actions.shape[0] == 500 for _, r in store.reals.values())


def test_rfea_trains_the_forests_picks_of_twice_the_offspring():
    store = MemoryStore()
    run_search(config(algorithm="rfea"), store, FakeEvaluator(), "r")
    g1 = store.candidates[1]
    chosen = [c for c in g1 if c.selected]
    assert len(g1) == 2 * len(chosen)
    assert min(c.predicted for c in chosen) >= max(c.predicted for c in g1 if not c.selected)


def test_bo_proposes_distinct_new_valid_bodies():
    from aiea_service.body import is_valid

    store = MemoryStore()
    run_search(config(algorithm="bo"), store, FakeEvaluator(), "r")
    g1 = store.candidates[1]
    assert len(g1) == 4 and all(c.selected and is_valid(c.body) for c in g1)
    assert len({c.body.tobytes() for c in g1}) == 4


def test_audit_trains_every_candidate_off_budget_and_never_as_parent():
    from aiea_service.evolution.accuracy import kendall_tau
    from aiea_service.evolution.run import AUDIT_IDS

    store = MemoryStore()
    s = run_search(config(audit=(1,)), store, FakeEvaluator(), "r")
    assert s.evals_used == 11 and len(store.reals) == 11  # the budget is untouched
    assert sorted(store.audits) == sorted(AUDIT_IDS + c.candidate_id for c in store.candidates[1])
    parents = {c.parent_eval_id for g, cs in store.candidates.items() if g > 1 for c in cs}
    assert not parents & set(store.audits)
    assert kendall_tau([1, 2, 3], [10, 20, 30]) == 1.0 and kendall_tau([1, 2, 3], [3, 2, 1]) == -1.0
