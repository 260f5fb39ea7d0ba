"""Bodies to point masses and springs, checked against EvoGym's construction rules."""

import numpy as np
import pytest

from aiea_service.sim import mechanics as M
from aiea_service.sim.world import load_world, make_object, place_robot
from aiea_service.tasks import get_task
from tests.conftest import evogym_cases, load_case


def build(body, x=0, y=0):
    return M.build_object(make_object("robot", np.array(body), x, y))


def test_full_5x5_counts():
    o = build(np.full((5, 5), 3))
    assert o.n_points == 36
    assert len(o.springs) == 110
    assert int(o.is_surface.sum()) == 16
    assert get_task("Walker-v0").obs_dim(o.n_points) == 74


def test_point_creation_order_two_voxels():
    # Two side-by-side voxels: TL, TR, BL, BR of the first, then TR, BR of the second.
    o = build([[1, 3]], 0, 0)
    assert o.n_points == 6
    np.testing.assert_allclose(o.pos, [[0, .1], [.1, .1], [0, 0], [.1, 0], [.2, .1], [.2, 0]])
    assert o.corners.tolist() == [[0, 1, 3, 2], [1, 4, 5, 3]]


def test_diagonal_touch_gives_independent_points():
    # Voxels touching only at a corner, both other cells empty -> coincident, separate points.
    o = build([[3, 0], [0, 3]])
    assert o.n_points == 8
    p = o.pos[o.corners[0, M.BR]], o.pos[o.corners[1, M.TL]]
    np.testing.assert_allclose(p[0], p[1])
    assert o.corners[0, M.BR] != o.corners[1, M.TL]


def test_shared_edge_constants():
    # rigid|soft horizontal pair: the shared edge takes the soft constant; a soft|act pair the later voxel's.
    o = build([[1, 2, 3]])
    shared_rs = o.edges[0, M.RIGHT]
    shared_sa = o.edges[1, M.RIGHT]
    assert o.stiffness[shared_rs] == M.K_SOFT_MAIN
    assert o.stiffness[shared_sa] == M.K_ACT_MAIN
    assert o.stiffness[o.edges[0, M.LEFT]] == M.K_RIGID_MAIN
    # diagonals use the voxel's own constant
    diag = o.stiffness[-6:]
    assert diag.tolist() == [M.K_RIGID_STRUCT] * 2 + [M.K_SOFT_STRUCT] * 2 + [M.K_ACT_STRUCT] * 2
    assert np.allclose(o.rest0[-6:], np.sqrt(0.02))


def test_surface_edges_point_outwards():
    o = build([[3, 3], [3, 0]])
    for v in range(len(o.voxel_type)):
        centre = o.pos[o.corners[v]].mean(axis=0)
        for e in range(4):
            if o.surface_mask[v] >> e & 1:
                a, b = o.pos[o.springs[o.edges[v, e]]]
                d = b - a
                normal = np.array([-d[1], d[0]])
                assert normal @ ((a + b) / 2 - centre) > 0


def test_fixed_points_and_static_world():
    world = load_world("Walker-v0.json")
    ground = M.build_world(world)[0]
    assert ground.fixed.all()
    assert ground.n_points == 202


@pytest.mark.parametrize("name", [n for n in evogym_cases() if "__ones" in n])
def test_point_order_matches_evogym(name):
    """rel_pos in EvoGym's point order: offsets of our initial points equal EvoGym's to 1e-9."""
    from aiea_service.sim.layout import build_instance

    case = load_case(name)
    spec = get_task(str(case["task"]))
    inst = build_instance(place_robot(load_world(spec.world), case["body"], *spec.anchor))
    pts = inst.pos0[: inst.n_robot_points]
    rel = pts - pts.mean(axis=0)
    n = inst.n_robot_points
    assert case["obs0"].shape[0] == spec.obs_dim(n)
    np.testing.assert_allclose(case["obs0"][-2 * n:], np.concatenate([rel[:, 0], rel[:, 1]]), atol=1e-9, rtol=0)
