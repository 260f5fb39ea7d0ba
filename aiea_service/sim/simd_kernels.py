"""Taichi kernels of the lane layout (simd_layout): LANES instances per SIMD vector.

The parallel loop runs over blocks; inside a block every physics phase reads the same dense
topology indices for all lanes and works on ``LANES``-wide vectors (Taichi's CPU backend turns
element-wise math on ``ti.Vector`` values into ``<4 x double>`` instructions, two per 8-lane
value; it does not vectorise across loop iterations). Where lanes differ, masks and ``ti.select`` keep each
lane's own result; nothing ever combines two lanes' values, so a lane's trajectory is the same
whatever its companions, and it is bit-for-bit the packed kernel's (same operations, same
order: every phase's arithmetic is physics.py's, called here on lane vectors; see simd_layout for
the spring order).

What stays scalar per lane, inside the block: the contact resolution once a corner is found
inside another voxel (a rare, data-dependent edge search), the static-terrain cells near each
voxel (a data-dependent grid window), actuation and the output copies (once per env step).
"""


import taichi as ti

from . import kernels as K
from . import physics as P
from .kernels import OK, UNSTABLE
from .layout import Count
from .physics import mat42
from .simd_layout import (
    EDGE_SIGNS,
    LANE_F_WIDTH,
    LANE_I_WIDTH,
    LANES,
    NODES,
    NPTS,
    NSPR,
    NVOX,
    SIDE,
    LaneF,
    LaneI,
    Topo,
    topology_table,
)

vec = ti.types.vector(LANES, ti.f64)
ivec = ti.types.vector(LANES, ti.i32)
vec2 = K.vec2
ivec4 = K.ivec4


# Scratch slots in Taichi fields: stores to an ndarray make LLVM reload the array's pointer
# and shape (no alias information) and so split every vector store into four scalar ones,
# which undoes the vectorisation; field stores keep <4 x double> (docs/throughput.md). A launch
# copies its blocks in, steps them, and copies their state out, MAX_BLOCKS blocks per launch.
MAX_BLOCKS = 64
# A launch has at most MAX_BLOCKS blocks, too few for Taichi to use a second thread (kernels.
# THREAD_GRAIN): the block loop runs over THREAD_GRAIN indices per block, each block at the first
# of its own.
THREAD_GRAIN = K.THREAD_GRAIN
# The scratch fields SF (floats) and SI (ints) and the topology table ST, allocated by
# allocate_fields. The kernels read them as module globals, which Taichi looks up when it
# compiles a kernel, so they must exist before the first lane kernel runs, not at import.
SF = SI = ST = None


def allocate_fields() -> None:
    """Allocate the lanes' fields, once per process (the lane backend's constructor calls it).

    Fields need Taichi initialised (kernels.init) and work only on the thread that did it."""
    global SF, SI, ST
    if ST is not None:
        return
    if not K.on_init_thread():
        raise RuntimeError("the lane layout's fields need the thread that initialised Taichi")
    SF = ti.Vector.field(LANES, ti.f64, shape=(MAX_BLOCKS, LANE_F_WIDTH))
    SI = ti.Vector.field(LANES, ti.i32, shape=(MAX_BLOCKS, LANE_I_WIDTH))
    table = topology_table()
    ST = ti.field(ti.i32, shape=len(table))
    ST.from_numpy(table)


@ti.func
def some(m) -> ti.i32:
    """Any lane of mask m set, as a max over the lanes. Taichi's ``m.any()`` is an or-chain that
    LLVM turns into a branch per lane, and it then computes the mask lane by lane inside those
    branches, in odd vector widths: the pair loop of the contacts ran about 1.3x slower with it
    (docs/throughput.md, "Mask tests and the pair filter")."""
    return ti.select(m != 0, 1, 0).max() != 0


@ti.func
def lpos(F: ti.template(), S: ti.template(), b: ti.i32, sb: ti.i32, ln: ti.i32, pid: ti.i32) -> vec2:
    # b: the block's scratch slot (F); sb: the block itself (S, the static points, is not copied)
    """Position of point pid in lane ln: a point slot (< NPTS) or a static terrain point."""
    out = vec2(0.0, 0.0)
    if pid < NPTS:
        out = vec2(F[b, LaneF.pos + 2 * pid][ln], F[b, LaneF.pos + 2 * pid + 1][ln])
    else:
        q = pid - NPTS
        out = vec2(S[sb, 2 * q][ln], S[sb, 2 * q + 1][ln])
    return out


@ti.func
def lvt(F: ti.template(), b: ti.i32, ln: ti.i32, pid: ti.i32) -> vec2:
    out = vec2(0.0, 0.0)  # static points never move
    if pid < NPTS:
        out = vec2(F[b, LaneF.vt + 2 * pid][ln], F[b, LaneF.vt + 2 * pid + 1][ln])
    return out


@ti.func
def ladd(F: ti.template(), b: ti.i32, ln: ti.i32, pid: ti.i32, v: vec2):
    F[b, LaneF.fc + 2 * pid][ln] += v[0]
    F[b, LaneF.fc + 2 * pid + 1][ln] += v[1]


@ti.func
def lane_corners(F: ti.template(), S: ti.template(), b: ti.i32, sb: ti.i32, ln: ti.i32, ids: ivec4) -> mat42:
    out = mat42(0.0)
    for c in ti.static(range(4)):
        q = lpos(F, S, b, sb, ln, ids[c])
        out[c, 0] = q[0]
        out[c, 1] = q[1]
    return out


@ti.func
def corner_force(F: ti.template(), b: ti.i32, ln: ti.i32, ci: ti.i32, mc: mat42, rc: mat42, mid: ivec4, rid: ivec4,
                 mmask: ti.i32, rmask: ti.i32, w: ti.f64):
    """The packed kernel's resolve_pair after 'corner ci of M is inside R', for one lane (mc, rc:
    the voxels' corner positions in that lane)."""
    best, best_d = P.crossed_edge(mc, rc, ci, mmask, rmask)
    if best >= 0:
        pid = mid[ci]
        pa = rid[best]
        pb = rid[(best + 1) % 4]
        fp, fa, fb = P.contact_forces(P.corner(mc, ci), P.corner(rc, best), P.corner(rc, (best + 1) % 4),
                                      lvt(F, b, ln, pid), lvt(F, b, ln, pa), lvt(F, b, ln, pb), best_d, w)
        if pid < NPTS:
            ladd(F, b, ln, pid, fp)
        if pa < NPTS:
            ladd(F, b, ln, pa, fa)
        if pb < NPTS:
            ladd(F, b, ln, pb, fb)


@ti.func
def resolve_lane(F: ti.template(), S: ti.template(), b: ti.i32, sb: ti.i32, ln: ti.i32, mid: ivec4, rid: ivec4,
                 mmask: ti.i32, rmask: ti.i32, w: ti.f64, rx0: ti.f64, ry0: ti.f64, rx1: ti.f64, ry1: ti.f64):
    """The packed kernel's resolve_pair for one lane (robot voxel against a terrain cell)."""
    mc = lane_corners(F, S, b, sb, ln, mid)
    rc = lane_corners(F, S, b, sb, ln, rid)
    for ci in range(4):
        if P.corner_inside(mc, rc, mid, rid, ci, rx0, ry0, rx1, ry1):
            corner_force(F, b, ln, ci, mc, rc, mid, rid, mmask, rmask, w)


@ti.func
def vpt(F: ti.template(), b: ti.i32, o: ti.i32, pid: ti.i32):
    return F[b, o + 2 * pid], F[b, o + 2 * pid + 1]


@ti.func
def twin_xy(F: ti.template(), T: ti.template(), b: ti.i32, o: ti.i32, n: ti.i32, tw: ivec):
    """x, y vectors of node n's point in region o, or of its twin in the lanes where tw is set."""
    x, y = vpt(F, b, o, n)
    t = T[Topo.twin + n]
    if t >= 0:
        use = tw != 0
        if some(use):
            tx, ty = vpt(F, b, o, t)
            x = ti.select(use, tx, x)
            y = ti.select(use, ty, y)
    return x, y


@ti.func
def end_xy(F: ti.template(), I: ti.template(), T: ti.template(), b: ti.i32, o: ti.i32, s: ti.i32, end: ti.i32):
    return twin_xy(F, T, b, o, T[Topo.spring_ends + 2 * s + end], I[b, LaneI.spring_twin + 2 * s + end])


@ti.func
def corner_xy(F: ti.template(), I: ti.template(), T: ti.template(), b: ti.i32, v: ti.i32, c: ti.i32):
    return twin_xy(F, T, b, LaneF.pos, T[Topo.voxel_corners + 4 * v + c], I[b, LaneI.corner_twin + 4 * v + c])


@ti.func
def to_node(F: ti.template(), I: ti.template(), T: ti.template(), b: ti.i32, o: ti.i32, n: ti.i32, q_tw: ti.i32,
            do: ivec, x: vec, y: vec, add: ti.template()):
    """Set (add: add to) node n's x, y in region o in the lanes of ``do``; in the lanes whose twin
    flag I[b, q_tw] is set, its twin's instead (the write side of twin_xy)."""
    t = T[Topo.twin + n]
    tw = ivec(0)
    if t >= 0:
        tw = I[b, q_tw]
    for k in ti.static(range(2)):
        v = x if ti.static(k == 0) else y
        on_n = (do != 0) & (tw == 0)
        new = v
        if ti.static(add):
            new = F[b, o + 2 * n + k] + v
        F[b, o + 2 * n + k] = ti.select(on_n, new, F[b, o + 2 * n + k])
    if t >= 0:
        on_t = (do != 0) & (tw != 0)
        if some(on_t):
            for k in ti.static(range(2)):
                v = x if ti.static(k == 0) else y
                new = v
                if ti.static(add):
                    new = F[b, o + 2 * t + k] + v
                F[b, o + 2 * t + k] = ti.select(on_t, new, F[b, o + 2 * t + k])


@ti.func
def put_end(F: ti.template(), I: ti.template(), T: ti.template(), b: ti.i32, s: ti.i32, end: ti.i32, do: ivec,
            x: vec, y: vec):
    """Write a spring end's new position in the lanes of ``do`` (to the twin where the end uses it)."""
    to_node(F, I, T, b, LaneF.pos, T[Topo.spring_ends + 2 * s + end], LaneI.spring_twin + 2 * s + end, do, x, y, False)


@ti.func
def cached_corner(F: ti.template(), b: ti.i32, v: ti.i32, c: ti.i32):
    """Corner c of voxel slot v as this substep's box pass gathered it (region corners)."""
    return F[b, LaneF.corners + 8 * v + 2 * c], F[b, LaneF.corners + 8 * v + 2 * c + 1]


@ti.func
def lane_ids(I: ti.template(), T: ti.template(), b: ti.i32, v: ti.i32, ln: ti.i32) -> ivec4:
    """Point slots of voxel v's corners (TL, TR, BR, BL) in lane ln."""
    out = ivec4(0)
    for c in ti.static(range(4)):
        n = T[Topo.voxel_corners + 4 * v + c]
        out[c] = n
        if I[b, LaneI.corner_twin + 4 * v + c][ln] != 0:
            out[c] = T[Topo.twin + n]
    return out


@ti.func
def resolve_vec(F: ti.template(), S: ti.template(), I: ti.template(), T: ti.template(), b: ti.i32, sb: ti.i32,
                mv: ti.i32,
                rv: ti.i32, lanes: ivec):
    """Robot voxel slot mv against robot voxel slot rv in every lane of ``lanes`` at once.

    Corner nodes are the dense topology's (the same in every lane, twins by select); the
    inside tests run on vectors, and only a lane whose corner is inside goes on to the scalar
    edge search.
    """
    rx0 = F[b, LaneF.bbox + 4 * rv]
    ry0 = F[b, LaneF.bbox + 4 * rv + 1]
    rx1 = F[b, LaneF.bbox + 4 * rv + 2]
    ry1 = F[b, LaneF.bbox + 4 * rv + 3]
    dr = rv // SIDE - mv // SIDE
    dc = rv % SIDE - mv % SIDE
    if some(lanes & corner_may_be_inside(F, I, b, mv, rv, dr, dc, rx0, ry0, rx1, ry1)):
        corners_inside(F, S, I, T, b, sb, mv, rv, lanes, rx0, ry0, rx1, ry1, dr, dc)


@ti.func
def shared_corner(ci, dr: ti.i32, dc: ti.i32):
    """Whether R (dr rows, dc columns from M) has a corner at the lattice node of M's corner ci,
    and which (corner offsets: TL (0, 0), TR (0, 1), BR (1, 1), BL (1, 0)). The same node is the
    same point unless the voxels touch only there and one of them uses the node's twin."""
    ty = ci // 2 - dr
    tx = ti.cast(ci == 1 or ci == 2, ti.i32) - dc
    return 0 <= ty and ty <= 1 and 0 <= tx and tx <= 1, ti.select(ty == 1, 3 - tx, tx)


@ti.func
def corner_may_be_inside(F: ti.template(), I: ti.template(), b: ti.i32, mv: ti.i32, rv: ti.i32, dr: ti.i32,
                         dc: ti.i32, rx0: vec, ry0: vec, rx1: vec, ry1: vec) -> ivec:
    """The lanes where some corner of M may be inside R: a filter before corners_inside, whose
    tests it implies (so skipping it where this is false changes nothing).

    A corner in R's box lies on the inner side of each of the box's sides, so one side is a
    necessary condition: the side (or two) facing M, which M's far corners almost never pass.
    Neighbours' boxes overlap in nearly every lane and substep, but a corner in the other's box
    is rare (Walker-v0, random bodies: 3.3 of 571 corner tests per block and substep found
    one; 7.4 of 143 voxel-pair directions pass this filter), and the whole step ran 1.09x
    faster with it (docs/throughput.md, "Mask tests and the pair filter"). A corner R shares with M passes
    where the two use different points of that node (twins), as in corners_inside.
    Rows grow downwards and y upwards: R below M (dr > 0) has the lower y.
    """
    need = ivec(0)
    for ci in ti.static(range(4)):
        shared, cj = shared_corner(ci, dr, dc)
        if shared:
            if dr != 0 and dc != 0:  # edge neighbours share both points of their common edge
                need = need | (I[b, LaneI.corner_twin + 4 * mv + ci] != I[b, LaneI.corner_twin + 4 * rv + cj])
        else:
            px, py = cached_corner(F, b, mv, ci)
            t = ivec(1)
            if dc > 0:
                t = px >= rx0
            elif dc < 0:
                t = px <= rx1
            if dr > 0:
                t = t & (py <= ry1)
            elif dr < 0:
                t = t & (py >= ry0)
            need = need | t
    return need


@ti.func
def corners_inside(F: ti.template(), S: ti.template(), I: ti.template(), T: ti.template(), b: ti.i32, sb: ti.i32,
                   mv: ti.i32, rv: ti.i32, lanes: ivec, rx0: vec, ry0: vec, rx1: vec, ry1: vec, dr: ti.i32,
                   dc: ti.i32):
    """The corners of M inside R, in every lane of ``lanes``, and their contact forces."""
    for ci in range(4):
        cand = lanes
        shared, cj = shared_corner(ci, dr, dc)
        if shared:
            if dr == 0 or dc == 0:
                cand = ivec(0)  # edge neighbours share these points in every lane that has both
            else:
                cand = lanes & (I[b, LaneI.corner_twin + 4 * mv + ci] != I[b, LaneI.corner_twin + 4 * rv + cj])
        if some(cand):
            px, py = cached_corner(F, b, mv, ci)
            inbox = cand & P.in_box(px, py, rx0, ry0, rx1, ry1)
            if some(inbox):
                tlx, tly = cached_corner(F, b, rv, 0)
                trx, try_ = cached_corner(F, b, rv, 1)
                brx, bry = cached_corner(F, b, rv, 2)
                blx, bly = cached_corner(F, b, rv, 3)
                inside = inbox & P.inside_quad(tlx - px, tly - py, trx - px, try_ - py, brx - px, bry - py,
                                               blx - px, bly - py)
                if some(inside):
                    for ln in range(LANES):
                        if inside[ln]:
                            mid = lane_ids(I, T, b, mv, ln)
                            rid = lane_ids(I, T, b, rv, ln)
                            corner_force(F, b, ln, ci, lane_corners(F, S, b, sb, ln, mid),
                                         lane_corners(F, S, b, sb, ln, rid), mid, rid, I[b, LaneI.surface + mv][ln],
                                         I[b, LaneI.surface + rv][ln], 2.0)


@ti.func
def signed(x, k: ti.template()):
    """Spring k's term on a point with its sign (EDGE_SIGNS[k], a compile-time +1 or -1: ±x exactly)."""
    out = x
    if ti.static(EDGE_SIGNS[k] < 0):
        out = -x
    return out


@ti.func
def edge_term(F: ti.template(), T: ti.template(), b: ti.i32, nd: ti.i32, e: ti.template()):
    s = ti.max(T[Topo.incident + 8 * nd + e], 0)  # -1 (outside the lattice) is never selected
    return signed(F[b, LaneF.spring_force + 2 * s], e), signed(F[b, LaneF.spring_force + 2 * s + 1], e)


@ti.func
def node_sum(F: ti.template(), I: ti.template(), T: ti.template(), b: ti.i32, i: ti.i32, ax: vec, ay: vec):
    """ax, ay plus the spring terms of spring_force on point slot i in the packed kernel's order (simd_layout)."""
    nd = T[Topo.slot_node + i]
    e0x, e0y = edge_term(F, T, b, nd, 0)
    e1x, e1y = edge_term(F, T, b, nd, 1)
    e2x, e2y = edge_term(F, T, b, nd, 2)
    e3x, e3y = edge_term(F, T, b, nd, 3)
    # The k-th edge of a point in its lane's order is one of EDGE_CODES[k] (simd_layout.lane_of
    # refuses a body where it is not): 5 selects per coordinate instead of 12.
    for k in ti.static(range(4)):
        code = I[b, LaneI.edge_order + 4 * i + k]
        px = e0x
        py = e0y
        if ti.static(k == 0):
            px = ti.select(code == 1, e1x, e2x)
            py = ti.select(code == 1, e1y, e2y)
        if ti.static(k == 1):
            px = ti.select(code == 0, e0x, e3x)
            py = ti.select(code == 0, e0y, e3y)
        if ti.static(k == 2):
            px = ti.select(code == 2, e2x, ti.select(code == 3, e3x, e1x))
            py = ti.select(code == 2, e2y, ti.select(code == 3, e3y, e1y))
        if ti.static(k == 3):
            px = ti.select(code == 3, e3x, e2x)
            py = ti.select(code == 3, e3y, e2y)
        if ti.static(k < 2):  # every point in use has two edges at least (lane_of checks)
            ax = ax + px
            ay = ay + py
        else:
            use = code >= 0
            ax = ti.select(use, ax + px, ax)
            ay = ti.select(use, ay + py, ay)
    for k in ti.static(range(4, 8)):
        s = T[Topo.incident + 8 * nd + k]
        if s >= 0:
            use = I[b, LaneI.diagonals + 4 * i + k - 4] != 0
            ax = ti.select(use, ax + signed(F[b, LaneF.spring_force + 2 * s], k), ax)
            ay = ti.select(use, ay + signed(F[b, LaneF.spring_force + 2 * s + 1], k), ay)
    return ax, ay


@ti.func
def spring(F: ti.template(), I: ti.template(), T: ti.template(), b: ti.i32, o: ti.i32, s: ti.i32):
    """Spring s's ends (x, y vectors in region o), its vector end 0 - end 1, and its length."""
    ax, ay = end_xy(F, I, T, b, o, s, 0)
    cx, cy = end_xy(F, I, T, b, o, s, 1)
    dx = ax - cx
    dy = ay - cy
    return ax, ay, cx, cy, dx, dy, P.length(dx, dy)


@ti.func
def unused_twin(I: ti.template(), b: ti.i32, i: ti.i32):
    """Point slot i is a twin (slots NODES and up) that no lane of block b uses."""
    return i >= NODES and not some(I[b, LaneI.point_used + i] != 0)


@ti.func
def stage_forces(F: ti.template(), I: ti.template(), T: ti.template(), b: ti.i32, stage: ti.i32):
    """RK4 stage ``stage`` in one pass over the springs and one over the points.

    Spring forces at the stage's state; then each point's force and, at once, its share of the
    stage (a point's update touches only its own coordinates, so it can follow its force). The
    operations and their order are relax-then-RK4's (physics.py), so the bits are the same,
    with three passes less per substep: stage 0 reads pos and vel themselves (no copy into
    ps, vs) and runs the relaxation (phase 2), whose lengths are that state's; stage 3
    advances pos and vel (rk4_advance) instead of writing a state no stage reads.
    """
    ox = LaneF.ps  # the stage's state
    ov = LaneF.vs
    if stage == 0:
        ox = LaneF.pos
        ov = LaneF.vel
    for s in range(NSPR):
        _ax, _ay, _cx, _cy, dx, dy, dist = spring(F, I, T, b, ox, s)
        if stage == 0:
            F[b, LaneF.rest + s] = P.relaxed_rest(dist, F[b, LaneF.goal + s])
        mag = P.spring_scale(dist, F[b, LaneF.rest + s], F[b, LaneF.k + s])
        F[b, LaneF.spring_force + 2 * s] = dx * mag
        F[b, LaneF.spring_force + 2 * s + 1] = dy * mag
    for i in range(NPTS):
        if unused_twin(I, b, i):
            continue  # no lane has it: nothing reads its force or state, and its pos stays
        vx = F[b, ov + 2 * i]
        fx, fy = P.point_force(vx, F[b, ov + 2 * i + 1], F[b, LaneF.fc + 2 * i], F[b, LaneF.fc + 2 * i + 1])
        y = F[b, ox + 2 * i + 1]
        under = y < 0
        if some(under):  # rare: tanh has no vector form, so only then
            ng = P.ground_normal(y)
            fy = ti.select(under, fy + ng, fy)
            g = vec(0.0)
            for ln in ti.static(range(LANES)):
                if under[ln]:
                    g[ln] = P.ground_friction(vx[ln], ng[ln])
            fx = ti.select(under, fx + g, fx)
        fx, fy = node_sum(F, I, T, b, i, fx, fy)
        here = I[b, LaneI.point_used + i] != 0
        for k in ti.static(range(2)):
            c = 2 * i + k
            kp = P.rk4_increment(F[b, ov + c])
            kv = P.rk4_increment(fx if ti.static(k == 0) else fy)
            accp = P.rk4_accumulate(F[b, LaneF.accp + c], kp, stage)
            accv = P.rk4_accumulate(F[b, LaneF.accv + c], kv, stage)
            if stage < 3:
                F[b, LaneF.accp + c] = accp
                F[b, LaneF.accv + c] = accv
                F[b, LaneF.ps + c] = P.rk4_next(F[b, LaneF.pos + c], kp, stage)
                F[b, LaneF.vs + c] = P.rk4_next(F[b, LaneF.vel + c], kv, stage)
            else:  # the lanes without this point keep theirs
                F[b, LaneF.pos + c] = ti.select(here, P.rk4_advance(F[b, LaneF.pos + c], accp), F[b, LaneF.pos + c])
                F[b, LaneF.vel + c] = ti.select(here, P.rk4_advance(F[b, LaneF.vel + c], accv), F[b, LaneF.vel + c])


@ti.func
def box_of(F: ti.template(), b: ti.i32, v: ti.i32):
    return F[b, LaneF.bbox + 4 * v], F[b, LaneF.bbox + 4 * v + 1], F[b, LaneF.bbox + 4 * v + 2], F[b, LaneF.bbox + 4 * v + 3]


@ti.kernel
def reset_kernel(F: ti.types.ndarray(dtype=vec, ndim=2), I: ti.types.ndarray(dtype=ivec, ndim=2),
                 IO: ti.types.ndarray(), mask: ti.types.ndarray(), o_status: ti.i32, o_sp: ti.i32, o_sv: ti.i32):
    for b in range(F.shape[0]):
        m = ivec(0)
        for ln in ti.static(range(LANES)):
            inst = b * LANES + ln
            if inst < mask.shape[0]:
                m[ln] = mask[inst]
        if some(m):
            reset_block(F, I, IO, b, m, o_status, o_sp, o_sv)


@ti.func
def reset_block(F: ti.template(), I: ti.template(), IO: ti.template(), b: ti.i32, m: ivec, o_status: ti.i32,
                o_sp: ti.i32, o_sv: ti.i32):
    """The lanes of block b where m is set back to their initial state (IO snapshot and status too)."""
    on = m != 0
    for i in range(2 * NPTS):
        x = F[b, LaneF.pos0 + i]
        F[b, LaneF.pos + i] = ti.select(on, x, F[b, LaneF.pos + i])
        F[b, LaneF.plast + i] = ti.select(on, x, F[b, LaneF.plast + i])
        F[b, LaneF.vel + i] = ti.select(on, vec(0.0), F[b, LaneF.vel + i])
        F[b, LaneF.vt + i] = ti.select(on, vec(0.0), F[b, LaneF.vt + i])
    for s in range(NSPR):
        F[b, LaneF.goal + s] = ti.select(on, F[b, LaneF.l0 + s], F[b, LaneF.goal + s])
    for ln in range(LANES):
        if m[ln] != 0:
            inst = b * LANES + ln
            for k in range(I[b, LaneI.cnt + Count.n_points][ln]):
                nd = I[b, LaneI.body_slot + k][ln]
                for c in ti.static(range(2)):
                    IO[inst, o_sp + 2 * k + c] = F[b, LaneF.pos0 + 2 * nd + c][ln]
                    IO[inst, o_sv + 2 * k + c] = 0.0
            IO[inst, o_status] = OK


# From this many lanes near terrain on, a voxel's terrain tests run on vectors (terrain_vec);
# below, lane by lane. Both give the same bits (the same tests, the same forces in the same order).
TERRAIN_VEC_FROM = 2


@ti.func
def terrain_vec(F: ti.template(), I: ti.template(), S: ti.template(), T: ti.template(), b: ti.i32, sb: ti.i32,
                i: ti.i32, near: ivec, bx0: vec, by0: vec, bx1: vec, by1: vec, world: ivec, st_i: ti.template(),
                st_f: ti.template(), st_r: ti.template()):
    """Robot voxel slot i against the static-terrain cells near it, in the lanes of ``near``.

    Each lane visits its own grid window (P.grid_window) in the scalar loop's order: the window
    offsets (dy, dx) run row by row over the largest window of the block, masked per lane. For
    one offset, every lane's cell (mask, weight, box and corner points) is gathered lane by lane;
    then resolve_lane's two directions and four corners run on vectors (terrain_corner), in the
    scalar loop's order, so every lane adds the same forces in the same order. A robot point is
    never a terrain point, so corner_inside's shared-point check is always false here.
    """
    gh = st_i.shape[1]
    gw = st_i.shape[2]
    wx0 = ivec(0)
    wy0 = ivec(0)
    wnx = ivec(0)
    wny = ivec(0)
    mx = 0
    my = 0
    for ln in ti.static(range(LANES)):
        if near[ln]:
            a0, a1, a2, a3 = P.grid_window(bx0[ln], by0[ln], bx1[ln], by1[ln], gw, gh)
            wx0[ln] = a0
            wy0[ln] = a1
            wnx[ln] = a2
            wny[ln] = a3
            mx = ti.max(mx, a2)
            my = ti.max(my, a3)
    for k in range(mx * my):
        dy = k // mx
        dx = k % mx
        on = ivec(0)
        rm = ivec(0)
        w = vec(1.0)
        sx0 = vec(0.0)
        sy0 = vec(0.0)
        sx1 = vec(0.0)
        sy1 = vec(0.0)
        ctlx = vec(0.0)
        ctly = vec(0.0)
        ctrx = vec(0.0)
        ctry = vec(0.0)
        cbrx = vec(0.0)
        cbry = vec(0.0)
        cblx = vec(0.0)
        cbly = vec(0.0)
        for ln in ti.static(range(LANES)):
            if near[ln] and dy < wny[ln] and dx < wnx[ln]:
                cy = wy0[ln] + dy
                cx = wx0[ln] + dx
                wid = world[ln]
                if st_r[wid, cy, 0] <= cx and cx <= st_r[wid, cy, 1]:
                    if st_i[wid, cy, cx, 0] != 0:
                        a0, a1, a2, a3 = K.cell_box(st_f, wid, cy, cx)
                        if not (bx0[ln] > a2 or bx1[ln] < a0 or by0[ln] > a3 or by1[ln] < a1):
                            on[ln] = 1
                            rm[ln] = st_i[wid, cy, cx, 0]
                            if st_i[wid, cy, cx, 1] == 0:
                                w[ln] = 2.0
                            sx0[ln] = a0
                            sy0[ln] = a1
                            sx1[ln] = a2
                            sy1[ln] = a3
                            q = st_i[wid, cy, cx, 2]
                            ctlx[ln] = S[sb, 2 * q][ln]
                            ctly[ln] = S[sb, 2 * q + 1][ln]
                            q = st_i[wid, cy, cx, 3]
                            ctrx[ln] = S[sb, 2 * q][ln]
                            ctry[ln] = S[sb, 2 * q + 1][ln]
                            q = st_i[wid, cy, cx, 4]
                            cbrx[ln] = S[sb, 2 * q][ln]
                            cbry[ln] = S[sb, 2 * q + 1][ln]
                            q = st_i[wid, cy, cx, 5]
                            cblx[ln] = S[sb, 2 * q][ln]
                            cbly[ln] = S[sb, 2 * q + 1][ln]
        if some(on):
            for d in range(2):  # d = 0: the voxel's corners in the cell; 1: the cell's in the voxel
                for ci in range(4):
                    terrain_corner(F, I, T, b, i, d, ci, on, rm, w, sx0, sy0, sx1, sy1, bx0, by0, bx1, by1,
                                   ctlx, ctly, ctrx, ctry, cbrx, cbry, cblx, cbly)


@ti.func
def pick4s(k: ti.template(), a, b, c, d):
    """a, b, c or d by a compile-time k."""
    out = a
    if ti.static(k == 1):
        out = b
    if ti.static(k == 2):
        out = c
    if ti.static(k == 3):
        out = d
    return out


@ti.func
def pick4(k, a, b, c, d):
    """a, b, c or d by k (0..3), lane by lane (k an ivec) or for all lanes (k an int)."""
    return ti.select(k == 0, a, ti.select(k == 1, b, ti.select(k == 2, c, d)))


@ti.func
def voxel_vt(F: ti.template(), I: ti.template(), T: ti.template(), b: ti.i32, v: ti.i32, c: ti.i32):
    return twin_xy(F, T, b, LaneF.vt, T[Topo.voxel_corners + 4 * v + c], I[b, LaneI.corner_twin + 4 * v + c])


@ti.func
def add_to_corner(F: ti.template(), I: ti.template(), T: ti.template(), b: ti.i32, v: ti.i32, c: ti.i32, m: ivec,
                  ax: vec, ay: vec):
    """Add (ax, ay) to the contact force of voxel v's corner c in the lanes of m (to the twin where
    the corner uses it): the scalar ladd, lane by lane."""
    to_node(F, I, T, b, LaneF.fc, T[Topo.voxel_corners + 4 * v + c], LaneI.corner_twin + 4 * v + c, m, ax, ay, True)


@ti.func
def terrain_corner(F: ti.template(), I: ti.template(), T: ti.template(), b: ti.i32, i: ti.i32, d: ti.i32,
                   ci: ti.i32, on: ivec, cell_mask: ivec, w: vec, sx0: vec, sy0: vec, sx1: vec, sy1: vec,
                   bx0: vec, by0: vec, bx1: vec, by1: vec, ctlx: vec, ctly: vec, ctrx: vec, ctry: vec,
                   cbrx: vec, cbry: vec, cblx: vec, cbly: vec):
    """resolve_lane's corner ci on lane vectors: M is the voxel (d = 0) or the cell (d = 1); the
    inside test, physics.crossed_edge and physics.contact_forces with selects for branches."""
    # First the box test alone, on the corner and box it needs (no selects): most corners fail
    # it in every lane (a voxel resting on the ground has 3 of its 8 tests inside), and the
    # full test below is most of the terrain contacts' time (measured, benchmarks/sim_phases.py).
    px = vec(0.0)
    py = vec(0.0)
    inbox = ivec(0)
    if d == 0:
        px, py = cached_corner(F, b, i, ci)
        inbox = on & P.in_box(px, py, sx0, sy0, sx1, sy1)
    else:
        px = pick4(ci, ctlx, ctrx, cbrx, cblx)
        py = pick4(ci, ctly, ctry, cbry, cbly)
        inbox = on & P.in_box(px, py, bx0, by0, bx1, by1)
    if some(inbox):
        terrain_inside(F, I, T, b, i, d, ci, inbox, cell_mask, w, px, py, ctlx, ctly, ctrx, ctry, cbrx, cbry,
                       cblx, cbly)


@ti.func
def terrain_inside(F: ti.template(), I: ti.template(), T: ti.template(), b: ti.i32, i: ti.i32, d: ti.i32,
                   ci: ti.i32, inbox: ivec, cell_mask: ivec, w: vec, px: vec, py: vec, ctlx: vec, ctly: vec,
                   ctrx: vec, ctry: vec, cbrx: vec, cbry: vec, cblx: vec, cbly: vec):
    """terrain_corner past the box test: the quadrilateral test, the edge search and the forces."""
    v0x, v0y = cached_corner(F, b, i, 0)
    v1x, v1y = cached_corner(F, b, i, 1)
    v2x, v2y = cached_corner(F, b, i, 2)
    v3x, v3y = cached_corner(F, b, i, 3)
    vox = d == 0
    # M's and R's corners (TL, TR, BR, BL)
    m0x, m0y = ti.select(vox, v0x, ctlx), ti.select(vox, v0y, ctly)
    m1x, m1y = ti.select(vox, v1x, ctrx), ti.select(vox, v1y, ctry)
    m2x, m2y = ti.select(vox, v2x, cbrx), ti.select(vox, v2y, cbry)
    m3x, m3y = ti.select(vox, v3x, cblx), ti.select(vox, v3y, cbly)
    r0x, r0y = ti.select(vox, ctlx, v0x), ti.select(vox, ctly, v0y)
    r1x, r1y = ti.select(vox, ctrx, v1x), ti.select(vox, ctry, v1y)
    r2x, r2y = ti.select(vox, cbrx, v2x), ti.select(vox, cbry, v2y)
    r3x, r3y = ti.select(vox, cblx, v3x), ti.select(vox, cbly, v3y)
    mmask = ti.select(vox, I[b, LaneI.surface + i], cell_mask)
    rmask = ti.select(vox, cell_mask, I[b, LaneI.surface + i])
    inside = inbox & P.inside_quad(r0x - px, r0y - py, r1x - px, r1y - py, r2x - px, r2y - py, r3x - px,
                                   r3y - py)
    if some(inside):
        # crossed_edge: M's two edges at corner ci (edge_ends: bottom and left may be reversed)
        a1x, a1y, b1x, b1y = m0x, m0y, m1x, m1y  # top: TL -> TR
        if ci >= 2:
            sw = ((mmask >> 2) & 1) == 0  # bottom: BR -> BL unless reversed
            a1x, a1y = ti.select(sw, m3x, m2x), ti.select(sw, m3y, m2y)
            b1x, b1y = ti.select(sw, m2x, m3x), ti.select(sw, m2y, m3y)
        a2x, a2y, b2x, b2y = m1x, m1y, m2x, m2y  # right: TR -> BR
        if ci == 0 or ci == 3:
            sw = ((mmask >> 3) & 1) == 0  # left: BL -> TL unless reversed
            a2x, a2y = ti.select(sw, m0x, m3x), ti.select(sw, m0y, m3y)
            b2x, b2y = ti.select(sw, m3x, m0x), ti.select(sw, m3y, m0y)
        best = ivec(-1)
        best_d = vec(0.0)
        for e in ti.static(range(4)):
            rax, ray = pick4s(e, r0x, r1x, r2x, r3x), pick4s(e, r0y, r1y, r2y, r3y)
            rbx, rby = pick4s((e + 1) % 4, r0x, r1x, r2x, r3x), pick4s((e + 1) % 4, r0y, r1y, r2y, r3y)
            has = inside & (((rmask >> e) & 1) != 0)
            hit = has & (P.segments_intersect_lanes(a1x, a1y, b1x, b1y, rax, ray, rbx, rby)
                         | P.segments_intersect_lanes(a2x, a2y, b2x, b2y, rax, ray, rbx, rby))
            if some(hit):
                dd = P.dist_point_line_lanes(px, py, rax, ray, rbx, rby)
                take = hit & ((best < 0) | (dd < best_d))
                best = ti.select(take, ivec(e), best)
                best_d = ti.select(take, dd, best_d)
        found = best >= 0
        if some(found):
            nxt = (best + 1) % 4
            rax, ray = pick4(best, r0x, r1x, r2x, r3x), pick4(best, r0y, r1y, r2y, r3y)
            rbx, rby = pick4(nxt, r0x, r1x, r2x, r3x), pick4(nxt, r0y, r1y, r2y, r3y)
            vpx = vec(0.0)  # static points never move
            vpy = vec(0.0)
            vax = vec(0.0)
            vay = vec(0.0)
            vbx = vec(0.0)
            vby = vec(0.0)
            if d == 0:
                vpx, vpy = voxel_vt(F, I, T, b, i, ci)
            else:
                t0x, t0y = voxel_vt(F, I, T, b, i, 0)
                t1x, t1y = voxel_vt(F, I, T, b, i, 1)
                t2x, t2y = voxel_vt(F, I, T, b, i, 2)
                t3x, t3y = voxel_vt(F, I, T, b, i, 3)
                vax, vay = pick4(best, t0x, t1x, t2x, t3x), pick4(best, t0y, t1y, t2y, t3y)
                vbx, vby = pick4(nxt, t0x, t1x, t2x, t3x), pick4(nxt, t0y, t1y, t2y, t3y)
            fpx, fpy, fax, fay, fbx, fby = P.contact_forces_lanes(px, py, rax, ray, rbx, rby, vpx, vpy, vax, vay,
                                                                  vbx, vby, best_d, w, found, LANES)
            if d == 0:  # the force on M's corner (the voxel's); the cell's points never move
                add_to_corner(F, I, T, b, i, ci, found, fpx, fpy)
            else:  # the forces on R's edge ends (the voxel's corners best and best + 1)
                for c in range(4):
                    ends = found & ((best == c) | (nxt == c))
                    if some(ends):
                        add_to_corner(F, I, T, b, i, c, ends, ti.select(best == c, fax, fbx),
                                      ti.select(best == c, fay, fby))

@ti.func
def contacts_phase(F: ti.template(), I: ti.template(), S: ti.template(), T: ti.template(), b: ti.i32, sb: ti.i32,
                   run: ivec, st_i: ti.template(), st_f: ti.template(),
                   st_r: ti.template(), part: ti.template() = 0) -> ivec:
    """Contact forces into fc; returns the self-intersection hit count of every lane."""
    gh = st_i.shape[1]
    gw = st_i.shape[2]
    world = I[b, LaneI.cnt + Count.world]
    # 1. contacts from positions and true velocities at the start of the substep
    for i in range(2 * NPTS):
        F[b, LaneF.fc + i] = vec(0.0)
    for v in range(NVOX):  # every profiling part too: the pair and terrain tests read the boxes
        if not some(I[b, LaneI.surface + v] != 0):
            continue  # a voxel slot no lane has: its box and corners are never read
        x0, y0 = corner_xy(F, I, T, b, v, 0)
        F[b, LaneF.corners + 8 * v] = x0
        F[b, LaneF.corners + 8 * v + 1] = y0
        x1, y1 = x0, y0
        for c in range(1, 4):
            px, py = corner_xy(F, I, T, b, v, c)
            F[b, LaneF.corners + 8 * v + 2 * c] = px
            F[b, LaneF.corners + 8 * v + 2 * c + 1] = py
            x0 = ti.min(x0, px)
            x1 = ti.max(x1, px)
            y0 = ti.min(y0, py)
            y1 = ti.max(y1, py)
        F[b, LaneF.bbox + 4 * v] = x0
        F[b, LaneF.bbox + 4 * v + 1] = y0
        F[b, LaneF.bbox + 4 * v + 2] = x1
        F[b, LaneF.bbox + 4 * v + 3] = y1
    hits = ivec(0)
    for i in range(NVOX):
        on_i = run & (I[b, LaneI.surface + i] != 0)
        if some(on_i):
            bx0, by0, bx1, by1 = box_of(F, b, i)
            ri = i // SIDE
            ci = i % SIDE
            for j in range(i + 1, NVOX if ti.static(part in (0, 2, 4)) else 0):
                sx0, sy0, sx1, sy1 = box_of(F, b, j)
                ov = on_i & (I[b, LaneI.surface + j] != 0) & (
                    ((bx0 > sx1) | (bx1 < sx0) | (by0 > sy1) | (by1 < sy0)) == 0)
                if some(ov):
                    if ti.static(part != 4):
                        for d in range(2):  # one call site: the contact code is most of the compile time
                            resolve_vec(F, S, I, T, b, sb, i + d * (j - i), j - d * (j - i), ov)
                    # self-intersection (docs/evogym-physics.md §3): overlapping boxes of voxels
                    # that are not neighbours
                    if P.apart(ri, ci, j // SIDE, j % SIDE):
                        hits += ti.select(ov, ivec(2), ivec(0))
            # static terrain cells near this voxel, lane by lane, in the lanes whose box reaches
            # the band of heights the lane's terrain occupies (outside it every cell test fails)
            near = on_i & (by0 <= F[b, LaneF.terrain_band + 1]) & (by1 >= F[b, LaneF.terrain_band])
            n_near = 0
            if ti.static(part in (0, 3)):
                n_near = ti.select(near != 0, ivec(1), ivec(0)).sum()
            if n_near >= TERRAIN_VEC_FROM:
                terrain_vec(F, I, S, T, b, sb, i, near, bx0, by0, bx1, by1, world, st_i, st_f, st_r)
            elif n_near > 0:
                for ln in range(LANES):
                    if near[ln]:
                        lx0, ly0, lx1, ly1 = bx0[ln], by0[ln], bx1[ln], by1[ln]
                        wid = world[ln]
                        cx0, cy0, ncx, ncy = P.grid_window(lx0, ly0, lx1, ly1, gw, gh)
                        mid = lane_ids(I, T, b, i, ln)
                        mask_i = I[b, LaneI.surface + i][ln]
                        for cell in range(ncx * ncy):
                            cy = cy0 + cell // ncx
                            cx = cx0 + cell % ncx
                            mask_j = 0
                            # st_r: the occupied columns of each row; skipping empty cells changes nothing
                            if st_r[wid, cy, 0] <= cx and cx <= st_r[wid, cy, 1]:
                                mask_j = st_i[wid, cy, cx, 0]
                            if mask_j != 0:
                                sx0, sy0, sx1, sy1 = K.cell_box(st_f, wid, cy, cx)
                                if not (lx0 > sx1 or lx1 < sx0 or ly0 > sy1 or ly1 < sy0):
                                    rid = ivec4(0)
                                    for c in ti.static(range(4)):
                                        rid[c] = NPTS + st_i[wid, cy, cx, 2 + c]
                                    w = 1.0
                                    if st_i[wid, cy, cx, 1] == 0:
                                        w = 2.0
                                    for d in range(2):  # one call site (compile time)
                                        m_ids, r_ids, mm, rm = mid, rid, mask_i, mask_j
                                        q0, q1, q2, q3 = sx0, sy0, sx1, sy1
                                        if d == 1:
                                            m_ids, r_ids, mm, rm = rid, mid, mask_j, mask_i
                                            q0, q1, q2, q3 = lx0, ly0, lx1, ly1
                                        resolve_lane(F, S, b, sb, ln, m_ids, r_ids, mm, rm, w, q0, q1, q2, q3)
    return hits


@ti.func
def rk4_phase(F: ti.template(), I: ti.template(), S: ti.template(), T: ti.template(), b: ti.i32, run: ivec):
    # 2. rest-length relaxation (this is how actuation acts) and 3. RK4 over dt with contact
    # forces and rest lengths frozen: both in stage_forces
    for stage in range(4):
        stage_forces(F, I, T, b, stage)


@ti.func
def strain_phase(F: ti.template(), I: ti.template(), S: ti.template(), T: ti.template(), b: ti.i32, run: ivec):
    # 4a. strain limiting (Jacobi), only in lanes where some spring is violated. One pass over the
    # springs both looks and sets the corrections: a spring's correction is non-zero exactly where
    # it is strained (the same stress test), and the lengths are not computed twice.
    violated = ivec(0)
    for s in range(NSPR):
        _ax, _ay, _cx, _cy, dx, dy, dist = spring(F, I, T, b, LaneF.pos, s)
        l0 = F[b, LaneF.l0 + s]
        st = P.strained(dist, l0)
        violated = violated | ti.select((I[b, LaneI.spring_used + s] != 0) & st, ivec(1), ivec(0))
        if some(st):
            mag = P.soft_strain_magnitude(dist, l0)
            # a spring with no correction adds +-0.0: exact no-op on a sum that starts at +0
            nz = mag != 0.0
            F[b, LaneF.spring_force + 2 * s] = ti.select(nz, dx * mag * P.SOFT_STEP, vec(0.0))
            F[b, LaneF.spring_force + 2 * s + 1] = ti.select(nz, dy * mag * P.SOFT_STEP, vec(0.0))
        else:
            F[b, LaneF.spring_force + 2 * s] = vec(0.0)
            F[b, LaneF.spring_force + 2 * s + 1] = vec(0.0)
    violated = violated & run
    if some(violated):
        on = violated != 0
        for i in range(NPTS):
            if unused_twin(I, b, i):
                continue  # its position is never read
            cx, cy = node_sum(F, I, T, b, i, vec(0.0), vec(0.0))
            F[b, LaneF.pos + 2 * i] = ti.select(on, F[b, LaneF.pos + 2 * i] + cx, F[b, LaneF.pos + 2 * i])
            F[b, LaneF.pos + 2 * i + 1] = ti.select(on, F[b, LaneF.pos + 2 * i + 1] + cy,
                                                F[b, LaneF.pos + 2 * i + 1])


@ti.func
def rigid_phase(F: ti.template(), I: ti.template(), S: ti.template(), T: ti.template(), b: ti.i32, run: ivec):
    # 4b. rigid voxels' edges, sequentially in voxel order (Gauss-Seidel)
    for v in range(NVOX):
        rig = run & (I[b, LaneI.rigid + v] != 0)
        if some(rig):
            for e in range(4):
                s = T[Topo.voxel_edges + 4 * v + e]
                ax, ay, cx, cy, dx, dy, dist = spring(F, I, T, b, LaneF.pos, s)
                mag = P.rigid_strain_magnitude(dist, F[b, LaneF.l0 + s])
                do = rig & (mag != 0.0)
                if some(do):
                    put_end(F, I, T, b, s, 0, do, ax - dx * mag * P.RIGID_STEP, ay - dy * mag * P.RIGID_STEP)
                    put_end(F, I, T, b, s, 1, do, cx + dx * mag * P.RIGID_STEP, cy + dy * mag * P.RIGID_STEP)


@ti.func
def velocity_phase(F: ti.template(), I: ti.template(), S: ti.template(), T: ti.template(), b: ti.i32, run: ivec):
    # 5. finite-difference ("true") velocity, used only by contacts
    P.true_velocity(F, b, LaneF.pos, LaneF.plast, LaneF.vt, 2 * NPTS)


@ti.kernel
def step_kernel(n_sub: ti.i32, F: ti.types.ndarray(dtype=vec, ndim=2), I: ti.types.ndarray(dtype=ivec, ndim=2),
                S: ti.types.ndarray(dtype=vec, ndim=2), IO: ti.types.ndarray(), st_i: ti.types.ndarray(),
                st_f: ti.types.ndarray(), st_r: ti.types.ndarray(), b0: ti.i32, nb: ti.i32, o_act: ti.i32,
                o_live: ti.i32, o_status: ti.i32, o_done: ti.i32, o_sp: ti.i32, o_sv: ti.i32):
    """One env step of blocks b0 .. b0+nb-1 (nb <= MAX_BLOCKS), each in scratch slot b - b0."""
    for t in range(nb * THREAD_GRAIN):  # one block per THREAD_GRAIN indices (see THREAD_GRAIN)
        if t % THREAD_GRAIN == 0:
            bl = t // THREAD_GRAIN
            step_block(n_sub, F, I, S, IO, st_i, st_f, st_r, b0 + bl, bl, o_act, o_live, o_status, o_done, o_sp,
                       o_sv)


@ti.func
def step_block(n_sub: ti.i32, F: ti.template(), I: ti.template(), S: ti.template(), IO: ti.template(),
               st_i: ti.template(), st_f: ti.template(), st_r: ti.template(), b: ti.i32, bl: ti.i32, o_act: ti.i32,
               o_live: ti.i32, o_status: ti.i32, o_done: ti.i32, o_sp: ti.i32, o_sv: ti.i32):
    """One env step of block b's live lanes (actions already in IO) in scratch slot bl: actuate,
    n_sub substeps, finish (status and snapshot out)."""
    active = ivec(0)
    for ln in ti.static(range(LANES)):
        inst = b * LANES + ln
        if inst < IO.shape[0]:
            if IO[inst, o_live] != 0.0 and IO[inst, o_status] == OK:
                active[ln] = 1
    if some(active):
        for q in range(LaneF.fc):  # the block's state and constants into its scratch slot
            SF[bl, q] = F[b, q]
        for q in range(LaneF.pos0, LANE_F_WIDTH):
            SF[bl, q] = F[b, q]
        for q in range(LANE_I_WIDTH):
            SI[bl, q] = I[b, q]
        actuate(SF, SI, IO, b, bl, active, o_act)
        nrs = SI[bl, LaneI.cnt + Count.n_robot_surface]
        done = ivec(0)
        unstable = ivec(0)
        for _sub in range(n_sub):
            run = active & (unstable == 0)
            if some(run):
                hits = contacts_phase(SF, SI, S, ST, bl, b, run, st_i, st_f, st_r)
                rk4_phase(SF, SI, S, ST, bl, run)
                strain_phase(SF, SI, S, ST, bl, run)
                rigid_phase(SF, SI, S, ST, bl, run)
                velocity_phase(SF, SI, S, ST, bl, run)
                # 6. robot self-intersection verdict (hits counted with the contacts)
                now = run & (hits > nrs)
                unstable = unstable | now
                done += ti.select(run & (now == 0), ivec(1), ivec(0))
        finish(SF, SI, IO, b, bl, active, done, unstable, o_status, o_done, o_sp, o_sv)
        for q in range(LaneF.fc):  # state back (the scratch regions need not survive the step)
            F[b, q] = SF[bl, q]
        for s in range(NSPR):
            F[b, LaneF.goal + s] = SF[bl, LaneF.goal + s]


@ti.func
def actuate(F: ti.template(), I: ti.template(), IO: ti.template(), b: ti.i32, bl: ti.i32, active: ivec,
            o_act: ti.i32):
    """Goal lengths of the actuated edges of block b's active lanes (scratch slot bl) from this
    step's actions (docs/evogym-physics.md §4): once per env step, scalar per lane."""
    for ln in range(LANES):
        if active[ln] != 0:
            inst = b * LANES + ln
            for e in range(I[bl, LaneI.cnt + Count.n_act_edges][ln]):
                sid = I[bl, LaneI.act + 3 * e][ln]
                a1 = I[bl, LaneI.act + 3 * e + 1][ln]
                a2 = I[bl, LaneI.act + 3 * e + 2][ln]
                second = 0.0
                if a2 >= 0:
                    second = IO[inst, o_act + a2]
                F[bl, LaneF.goal + sid][ln] = P.goal_length(F[bl, LaneF.l0 + sid][ln], IO[inst, o_act + a1], second,
                                                            a2 >= 0)


@ti.func
def finish(F: ti.template(), I: ti.template(), IO: ti.template(), b: ti.i32, bl: ti.i32, active: ivec, done: ivec,
           unstable: ivec, o_status: ti.i32, o_done: ti.i32, o_sp: ti.i32, o_sv: ti.i32):
    """Substeps done and status out for block b's active lanes; the snapshot too (body points in
    body order), unless the lane became unstable or exploded."""
    for ln in range(LANES):
        if active[ln] != 0:
            inst = b * LANES + ln
            IO[inst, o_done] = done[ln]
            if unstable[ln] != 0:
                IO[inst, o_status] = UNSTABLE
            else:
                n_pts = I[bl, LaneI.cnt + Count.n_points][ln]
                finite = True
                for k in range(n_pts):
                    nd = I[bl, LaneI.body_slot + k][ln]
                    for c in ti.static(range(2)):
                        if P.escaped(F[bl, LaneF.pos + 2 * nd + c][ln], F[bl, LaneF.vel + 2 * nd + c][ln]):
                            finite = False
                if finite:
                    for k in range(n_pts):
                        nd = I[bl, LaneI.body_slot + k][ln]
                        for c in ti.static(range(2)):
                            IO[inst, o_sp + 2 * k + c] = F[bl, LaneF.pos + 2 * nd + c][ln]
                            IO[inst, o_sv + 2 * k + c] = F[bl, LaneF.vel + 2 * nd + c][ln]
                else:
                    IO[inst, o_status] = K.FAILED


@ti.kernel
def profile_kernel(phase: ti.template(), reps: ti.i32, F: ti.types.ndarray(dtype=vec, ndim=2),
                   I: ti.types.ndarray(dtype=ivec, ndim=2), S: ti.types.ndarray(dtype=vec, ndim=2),
                   st_i: ti.types.ndarray(), st_f: ti.types.ndarray(), st_r: ti.types.ndarray(), nb: ti.i32):
    """One phase ``reps`` times in blocks 0..nb-1, all lanes on (benchmarks/sim_phases.py)."""
    for b in range(nb):
        for q in range(LANE_F_WIDTH):
            SF[b, q] = F[b, q]
        for q in range(LANE_I_WIDTH):
            SI[b, q] = I[b, q]
        run = ivec(1)
        for _ in range(reps):
            if ti.static(phase == 0):
                contacts_phase(SF, SI, S, ST, b, b, run, st_i, st_f, st_r)
            if ti.static(phase == 2):
                rk4_phase(SF, SI, S, ST, b, run)
            if ti.static(phase == 3):
                strain_phase(SF, SI, S, ST, b, run)
            if ti.static(phase == 4):
                rigid_phase(SF, SI, S, ST, b, run)
            if ti.static(phase == 5):
                velocity_phase(SF, SI, S, ST, b, run)
            if ti.static(phase >= 6):  # contacts split (each after the box pass): 6 boxes only, 7 robot
                # pairs, 8 terrain cells, 9 pair box tests
                contacts_phase(SF, SI, S, ST, b, b, run, st_i, st_f, st_r, phase - 5)


PHASES = ("contacts", "(relax: in rk4)", "rk4", "strain", "rigid", "velocity", "c:boxes", "c:pairs", "c:terrain", "c:pairtests")
