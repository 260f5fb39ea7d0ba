"""Eq. 7's two readings (issue 28, item 3): ``error_reading: column|additive`` is a stored run
setting, and every audited generation carries both readings' e on the same candidates, so
``aiea accuracy`` ranks r-hat, r-hat + e (column) and r-hat + e (additive) side by side."""

import json

import numpy as np
import pytest

from aiea_service.cli import main
from aiea_service.config import stored_config
from aiea_service.evolution.accuracy import accuracy_from_rows, kendall_tau
from aiea_service.evolution.error_estimation import perturbed_actions
from aiea_service.evolution.memory_store import MemoryStore
from aiea_service.evolution.run import run_search
from aiea_service.runs import start_run

from .test_fig13_accuracy import numpy_fake_ppo
from .test_run import config


@pytest.mark.parametrize("variant,mid,low", [("paper", 1.1, 0.6), ("code", 0.0, -1.6)])
def test_additive_reading_adds_the_same_draws_centred_that_column_reading_puts_in(variant, mid, low):
    a = np.random.default_rng(0).uniform(0.6, 1.6, size=(50, 3))
    col = perturbed_actions(a, np.random.default_rng(9), variant, "column")
    add = perturbed_actions(a, np.random.default_rng(9), variant, "additive")
    raw = np.random.default_rng(9).uniform(low, 1.6, size=(3, 50))  # one (T,) draw per column, in order
    for j in range(3):
        others = [k for k in range(3) if k != j]
        assert np.array_equal(col[j][:, others], a[:, others]) and np.array_equal(add[j][:, others], a[:, others])
        assert np.allclose(col[j][:, j], np.clip(raw[j], 0.6, 1.6))
        assert np.allclose(add[j][:, j], np.clip(a[:, j] + raw[j] - mid, 0.6, 1.6))
    assert not np.allclose(col[0], add[0])


def test_bad_reading_is_refused():
    with pytest.raises(ValueError, match="error reading"):
        perturbed_actions(np.ones((4, 2)), np.random.default_rng(0), "paper", "multiplicative")
    with pytest.raises(ValueError):
        config(error_reading="multiplicative")


def _gen1(store):
    return store.candidates[1]


def test_audited_generation_stores_both_readings_and_the_run_selects_with_its_own():
    col, add, plain = MemoryStore(), MemoryStore(), MemoryStore()
    run_search(config(audit=(1,)), col, numpy_fake_ppo(), "c")
    run_search(config(audit=(1,), error_reading="additive"), add, numpy_fake_ppo(), "a")
    run_search(config(error_reading="additive"), plain, numpy_fake_ppo(), "p")
    c1, a1 = _gen1(col), _gen1(add)
    # generation 1's candidates and r-hat do not depend on the reading; both readings are stored on both runs
    assert [c.body.tobytes() for c in c1] == [c.body.tobytes() for c in a1]
    assert [c.score.r_hat for c in c1] == [c.score.r_hat for c in a1]
    assert [c.error_column for c in c1] == [c.error_column for c in a1]
    assert [c.error_additive for c in c1] == [c.error_additive for c in a1]
    # each run's own e (what it selected with) is its reading's, from the same stream
    assert [c.score.error for c in c1] == [c.error_column for c in c1]
    assert [c.score.error for c in a1] == [c.error_additive for c in a1]
    assert any(c.error_column != c.error_additive for c in c1)
    # only audited generations carry them; auditing changes nothing the run draws or trains
    assert all(c.error_column is None for g, cs in add.candidates.items() if g != 1 for c in cs)
    assert [c.body.tobytes() for c in a1] == [c.body.tobytes() for c in _gen1(plain)]
    assert sorted(add.reals) == sorted(plain.reals)


def test_accuracy_ranks_r_hat_and_both_readings_on_the_same_candidates():
    truth = [5.0, 4.0, 3.0, 2.0, 1.0]
    r_hat, e_col, e_add = [5, 4, 1, 2, 3], [0, 0, 2.5, 0, -2], [0, 0, 0, 0, -2.5]
    rows = []
    for cid in range(5):
        rows.append({"kind": "surrogate", "candidate_id": cid, "generation": 1, "score": r_hat[cid] + e_col[cid],
                     "surrogate_reward": r_hat[cid], "error_column": e_col[cid], "error_additive": e_add[cid],
                     "selected": cid < 2, "matched_eval_id": 0, "status": "ok", "real_reward": None})
        rows.append({"kind": "audit", "candidate_id": cid, "generation": 1, "status": "ok", "real_reward": truth[cid],
                     "selected": cid < 2})
    (g,) = accuracy_from_rows(rows, "aiea")
    assert g.tau_r_hat == kendall_tau(r_hat, truth) == 0.4
    assert g.tau_error_column == 1.0  # e puts the candidates in the true order
    assert g.tau_error_additive == kendall_tau([5, 4, 1, 2, 0.5], truth) == 0.8
    old = accuracy_from_rows([{k: v for k, v in r.items() if k not in ("error_column", "error_additive")}
                              for r in rows], "aiea")  # a version-2 archive: r-hat's tau only
    assert old[0].tau_r_hat == 0.4 and old[0].tau_error_column is None


def test_cli_accuracy_json_and_stored_setting(tmp_path, capsys):
    start_run(config(audit=(1,), error_reading="additive", run_id="r"), tmp_path, evaluator=numpy_fake_ppo())
    assert main(["accuracy", "r", "--archive", str(tmp_path), "--json"]) == 0
    (g,) = json.loads(capsys.readouterr().out)
    for k in ("tau_r_hat", "tau_error_column", "tau_error_additive"):
        assert isinstance(g[k], float), k
    manifest = json.loads((tmp_path / "r" / "manifest.json").read_text())
    assert manifest["config"]["error_reading"] == "additive"
    old = {k: v for k, v in manifest["config"].items() if k not in ("error_reading", "ppo_flavor")}
    assert stored_config(old).error_reading == "column"  # a manifest from before the setting
