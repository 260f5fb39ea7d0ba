"""Voxels to point masses and springs, exactly as EvoGym builds them (docs/evogym-physics.md §2).

Everything here mirrors EvoGym's ObjectCreator so that point indices (hence observation
order), spring constants and the floating-point initial positions are identical:
positions are computed as ``X*0.1 + c*0.1`` and ``(Y*0.1 + H*0.1) - r*0.1`` like the C++.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..body import EMPTY, FIXED, H_ACT, RIGID, SOFT, V_ACT, VOXEL_SIZE
from .world import World, WorldObject

CELL = VOXEL_SIZE  # the short name the geometry below reads
DIAG_L0 = math.sqrt(CELL * CELL + CELL * CELL)

# Spring constants (ObjectCreator.h): main = boundary edges, struct = diagonals.
K_RIGID_MAIN = 300000000.0 / 3.5
K_RIGID_STRUCT = K_RIGID_MAIN / 2.0
K_ACT_MAIN = 300000000.0 / 5
K_ACT_STRUCT = K_ACT_MAIN / 2.0
K_SOFT_MAIN = 300000000.0 / 6
K_SOFT_STRUCT = K_SOFT_MAIN / 4.0

# Corner order used for geometry (TL, TR, BR, BL) and edge order (top, right, bottom, left).
TL, TR, BR, BL = 0, 1, 2, 3
TOP, RIGHT, BOTTOM, LEFT = 0, 1, 2, 3


@dataclass
class ObjectMechanics:
    """Points, springs and voxels of one object, with object-local indices."""

    name: str
    is_robot: bool
    pos: np.ndarray  # (n_points, 2) float64
    fixed: np.ndarray  # (n_points,) bool
    springs: np.ndarray  # (n_springs, 2) int32, oriented: surface edges have outward left normals
    rest0: np.ndarray  # (n_springs,) L0
    stiffness: np.ndarray  # (n_springs,) k
    voxel_type: np.ndarray  # (n_voxels,) int8, in scan order (top row first)
    voxel_rc: np.ndarray  # (n_voxels, 2) structure (row, col)
    voxel_cell: np.ndarray  # (n_voxels, 2) world grid cell (x, y)
    corners: np.ndarray  # (n_voxels, 4) point ids (TL, TR, BR, BL)
    edges: np.ndarray  # (n_voxels, 4) spring ids (top, right, bottom, left)
    surface_mask: np.ndarray  # (n_voxels,) int: bit e set if edge e is a surface edge
    structure_width: int

    @property
    def is_surface(self) -> np.ndarray:
        return self.surface_mask != 0

    @property
    def n_points(self) -> int:
        return len(self.pos)


def build_object(obj: WorldObject) -> ObjectMechanics:
    s = obj.structure
    h, w = s.shape
    links = obj.links

    def linked(r: int, c: int, rr: int, cc: int) -> bool:
        if not (0 <= rr < h and 0 <= cc < w) or s[rr, cc] == EMPTY or s[r, c] == EMPTY:
            return False
        a, b = r * w + c, rr * w + cc
        return (min(a, b), max(a, b)) in links

    start_x, start_y = obj.x * CELL, obj.y * CELL
    max_y = start_y + h * CELL
    pos: list[tuple[float, float]] = []
    springs: list[list[int]] = []
    rest0: list[float] = []
    k: list[float] = []
    corner = {}  # (r, c) -> [TL, TR, BR, BL]
    edge = {}  # (r, c) -> [top, right, bottom, left]

    def point(x: float, y: float) -> int:
        pos.append((x, y))
        return len(pos) - 1

    def spring(a: int, b: int, l0: float, kk: float) -> int:
        springs.append([a, b])
        rest0.append(l0)
        k.append(kk)
        return len(springs) - 1

    order = [(r, c) for r in range(h) for c in range(w) if s[r, c] != EMPTY]
    for r, c in order:
        top = (r - 1, c) if linked(r, c, r - 1, c) else None
        left = (r, c - 1) if linked(r, c, r, c - 1) else None
        # Diagonal neighbours share a corner only through a linked cardinal neighbour.
        top_left = (r - 1, c - 1) if (top and linked(r - 1, c, r - 1, c - 1)) or (
            left and linked(r, c - 1, r - 1, c - 1)) else None
        right_linked = linked(r, c, r, c + 1)
        top_right = (r - 1, c + 1) if (top and linked(r - 1, c, r - 1, c + 1)) or (
            right_linked and linked(r, c + 1, r - 1, c + 1)) else None
        cs = [-1, -1, -1, -1]
        # TL: from top's BL, left's TR, or top-left's BR (later assignments win, as in C++).
        if top in corner:
            cs[TL] = corner[top][BL]
        if left in corner:
            cs[TL] = corner[left][TR]
        if top_left in corner:
            cs[TL] = corner[top_left][BR]
        if cs[TL] < 0:
            cs[TL] = point(start_x + c * CELL, max_y - r * CELL)
        if top in corner:
            cs[TR] = corner[top][BR]
        if top_right in corner:
            cs[TR] = corner[top_right][BL]
        if cs[TR] < 0:
            cs[TR] = point(start_x + (c + 1) * CELL, max_y - r * CELL)
        if left in corner:
            cs[BL] = corner[left][BR]
        if cs[BL] < 0:
            cs[BL] = point(start_x + c * CELL, max_y - (r + 1) * CELL)
        cs[BR] = point(start_x + (c + 1) * CELL, max_y - (r + 1) * CELL)
        corner[(r, c)] = cs
        es = [-1, -1, -1, -1]
        es[TOP] = edge[top][BOTTOM] if top in edge else spring(cs[TL], cs[TR], abs(CELL), K_RIGID_MAIN)
        es[BOTTOM] = spring(cs[BL], cs[BR], abs(CELL), K_RIGID_MAIN)
        es[LEFT] = edge[left][RIGHT] if left in edge else spring(cs[TL], cs[BL], abs(CELL), K_RIGID_MAIN)
        es[RIGHT] = spring(cs[TR], cs[BR], abs(CELL), K_RIGID_MAIN)
        edge[(r, c)] = es

    # Second pass: diagonals, and soft/actuator voxels overwrite their boundary constants.
    for r, c in order:
        t = s[r, c]
        cs, es = corner[(r, c)], edge[(r, c)]
        if t in (RIGID, FIXED):
            main, struct = None, K_RIGID_STRUCT
        elif t == SOFT:
            main, struct = K_SOFT_MAIN, K_SOFT_STRUCT
        else:
            main, struct = K_ACT_MAIN, K_ACT_STRUCT
        if main is not None:
            for e in es:
                k[e] = main
        spring(cs[TR], cs[BL], DIAG_L0, struct)
        spring(cs[TL], cs[BR], DIAG_L0, struct)

    fixed = np.zeros(len(pos), dtype=bool)
    for r, c in order:
        if s[r, c] == FIXED:
            fixed[corner[(r, c)]] = True

    # Surface edges, oriented so that the left normal (-dy, dx) points out of the voxel.
    springs_arr = np.array(springs, dtype=np.int32).reshape(-1, 2)
    masks = []
    for r, c in order:
        mask = 0
        for e, (rr, cc) in enumerate(((r - 1, c), (r, c + 1), (r + 1, c), (r, c - 1))):
            if not linked(r, c, rr, cc):
                mask |= 1 << e
        masks.append(mask)
        es = edge[(r, c)]
        # Creation orientation: top TL->TR, right TR->BR, bottom BL->BR, left TL->BL;
        # bottom and left point the wrong way for an outward left normal and are swapped.
        for e in (BOTTOM, LEFT):
            if mask & (1 << e):
                springs_arr[es[e]] = springs_arr[es[e]][::-1]

    return ObjectMechanics(
        name=obj.name,
        is_robot=obj.is_robot,
        pos=np.array(pos, dtype=np.float64).reshape(-1, 2),
        fixed=fixed,
        springs=springs_arr,
        rest0=np.array(rest0, dtype=np.float64),
        stiffness=np.array(k, dtype=np.float64),
        voxel_type=np.array([s[r, c] for r, c in order], dtype=np.int8),
        voxel_rc=np.array(order, dtype=np.int32).reshape(-1, 2),
        voxel_cell=np.array([(obj.x + c, obj.y + h - 1 - r) for r, c in order], dtype=np.int32).reshape(-1, 2),
        corners=np.array([corner[o] for o in order], dtype=np.int32).reshape(-1, 4),
        edges=np.array([edge[o] for o in order], dtype=np.int32).reshape(-1, 4),
        surface_mask=np.array(masks, dtype=np.int32),
        structure_width=w,
    )


def actuated_edges(obj: ObjectMechanics) -> tuple[np.ndarray, np.ndarray]:
    """Per actuated spring: (spring id, [actuator slot, actuator slot or -1]).

    Actuator slots follow the row-major order of actuator voxels (the env's action order).
    H_ACT drives its top and bottom edges, V_ACT its left and right edges; an edge driven by
    two actuators uses their mean (spec §4).
    """
    drivers: dict[int, list[int]] = {}
    slot = 0
    order = np.lexsort((obj.voxel_rc[:, 1], obj.voxel_rc[:, 0]))  # already scan order
    for v in order:
        t = obj.voxel_type[v]
        if t not in (H_ACT, V_ACT):
            continue
        sides = (TOP, BOTTOM) if t == H_ACT else (LEFT, RIGHT)
        for side in sides:
            drivers.setdefault(int(obj.edges[v, side]), []).append(slot)
        slot += 1
    ids = np.array(sorted(drivers), dtype=np.int32)
    slots = np.full((len(ids), 2), -1, dtype=np.int32)
    for i, e in enumerate(ids):
        d = drivers[int(e)]
        slots[i, : len(d)] = d
    return ids, slots


def build_world(world: World) -> list[ObjectMechanics]:
    """Mechanics of every object in EvoSim's load order (robots first, then by name)."""
    return [build_object(o) for o in world.load_order()]

