"""Pack many instances (world + body) into padded arrays for the batched kernels.

Each instance simulates only its *dynamic* objects (robot, packages, beams, blocks, terrain
pieces that contain non-fixed voxels). Objects made only of FIXED voxels never move, so they
are not integrated at all: their surface voxels go into a per-world grid lookup used by the
contact pass (docs/contracts.md: static terrain is data). FIXED voxels of dynamic objects go into that
grid too, with the ids of their (pinned) points so that forces on them are still applied.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

import numpy as np

from ..body import FIXED, RIGID, actuator_count
from .mechanics import CELL, ObjectMechanics, actuated_edges, build_world
from .world import World


class Count(IntEnum):
    """Columns of an instance's counts region (``cnt``): the lengths the kernels loop over.
    Both layouts store these columns (simd_layout's ``cnt`` too)."""

    n_points = 0  # simulated points (the robot's first, then the other dynamic objects')
    n_springs = 1
    n_dyn_voxels = 2  # surface voxels of the dynamic objects: the contact pass's voxels
    n_robot_surface = 3  # the robot's surface voxels (the first of those): the self-intersection test
    n_rigid_edges = 4
    n_act_edges = 5  # actuated springs
    n_actuators = 6  # action columns
    world = 7  # index into the plan's static grid table
    n_robot_points = 8
    np_capacity = 9  # the batch's point capacity NP: static points are stored after it


N_COUNTS = len(Count)

# Per-instance packed rows: every instance owns one row of F (float state, scratch and
# constants), one row of I (counts and topology) and one row of IO (actions in; status and
# snapshot out); few kernel arguments keep the launch cheap (Taichi pays per array argument).
# Region -> what it holds; its size per instance is make_plan's, its column offset the plan's
# ``offsets[Region.<name>]``.
F_REGIONS = {
    "pos": "x, y of every simulated point, then of the world's static points (after NP)",
    "vel": "point velocities (RK4 state)",
    "vt": "finite-difference ('true') velocities of the last substep: what contacts read",
    "plast": "positions at the end of the previous substep (for vt)",
    "fc": "contact forces of this substep, frozen through RK4",
    "frc": "forces at an RK4 stage; the strain pass's corrections",
    "ps": "RK4 stage positions",
    "vs": "RK4 stage velocities",
    "accp": "RK4 accumulated position increments",
    "accv": "RK4 accumulated velocity increments",
    "pos0": "initial positions (reset)",
    "l0": "springs' rest lengths at rest",
    "k": "springs' stiffness",
    "goal": "springs' goal lengths (actuation)",
    "rest": "springs' current rest lengths (relaxing toward goal)",
    "bbox": "boxes of the dynamic voxels (xmin, ymin, xmax, ymax), start of the substep",
}
I_REGIONS = {
    "cnt": "the counts (Count)",
    "fixed": "per point: 1 if pinned (a FIXED voxel's corner)",
    "sab": "per spring: its two point ids",
    "dv": "per dynamic surface voxel: 4 corner ids (TL, TR, BR, BL), surface mask, object, row, column",
    "rigid": "spring ids of the rigid voxels' edges (top, right, bottom, left per voxel)",
    "act": "per actuated spring: its id and its one or two action columns (-1: none)",
}
IO_REGIONS = {
    "actions": "this step's actions, one column per actuator",
    "live": "1.0 if the instance is stepped",
    "status": "OK, UNSTABLE or FAILED (kernels)",
    "done": "substeps run in the last step",
    "snap_pos": "positions after the last good step (what the tasks observe)",
    "snap_vel": "velocities after the last good step",
}
# Index of every region into the plan's offsets (O in the kernels).
Region = IntEnum("Region", [(name, i) for i, name in enumerate((*F_REGIONS, *I_REGIONS, *IO_REGIONS))])
N_REGIONS = len(Region)


@dataclass
class InstanceLayout:
    """Host-side description of one instance (numpy, unpadded)."""

    objects: list[ObjectMechanics]
    dynamic: list[int]  # indices into objects of the simulated ones (robot first)
    point_offset: dict[str, int]  # object name -> first point id (dynamic objects)
    pos0: np.ndarray
    fixed: np.ndarray
    springs: np.ndarray
    rest0: np.ndarray
    stiffness: np.ndarray
    dyn_voxels: np.ndarray  # (n, 8): 4 corner ids, mask, object index, row, col
    rigid_edges: np.ndarray
    act_edges: np.ndarray
    act_slots: np.ndarray
    n_actuators: int
    n_robot_points: int
    n_robot_surface: int
    world_key: tuple
    # Surface cells made of FIXED voxels: (x, y, surface mask, object index, corner refs, box).
    # A corner ref is ("dyn", point id) for a pinned point of a dynamic object, or
    # ("static", index into static_pos) for a point of an all-fixed object.
    static_cells: list[tuple] = field(default_factory=list)
    static_pos: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    static_ranges: dict = field(default_factory=dict)  # all-fixed object name -> (lo, hi) in static_pos

    def object_range(self, name: str) -> tuple[int, int]:
        for i in self.dynamic:
            if self.objects[i].name == name:
                start = self.point_offset[name]
                return start, start + self.objects[i].n_points
        raise KeyError(name)


def _world_key(world: World) -> tuple:
    """Identity of the non-robot part of a world (instances with equal keys share a grid)."""
    return tuple(
        (o.name, o.x, o.y, o.structure.tobytes(), o.structure.shape, tuple(sorted(o.links)))
        for o in world.load_order() if not o.is_robot
    )


def build_instance(world: World) -> InstanceLayout:
    objects = build_world(world)
    robots = [i for i, o in enumerate(objects) if o.is_robot]
    if len(robots) != 1:
        raise ValueError(f"a task world needs exactly one robot, found {len(robots)}")
    dynamic = [i for i, o in enumerate(objects) if not np.all(o.voxel_type == FIXED)]
    offset, n = {}, 0
    for i in dynamic:
        offset[objects[i].name] = n
        n += objects[i].n_points
    pos0, fixed, springs, rest0, k, dvox, rigid = [], [], [], [], [], [], []
    s_off = 0
    static_cells = []
    for i in dynamic:
        o = objects[i]
        p_off = offset[o.name]
        pos0.append(o.pos)
        fixed.append(o.fixed)
        springs.append(o.springs + p_off)
        rest0.append(o.rest0)
        k.append(o.stiffness)
        for v in range(len(o.voxel_type)):
            if o.voxel_type[v] == RIGID:
                rigid.extend(int(e) + s_off for e in o.edges[v])  # top, right, bottom, left
            if not o.surface_mask[v]:
                continue
            ids = [int(c) + p_off for c in o.corners[v]]
            if o.voxel_type[v] == FIXED:
                static_cells.append((int(o.voxel_cell[v, 0]), int(o.voxel_cell[v, 1]), int(o.surface_mask[v]), i,
                                     [("dyn", c) for c in ids], _box(o.pos[o.corners[v]])))
            else:
                r, c = o.voxel_rc[v]
                dvox.append(ids + [int(o.surface_mask[v]), i, int(r), int(c)])
        s_off += len(o.springs)
    static_pos, s_base, static_ranges = [], 0, {}
    for i, o in enumerate(objects):
        if i in dynamic:
            continue
        static_pos.append(o.pos)
        static_ranges[o.name] = (s_base, s_base + o.n_points)
        for v in np.nonzero(o.surface_mask)[0]:
            static_cells.append((int(o.voxel_cell[v, 0]), int(o.voxel_cell[v, 1]), int(o.surface_mask[v]), i,
                                 [("static", int(c) + s_base) for c in o.corners[v]], _box(o.pos[o.corners[v]])))
        s_base += o.n_points
    robot = objects[robots[0]]
    act_ids, act_slots = actuated_edges(robot)
    return InstanceLayout(
        objects=objects,
        dynamic=dynamic,
        point_offset=offset,
        pos0=np.concatenate(pos0),
        fixed=np.concatenate(fixed),
        springs=np.concatenate(springs),
        rest0=np.concatenate(rest0),
        stiffness=np.concatenate(k),
        dyn_voxels=np.array(dvox, dtype=np.int32).reshape(-1, 8),
        rigid_edges=np.array(rigid, dtype=np.int32),
        act_edges=act_ids,  # robot is the first dynamic object: its spring ids need no offset
        act_slots=act_slots,
        n_actuators=actuator_count(robot.voxel_type),
        n_robot_points=robot.n_points,
        n_robot_surface=int(robot.is_surface.sum()),
        world_key=_world_key(world),
        static_cells=static_cells,
        static_pos=np.concatenate(static_pos) if static_pos else np.zeros((0, 2)),
        static_ranges=static_ranges,
    )


def _box(corners: np.ndarray) -> list[float]:
    return [float(corners[:, 0].min()), float(corners[:, 1].min()), float(corners[:, 0].max()),
            float(corners[:, 1].max())]


@dataclass
class Plan:
    """Column layout, capacities and the static-grid table shared by every row of a batch."""

    offsets: np.ndarray  # (N_REGIONS,) int32 column offsets of every region (index: Region)
    sizes: dict[str, int]  # region sizes (per instance)
    capacity: dict[str, int]  # NP, NS, NV, NR, NE, NA, NSTAT
    widths: tuple[int, int, int]  # columns of F, I, IO
    worlds: dict[tuple, int]  # world key -> index into the static grid table
    static_i: np.ndarray  # (W, GH, GW, 6) int32: mask, object, 4 encoded corner refs
    static_f: np.ndarray  # (W, GH, GW, 4) box of the cell (xmin, ymin, xmax, ymax)


@dataclass
class BatchArrays:
    """Packed per-instance rows (F_REGIONS, I_REGIONS, IO_REGIONS)."""

    F: np.ndarray  # (B, LF) float64: state, scratch and float constants
    I: np.ndarray  # (B, LI) int32: counts and topology
    IO: np.ndarray  # (B, LIO) float64: actions, live, status, snapshot
    plan: Plan

    @property
    def offsets(self) -> np.ndarray:
        return self.plan.offsets

    @property
    def capacity(self) -> dict[str, int]:
        return self.plan.capacity


def make_plan(instances: list[InstanceLayout]) -> Plan:
    """Capacities and static grids big enough for every given instance (and their worlds)."""
    worlds: dict[tuple, int] = {}
    cells_of: list[tuple] = []
    for inst in instances:
        if inst.world_key not in worlds:
            worlds[inst.world_key] = len(worlds)
            cells_of.append((inst.static_cells, inst.n_robot_points))
    gw = max([c[0] for cells, _ in cells_of for c in cells] + [0]) + 1
    gh = max([c[1] for cells, _ in cells_of for c in cells] + [0]) + 1
    # Corner refs are encoded so one grid serves every instance of a world: a point of an
    # all-fixed object is e >= 0, stored after the simulated points (id = NP + e); a pinned
    # point of a dynamic object is -2 - (id - robot points), decoded with the instance's
    # robot point count.
    static_i = np.zeros((len(cells_of), gh, gw, 6), dtype=np.int32)
    static_f = np.zeros((len(cells_of), gh, gw, 4), dtype=np.float64)
    for w, (cells, n_robot) in enumerate(cells_of):
        for x, y, mask, obj, refs, box in cells:
            static_i[w, y, x, 0] = mask
            static_i[w, y, x, 1] = obj
            static_i[w, y, x, 2:] = [e if kind == "static" else -2 - (e - n_robot) for kind, e in refs]
            static_f[w, y, x] = box
            # physics.grid_window leaves out cells more than GRID_MARGIN (1e-6 cells) past a box:
            # that needs every cell's box on its grid lines
            if np.abs(np.asarray(box) - CELL * np.array([x, y, x + 1, y + 1])).max() > 1e-9:
                raise ValueError(f"static cell ({x}, {y}) has box {box}, off its grid cell")

    cap = {
        "NP": max(len(i.pos0) for i in instances),
        "NS": max(len(i.springs) for i in instances),
        "NV": max(max(len(i.dyn_voxels) for i in instances), 1),
        "NR": max(max(len(i.rigid_edges) for i in instances), 1),
        "NE": max(max(len(i.act_edges) for i in instances), 1),
        "NA": max(i.n_actuators for i in instances),
        "NSTAT": max(len(i.static_pos) for i in instances),
    }
    np_, ns, nv = cap["NP"], cap["NS"], cap["NV"]
    sizes = {r: 2 * np_ for r in ("vel", "plast", "fc", "frc", "ps", "vs", "accp", "accv", "pos0",
                                  "snap_pos", "snap_vel")}
    sizes.update(pos=2 * (np_ + cap["NSTAT"]), vt=2 * (np_ + cap["NSTAT"]))  # static points ride along
    sizes.update(l0=ns, k=ns, goal=ns, rest=ns, bbox=4 * nv, cnt=N_COUNTS, fixed=np_, sab=2 * ns,
                 dv=8 * nv, rigid=cap["NR"], act=3 * cap["NE"], actions=cap["NA"], live=1, status=1, done=1)
    offsets = np.zeros(N_REGIONS, dtype=np.int32)
    widths = []
    for group in (F_REGIONS, I_REGIONS, IO_REGIONS):
        col = 0
        for name in group:
            offsets[Region[name]] = col
            col += sizes[name]
        widths.append(col)
    return Plan(offsets, sizes, cap, tuple(widths), worlds, static_i, static_f)


def count_row(plan: Plan, inst: InstanceLayout) -> np.ndarray:
    """The instance's counts region (Count's columns) under ``plan``."""
    row = np.zeros(N_COUNTS, dtype=np.int32)
    row[Count.n_points] = len(inst.pos0)
    row[Count.n_springs] = len(inst.springs)
    row[Count.n_dyn_voxels] = len(inst.dyn_voxels)
    row[Count.n_robot_surface] = inst.n_robot_surface
    row[Count.n_rigid_edges] = len(inst.rigid_edges)
    row[Count.n_act_edges] = len(inst.act_edges)
    row[Count.n_actuators] = inst.n_actuators
    row[Count.world] = plan.worlds[inst.world_key]
    row[Count.n_robot_points] = inst.n_robot_points
    row[Count.np_capacity] = plan.capacity["NP"]
    return row


def pack_rows(plan: Plan, instances: list[InstanceLayout]) -> tuple[np.ndarray, np.ndarray]:
    """F and I rows of the given instances under an existing plan."""
    cap = plan.capacity
    np_ = cap["NP"]
    F = np.zeros((len(instances), plan.widths[0]))
    I = np.zeros((len(instances), plan.widths[1]), dtype=np.int32)

    def put(arr, name, b, values):
        o = plan.offsets[Region[name]]
        flat = np.asarray(values).ravel()
        if len(flat) > plan.sizes[name]:
            raise ValueError(f"instance {b} does not fit the batch's {name} capacity")
        arr[b, o: o + len(flat)] = flat

    for b, inst in enumerate(instances):
        if inst.world_key not in plan.worlds:
            raise ValueError("instance world was not reserved when the batch was built")
        put(I, "cnt", b, count_row(plan, inst))
        put(F, "pos0", b, inst.pos0)
        o = plan.offsets[Region.pos] + 2 * np_
        F[b, o: o + 2 * len(inst.static_pos)] = inst.static_pos.ravel()
        put(F, "l0", b, inst.rest0)
        put(F, "k", b, inst.stiffness)
        put(I, "fixed", b, inst.fixed.astype(np.int32))
        put(I, "sab", b, inst.springs)
        put(I, "dv", b, inst.dyn_voxels)
        put(I, "rigid", b, inst.rigid_edges)
        put(I, "act", b, np.concatenate([inst.act_edges[:, None], inst.act_slots], axis=1))
    return F, I


def pack(instances: list[InstanceLayout], reserve: list[InstanceLayout] = ()) -> BatchArrays:
    """Rows for ``instances``; ``reserve`` widens capacities and grids for later replacements."""
    plan = make_plan(list(instances) + list(reserve))
    F, I = pack_rows(plan, instances)
    return BatchArrays(F, I, np.zeros((len(instances), plan.widths[2])), plan)
