"""train_bodies' contract: input order, bookkeeping, progress and cancellation, bad input."""

import numpy as np
import pytest

from aiea_service.control.batched import train_bodies
from aiea_service.control.ppo import PPOSettings

A = np.array([[3, 3, 3], [3, 0, 3], [4, 0, 4]])
B = np.array([[4, 4, 4], [3, 0, 3]])
SETTINGS = PPOSettings(updates=3, eval_every=2, n_steps=16, n_minibatches=2, n_epochs=1, rollout="numpy")


@pytest.mark.slow  # real PPO
def test_results_in_input_order_with_train_bodys_bookkeeping():
    calls = []
    res = train_bodies("Walker-v0", [A, B], [1, 2], SETTINGS, progress=lambda *a: calls.append(a))
    assert [r.actions.shape[1] for r in res] == [7, 5]  # each body's own actuators, in input order
    for r in res:
        assert r.updates == 3 and r.env_steps == 3 * 16
        assert [u for u, _ in r.evaluations] == [2, 3]
        assert r.fitness == max(x for _, x in r.evaluations)
        assert r.actions.dtype == np.float32 and r.eval_env_steps >= len(r.actions)
        assert r.timings["group_size"] == 2 and r.timings["wall_s"] * 2 == pytest.approx(r.timings["group_wall_s"])
    assert [c[:2] for c in calls] == [(2, 3), (3, 3)]
    assert calls[-1][2] == [r.fitness for r in res]


@pytest.mark.slow  # real PPO
def test_progress_may_cancel():
    def stop(update, updates, best):
        raise KeyboardInterrupt("cancelled")

    with pytest.raises(KeyboardInterrupt):
        train_bodies("Walker-v0", [A], [1], SETTINGS, progress=stop)


def test_bad_input():
    assert train_bodies("Walker-v0", [], [], SETTINGS) == []
    with pytest.raises(ValueError, match="one seed per body"):
        train_bodies("Walker-v0", [A, B], [1], SETTINGS)
    with pytest.raises(ValueError, match="divisible"):
        train_bodies("Walker-v0", [A], [1], PPOSettings(n_steps=30, n_minibatches=4))
