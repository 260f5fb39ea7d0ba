"""Lane layout: blocks of LANES instances sharing one dense padded 5x5 topology.

Every point, spring and voxel a body of at most 5x5 voxels can have exists once in the dense
topology (a 6x6 lattice of points, 110 springs, 25 voxel slots); an instance uses the subset
its body has, marked by per-lane masks. Because the topology is the same for every lane, the
kernel reads the same indices for the LANES instances of a block and does each operation on
a LANES-wide vector (one instance per SIMD lane).

Bit-identity with the packed kernel: the packed kernel adds the springs' forces on a point in
the order of the body's spring ids. Diagonals always come after the edges and in a fixed order
(voxel scan order), but the order of a point's up to four edges depends on which of the four
voxels around it exist. Each lane therefore carries, per point, the order of its edges (``edge_order``)
and the kernel sums them in that order with selects: the same additions in the same order as the
packed kernel, so the same bits.

Two voxels that touch only at a corner (their common neighbours empty) do not share that
corner's point in EvoGym: such an inner lattice node has two points. Each of the 16 inner nodes
therefore has a twin point slot, and per lane every spring end and voxel corner says whether it
uses the node's point or its twin (a select on the position, the same in all other respects).

An instance fits when its only simulated object is the robot and the robot fits in 5x5;
everything else in its world must be all-fixed (static terrain). ``lane_of`` returns None for
the others, which run in the packed layout.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from ..body import RIGID, VOXEL_SIZE
from .layout import N_COUNTS, Count, InstanceLayout, Plan, count_row

LANES = 8  # two AVX2 vectors per value: per-block overhead (indices, masks, branches) is shared by 8
SIDE = 5  # voxels per side
NODES = (SIDE + 1) ** 2  # 36 lattice nodes
INNER = [r * (SIDE + 1) + c for r in range(1, SIDE) for c in range(1, SIDE)]
NPTS = NODES + len(INNER)  # point slots: a point per node, then a twin per inner node
TWIN = np.full(NODES, -1, dtype=np.int32)
TWIN[INNER] = NODES + np.arange(len(INNER))
PNODE = np.concatenate([np.arange(NODES), INNER]).astype(np.int32)  # point slot -> its node
NVOX = SIDE * SIDE  # 25 voxel slots
# The edges (0 up, 1 left, 2 right, 3 down) that can come k-th in a point's spring order: EvoGym
# builds a body's springs voxel by voxel, so of 4! orders only 11 occur (counted over random
# bodies); the kernel's node_sum selects each position's edge among these only, and adds the
# first two unmasked (a point in use is a voxel corner: it has two edges at least).
EDGE_CODES = ((1, 2), (0, 3), (2, 3, 1), (3, 2))
MAX_ACT = 60  # every edge of the lattice at most (30 horizontal + 30 vertical)


def node(r: int, c: int) -> int:
    return r * (SIDE + 1) + c


def _dense_springs() -> tuple[np.ndarray, dict, np.ndarray]:
    """Dense springs (a, b), their index by unordered node pair, and voxel edges (T, R, B, L)."""
    ab = []
    for r in range(SIDE + 1):  # horizontal edges
        for c in range(SIDE):
            ab.append((node(r, c), node(r, c + 1)))
    for r in range(SIDE):  # vertical edges
        for c in range(SIDE + 1):
            ab.append((node(r, c), node(r + 1, c)))
    for r in range(SIDE):  # diagonals: TR-BL then TL-BR of every voxel
        for c in range(SIDE):
            ab.append((node(r, c + 1), node(r + 1, c)))
            ab.append((node(r, c), node(r + 1, c + 1)))
    ab = np.array(ab, dtype=np.int32)
    index = {frozenset((int(a), int(b))): s for s, (a, b) in enumerate(ab)}
    edges = np.zeros((NVOX, 4), dtype=np.int32)
    for r in range(SIDE):
        for c in range(SIDE):
            tl, tr, br, bl = node(r, c), node(r, c + 1), node(r + 1, c + 1), node(r + 1, c)
            edges[r * SIDE + c] = [index[frozenset(p)] for p in ((tl, tr), (tr, br), (bl, br), (tl, bl))]
    return ab, index, edges


SPRINGS, SPRING_INDEX, VOXEL_EDGES = _dense_springs()
NSPR = len(SPRINGS)  # 110
VOXEL_CORNERS = np.array([[node(r, c), node(r, c + 1), node(r + 1, c + 1), node(r + 1, c)]
                          for r in range(SIDE) for c in range(SIDE)], dtype=np.int32)


def _incidence() -> tuple[np.ndarray, np.ndarray]:
    """Per node: dense ids of [up, left, right, down, diag NW, NE, SW, SE] (-1 if outside) and
    the sign of each spring's force on the node (-1: node is the spring's a, +1: its b)."""
    inc = np.full((NODES, 8), -1, dtype=np.int32)
    sgn = np.zeros((NODES, 8), dtype=np.int32)
    for r in range(SIDE + 1):
        for c in range(SIDE + 1):
            n = node(r, c)
            cands = [
                (r - 1, c) if r > 0 else None, (r, c - 1) if c > 0 else None,
                (r, c + 1) if c < SIDE else None, (r + 1, c) if r < SIDE else None,
                (r - 1, c - 1) if r > 0 and c > 0 else None, (r - 1, c + 1) if r > 0 and c < SIDE else None,
                (r + 1, c - 1) if r < SIDE and c > 0 else None, (r + 1, c + 1) if r < SIDE and c < SIDE else None,
            ]
            for k, other in enumerate(cands):
                if other is None:
                    continue
                s = SPRING_INDEX[frozenset((n, node(*other)))]
                inc[n, k] = s
                sgn[n, k] = -1 if SPRINGS[s, 0] == n else 1
    return inc, sgn


INCIDENT, INCIDENT_SIGN = _incidence()
# The sign depends only on the incidence slot (a node is the second end of its up, left, NW and
# NE springs, the first of the others), so the kernel has it as a compile-time constant.
EDGE_SIGNS = (1, 1, -1, -1, 1, 1, -1, -1)
if not all(set(INCIDENT_SIGN[INCIDENT[:, k] >= 0, k].tolist()) == {EDGE_SIGNS[k]} for k in range(8)):
    raise RuntimeError("the dense topology's spring signs are not EDGE_SIGNS")


# The dense topology, the same in every lane and block (the int32 table the kernels read as T,
# one field): region -> its array, in table order; offsets in Topo.
TOPOLOGY = {
    "spring_ends": SPRINGS,  # (NSPR, 2) the two nodes of every dense spring
    "voxel_corners": VOXEL_CORNERS,  # (NVOX, 4) the TL, TR, BR, BL nodes of every voxel slot
    "voxel_edges": VOXEL_EDGES,  # (NVOX, 4) the springs of its top, right, bottom, left edges
    "incident": INCIDENT,  # (NODES, 8) a node's springs: up, left, right, down, NW, NE, SW, SE (-1: none)
    "incident_sign": INCIDENT_SIGN,  # (NODES, 8) -1 where the node is the spring's first end, +1 second
    "twin": TWIN,  # (NODES,) an inner node's twin point slot (-1: none)
    "slot_node": PNODE,  # (NPTS,) the node of every point slot
}


def _offsets(name: str, sizes: dict[str, int]) -> tuple[type[IntEnum], int]:
    """The regions' column offsets as an IntEnum (members named as the regions), and the width."""
    cols, col = [], 0
    for region, n in sizes.items():
        cols.append((region, col))
        col += n
    return IntEnum(name, cols), col


Topo, TOPOLOGY_SIZE = _offsets("Topo", {k: v.size for k, v in TOPOLOGY.items()})


def topology_table() -> np.ndarray:
    """The uniform (all lanes, all blocks) topology as one int32 array; offsets in Topo."""
    return np.concatenate([a.ravel() for a in TOPOLOGY.values()]).astype(np.int32)


# Per-lane float regions (one LANES-vector per entry), fixed offsets (LaneF).
# Regions from "fc" up to "pos0" are per-substep scratch: a launch neither copies them into its
# scratch slots nor back.
F_SIZES = {
    "pos": 2 * NPTS,  # x, y of every point slot
    "vel": 2 * NPTS,  # velocities (RK4 state)
    "vt": 2 * NPTS,  # finite-difference ("true") velocities of the last substep: what contacts read
    "plast": 2 * NPTS,  # positions at the end of the previous substep (for vt)
    "fc": 2 * NPTS,  # contact forces of this substep, frozen through RK4
    "ps": 2 * NPTS,  # RK4 stage positions
    "vs": 2 * NPTS,  # RK4 stage velocities
    "accp": 2 * NPTS,  # RK4 accumulated position increments
    "accv": 2 * NPTS,  # RK4 accumulated velocity increments
    "corners": 8 * NVOX,  # each voxel slot's corner positions, gathered once per substep (boxes, pair tests)
    "pos0": 2 * NPTS,  # initial positions (absent slots: their lattice positions)
    "l0": NSPR,  # springs' rest lengths at rest (absent springs: 1)
    "k": NSPR,  # springs' stiffness (absent springs: 0)
    "goal": NSPR,  # springs' goal lengths (actuation)
    "rest": NSPR,  # springs' current rest lengths
    "spring_force": 2 * NSPR,  # every spring's force, or strain correction, before the per-point sums
    "bbox": 4 * NVOX,  # voxel slots' boxes (xmin, ymin, xmax, ymax), start of the substep
    # the lowest bottom and highest top of the lane's static-terrain cells (a voxel box outside
    # that band meets no cell; +inf / -inf: no terrain)
    "terrain_band": 2,
}
# Per-lane int regions, fixed offsets (LaneI).
I_SIZES = {
    "edge_order": 4 * NPTS,  # per point slot its edges (0 up, 1 left, 2 right, 3 down) in spring order, -1 after
    "diagonals": 4 * NPTS,  # per point slot: which of its diagonals (NW, NE, SW, SE) the body has
    "spring_twin": 2 * NSPR,  # per spring end: 1 where it uses its node's twin point
    "corner_twin": 4 * NVOX,  # per voxel corner: 1 where it uses its node's twin point
    "surface": NVOX,  # per voxel slot: its surface-edge mask (0: no surface voxel there)
    "rigid": NVOX,  # per voxel slot: 1 if rigid
    "point_used": NPTS,  # per point slot: 1 if the body has it
    "spring_used": NSPR,  # per dense spring: 1 if the body has it
    "cnt": N_COUNTS,  # the counts, layout.Count's columns (as the packed row's)
    "body_slot": NPTS,  # body point id -> its point slot
    "act": 3 * MAX_ACT,  # per actuated spring: its dense id and its one or two action columns (-1: none)
}
LaneF, LANE_F_WIDTH = _offsets("LaneF", F_SIZES)
LaneI, LANE_I_WIDTH = _offsets("LaneI", I_SIZES)


@dataclass
class Lane:
    """One instance in lane form (unpadded numpy rows of the F and I regions)."""

    f: dict[str, np.ndarray]
    i: dict[str, np.ndarray]
    static_pos: np.ndarray


def lane_of(inst: InstanceLayout, plan: Plan) -> Lane | None:
    """The instance in lane form, or None when it does not fit the dense topology."""
    if len(inst.dynamic) != 1 or inst.world_key not in plan.worlds:
        return None
    robot = inst.objects[inst.dynamic[0]]
    if not robot.is_robot or robot.voxel_rc[:, 0].max() >= SIDE or robot.voxel_rc[:, 1].max() >= SIDE:
        return None
    if robot.fixed.any():
        return None
    n_pts = robot.n_points
    bslot = np.full(n_pts, -1, dtype=np.int64)  # body point -> point slot
    owner: dict[int, int] = {}  # point slot -> body point
    ctw = np.zeros((NVOX, 4), dtype=np.int32)
    for (r, c), cs in zip(robot.voxel_rc, robot.corners):
        v = int(r) * SIDE + int(c)
        for k_, (p, nd) in enumerate(zip(cs, VOXEL_CORNERS[v])):
            if bslot[p] < 0:
                slot = int(nd) if int(nd) not in owner else int(TWIN[nd])
                if slot < 0 or slot in owner:
                    return None
                owner[slot] = int(p)
                bslot[p] = slot
            if PNODE[bslot[p]] != nd:
                return None
            ctw[v, k_] = int(bslot[p] >= NODES)
    pos0 = np.zeros((NPTS, 2))
    for sl in range(NPTS):  # absent slots: lattice positions (never moved, never read)
        r, c = divmod(int(PNODE[sl]), SIDE + 1)
        pos0[sl] = (c * VOXEL_SIZE, -r * VOXEL_SIZE)
    pos0[bslot] = robot.pos
    pm = np.zeros(NPTS, dtype=np.int32)
    pm[bslot] = 1
    dense = np.array([SPRING_INDEX.get(frozenset((int(PNODE[bslot[a]]), int(PNODE[bslot[b]]))), -1)
                      for a, b in robot.springs])
    if (dense < 0).any() or len(set(dense.tolist())) != len(dense):
        return None
    sm = np.zeros(NSPR, dtype=np.int32)
    sm[dense] = 1
    stw = np.zeros((NSPR, 2), dtype=np.int32)
    end_slot = np.zeros((NSPR, 2), dtype=np.int64)
    for (a, b), s in zip(robot.springs, dense):
        for end in range(2):
            slot = next(int(bslot[p]) for p in (a, b) if PNODE[bslot[p]] == SPRINGS[s, end])
            end_slot[s, end] = slot
            stw[s, end] = int(slot >= NODES)
    l0 = np.ones(NSPR)
    k = np.zeros(NSPR)
    l0[dense] = robot.rest0
    k[dense] = robot.stiffness
    # The order in which the packed kernel adds each point's springs (body spring id order).
    body_id = np.full(NSPR, -1)
    body_id[dense] = np.arange(len(dense))
    ecode = np.full((NPTS, 4), -1, dtype=np.int32)
    dm = np.zeros((NPTS, 4), dtype=np.int32)
    for sl in range(NPTS):
        if not pm[sl]:
            continue
        nd = int(PNODE[sl])
        inc = [(int(body_id[s]), k_) for k_, s in enumerate(INCIDENT[nd])
               if s >= 0 and body_id[s] >= 0 and sl in end_slot[s]]
        order = [k_ for _, k_ in sorted(inc)]
        edges = [k_ for k_ in order if k_ < 4]
        diags = [k_ for k_ in order if k_ >= 4]
        if order != edges + sorted(diags):
            return None  # not the order the kernel assumes (edges, then diagonals NW, NE, SW, SE)
        if len(edges) < 2 or any(e not in EDGE_CODES[k_] for k_, e in enumerate(edges)):
            return None  # an edge order simd_kernels.node_sum does not select from
        ecode[sl, : len(edges)] = edges
        dm[sl, [k_ - 4 for k_ in diags]] = 1
    vsm = np.zeros(NVOX, dtype=np.int32)
    vrig = np.zeros(NVOX, dtype=np.int32)
    for v, (r, c) in enumerate(robot.voxel_rc):
        slot = int(r) * SIDE + int(c)
        vsm[slot] = robot.surface_mask[v]
        vrig[slot] = robot.voxel_type[v] == RIGID
    # Robot surface voxels must be the instance's dynamic voxels in slot order.
    dv = inst.dyn_voxels
    slots = [int(r) * SIDE + int(c) for r, c in dv[:, 6:8]]
    if slots != sorted(slots) or len(slots) != int((vsm != 0).sum()):
        return None
    for cell in inst.static_cells:
        if any(kind != "static" for kind, _ in cell[4]):
            return None
    act = np.full((MAX_ACT, 3), -1, dtype=np.int32)
    act[: len(inst.act_edges), 0] = dense[inst.act_edges]
    act[: len(inst.act_edges), 1:] = inst.act_slots
    bn = np.zeros(NPTS, dtype=np.int32)
    bn[:n_pts] = bslot
    return Lane(
        f={"pos0": pos0.ravel(), "l0": l0, "k": k},
        i={"edge_order": ecode.ravel(), "diagonals": dm.ravel(), "spring_twin": stw.ravel(),
           "corner_twin": ctw.ravel(), "surface": vsm, "rigid": vrig, "point_used": pm, "spring_used": sm,
           "cnt": count_row(plan, inst), "body_slot": bn, "act": act.ravel()},
        static_pos=inst.static_pos,
    )


def pack_lanes(lanes: list[Lane], n_static: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Block arrays F (NB, WF, LANES), I (NB, WI, LANES), S (NB, 2*n_static, LANES).

    Lanes beyond the batch (the last block's padding) have every mask zero and are never live.
    """
    nb = (len(lanes) + LANES - 1) // LANES
    F = np.zeros((nb, LANE_F_WIDTH, LANES))
    I = np.zeros((nb, LANE_I_WIDTH, LANES), dtype=np.int32)
    S = np.zeros((nb, max(2 * n_static, 1), LANES))
    F[:, LaneF.l0: LaneF.l0 + NSPR, :] = 1.0
    for idx, lane in enumerate(lanes):
        put_lane(F, I, S, idx, lane)
    return F, I, S


def put_lane(F: np.ndarray, I: np.ndarray, S: np.ndarray, idx: int, lane: Lane) -> None:
    b, ln = divmod(idx, LANES)
    for name, v in lane.f.items():
        F[b, LaneF[name]: LaneF[name] + len(v), ln] = v
    for name, v in lane.i.items():
        I[b, LaneI[name]: LaneI[name] + len(v), ln] = v
    sp = lane.static_pos.ravel()
    if len(sp) > S.shape[1]:
        raise ValueError("instance does not fit the batch's static point capacity")
    S[b, :, ln] = 0.0
    S[b, : len(sp), ln] = sp


def put_terrain_band(F: np.ndarray, I: np.ndarray, static_i: np.ndarray, static_f: np.ndarray) -> None:
    """Fill every lane's "terrain_band": the lowest bottom and highest top of its world's occupied
    static cells (``static_i``/``static_f``: layout.Plan's (W, GH, GW, ...) grid)."""
    occ = static_i[..., 0] != 0
    lo = np.where(occ, static_f[..., 1], np.inf).reshape(len(occ), -1).min(axis=1)
    hi = np.where(occ, static_f[..., 3], -np.inf).reshape(len(occ), -1).max(axis=1)
    world = I[:, LaneI.cnt + Count.world, :]
    F[:, LaneF.terrain_band, :] = lo[world]
    F[:, LaneF.terrain_band + 1, :] = hi[world]
