"""Choices the lane layout makes before any kernel runs: the terrain band each lane skips by
(exact only if it covers every occupied cell of the lane's world) and where `auto` runs lanes."""

import numpy as np

from aiea_service.sim.layout import Count
from aiea_service.sim.simd_layout import LANE_F_WIDTH, LANE_I_WIDTH, LANES, LaneF, LaneI, put_terrain_band


def test_each_lane_gets_the_band_of_its_own_world_and_an_empty_world_gets_none():
    # world 0: two occupied cells (rows 0 and 2); world 1: no occupied cell
    static_i = np.zeros((2, 3, 4, 6), dtype=np.int32)
    static_f = np.zeros((2, 3, 4, 4))
    for cy in range(3):
        for cx in range(4):
            static_f[:, cy, cx] = (cx * 0.1, cy * 0.1, (cx + 1) * 0.1, (cy + 1) * 0.1)
    static_i[0, 0, 1, 0] = 1
    static_i[0, 2, 3, 0] = 1
    static_f[0, 1, 2] = (-5.0, -5.0, 5.0, 5.0)  # an unoccupied cell's box never counts
    nb = 2
    F = np.zeros((nb, LANE_F_WIDTH, LANES))
    I = np.zeros((nb, LANE_I_WIDTH, LANES), dtype=np.int32)
    I[1, LaneI.cnt + Count.world, ::2] = 1  # block 1: even lanes in world 1
    put_terrain_band(F, I, static_i, static_f)
    lo, hi = F[:, LaneF.terrain_band], F[:, LaneF.terrain_band + 1]
    assert np.all(lo[0] == 0.0) and np.allclose(hi[0], 0.3)
    assert np.all(np.isinf(lo[1, ::2])) and np.all(lo[1, ::2] > 0)
    assert np.all(np.isinf(hi[1, ::2])) and np.all(hi[1, ::2] < 0)
    assert np.all(lo[1, 1::2] == 0.0) and np.allclose(hi[1, 1::2], 0.3)


def test_auto_layout_runs_lanes_where_blocks_are_well_filled():
    from aiea_service.sim.simulator import auto_layout

    # lanes / packed per CPU second measured: batch 4 0.88x, 8 1.52x, 12 1.23x, 16 1.58x
    assert [auto_layout(b) for b in (1, 4, 7)] == ["packed"] * 3
    assert [auto_layout(b) for b in (8, 12, 16, 20, 64, 1024)] == ["simd"] * 6
    assert [auto_layout(b) for b in (9, 10, 11)] == ["packed"] * 3  # a second block mostly empty


def test_random_bodies_of_every_shape_fit_the_lanes_edge_orders():
    # node_sum selects a point's k-th edge among EDGE_CODES[k] only; a body outside those orders
    # would silently run packed (slower), so every random body must fit
    from aiea_service.body import random_body
    from aiea_service.sim.layout import build_instance, make_plan
    from aiea_service.sim.simd_layout import lane_of
    from aiea_service.sim.world import load_world, place_robot

    rng = np.random.default_rng(3)
    base = load_world("Walker-v0.json")
    for shape in [(5, 5), (4, 4), (3, 5), (5, 2)]:
        insts = [build_instance(place_robot(base, random_body(rng, shape), 1, 1)) for _ in range(150)]
        plan = make_plan(insts)
        assert all(lane_of(i, plan) is not None for i in insts), shape


def test_a_static_cell_off_its_grid_lines_is_refused():
    # physics.grid_window skips cells more than 1e-6 cells past a box: true only on the grid
    import pytest

    from aiea_service.body import random_body
    from aiea_service.sim.layout import build_instance, make_plan
    from aiea_service.sim.world import load_world, place_robot

    inst = build_instance(place_robot(load_world("Walker-v0.json"), random_body(np.random.default_rng(0)), 1, 1))
    x, y, mask, obj, refs, box = inst.static_cells[0]
    inst.static_cells[0] = (x, y, mask, obj, refs, [box[0] + 1e-6, box[1], box[2], box[3]])
    with pytest.raises(ValueError, match="off its grid cell"):
        make_plan([inst])
