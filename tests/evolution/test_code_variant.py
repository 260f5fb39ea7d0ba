"""``--variant code`` has the authors' three selection rules (issue 11, item 5): a child must beat
its matched design, k = max(4, ceil(0.6 N (N_max - N_cur - 1) / (N_max - 1))), and P leaves out
the next local-search parent."""

import dataclasses

import numpy as np

from aiea_service.body import random_body
from aiea_service.evolution.aiea import Params, State, ask, beats_matched, code_k, n_selected
from aiea_service.evolution.state import RealDesign

from .helpers import FakeRollout

TASK = "Walker-v0"


def state_with(fitnesses, seed=0) -> State:
    rng, designs = np.random.default_rng(seed), []
    for i, f in enumerate(fitnesses):
        b = random_body(rng)
        designs.append(RealDesign(i, i, 0, b, "init", "ok", f, np.full((6, int((b >= 3).sum())), 1.0)))
    return State(designs=tuple(designs), next_candidate_id=len(fitnesses), generation=1)


def aiea_generation(st: State, generation: int, rng, *, pop_size, max_evals, fn, variant="paper"):
    """One AIEA ask in generation ``generation`` with a fake rollout ``fn``; its proposal."""
    params = Params(TASK, pop_size, max_evals, 0, FakeRollout(fn), variant)
    return ask(dataclasses.replace(st, generation=generation), params, rng)[0]


def mean_action(b, a):
    return float(np.mean(a))  # in [0.6, 1.6]: r-hat near 1.1 for filled columns, 1.0 for inherited ones


def test_code_k_floor_and_budget_cap():
    assert code_k(4, 90, 100) == 4 and n_selected(4, 90, 100) == 1  # the floor of 4 vs the paper's k
    assert code_k(20, 20, 100) == 10  # ceil(20 * 0.6 * 79 / 99) = 10
    assert code_k(4, 98, 100) == 2  # capped by the budget left


def test_selected_children_beat_their_matched_design():
    picked_failing_with_paper = 0
    for seed in range(8):
        fits = [1.5, 1.4, 0.7, 0.6, 0.65, 1.45]  # children of the strong designs rarely beat them
        for variant in ("code", "paper"):
            st = state_with(fits, seed)
            plan = aiea_generation(st, 1, np.random.default_rng(seed), pop_size=6, max_evals=40, fn=mean_action,
                                   variant=variant)
            sel = [c for c in plan.candidates if c.selected]
            passed = [c for c in plan.candidates if beats_matched(c.score)]
            if variant == "code":
                if len(passed) >= 4:
                    assert all(beats_matched(c.score) for c in sel)
                    assert len(sel) == min(len(passed), code_k(6, 6, 40))
                    top = sorted(passed, key=lambda c: -c.score.score)[:len(sel)]
                    assert {c.candidate_id for c in sel} == {c.candidate_id for c in top}
                else:
                    assert set(c.candidate_id for c in passed) <= set(c.candidate_id for c in sel)
            else:
                picked_failing_with_paper += sum(not beats_matched(c.score) for c in sel)
    assert picked_failing_with_paper > 0  # the test's setting does separate the two rules


def test_fewer_than_four_passing_are_topped_up_to_k():
    st = state_with([9.0] * 6)  # nothing beats a design of fitness 9 (r-hat <= 1.6, code e <= 0 here)
    plan = aiea_generation(st, 1, np.random.default_rng(0), pop_size=4, max_evals=100, fn=mean_action,
                           variant="code")
    assert sum(c.selected for c in plan.candidates) == code_k(4, 6, 100) == 4


def test_population_leaves_out_the_next_local_search_parent():
    fits = [3.0, 2.0, 1.0, 0.5, 0.4, 0.3]
    hits = {"code": 0, "paper": 0}
    for seed in range(12):
        for variant in hits:
            st = state_with(fits, seed)
            st = dataclasses.replace(st, local_search_used=frozenset({0}))  # generation 2: 0 was gen 1's O2 parent
            plan = aiea_generation(st, 2, np.random.default_rng(seed), pop_size=4, max_evals=100, fn=mean_action,
                                   variant=variant)
            ls_parent = plan.candidates[-1].parent_eval_id
            assert ls_parent == 1  # the best not yet used
            hits[variant] += sum(c.parent_eval_id == ls_parent for c in plan.candidates if c.origin == "mutation")
    assert hits["code"] == 0 and hits["paper"] > 0
    st = state_with(fits)  # generation 1: P is the whole initial population, p_best included
    plan = aiea_generation(st, 1, np.random.default_rng(0), pop_size=6, max_evals=100, fn=mean_action,
                           variant="code")
    assert plan.candidates[-1].parent_eval_id == 0
