"""The ask/tell algorithms and the one run loop reproduce, bit for bit, what the code before them
proposed, scored, selected and trained (``trajectories.py``; fixture recorded on commit ddf95e2),
live and after a crash and resume."""

import json

import pytest

from aiea_service.evolution.memory_store import MemoryStore
from aiea_service.evolution.run import AUDIT_IDS, run_search

from . import trajectories as t

RECORDED = json.loads(t.FIXTURE.read_text())


def test_the_fixture_covers_every_algorithm_and_variant():
    from aiea_service.evolution.registry import ALGORITHMS

    covered = {(t.config_of(n)[0].algorithm, t.config_of(n)[0].variant) for n in t.RUNS}
    assert covered == {(a.name, v) for a in ALGORITHMS.values() for v in a.variants} - {("ga", "code"),
                                                                                      ("gac", "code"),
                                                                                      ("rfea", "code")}
    assert set(RECORDED) == set(t.RUNS)


@pytest.mark.parametrize("name", list(t.RUNS))
def test_same_candidates_selections_and_trainings_as_recorded(name):
    assert t.describe(t.run(name)) == RECORDED[name]


@pytest.mark.parametrize("name, crash_after", [("aiea", 6), ("aiea-code", 9), ("aieac", 5), ("ga-failed", 7),
                                               ("bo", 6), ("rfea", 8), ("aiea-audit", 12)])
def test_a_resumed_run_reproduces_the_recording(name, crash_after):
    config, fail = t.config_of(name)
    store = MemoryStore()
    with pytest.raises(KeyboardInterrupt):
        run_search(config, store, t.cheap_ppo(fail, crash_after=crash_after), "r")
    before = set(store.reals) | set(store.audits)
    again = t.cheap_ppo(fail)
    run_search(config, store, again, "r")
    assert not before & set(again.trained)  # nothing trained twice
    assert [i for i in again.trained if i < AUDIT_IDS] == sorted(set(range(config.max_evals)) - before)
    want = RECORDED[name]
    got = t.describe(store, costs=False)
    assert got == {**want, "generations": {g: {"candidates": v["candidates"]} for g, v in want["generations"].items()}}
