import numpy as np
import pytest

from aiea_service.evolution.error_estimation import error_from_returns, estimate_errors, perturbed_actions

from .helpers import BODY_M, FakeRollout, design

A_STAR = np.ones((5, 3))  # a*_m for a body with 3 actuators; a U(0.6, 1.6) draw is never exactly 1.0
BODY_3 = np.array([[0, 0, 0, 0, 0],
                   [0, 3, 1, 4, 0],
                   [0, 2, 0, 3, 0],
                   [0, 1, 0, 1, 0],
                   [0, 1, 0, 1, 0]], dtype=np.int8)


def by_perturbed_column(table, unperturbed):
    """Fake F(s_m, A): ``unperturbed`` for a*_m itself, ``table[j]`` when column j was replaced."""
    def fn(body, actions):
        changed = np.flatnonzero((actions != A_STAR).any(axis=0))
        assert len(changed) <= 1, "exactly one column is perturbed at a time"
        return unperturbed if len(changed) == 0 else table[changed[0]]
    return fn


def test_eq7_by_hand_paper_variant():
    m = design(4, BODY_3, fitness=9.5, actions=A_STAR)  # PPO-reported 9.5 is not used by the paper variant
    fake = FakeRollout(by_perturbed_column([4.0, 7.0, 12.0], unperturbed=10.0))
    batch = estimate_errors("Walker-v0", [m], np.random.default_rng(0), rollout_fn=fake)
    est = batch.estimates[4]
    # Eq. 7: (l F(s,a*) - sum_j F_j) / l = (3*10 - (4+7+12)) / 3 = 7/3: positive = perturbing hurts on average
    assert est.error == pytest.approx(7 / 3)
    assert est.reference == 10.0 and est.column_returns.tolist() == [4.0, 7.0, 12.0] and est.kept.all()
    assert len(fake.calls) == 1 and fake.calls[0]["n"] == 4  # a*_m itself + one replay per column
    sent = fake.calls[0]["actions"]
    assert np.array_equal(sent[0], A_STAR)
    rng = np.random.default_rng(0)
    for j, p in enumerate(sent[1:]):  # column j replaced by one (T,) U(0.6, 1.6) draw, columns in order
        assert np.array_equal(p[:, j], rng.uniform(0.6, 1.6, 5))
        assert np.array_equal(np.delete(p, j, axis=1), np.delete(A_STAR, j, axis=1))
    assert all(np.array_equal(b, BODY_3) for b in fake.calls[0]["bodies"])
    assert batch.replays == 4 and batch.env_steps == 20


def test_eq7_by_hand_code_variant():
    fake = FakeRollout(by_perturbed_column([2.0, 7.0, 12.0], unperturbed=-99.0))
    m = design(4, BODY_3, fitness=9.0, actions=A_STAR)
    est = estimate_errors("Walker-v0", [m], np.random.default_rng(0), variant="code", rollout_fn=fake).estimates[4]
    # reference f_m = 9 (PPO-reported, no baseline replay); filter F_j > 9/3 drops F_0 = 2
    assert fake.calls[0]["n"] == 3 and est.reference == 9.0
    assert est.kept.tolist() == [False, True, True]
    assert est.error == pytest.approx(((9 - 7) + (9 - 12)) / 2)
    # nothing kept -> e = 0
    none = error_from_returns(design(5, BODY_3, fitness=30.0, actions=A_STAR), [2.0, 7.0, 9.0], "code")
    assert none.error == 0.0 and not none.kept.any()
    # the code's noise is the clipped U(-1.6, 1.6)
    cols = [p[:, j] for j, p in enumerate(perturbed_actions(np.ones((4000, 3)), np.random.default_rng(1), "code"))]
    assert all(0.6 <= c.min() and c.max() <= 1.6 and 0.64 < (c == 0.6).mean() < 0.74 for c in cols)


def test_several_designs_one_call_and_order():
    d1, d2 = design(1, BODY_3, actions=A_STAR), design(2, BODY_M)
    fake = FakeRollout(lambda b, a: float(a.sum()))
    batch = estimate_errors("Walker-v0", [d1, d2], np.random.default_rng(0), rollout_fn=fake)
    assert len(fake.calls) == 1 and fake.calls[0]["n"] == (3 + 1) + (7 + 1)
    for d in (d1, d2):
        est = batch.estimates[d.eval_id]
        assert est.reference == pytest.approx(d.actions.sum())
        assert est.error == pytest.approx(est.reference - est.column_returns.mean())
    assert estimate_errors("Walker-v0", [], np.random.default_rng(0), rollout_fn=fake).estimates == {}
    assert len(fake.calls) == 1


def test_error_bad_input():
    m = design(1, BODY_3, actions=A_STAR)
    with pytest.raises(ValueError, match="expected 4 replay returns"):
        error_from_returns(m, [1.0, 2.0])
    with pytest.raises(ValueError, match="variant"):
        error_from_returns(m, [1.0] * 4, variant="nope")
    with pytest.raises(ValueError, match="distinct"):
        estimate_errors("Walker-v0", [m, m], np.random.default_rng(0), rollout_fn=FakeRollout(lambda b, a: 0.0))
