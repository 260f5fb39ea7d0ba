"""The lane layout (4 instances in SIMD lanes over one dense 5x5 topology) against the packed
kernel: the same bits on every world it holds, and the packed kernel for worlds it cannot hold."""

import numpy as np
import pytest

from aiea_service.body import random_body
from aiea_service.sim import simd_layout as SL
from aiea_service.sim.layout import build_instance, make_plan
from aiea_service.sim.simulator import BatchSimulator
from aiea_service.sim.world import load_world, place_robot
from aiea_service.tasks.catalogue import get_task
from aiea_service.tasks.runner import TaskBatch

# A ring whose voxels (0, 1) and (1, 2) touch only at a corner: a lattice node with two points
# (a twin slot).
CORNER_ONLY = np.array([[3, 3, 0], [3, 0, 4], [3, 3, 3]], dtype=np.int8)


def run(task: str, bodies: list, layout: str, steps: int) -> tuple[np.ndarray, np.ndarray, str]:
    tb = TaskBatch(task, bodies)
    sim = BatchSimulator([place_robot(tb.spec.base_world(r), b, *tb.spec.anchor) for b, r in zip(tb.bodies, tb.rngs)],
                         layout=layout)
    sim.reset()
    rng = np.random.default_rng(9)
    pos, status = [], []
    for _ in range(steps):
        st = sim.step(rng.uniform(0.6, 1.6, size=(len(bodies), sim.max_actuators)))
        pos.append(sim.snapshot_pos().copy())
        status.append(st.copy())
        if (st != 0).any():
            sim.reset(st != 0)
    return np.array(pos), np.array(status), sim.layout


def test_corner_only_body_uses_a_twin_point():
    base = load_world("Walker-v0.json")
    inst = build_instance(place_robot(base, CORNER_ONLY, 1, 1))
    lane = SL.lane_of(inst, make_plan([inst]))
    assert lane is not None
    pm = lane.i["point_used"]
    assert pm[SL.NODES:].sum() == 1  # exactly one twin in use
    assert pm.sum() == inst.n_robot_points


@pytest.mark.parametrize("task,steps", [("Walker-v0", 40), ("Climber-v0", 15), ("UpStepper-v0", 15)])
def test_lanes_match_the_packed_kernel_bit_for_bit(task, steps):
    rng = np.random.default_rng(4)
    bodies = [random_body(rng) for _ in range(10)] + [CORNER_ONLY]  # 2 blocks, padding lanes in the second
    ref, ref_status, lay_ref = run(task, bodies, "packed", steps)
    got, got_status, lay = run(task, bodies, "simd", steps)
    assert (lay_ref, lay) == ("packed", "simd")
    np.testing.assert_array_equal(got_status, ref_status)
    assert np.array_equal(got, ref)  # bits, not a tolerance
    assert np.abs(got[-1] - got[0]).max() > 1e-3  # they really moved


def test_worlds_the_lanes_cannot_hold_run_packed():
    rng = np.random.default_rng(2)
    assert run("Carrier-v0", [random_body(rng)], "simd", 1)[2] == "packed"  # a package: two dynamic objects
    big = np.full((6, 5), 2, dtype=np.int8)
    big[0, 0] = 3
    assert run("Walker-v0", [random_body(rng), big], "simd", 1)[2] == "packed"  # body over 5x5
    assert run("Walker-v0", [random_body(rng)], "simd", 1)[2] == "simd"


def test_every_task_without_moving_objects_fits_the_lanes():
    rng = np.random.default_rng(0)
    body = random_body(rng)
    fits = set()
    for task in ("Walker-v0", "Climber-v0", "Jumper-v0", "ObstacleTraverser-v1", "Carrier-v0", "BridgeWalker-v0"):
        spec = get_task(task)
        import random

        inst = build_instance(place_robot(spec.base_world(random.Random(0)), body, *spec.anchor))
        if SL.lane_of(inst, make_plan([inst])) is not None:
            fits.add(task)
    assert fits == {"Walker-v0", "Climber-v0", "Jumper-v0", "ObstacleTraverser-v1"}


def test_lane_and_companions_do_not_change_an_instance():
    rng = np.random.default_rng(12)
    target, others = random_body(rng), [random_body(rng) for _ in range(9)]
    base = load_world("Walker-v0.json")

    def track(bodies: list, slot: int) -> np.ndarray:
        sim = BatchSimulator([place_robot(base, b, 1, 1) for b in bodies], layout="simd")
        assert sim.layout == "simd"
        n = sim.n_robot_points[slot]
        out = []
        for t in range(25):  # every instance gets the same sine gait, whatever the batch width
            sim.step(1.1 + 0.5 * np.sin(0.3 * t + np.arange(sim.max_actuators))[None].repeat(len(bodies), 0))
            out.append(sim.snapshot_pos()[slot, :n].copy())
        return np.array(out)

    alone = track([target], 0)
    assert np.array_equal(alone, track(others[:6] + [target] + others[6:], 6))  # lane 6 of block 0
    assert np.array_equal(alone, track(others + [target], 9))  # lane 1 of block 1
    assert np.abs(alone[-1] - alone[0]).max() > 1e-3


def test_unknown_layout_is_refused():
    with pytest.raises(ValueError, match="unknown layout"):
        BatchSimulator([place_robot(load_world("Walker-v0.json"), CORNER_ONLY, 1, 1)], layout="wide")


def test_lane_kernel_compiles_once_for_bodies_sizes_tasks_and_launches():
    from aiea_service.sim import simd_kernels as SK

    rng = np.random.default_rng(3)
    run("Walker-v0", [random_body(rng)], "simd", 1)
    for task, n in (("Climber-v0", 3), ("Walker-v0", SL.LANES * SK.MAX_BLOCKS + 1)):  # the last: two launches
        assert run(task, [random_body(rng) for _ in range(n)], "simd", 1)[2] == "simd"
    assert len(SK.step_kernel._primal.compiled_kernels) == 1


def test_replace_gives_a_lane_a_new_body():
    rng = np.random.default_rng(21)
    a, b, c = random_body(rng), random_body(rng), CORNER_ONLY
    base = load_world("Walker-v0.json")
    sim = BatchSimulator([place_robot(base, x, 1, 1) for x in (a, b)], layout="simd",
                         reserve=[place_robot(base, c, 1, 1)])
    sim.step(np.full((2, sim.max_actuators), 1.3))
    sim.replace([1], [place_robot(base, c, 1, 1)])
    ref = BatchSimulator([place_robot(base, x, 1, 1) for x in (a, c)], layout="packed")
    assert sim.layout == "simd"
    sim.reset()
    for t in range(15):
        acts = 1.1 + 0.4 * np.sin(0.5 * t + np.arange(max(sim.max_actuators, ref.max_actuators)))[None].repeat(2, 0)
        sim.step(acts[:, : max(sim.max_actuators, ref.max_actuators)])
        ref.step(acts)
        n = ref.n_robot_points[1]
        assert np.array_equal(sim.snapshot_pos()[1, :n], ref.snapshot_pos()[1, :n])
