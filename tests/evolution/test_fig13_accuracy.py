"""Fig. 13's comparison on the same candidates (issue 11, item 6): an audited AIEA generation also
stores the RFEA forest's score of every candidate, and ``aiea accuracy --json`` reports both taus."""

import json

import numpy as np

from aiea_service.cli import main
from aiea_service.evolution.accuracy import accuracy_from_rows, kendall_tau
from aiea_service.evolution.memory_store import MemoryStore
from aiea_service.evolution.rfea import forest_predictions
from aiea_service.evolution.run import run_search
from aiea_service.evolution.state import History
from aiea_service.runs import start_run
from tests.fakes import FakeEvaluator

from .helpers import FakeRollout
from .test_run import config


def numpy_fake_ppo() -> FakeEvaluator:
    """The fake PPO with a numpy stand-in for the rollouts too: these tests are about bookkeeping."""
    return FakeEvaluator(rollouts=FakeRollout(lambda b, a: float(a.sum() + b.sum())))


def test_audited_aiea_generation_stores_the_forests_score_of_the_same_candidates():
    audited, plain = MemoryStore(), MemoryStore()
    run_search(config(audit=(1,)), audited, numpy_fake_ppo(), "r")
    run_search(config(), plain, numpy_fake_ppo(), "r")
    g1 = audited.candidates[1]
    assert all(c.rf_score is not None for c in g1)
    assert all(c.rf_score is None for g in audited.candidates if g != 1 for c in audited.candidates[g])
    # the forest is RFEA's, fitted on the real evaluations before generation 1 (the initial population)
    st = History(designs=tuple(r for r in audited.load()[1] if r.generation == 0))
    rs = int(np.random.default_rng([3, 1, 0xF0857]).integers(2**31 - 1))
    assert np.allclose([c.rf_score for c in g1], forest_predictions(st.ok(), [c.body for c in g1], rs))
    # auditing does not change what the run draws or trains
    assert [c.body.tobytes() for c in g1] == [c.body.tobytes() for c in plain.candidates[1]]
    assert sorted(audited.reals) == sorted(plain.reals)


def rows_of(scores, rf, truth, selected):
    out = []
    for cid, (s, f, t, sel) in enumerate(zip(scores, rf, truth, selected)):
        out.append({"kind": "surrogate", "candidate_id": cid, "generation": 1, "score": s, "rf_score": f,
                    "selected": sel, "matched_eval_id": 0, "status": "ok", "real_reward": None})
        out.append({"kind": "audit", "candidate_id": cid, "generation": 1, "score": None, "status": "ok",
                    "real_reward": t, "selected": sel})
    return out


def test_accuracy_has_both_taus_and_both_survivor_ranks():
    truth = [5.0, 4.0, 3.0, 2.0, 1.0]
    acc = accuracy_from_rows(rows_of([1, 2, 3, 4, 5], [5, 4, 3, 1, 2], truth, [False, False, False, True, True]),
                             "aiea")
    (g,) = acc
    assert g.tau_inheritance == -1.0 and g.tau_rf == kendall_tau([5, 4, 3, 1, 2], truth)
    assert g.survivor_rank_inheritance == [4, 5]  # AIEA chose the two truly worst
    assert g.survivor_rank_rf == [1, 2]  # the forest's top 2 (as many as were selected)
    assert set(g.as_json()) == {"generation", "candidates", "tau_inheritance", "tau_rf",
                                "survivor_rank_inheritance", "survivor_rank_rf",
                                "tau_r_hat", "tau_error_column", "tau_error_additive"}
    old = accuracy_from_rows(rows_of([1, 2, 3, 4, 5], [None] * 5, truth, [False] * 3 + [True] * 2), "aiea")
    assert old[0].tau_rf is None and old[0].tau_inheritance == -1.0  # archives without rf_score
    rfea = accuracy_from_rows([{**r, "matched_eval_id": None} for r in rows_of([5, 4, 3, 2, 1], [None] * 5, truth,
                                                                                 [True] * 2 + [False] * 3)], "rfea")
    assert rfea[0].tau_rf == 1.0 and rfea[0].tau_inheritance is None and rfea[0].survivor_rank_rf == [1, 2]


def test_cli_accuracy_json_prints_both(tmp_path, capsys):
    start_run(config(audit=(1,), run_id="a"), tmp_path, evaluator=numpy_fake_ppo())
    assert main(["accuracy", "a", "--archive", str(tmp_path), "--json"]) == 0
    (g,) = json.loads(capsys.readouterr().out)
    assert g["generation"] == 1 and g["candidates"] == 8
    assert isinstance(g["tau_inheritance"], float) and isinstance(g["tau_rf"], float)
    assert len(g["survivor_rank_inheritance"]) == len(g["survivor_rank_rf"]) >= 1
