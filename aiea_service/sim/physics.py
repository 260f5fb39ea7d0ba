"""The arithmetic of one EvoGym substep, phase by phase, as Taichi functions of values.

Both layouts call these functions: the packed kernel (kernels.py) with one instance's scalars,
the lane layout (simd_kernels.py) with ``LANES``-wide vectors where its lanes run in step. The
layouts differ only in how they gather a spring's ends or a voxel's corners and scatter forces
back; every floating-point operation of a phase, and its order, is written here once, which is
what keeps the two layouts' trajectories bit-identical (tests/sim/test_pinned_states.py pins
them). Where a value may be a vector, a branch is ``ti.select``: on a scalar it gives the bits an
``if`` gives (both sides are computed, one is kept, and nothing traps).

The substep's phases (docs/evogym-physics.md §3), and the functions each layout builds them from:
1 contacts (``corner_inside``, ``inside_quad``, ``crossed_edge``, ``contact_forces``, ``grid_window``),
2 rest-length relaxation (``relaxed_rest``), 3 RK4 (``point_force``, ``ground_*``,
``spring_scale``, ``rk4_stage`` (``rk4_increment``, ``rk4_accumulate``, ``rk4_next``), ``rk4_advance``), 4a strain limiting of every spring
(``strained``, ``soft_strain_magnitude``), 4b rigid voxels' edges (``rigid_strain_magnitude``),
5 finite-difference velocity (``true_velocity``), 6 self-intersection (``apart``); actuation
once per env step (``goal_length``).
"""

import os

os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")  # keep stdout clean for --json output
import taichi as ti  # noqa: E402

from ..body import ACTION_HIGH, ACTION_LOW  # noqa: E402

# Physical constants (docs/evogym-physics.md §5).
DT = 1e-4
DRAG = 0.1
GRAVITY = 110.0
K_GROUND = 2000000.0 * 7
K_OBJ = 300000.0 * 7
C_DAMP = 140.0
D_OFFSET = 0.005
MU = 0.2
FRICTION = 150.0 * 8
RELAX = 0.006
STRAIN = 0.25
STRAIN_RIGID = 0.03
PARALLEL_EPS = 0.0001
SOFT_STEP = 0.8  # share of a soft spring's excess strain corrected per substep (Jacobi)
RIGID_STEP = 0.5  # share moved by each end of a rigid edge (Gauss-Seidel)
POS_LIMIT, VEL_LIMIT = 1e6, 1e9  # beyond these an instance has exploded ("failed")

vec2 = ti.types.vector(2, ti.f64)
ivec4 = ti.types.vector(4, ti.i32)
mat42 = ti.types.matrix(4, 2, ti.f64)  # a voxel's corner positions, TL TR BR BL


# --------------------------------------------------------------------------- actuation


@ti.func
def goal_length(l0: ti.f64, first: ti.f64, second: ti.f64, two: ti.i32) -> ti.f64:
    """L_goal = L0 * mean of the clipped actions driving the edge (one, or two when ``two``)."""
    total = 0.0 + ti.min(ti.max(first, ACTION_LOW), ACTION_HIGH)
    cnt = 1.0
    if two:
        total += ti.min(ti.max(second, ACTION_LOW), ACTION_HIGH)
        cnt = 2.0
    return total * (l0 / cnt)


# --------------------------------------------------------------------------- 1. contacts


@ti.func
def segments_intersect(a1: vec2, b1: vec2, a2: vec2, b2: vec2) -> bool:
    """EvoGym's get_intersecting: inclusive parameters, nearly parallel pairs rejected."""
    d1 = b1 - a1
    d2 = b2 - a2
    det = -d1[0] * d2[1] + d2[0] * d1[1]
    hit = False
    if ti.abs(det) >= PARALLEL_EPS:
        xd = a2[0] - a1[0]
        yd = a2[1] - a1[1]
        t = (-d2[1] * xd + d2[0] * yd) / det
        s = (-d1[1] * xd + d1[0] * yd) / det
        hit = 0.0 <= t and t <= 1.0 and 0.0 <= s and s <= 1.0
    return hit


@ti.func
def dist_point_line(p: vec2, a: vec2, b: vec2) -> ti.f64:
    base = b - a
    length = ti.sqrt(base[0] * base[0] + base[1] * base[1])
    out = 1000.0
    if length >= 0.000001:
        slant = p - a
        out = ti.abs(base[0] * slant[1] - slant[0] * base[1]) / length
    return out


@ti.func
def edge_ends(e: ti.i32, mask: ti.i32):
    """Corner indices (TL0, TR1, BR2, BL3) of boundary edge e in EvoGym's stored orientation.

    Edges are created as top TL->TR, right TR->BR, bottom BL->BR, left TL->BL; surface bottom
    and left edges were swapped at load time so that their left normal points outwards.
    """
    ia = e
    ib = (e + 1) % 4
    if e == 2 and ((mask >> 2) & 1) == 0:
        ia, ib = 3, 2
    if e == 3 and ((mask >> 3) & 1) == 0:
        ia, ib = 0, 3
    return ia, ib


@ti.func
def in_box(x, y, x0, y0, x1, y1):
    """Point (x, y) inside the box, boundaries included."""
    return (x0 <= x) & (x <= x1) & (y0 <= y) & (y <= y1)


@ti.func
def inside_quad(ax, ay, bx, by, cx, cy, dx, dy):
    """EvoGym's Boxel::point_in_boxel in its sign-product form (boundaries count): the voxel's
    corners TL (a), TR (b), BR (c), BL (d) are given relative to the point."""
    ca = ax * by - ay * bx
    cb = bx * cy - by * cx
    cc = cx * ay - cy * ax
    first = (cc * ca >= 0.0) & (cc * cb >= 0.0)
    second = (cc * (ax * dy - ay * dx) >= 0.0) & (cc * (dx * cy - dy * cx) >= 0.0)
    return first | second


@ti.func
def corner(c: mat42, i: ti.i32) -> vec2:
    return vec2(c[i, 0], c[i, 1])


@ti.func
def corner_inside(mc: mat42, rc: mat42, mid: ivec4, rid: ivec4, ci: ti.i32, rx0: ti.f64, ry0: ti.f64, rx1: ti.f64,
                  ry1: ti.f64) -> bool:
    """Corner ci of voxel M inside voxel R: within R's box (rx0, ry0, rx1, ry1), not a point of R
    itself, and inside R's quadrilateral."""
    p = corner(mc, ci)
    inside = False
    if in_box(p[0], p[1], rx0, ry0, rx1, ry1):
        shared = False
        for cj in range(4):
            if rid[cj] == mid[ci]:
                shared = True
        if not shared:
            inside = inside_quad(rc[0, 0] - p[0], rc[0, 1] - p[1], rc[1, 0] - p[0], rc[1, 1] - p[1],
                                 rc[2, 0] - p[0], rc[2, 1] - p[1], rc[3, 0] - p[0], rc[3, 1] - p[1])
    return inside


@ti.func
def crossed_edge(mc: mat42, rc: mat42, ci: ti.i32, mmask: ti.i32, rmask: ti.i32):
    """The surface edge of R (index e: corner e to e+1) nearest to M's corner ci among those that
    cross one of the two edges of M at that corner; (-1, 0.0) if none does."""
    p = corner(mc, ci)
    # Edges of M incident to corner ci: TL top+left, TR top+right, BR bottom+right, BL bottom+left.
    e1 = 0
    if ci >= 2:
        e1 = 2
    e2 = 1
    if ci == 0 or ci == 3:
        e2 = 3
    m1a, m1b = edge_ends(e1, mmask)
    m2a, m2b = edge_ends(e2, mmask)
    a1 = corner(mc, m1a)
    b1 = corner(mc, m1b)
    a2 = corner(mc, m2a)
    b2 = corner(mc, m2b)
    best = -1
    best_d = 0.0
    for e in range(4):
        if (rmask >> e) & 1:
            ra = corner(rc, e)
            rb = corner(rc, (e + 1) % 4)
            if segments_intersect(a1, b1, ra, rb) or segments_intersect(a2, b2, ra, rb):
                d = dist_point_line(p, ra, rb)
                if best < 0 or d < best_d:
                    best = e
                    best_d = d
    return best, best_d


# Lane-vector forms of segments_intersect, dist_point_line and contact_forces (x and y as
# separate vectors, branches as selects) for the lane layout's terrain contacts. They must stay
# operation for operation the scalar ones above: tests/sim/test_simd.py compares the two
# layouts bit for bit.


@ti.func
def segments_intersect_lanes(a1x, a1y, b1x, b1y, a2x, a2y, b2x, b2y):
    d1x = b1x - a1x
    d1y = b1y - a1y
    d2x = b2x - a2x
    d2y = b2y - a2y
    det = -d1x * d2y + d2x * d1y
    xd = a2x - a1x
    yd = a2y - a1y
    t = (-d2y * xd + d2x * yd) / det
    s = (-d1y * xd + d1x * yd) / det
    return (ti.abs(det) >= PARALLEL_EPS) & (0.0 <= t) & (t <= 1.0) & (0.0 <= s) & (s <= 1.0)


@ti.func
def dist_point_line_lanes(px, py, ax, ay, bx, by):
    basex = bx - ax
    basey = by - ay
    length = ti.sqrt(basex * basex + basey * basey)
    slantx = px - ax
    slanty = py - ay
    return ti.select(length >= 0.000001, ti.abs(basex * slanty - slantx * basey) / length, 1000.0)


@ti.func
def contact_forces_lanes(px, py, rax, ray, rbx, rby, vpx, vpy, vax, vay, vbx, vby, d, w, on, lanes: ti.template()):
    """contact_forces on lane vectors; tanh (no vector form) lane by lane where ``on``."""
    slopex = rbx - rax
    slopey = rby - ray
    nrawx = -slopey
    nrawy = slopex
    norm = ti.sqrt(nrawx * nrawx + nrawy * nrawy)
    nx = nrawx / norm
    ny = nrawy / norm
    nfx = nx * K_OBJ * (D_OFFSET + d)
    nfy = ny * K_OBJ * (D_OFFSET + d)
    dp = (nx * vpx + ny * vpy)
    dpx = nx * (-1.0) * dp * C_DAMP
    dpy = ny * (-1.0) * dp * C_DAMP
    da = (nx * vax + ny * vay)
    dax = nx * da * C_DAMP
    day = ny * da * C_DAMP
    db = (nx * vbx + ny * vby)
    dbx = nx * db * C_DAMP
    dby = ny * db * C_DAMP
    tx = -ny
    ty = nx
    s = tx * vpx + ty * vpy
    nmag = ti.sqrt(nfx * nfx + nfy * nfy)
    neg = s < 0
    s = ti.select(neg, -s, s)
    tx = ti.select(neg, -tx, tx)
    ty = ti.select(neg, -ty, ty)
    arg = s / (MU * nmag)
    th = ti.zero(arg)
    for ln in ti.static(range(lanes)):
        if on[ln]:
            th[ln] = ti.tanh(arg[ln])
    frx = FRICTION * tx * (-1.0) * MU * nmag * th
    fry = FRICTION * ty * (-1.0) * MU * nmag * th
    return (w * (nfx + dpx + frx), w * (nfy + dpy + fry),
            -w * (nfx / 2 + dax / 2 + frx / 2), -w * (nfy / 2 + day / 2 + fry / 2),
            -w * (nfx / 2 + dbx / 2 + frx / 2), -w * (nfy / 2 + dby / 2 + fry / 2))


@ti.func
def contact_forces(p: vec2, ra: vec2, rb: vec2, vp: vec2, va: vec2, vb: vec2, d: ti.f64, w: ti.f64):
    """Penalty force of a corner at p, ``d`` inside the edge ra->rb, with true velocities vp, va,
    vb (docs/evogym-physics.md §3): the force on the corner and on each end of the edge."""
    slope = rb - ra
    nraw = vec2(-slope[1], slope[0])
    n = nraw / ti.sqrt(nraw[0] * nraw[0] + nraw[1] * nraw[1])
    normal_force = n * K_OBJ * (D_OFFSET + d)
    damp_p = n * (-1.0) * (n[0] * vp[0] + n[1] * vp[1]) * C_DAMP
    damp_a = n * (n[0] * va[0] + n[1] * va[1]) * C_DAMP
    damp_b = n * (n[0] * vb[0] + n[1] * vb[1]) * C_DAMP
    tangent = vec2(-n[1], n[0])
    s = tangent[0] * vp[0] + tangent[1] * vp[1]
    nmag = ti.sqrt(normal_force[0] * normal_force[0] + normal_force[1] * normal_force[1])
    if s < 0:
        s = -s
        tangent = -tangent
    friction = FRICTION * tangent * (-1.0) * MU * nmag * ti.tanh(s / (MU * nmag))
    return (w * (normal_force + damp_p + friction), -w * (normal_force / 2 + damp_a / 2 + friction / 2),
            -w * (normal_force / 2 + damp_b / 2 + friction / 2))


# Cell boxes lie within 1e-9 of their grid lines (layout.make_plan checks it), so a cell more
# than GRID_MARGIN cells past a box's edge cannot touch the box.
GRID_MARGIN = 1e-6


@ti.func
def grid_window(x0: ti.f64, y0: ti.f64, x1: ti.f64, y1: ti.f64, gw: ti.i32, gh: ti.i32):
    """Static-terrain cells (0.1 apart) that a box can touch: first column, first row, columns, rows.

    Only cells within GRID_MARGIN of the box: the others fail the box-overlap test anyway, so
    leaving them out changes no force and no order (a box 0.1 wide visits 2x2 cells, not 4x4).
    """
    cx0 = ti.max(ti.cast(ti.floor(x0 * 10.0 - GRID_MARGIN), ti.i32), 0)
    cx1 = ti.min(ti.cast(ti.floor(x1 * 10.0 + GRID_MARGIN), ti.i32), gw - 1)
    cy0 = ti.max(ti.cast(ti.floor(y0 * 10.0 - GRID_MARGIN), ti.i32), 0)
    cy1 = ti.min(ti.cast(ti.floor(y1 * 10.0 + GRID_MARGIN), ti.i32), gh - 1)
    ncx = ti.max(cx1 - cx0 + 1, 0)
    ncy = ti.max(cy1 - cy0 + 1, 0)
    if not (x0 > -1e6 and x1 < 1e6 and y0 > -1e6 and y1 < 1e6):
        ncx = 0  # NaN or runaway box: float->int casts are undefined; no grid window
        ncy = 0
    return cx0, cy0, ncx, ncy


# --------------------------------------------------------------------------- 2. relaxation, 3. RK4


@ti.func
def length(dx, dy):
    return ti.sqrt(dx * dx + dy * dy)


@ti.func
def relaxed_rest(dist, goal):
    """Rest length after one substep's relaxation toward the actuation goal (how actuation acts)."""
    return dist + (goal - dist) * RELAX


@ti.func
def point_force(vx, vy, fcx, fcy):
    """Drag, gravity and the (frozen) contact force on a point."""
    return vx * (-DRAG) + fcx, vy * (-DRAG) + (-GRAVITY) + fcy


@ti.func
def ground_normal(y):
    """The ground's penalty force on a point below it (y < 0)."""
    return y * (-K_GROUND)


@ti.func
def ground_friction(vx: ti.f64, ng: ti.f64) -> ti.f64:
    return (-10.0 * MU) * (ng * ti.tanh(vx * ng * MU))


@ti.func
def spring_scale(dist, rest, k):
    """Spring force per unit of end-to-end vector: force on end a is -d * scale, on end b +d * scale."""
    return (dist - rest) * k / dist


@ti.func
def rk4_stage(F: ti.template(), row: ti.i32, o_pos: ti.i32, o_vel: ti.i32, o_ps: ti.i32, o_vs: ti.i32,
              o_frc: ti.i32, o_accp: ti.i32, o_accv: ti.i32, n2: ti.i32, stage: ti.i32):
    """Accumulate RK4 stage ``stage`` (forces in frc at state ps, vs) and set the next stage's state."""
    for i in range(n2):
        kp = rk4_increment(F[row, o_vs + i])
        kv = rk4_increment(F[row, o_frc + i])
        F[row, o_accp + i] = rk4_accumulate(F[row, o_accp + i], kp, stage)
        F[row, o_accv + i] = rk4_accumulate(F[row, o_accv + i], kv, stage)
        F[row, o_ps + i] = rk4_next(F[row, o_pos + i], kp, stage)
        F[row, o_vs + i] = rk4_next(F[row, o_vel + i], kv, stage)


# One coordinate's share of an RK4 stage, as values: the lane layout applies them point by point
# as soon as a point's force is summed (simd_kernels.stage_forces), rk4_stage above in a loop.
@ti.func
def rk4_increment(rate):
    """A stage's increment of a coordinate whose rate of change is ``rate`` (velocity or force)."""
    return rate * DT


@ti.func
def rk4_accumulate(acc, k, stage: ti.i32):
    """The weighted sum of increments: k1 + 2 k2 + 2 k3 + k4 (``acc`` is not read at stage 0)."""
    out = k
    if stage != 0:
        weight = 1.0
        if stage == 1 or stage == 2:
            weight = 2.0
        out = acc + weight * k
    return out


@ti.func
def rk4_next(x0, k, stage: ti.i32):
    """The state at which the next stage is evaluated: x0 + k/2, x0 + k/2, x0 + k."""
    nxt = 0.5
    if stage >= 2:
        nxt = 1.0
    return x0 + k * nxt


@ti.func
def rk4_advance(x, acc):
    return x + acc / 6


# --------------------------------------------------------------------------- 4. strain limiting


@ti.func
def strained(dist, l0):
    """A soft spring beyond its strain limit."""
    stress = dist / l0
    return (stress > 1 + STRAIN) | (stress < 1 - STRAIN)


@ti.func
def excess(dist, l0, bound):
    """Half of a spring's length beyond ``bound`` times its rest length, per unit of its length:
    the correction of phases 4a and 4b, in which each end moves by a share of it."""
    return (dist - l0 * bound) / (dist * 2)


@ti.func
def soft_strain_magnitude(dist, l0):
    """Phase 4a: a spring's excess beyond +-STRAIN (0 within)."""
    stress = dist / l0
    mag = ti.select(stress > 1 + STRAIN, excess(dist, l0, 1 + STRAIN), 0.0)
    return ti.select(stress < 1 - STRAIN, excess(dist, l0, 1 - STRAIN), mag)


@ti.func
def rigid_strain_magnitude(dist, l0):
    """Phase 4b: the same for a rigid edge's +-STRAIN_RIGID. EvoGym tests these the other way
    round ("not below the upper limit", then "not above the lower one", adding), so a NaN length
    corrects (and spreads), where 4a leaves it: kept, for the same bits."""
    stress = dist / l0
    mag = ti.select(stress < 1 + STRAIN_RIGID, 0.0, excess(dist, l0, 1 + STRAIN_RIGID))
    return ti.select(stress > 1 - STRAIN_RIGID, mag, mag + excess(dist, l0, 1 - STRAIN_RIGID))


# --------------------------------------------------------------------------- 5. velocity, 6. self-intersection


@ti.func
def true_velocity(F: ti.template(), row: ti.i32, o_pos: ti.i32, o_plast: ti.i32, o_vt: ti.i32, n2: ti.i32):
    """Finite-difference ("true") velocity over the substep, used only by contacts."""
    for i in range(n2):
        F[row, o_vt + i] = (F[row, o_pos + i] - F[row, o_plast + i]) / DT
        F[row, o_plast + i] = F[row, o_pos + i]


@ti.func
def apart(r1: ti.i32, c1: ti.i32, r2: ti.i32, c2: ti.i32) -> bool:
    """Two voxels of the robot that are not lattice neighbours (their overlap is a self-intersection)."""
    return ti.abs(r1 - r2) > 1 or ti.abs(c1 - c2) > 1


@ti.func
def escaped(x: ti.f64, v: ti.f64) -> bool:
    return not (ti.abs(x) < POS_LIMIT) or not (ti.abs(v) < VEL_LIMIT)
