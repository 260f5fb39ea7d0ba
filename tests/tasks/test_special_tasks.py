"""Reward, termination and reset rules of the tasks with state or randomness (spec §9.1)."""

import math
import random

import numpy as np
import pytest

from aiea_service.tasks import TASKS, get_task
from aiea_service.tasks import special as S
from aiea_service.tasks.geometry import hull_area, orientation_one
from aiea_service.tasks.rewards import flip
from aiea_service.tasks.rollout import rollout
from aiea_service.tasks.runner import TaskBatch
from aiea_service.tasks.spec import StepContext

FULL = np.full((5, 5), 3)
SMALL = np.array([[3, 3, 3], [3, 0, 3]])


def test_catalogue_has_all_32_evogym_ids_and_paper_difficulties():
    assert len(TASKS) == 32 and "WingspanMazimizer-v0" in TASKS  # the contract: every id EvoGym 2.0.0 registers
    counts = {d: sum(t.difficulty == d for t in TASKS.values()) for d in ("easy", "medium", "hard")}
    assert counts == {"easy": 11, "medium": 11, "hard": 10}  # the paper's 11/11/9 plus Traverser-v0
    assert get_task("HeightMaximizer-v0").difficulty == "medium"
    assert get_task("Traverser-v0").difficulty == "hard" and get_task("Traverser-v0").budget == 200
    assert {t.budget for t in TASKS.values() if t.difficulty == "medium"} == {150}


def test_biwalk_goals_follow_pythons_random_after_seed():
    random.seed(123)
    expected = []
    cur, dist = 35, 0
    while dist < 100:
        g = random.randrange(20, 50)
        dist += abs(cur - g)
        cur = g
        expected.append(g)
    assert S.draw_goals(random.Random(123)) == expected
    tb = TaskBatch("BidirectionalWalker-v0", [SMALL, SMALL], seeds=[123, 7])
    obs = tb.reset()
    assert tb.state["goals"][0] == expected
    dim = tb.obs_dims[0]
    assert obs[0, dim - 3] == 0 and obs[0, dim - 2] == pytest.approx(expected[0] * 0.1)
    assert tb.state["goals"][1] == S.draw_goals(random.Random(7))
    tb.reset(seeds=[123, None])
    assert tb.state["goals"][0] == expected  # reseeded: same goals again


def test_biwalk_reaching_a_goal_advances_and_reevaluates():
    state = {"goals": [[40, 45]], "current": np.array([0]), "goal_obs": np.zeros((1, 3))}
    ctx = StepContext(com0={"robot": np.array([[3.85, 0.3]])}, com1={"robot": np.array([[3.95, 0.3]])},
                      unstable=np.array([False]), step=np.array([1]), state=state)
    r, done = S.biwalk_reward(ctx)
    # Goal 40 (x 4.0) is within 0.2 after the step: advance, and the step reward is goal 45's.
    assert state["current"][0] == 1 and not done[0]
    assert r[0] == pytest.approx(abs(4.5 - 3.85) - abs(4.5 - 3.95))


def test_flip_counter_unwraps_orientation():
    state = {"num_flips": np.array([0, 0])}
    ctx = StepContext(com0={"robot": np.zeros((2, 2))}, com1={"robot": np.ones((2, 2))}, unstable=np.zeros(2, bool),
                      step=np.ones(2), state=state, ort0=np.array([6.2, 0.1]), ort1=np.array([0.05, 6.25]))
    r, done = flip(ctx)
    assert state["num_flips"].tolist() == [1, -1]
    assert r[0] == pytest.approx(0.05 + 2 * math.pi - 6.2)  # counter-clockwise through 2pi: positive
    assert r[1] == pytest.approx(6.25 - 2 * math.pi - 0.1)
    assert not done.any()


def test_catcher_drop_is_seeded_and_reproducible():
    random.seed(5)
    ox, oy = random.randint(-6, 4), random.randint(0, 5)
    a = TaskBatch("Catcher-v0", [SMALL, SMALL], seeds=[5, 5])
    a.reset()
    pkg = a.sim.instances[0].object_range("package")
    p = a.sim.state().pos[0, pkg[0]: pkg[1]]
    assert p[:, 0].min() == pytest.approx((21 + ox) * 0.1) and p[:, 1].min() == pytest.approx((41 + oy) * 0.1)
    np.testing.assert_array_equal(a.sim.state().pos[0], a.sim.state().pos[1])
    # A reset without a seed draws the next offsets from the instance's own stream.
    rng = random.Random(5)
    S.catch_offsets(rng)
    nxt = S.catch_offsets(rng)
    a.reset(np.array([True, False]))
    p = a.sim.state().pos[0, pkg[0]: pkg[1]]
    assert p[:, 0].min() == pytest.approx((21 + nxt[0]) * 0.1)
    assert p[:, 1].min() == pytest.approx((41 + nxt[1]) * 0.1)


def test_traverser_has_27_rigid_blocks_in_the_floor_view():
    world = S.traverser_world()
    blocks = [o for o in world.objects if o.name.startswith("block_")]
    assert len(blocks) == 27 and all((o.structure == 1).all() for o in blocks)
    assert len(get_task("Traverser-v0").terrain) == 28
    tb = TaskBatch("Traverser-v0", [SMALL])
    assert tb.sim.instances[0].dynamic[0] == 0 and len(tb.sim.instances[0].dynamic) == 28  # robot + blocks move


def test_hull_area_and_orientation():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [0.5, 0]], dtype=float)
    assert hull_area(square) == pytest.approx(1.0)
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=float)
    theta = 0.3
    rot = pts @ np.array([[math.cos(theta), math.sin(theta)], [-math.sin(theta), math.cos(theta)]])
    assert orientation_one(rot, pts) == pytest.approx(theta, abs=1e-6)  # counter-clockwise positive
    assert orientation_one(pts @ np.array([[math.cos(theta), -math.sin(theta)], [math.sin(theta), math.cos(theta)]]),
                           pts) == pytest.approx(2 * 3.1415926 - theta, abs=1e-6)


def test_floor_observation_sees_the_steps():
    tb = TaskBatch("UpStepper-v0", [FULL])
    obs = tb.reset()[0]
    floor = obs[-11:]
    # Centre column: robot com y 0.35 above the ground top at y 0.1 -> 0.25; clipped to 0.5 max.
    assert floor[5] == pytest.approx(0.25)
    assert (floor <= 0.5).all() and (floor >= 0).all()


def test_rollout_stop_versus_hold():
    acts = [np.full((20, 7), 1.3)]
    body = np.array([[3, 3, 3], [3, 0, 3], [3, 0, 3]])
    stop = rollout("Walker-v0", [body], acts, on_short="stop")
    hold = rollout("Walker-v0", [body], acts, on_short="hold")
    assert stop.steps[0] == 20 and hold.steps[0] == 500 and hold.truncated[0] and not stop.truncated[0]
    with pytest.raises(ValueError, match="on_short"):
        rollout("Walker-v0", [body], acts, on_short="loop")


def test_rollout_batches_different_bodies_and_lengths():
    rng = np.random.default_rng(0)
    bodies = [FULL, SMALL, np.array([[4, 4], [4, 4]])]
    acts = [rng.uniform(0.6, 1.6, size=(n, int(np.isin(b, (3, 4)).sum()))) for b, n in zip(bodies, (30, 10, 50))]
    res = rollout("Carrier-v0", bodies, acts)
    assert res.steps.tolist() == [30, 10, 50]
    alone = rollout("Carrier-v0", [bodies[1]], [acts[1]])
    assert alone.returns[0] == res.returns[1]  # batch companions never change an instance's result
