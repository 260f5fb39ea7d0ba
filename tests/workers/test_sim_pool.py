"""The simulator actor pool: pooled rollouts equal one local batch bit for bit; a dead actor's chunk is redone."""

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # Ray session: the simulator actor pool

FIELDS = ("returns", "steps", "terminated", "truncated", "unstable")


def same(a, b) -> bool:
    return all(np.array_equal(getattr(a, k), getattr(b, k)) for k in FIELDS)


@pytest.mark.parametrize("mode", ["stop", "hold"])
def test_pool_equals_local_rollout(pool, rollout_case, local_rollout, mode):
    task, bodies, actions = rollout_case
    got = pool.rollout(task, bodies, actions, on_short=mode)
    assert same(got, local_rollout[mode])
    assert got.returns.dtype == np.float64 and got.steps.dtype == local_rollout[mode].steps.dtype


def test_pool_splits_in_large_chunks(pool, rollout_case):
    task, bodies, actions = rollout_case
    p = pool.submit(task, bodies, actions)
    assert p.ranges == [(0, 8), (8, 16)]  # one contiguous chunk per actor, never below min_chunk
    pool.gather(p)
    small = pool.submit(task, bodies[:5], actions[:5])
    assert small.ranges == [(0, 5)]
    pool.gather(small)


def test_killed_actor_mid_batch_still_completes(ray_session, pool, rollout_case, local_rollout):
    task, bodies, actions = rollout_case
    before = pool.replaced
    victim = pool.actors[0]
    pending = pool.submit(task, bodies, actions, on_short="hold")  # ~500 steps per chunk
    ray_session.kill(victim, no_restart=True)
    got = pool.gather(pending)
    assert same(got, local_rollout["hold"])
    assert pool.replaced == before + 1 and pool.actors[0] is not victim
    assert len(pool.wait_ready(timeout=120)) == 2  # the replacement serves


def test_bad_input_is_the_local_error(pool, rollout_case):
    task, bodies, actions = rollout_case
    with pytest.raises(ValueError, match="action matrix 3 has shape"):
        pool.rollout(task, bodies, actions[:3] + [actions[3][:, :-1]] + actions[4:])
    with pytest.raises(ValueError, match="on_short"):
        pool.rollout(task, bodies, actions, on_short="loop")
