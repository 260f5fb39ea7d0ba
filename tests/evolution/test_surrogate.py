import numpy as np
import pytest

from aiea_service.body import random_body
from aiea_service.evolution.structures import DesignIndex
from aiea_service.evolution.surrogate import score_generation

from .helpers import BODY_C, BODY_M, FakeRollout, design


def fake_return(body, actions):
    return float(actions.mean()) + 0.01 * int(np.count_nonzero(body))


def archive():
    far = random_body(np.random.default_rng(0))
    return [design(0, BODY_M, fitness=5.0, T=6), design(1, far, fitness=2.0, T=6)]


def mutants(parent, n, seed):
    reg = DesignIndex(evaluated=[parent])
    rng = np.random.default_rng(seed)
    return [reg.new_mutant(parent, rng, rate=0.05) for _ in range(n)]


def test_generation_is_scored_in_two_calls_then_one():
    designs = archive()
    cands = [BODY_C] + mutants(BODY_M, 5, seed=1) + mutants(designs[1].body, 4, seed=2)
    fake, cache = FakeRollout(fake_return), {}
    out = score_generation("Walker-v0", cands, designs, np.random.default_rng(0), cache, rollout_fn=fake)
    matched = {s.matched_eval_id for s in out.scores}
    assert matched == {0, 1}
    # call 1: the error replays of both matched designs (each once, however many candidates match it)
    # call 2: every candidate
    assert out.rollout_calls == len(fake.calls) == 2
    n_err = sum(d.n_actuators + 1 for d in designs)
    assert sorted(c["n"] for c in fake.calls) == sorted([n_err, len(cands)])
    assert set(cache) == {0, 1} and set(out.new_errors) == {0, 1}
    assert out.error_env_steps == 6 * n_err and out.candidate_env_steps == 6 * len(cands)
    for body, s in zip(cands, out.scores):
        assert s.r_hat == pytest.approx(fake_return(body, s.actions))
        assert s.error == cache[s.matched_eval_id].error
        assert s.score == pytest.approx(s.r_hat + s.error)
        assert s.actions.shape == (6, int(np.isin(body, (3, 4)).sum()))
        assert s.matched_fitness == {0: 5.0, 1: 2.0}[s.matched_eval_id]
    first = out.scores[0]  # BODY_C is nearest to BODY_M: the hand-made extract/fill case
    assert (first.matched_eval_id, first.distance) == (0, 4)
    assert first.inherited_columns.tolist() == [1, 3, 4, 6] and first.filled_columns.tolist() == [0, 2, 5]

    # next generation: every e_m cached -> one call, for the candidates only
    fake.calls.clear()
    again = score_generation("Walker-v0", cands[:3], designs, np.random.default_rng(1), cache, rollout_fn=fake)
    assert again.rollout_calls == len(fake.calls) == 1 and fake.calls[0]["n"] == 3
    assert again.new_errors == {}
    # a new archive member that gets matched costs one error call for it alone
    fake.calls.clear()
    designs.append(design(2, BODY_C, fitness=1.0, T=6))
    third = score_generation("Walker-v0", [BODY_C, cands[1]], designs, np.random.default_rng(2), cache, rollout_fn=fake)
    assert third.scores[0].matched_eval_id == 2 and set(third.new_errors) == {2}
    assert sorted(c["n"] for c in fake.calls) == [2, designs[2].n_actuators + 1]


def test_no_error_variant_empty_generation_and_determinism():
    designs = archive()
    cands = mutants(BODY_M, 4, seed=3)
    fake = FakeRollout(fake_return)
    out = score_generation("Walker-v0", cands, designs, np.random.default_rng(0), with_error=False, rollout_fn=fake)
    assert len(fake.calls) == 1 and all(s.error == 0.0 and s.score == s.r_hat for s in out.scores)
    assert score_generation("Walker-v0", [], designs, np.random.default_rng(0), rollout_fn=fake).scores == []
    assert len(fake.calls) == 1
    a = score_generation("Walker-v0", cands, designs, np.random.default_rng(5), rollout_fn=fake)
    b = score_generation("Walker-v0", cands, designs, np.random.default_rng(5), rollout_fn=fake)
    assert [s.score for s in a.scores] == [s.score for s in b.scores]
    assert all(np.array_equal(x.actions, y.actions) for x, y in zip(a.scores, b.scores))
    assert all(c["seeds"] == [0] * c["n"] and c["on_short"] == "stop" for c in fake.calls)


def test_code_variant_and_cache_guard():
    designs = archive()
    fake, cache = FakeRollout(fake_return), {}
    out = score_generation("Walker-v0", [BODY_C], designs, np.random.default_rng(0), cache, variant="code",
                           rollout_fn=fake)
    est = cache[0]
    assert est.variant == "code" and est.reference == 5.0 and len(est.column_returns) == 7
    assert sorted(c["n"] for c in fake.calls) == [1, 7]  # no baseline replay in the code variant
    assert out.scores[0].score == pytest.approx(out.scores[0].r_hat + est.error)
    filled = out.scores[0].actions[:, out.scores[0].filled_columns]
    assert 0.6 <= filled.min() and filled.max() <= 1.6
    with pytest.raises(ValueError, match="one cache per variant"):
        score_generation("Walker-v0", [BODY_C], designs, np.random.default_rng(0), cache, rollout_fn=fake)


def test_bad_input():
    fake = FakeRollout(fake_return)
    with pytest.raises(ValueError, match="archive is empty"):
        score_generation("Walker-v0", [BODY_C], [], np.random.default_rng(0), rollout_fn=fake)
    with pytest.raises(ValueError, match="not 4-connected"):
        score_generation("Walker-v0", [np.eye(5, dtype=int) * 3], archive(), np.random.default_rng(0), rollout_fn=fake)
    with pytest.raises(ValueError, match="variant"):
        score_generation("Walker-v0", [BODY_C], archive(), np.random.default_rng(0), variant="x", rollout_fn=fake)


def test_real_simulator_walker():
    """Real batched rollouts (Walker-v0, 12-step matrices): scores equal independent replays."""
    from aiea_service.tasks.rollout import rollout

    rng = np.random.default_rng(42)
    designs = []
    for i in range(2):
        body = random_body(rng)
        acts = rng.uniform(0.6, 1.6, (12, int(np.isin(body, (3, 4)).sum())))
        designs.append(design(i, body, fitness=0.0, actions=acts))
    cands = mutants(designs[0].body, 2, seed=1) + mutants(designs[1].body, 2, seed=2)
    calls = []

    def counting(*args, **kwargs):
        calls.append(len(args[1]))
        return rollout(*args, **kwargs)

    cache = {}
    out = score_generation("Walker-v0", cands, designs, np.random.default_rng(0), cache, rollout_fn=counting)
    assert len(calls) == 2 and sorted(calls) == sorted([4, sum(d.n_actuators + 1 for d in designs)])
    assert [s.matched_eval_id for s in out.scores] == [0, 0, 1, 1] and set(cache) == {0, 1}
    assert all(np.isfinite(s.score) for s in out.scores)
    # check against one independent replay of the inherited matrices and of each a*_m
    check = rollout("Walker-v0", cands + [d.body for d in designs],
                    [s.actions for s in out.scores] + [d.actions for d in designs], seeds=[0] * 6)
    assert np.array_equal(check.returns[:4], [s.r_hat for s in out.scores])
    assert np.array_equal(check.steps[:4], [12] * 4)
    for d, ref in zip(designs, check.returns[4:]):
        est = cache[d.eval_id]
        assert est.reference == ref  # the replayed F(s_m, a*_m), bit for bit whatever the batch
        assert est.error == pytest.approx(ref - est.column_returns.mean())
