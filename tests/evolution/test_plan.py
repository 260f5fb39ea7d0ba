"""Each registry entry's ``plan`` is what its ``ask`` does: the cost estimate's groups of one run are
the evaluate calls a real run of it makes (PPO replaced by ``tests.fakes.fake_training``, the
simulator by a numpy rollout: the sizes depend on neither)."""

import numpy as np
import pytest

from aiea_service.config import RunConfig
from aiea_service.evolution.memory_store import MemoryStore
from aiea_service.evolution.registry import ALGORITHMS
from aiea_service.evolution.run import run_search
from aiea_service.study.estimate import generation_groups
from tests.evolution.helpers import FakeRollout
from tests.fakes import fake_training


class SizeRecorder:
    """An evaluator that trains with ``fake_training`` and records the size of every evaluate call."""

    def __init__(self):
        self.calls: list[int] = []
        self.rollout = FakeRollout(lambda body, actions: float(np.mean(actions)) + 0.01 * float(body.sum()))

    def evaluate(self, requests, progress=None):
        self.calls.append(len(requests))
        out = [fake_training(r) for r in requests]
        for r in out:
            if progress:
                progress(r)
        return out


# BO's Gaussian process over a pool of 1,000, refitted each generation: ~15 CPU s a run, so the slow tier
@pytest.mark.parametrize("algorithm, variant", [
    pytest.param(a.name, v, marks=[pytest.mark.slow] if a.name == "bo" else [])
    for a in ALGORITHMS.values() for v in a.variants])
def test_plan_is_what_a_run_proposes_and_trains(algorithm, variant):
    entry = ALGORITHMS[algorithm]
    pop, budget = 4, 15
    audit = (1, 3) if entry.uses_surrogate else ()  # as a study audits (StudySpec.audited): a model to measure
    config = RunConfig(task="Walker-v0", algorithm=algorithm, variant=variant, seed=1, pop_size=pop,
                       max_evals=budget, ppo_updates=1, ppo_steps=16, eval_every=1, audit=audit)
    store, evaluator = MemoryStore(), SizeRecorder()
    run_search(config, store, evaluator, "r")
    used = 0
    for g in sorted(store.candidates):
        cands = store.candidates[g]
        trained = sum(c.selected for c in cands)
        if g > 0:
            assert entry.plan(pop, used, budget, variant) == (trained, len(cands)), (g, used)
        used += trained
    assert used == budget and len(store.candidates) > 3
    # the estimate's groups: generation 0, then each generation's trainings and, audited, its candidates
    assert [n for n, _ in generation_groups(algorithm, pop, budget, audit, variant)] == evaluator.calls
