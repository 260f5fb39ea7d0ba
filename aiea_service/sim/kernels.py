"""Taichi kernels of the batched EvoGym physics, packed layout (Taichi's runtime is set up here).

One env step of every live instance is one kernel launch: the outer loop over instances is
parallel, and each instance runs its 30 substeps serially inside one thread, one function per
phase in the order of docs/evogym-physics.md §3: ``contacts`` -> ``relax`` (rest lengths) ->
``rk4`` -> ``strain_limit`` (4a) and ``rigid_limit`` (4b) -> ``physics.true_velocity`` ->
``self_intersections``; ``actuate`` before the substeps and ``finish`` after them. The phases'
arithmetic is physics.py's, shared with the lane layout (simd_kernels.py); this module only
gathers and scatters one instance's packed rows. Because an instance never shares a thread or an
accumulator with another one, its trajectory is bit-identical whatever else is in the batch,
its slot, the batch size and the thread count (no float atomics anywhere).

All arrays are Taichi ndarrays passed as arguments, so kernels compile once per process (and
are kept in Taichi's offline cache) whatever the bodies, the batch size or the task.
"""

import contextlib
import os
import sys
import threading

os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")  # keep stdout clean for --json output
import taichi as ti  # noqa: E402

from . import physics as P  # noqa: E402
from .layout import N_REGIONS, Count, Region  # noqa: E402
from .physics import ivec4, mat42, vec2  # noqa: E402

# Instance status codes.
OK, UNSTABLE, FAILED = 0, 1, 2

_lock = threading.Lock()
_arch_name: str | None = None
_init_thread: int | None = None  # Taichi fields (the lane layout's scratch) work only on this thread


def on_init_thread() -> bool:
    """Whether this thread initialised Taichi (fields may be declared and used only there)."""
    return _init_thread == threading.get_ident()


def init(arch: str = "cpu", threads: int | None = None) -> str:
    """Initialise Taichi once per process (f64 default, no fast-math); return the arch used."""
    global _arch_name
    with _lock:
        if _arch_name is not None:
            return _arch_name
        archs = {"cpu": ti.cpu, "cuda": ti.cuda, "gpu": ti.gpu, "auto": ti.gpu}
        if arch not in archs:
            raise ValueError(f"unknown arch {arch!r}; choose cpu, cuda or auto")
        # cfg_optimization off: Taichi's own CFG passes (store-to-load forwarding, dead stores)
        # grow faster than linearly with a kernel's size and took 190 of the lane kernel's 234 s
        # cold compile, for no measurable speed (LLVM runs the same optimisations afterwards);
        # AIEA_TAICHI_CFG_OPT=1 turns them back on (docs/throughput.md, "Compile time").
        kwargs = dict(default_fp=ti.f64, default_ip=ti.i32, fast_math=False, log_level=ti.WARN,
                      offline_cache=True, random_seed=0,
                      cfg_optimization=os.environ.get("AIEA_TAICHI_CFG_OPT", "0") == "1")
        if threads:
            kwargs["cpu_max_num_threads"] = int(threads)
        cache = os.environ.get("AIEA_TAICHI_CACHE")  # where compiled kernels are kept between runs
        if cache:
            kwargs["offline_cache_file_path"] = cache
        with contextlib.redirect_stdout(sys.stderr):  # Taichi prints its arch banner to stdout
            if arch == "auto":
                try:
                    ti.init(arch=ti.gpu, **kwargs)
                except Exception:
                    ti.init(arch=ti.cpu, **kwargs)
            else:
                ti.init(arch=archs[arch], **kwargs)
        global _init_thread
        _init_thread = threading.get_ident()
        _arch_name = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
        if _arch_name == "x64" or _arch_name == "arm64":
            _arch_name = "cpu"
        return _arch_name


# The packed rows' regions (Region: index into O) and the counts' columns (Count) are
# layout.py's tables.


@ti.func
def offsets(O: ti.template()):
    """Every region's column offset, loaded once per instance and step (index with Region.<name>)."""
    o = ti.Vector([0] * N_REGIONS, ti.i32)
    for r in ti.static(range(N_REGIONS)):
        o[r] = O[r]
    return o


@ti.func
def get2(F: ti.template(), bi: ti.i32, o: ti.i32, i: ti.i32) -> vec2:
    return vec2(F[bi, o + 2 * i], F[bi, o + 2 * i + 1])


@ti.func
def add2(F: ti.template(), bi: ti.i32, o: ti.i32, i: ti.i32, v: vec2):
    F[bi, o + 2 * i] += v[0]
    F[bi, o + 2 * i + 1] += v[1]


@ti.func
def corners(F: ti.template(), bi: ti.i32, o_pos: ti.i32, ids: ivec4) -> mat42:
    out = mat42(0.0)
    for c in ti.static(range(4)):
        out[c, 0] = F[bi, o_pos + 2 * ids[c]]
        out[c, 1] = F[bi, o_pos + 2 * ids[c] + 1]
    return out


@ti.func
def spring(F: ti.template(), I: ti.template(), bi: ti.i32, o_x: ti.i32, o_sab: ti.i32, s: ti.i32):
    """Spring s's ends a, b, its vector x_a - x_b in region o_x, and its length."""
    a = I[bi, o_sab + 2 * s]
    b = I[bi, o_sab + 2 * s + 1]
    dx = F[bi, o_x + 2 * a] - F[bi, o_x + 2 * b]
    dy = F[bi, o_x + 2 * a + 1] - F[bi, o_x + 2 * b + 1]
    return a, b, dx, dy, P.length(dx, dy)


# --------------------------------------------------------------------------- the phases


@ti.func
def actuate(F: ti.template(), I: ti.template(), IO: ti.template(), bi: ti.i32, o: ti.template()):
    """Goal lengths of the actuated edges from this step's actions (docs/evogym-physics.md §4)."""
    o_act = o[Region.act]
    o_actions = o[Region.actions]
    for e in range(I[bi, o[Region.cnt] + Count.n_act_edges]):
        sid = I[bi, o_act + 3 * e]
        a1 = I[bi, o_act + 3 * e + 1]
        a2 = I[bi, o_act + 3 * e + 2]
        second = 0.0
        if a2 >= 0:
            second = IO[bi, o_actions + a2]
        F[bi, o[Region.goal] + sid] = P.goal_length(F[bi, o[Region.l0] + sid], IO[bi, o_actions + a1], second,
                                                    a2 >= 0)


@ti.func
def cell_box(st_f: ti.template(), wid: ti.i32, cy: ti.i32, cx: ti.i32):
    """Box of static-terrain cell (cy, cx) of world wid (layout.py's grid)."""
    return st_f[wid, cy, cx, 0], st_f[wid, cy, cx, 1], st_f[wid, cy, cx, 2], st_f[wid, cy, cx, 3]


@ti.func
def resolve_pair(F: ti.template(), bi: ti.i32, o_pos: ti.i32, o_vt: ti.i32, o_fc: ti.i32, n_points: ti.i32,
                 mid: ivec4, rid: ivec4, mmask: ti.i32, rmask: ti.i32, w: ti.f64,
                 rx0: ti.f64, ry0: ti.f64, rx1: ti.f64, ry1: ti.f64):
    """Penalty contact of the corners of voxel M against voxel R (docs/evogym-physics.md §3).

    A voxel is given by its corner point ids (TL, TR, BR, BL) into the position and true
    velocity regions; ids >= n_points are points of all-fixed objects (never moving, zero
    velocity, receiving no force). (rx0, ry0, rx1, ry1) is R's box: a corner outside it is
    not inside R.
    """
    mc = corners(F, bi, o_pos, mid)
    rc = corners(F, bi, o_pos, rid)
    for ci in range(4):
        if P.corner_inside(mc, rc, mid, rid, ci, rx0, ry0, rx1, ry1):
            best, best_d = P.crossed_edge(mc, rc, ci, mmask, rmask)
            if best >= 0:
                pid = mid[ci]
                pa = rid[best]
                pb = rid[(best + 1) % 4]
                fp, fa, fb = P.contact_forces(P.corner(mc, ci), P.corner(rc, best), P.corner(rc, (best + 1) % 4),
                                              get2(F, bi, o_vt, pid), get2(F, bi, o_vt, pa), get2(F, bi, o_vt, pb),
                                              best_d, w)
                if pid < n_points:
                    add2(F, bi, o_fc, pid, fp)
                if pa < n_points:
                    add2(F, bi, o_fc, pa, fa)
                if pb < n_points:
                    add2(F, bi, o_fc, pb, fb)


@ti.func
def contacts(F: ti.template(), I: ti.template(), bi: ti.i32, o: ti.template(), st_i: ti.template(),
             st_f: ti.template()):
    """Phase 1: contact forces into fc from positions and true velocities at the start of the
    substep; the voxels' boxes (bbox) stay for phase 6."""
    o_pos = o[Region.pos]
    o_vt = o[Region.vt]
    o_fc = o[Region.fc]
    o_bb = o[Region.bbox]
    o_dv = o[Region.dv]
    o_cnt = o[Region.cnt]
    n_points = I[bi, o_cnt + Count.n_points]
    n_dyn = I[bi, o_cnt + Count.n_dyn_voxels]
    wid = I[bi, o_cnt + Count.world]
    rp_off = I[bi, o_cnt + Count.n_robot_points]
    np_cap = I[bi, o_cnt + Count.np_capacity]
    gh = st_i.shape[1]
    gw = st_i.shape[2]
    for i in range(2 * n_points):
        F[bi, o_fc + i] = 0.0
    for i in range(n_dyn):
        p0 = I[bi, o_dv + 8 * i]
        x0 = F[bi, o_pos + 2 * p0]
        y0 = F[bi, o_pos + 2 * p0 + 1]
        x1, y1 = x0, y0
        for c in range(1, 4):
            pc = I[bi, o_dv + 8 * i + c]
            px = F[bi, o_pos + 2 * pc]
            py = F[bi, o_pos + 2 * pc + 1]
            x0 = ti.min(x0, px)
            x1 = ti.max(x1, px)
            y0 = ti.min(y0, py)
            y1 = ti.max(y1, py)
        F[bi, o_bb + 4 * i] = x0
        F[bi, o_bb + 4 * i + 1] = y0
        F[bi, o_bb + 4 * i + 2] = x1
        F[bi, o_bb + 4 * i + 3] = y1
    for i in range(n_dyn):
        ids_i = ivec4(I[bi, o_dv + 8 * i], I[bi, o_dv + 8 * i + 1], I[bi, o_dv + 8 * i + 2],
                      I[bi, o_dv + 8 * i + 3])
        mask_i = I[bi, o_dv + 8 * i + 4]
        obj_i = I[bi, o_dv + 8 * i + 5]
        bx0 = F[bi, o_bb + 4 * i]
        by0 = F[bi, o_bb + 4 * i + 1]
        bx1 = F[bi, o_bb + 4 * i + 2]
        by1 = F[bi, o_bb + 4 * i + 3]
        # Candidates: later dynamic voxels, then static grid cells near this box.
        cx0, cy0, ncx, ncy = P.grid_window(bx0, by0, bx1, by1, gw, gh)
        n_later = n_dyn - i - 1
        for q in range(n_later + ncx * ncy):
            hit = False
            mask_j = 0
            obj_j = -1
            ids_j = ivec4(0)
            sx0 = 0.0
            sy0 = 0.0
            sx1 = 0.0
            sy1 = 0.0
            if q < n_later:
                j = i + 1 + q
                sx0 = F[bi, o_bb + 4 * j]
                sy0 = F[bi, o_bb + 4 * j + 1]
                sx1 = F[bi, o_bb + 4 * j + 2]
                sy1 = F[bi, o_bb + 4 * j + 3]
                if not (bx0 > sx1 or bx1 < sx0 or by0 > sy1 or by1 < sy0):
                    for c in ti.static(range(4)):
                        ids_j[c] = I[bi, o_dv + 8 * j + c]
                    mask_j = I[bi, o_dv + 8 * j + 4]
                    obj_j = I[bi, o_dv + 8 * j + 5]
                    hit = True
            else:
                cell = q - n_later
                cy = cy0 + cell // ncx
                cx = cx0 + cell % ncx
                mask_j = st_i[wid, cy, cx, 0]
                if mask_j != 0:
                    sx0, sy0, sx1, sy1 = cell_box(st_f, wid, cy, cx)
                    if not (bx0 > sx1 or bx1 < sx0 or by0 > sy1 or by1 < sy0):
                        for c in ti.static(range(4)):
                            ref = st_i[wid, cy, cx, 2 + c]
                            ids_j[c] = np_cap + ref
                            if ref <= -2:
                                ids_j[c] = rp_off + (-2 - ref)
                        obj_j = st_i[wid, cy, cx, 1]
                        hit = True
            if hit:
                w = 1.0
                if obj_i == obj_j:
                    w = 2.0  # EvoGym's tree traversal visits same-object pairs twice
                resolve_pair(F, bi, o_pos, o_vt, o_fc, n_points, ids_i, ids_j, mask_i, mask_j, w,
                             sx0, sy0, sx1, sy1)
                resolve_pair(F, bi, o_pos, o_vt, o_fc, n_points, ids_j, ids_i, mask_j, mask_i, w,
                             bx0, by0, bx1, by1)


@ti.func
def relax(F: ti.template(), I: ti.template(), bi: ti.i32, o: ti.template()):
    """Phase 2: rest lengths relax toward the actuation goal (this is how actuation acts)."""
    for s in range(I[bi, o[Region.cnt] + Count.n_springs]):
        _a, _b, _dx, _dy, dist = spring(F, I, bi, o[Region.pos], o[Region.sab], s)
        F[bi, o[Region.rest] + s] = P.relaxed_rest(dist, F[bi, o[Region.goal] + s])


@ti.func
def stage_forces(F: ti.template(), I: ti.template(), bi: ti.i32, o: ti.template()):
    """Force on every point at an RK4 stage state (ps, vs) into frc (docs/evogym-physics.md §3)."""
    o_ps = o[Region.ps]
    o_vs = o[Region.vs]
    o_frc = o[Region.frc]
    o_fc = o[Region.fc]
    # Point terms first (drag, gravity, frozen contact forces, ground), then the springs'
    # scatter-add: the same terms EvoGym sums, in one fewer pass over the points.
    for i in range(I[bi, o[Region.cnt] + Count.n_points]):
        vx = F[bi, o_vs + 2 * i]
        fx, fy = P.point_force(vx, F[bi, o_vs + 2 * i + 1], F[bi, o_fc + 2 * i], F[bi, o_fc + 2 * i + 1])
        y = F[bi, o_ps + 2 * i + 1]
        if y < 0:
            ng = P.ground_normal(y)
            fy += ng
            fx += P.ground_friction(vx, ng)
        F[bi, o_frc + 2 * i] = fx
        F[bi, o_frc + 2 * i + 1] = fy
    for s in range(I[bi, o[Region.cnt] + Count.n_springs]):
        a, b, dx, dy, dist = spring(F, I, bi, o_ps, o[Region.sab], s)
        mag = P.spring_scale(dist, F[bi, o[Region.rest] + s], F[bi, o[Region.k] + s])
        F[bi, o_frc + 2 * a] -= dx * mag
        F[bi, o_frc + 2 * a + 1] -= dy * mag
        F[bi, o_frc + 2 * b] += dx * mag
        F[bi, o_frc + 2 * b + 1] += dy * mag


@ti.func
def rk4(F: ti.template(), I: ti.template(), bi: ti.i32, o: ti.template()):
    """Phase 3: RK4 over dt with contact forces and rest lengths frozen; fixed points stay."""
    o_pos = o[Region.pos]
    o_vel = o[Region.vel]
    o_accp = o[Region.accp]
    o_accv = o[Region.accv]
    n_points = I[bi, o[Region.cnt] + Count.n_points]
    for i in range(2 * n_points):
        F[bi, o[Region.ps] + i] = F[bi, o_pos + i]
        F[bi, o[Region.vs] + i] = F[bi, o_vel + i]
    for stage in range(4):
        stage_forces(F, I, bi, o)
        P.rk4_stage(F, bi, o_pos, o_vel, o[Region.ps], o[Region.vs], o[Region.frc], o_accp, o_accv, 2 * n_points,
                    stage)
    for i in range(n_points):
        if I[bi, o[Region.fixed] + i] == 0:
            for k in ti.static(range(2)):
                F[bi, o_pos + 2 * i + k] = P.rk4_advance(F[bi, o_pos + 2 * i + k], F[bi, o_accp + 2 * i + k])
                F[bi, o[Region.vel] + 2 * i + k] = P.rk4_advance(F[bi, o_vel + 2 * i + k], F[bi, o_accv + 2 * i + k])


@ti.func
def strain_limit(F: ti.template(), I: ti.template(), bi: ti.i32, o: ti.template()):
    """Phase 4a: strain limiting of every spring (Jacobi: corrections from the same positions).

    Violations are rare, so first look, then correct if needed.
    """
    o_pos = o[Region.pos]
    o_frc = o[Region.frc]
    o_sab = o[Region.sab]
    o_l0 = o[Region.l0]
    o_fixed = o[Region.fixed]
    n_springs = I[bi, o[Region.cnt] + Count.n_springs]
    n2 = 2 * I[bi, o[Region.cnt] + Count.n_points]
    violated = False
    for s in range(n_springs):
        _a, _b, _dx, _dy, dist = spring(F, I, bi, o_pos, o_sab, s)
        if P.strained(dist, F[bi, o_l0 + s]):
            violated = True
    if violated:
        for i in range(n2):
            F[bi, o_frc + i] = 0.0
        for s in range(n_springs):
            a, b, dx, dy, dist = spring(F, I, bi, o_pos, o_sab, s)
            mag = P.soft_strain_magnitude(dist, F[bi, o_l0 + s])
            if mag != 0.0:
                cx = dx * mag * P.SOFT_STEP
                cy = dy * mag * P.SOFT_STEP
                if I[bi, o_fixed + a] == 0:
                    F[bi, o_frc + 2 * a] -= cx
                    F[bi, o_frc + 2 * a + 1] -= cy
                if I[bi, o_fixed + b] == 0:
                    F[bi, o_frc + 2 * b] += cx
                    F[bi, o_frc + 2 * b + 1] += cy
        for i in range(n2):
            F[bi, o_pos + i] += F[bi, o_frc + i]


@ti.func
def rigid_limit(F: ti.template(), I: ti.template(), bi: ti.i32, o: ti.template()):
    """Phase 4b: rigid voxels' edges, sequentially (ignores fixed flags, as EvoGym does)."""
    o_pos = o[Region.pos]
    for r in range(I[bi, o[Region.cnt] + Count.n_rigid_edges]):
        s = I[bi, o[Region.rigid] + r]
        a, b, dx, dy, dist = spring(F, I, bi, o_pos, o[Region.sab], s)
        mag = P.rigid_strain_magnitude(dist, F[bi, o[Region.l0] + s])
        if mag != 0.0:
            F[bi, o_pos + 2 * a] -= dx * mag * P.RIGID_STEP
            F[bi, o_pos + 2 * a + 1] -= dy * mag * P.RIGID_STEP
            F[bi, o_pos + 2 * b] += dx * mag * P.RIGID_STEP
            F[bi, o_pos + 2 * b + 1] += dy * mag * P.RIGID_STEP


@ti.func
def self_intersections(F: ti.template(), I: ti.template(), bi: ti.i32, o: ti.template()) -> ti.i32:
    """Phase 6: twice the overlapping pairs of non-neighbouring robot surface voxels, on the
    start-of-substep boxes (docs/evogym-physics.md §3)."""
    o_bb = o[Region.bbox]
    o_dv = o[Region.dv]
    n_rsurf = I[bi, o[Region.cnt] + Count.n_robot_surface]
    hits = 0
    for i in range(n_rsurf):
        for j in range(i + 1, n_rsurf):
            if boxes_overlap(F, bi, o_bb, i, j):
                if P.apart(I[bi, o_dv + 8 * i + 6], I[bi, o_dv + 8 * i + 7], I[bi, o_dv + 8 * j + 6],
                           I[bi, o_dv + 8 * j + 7]):
                    hits += 2
    return hits


@ti.func
def boxes_overlap(F: ti.template(), bi: ti.i32, o_bb: ti.i32, i: ti.i32, j: ti.i32) -> bool:
    a = o_bb + 4 * i
    b = o_bb + 4 * j
    return not (F[bi, a] > F[bi, b + 2] or F[bi, a + 2] < F[bi, b]
                or F[bi, a + 1] > F[bi, b + 3] or F[bi, a + 3] < F[bi, b + 1])


@ti.func
def finish(F: ti.template(), I: ti.template(), IO: ti.template(), bi: ti.i32, o: ti.template(), done: ti.i32,
           unstable: bool):
    """Substeps done and status out; the snapshot too, unless the instance became unstable or exploded."""
    IO[bi, o[Region.done]] = done
    if unstable:
        IO[bi, o[Region.status]] = UNSTABLE
    else:
        o_pos = o[Region.pos]
        o_vel = o[Region.vel]
        n2 = 2 * I[bi, o[Region.cnt] + Count.n_points]
        finite = True
        for i in range(n2):
            if P.escaped(F[bi, o_pos + i], F[bi, o_vel + i]):
                finite = False
        if finite:
            for i in range(n2):
                IO[bi, o[Region.snap_pos] + i] = F[bi, o_pos + i]
                IO[bi, o[Region.snap_vel] + i] = F[bi, o_vel + i]
        else:
            IO[bi, o[Region.status]] = FAILED


# --------------------------------------------------------------------------- kernels


@ti.kernel
def reset_kernel(F: ti.types.ndarray(), I: ti.types.ndarray(), O: ti.types.ndarray(), IO: ti.types.ndarray(),
                 mask: ti.types.ndarray()):
    for bi in range(F.shape[0]):
        if mask[bi] != 0:
            reset_instance(F, I, IO, bi, offsets(O))


@ti.func
def reset_instance(F: ti.template(), I: ti.template(), IO: ti.template(), bi: ti.i32, o: ti.template()):
    """Instance bi back to its initial state: points at rest, goal lengths the rest lengths, status OK."""
    o_cnt = o[Region.cnt]
    n2 = 2 * I[bi, o_cnt + Count.n_points]
    for i in range(n2):
        x = F[bi, o[Region.pos0] + i]
        F[bi, o[Region.pos] + i] = x
        F[bi, o[Region.plast] + i] = x
        F[bi, o[Region.vel] + i] = 0.0
        F[bi, o[Region.vt] + i] = 0.0
        IO[bi, o[Region.snap_pos] + i] = x
        IO[bi, o[Region.snap_vel] + i] = 0.0
    for s in range(I[bi, o_cnt + Count.n_springs]):
        F[bi, o[Region.goal] + s] = F[bi, o[Region.l0] + s]
    IO[bi, o[Region.status]] = OK


@ti.kernel
def set_rows_kernel(F: ti.types.ndarray(), I: ti.types.ndarray(), newF: ti.types.ndarray(),
                    newI: ti.types.ndarray(), idx: ti.types.ndarray()):
    for r in range(idx.shape[0]):
        b = idx[r]
        for c in range(F.shape[1]):
            F[b, c] = newF[r, c]
        for c in range(I.shape[1]):
            I[b, c] = newI[r, c]


# Taichi 1.7's CPU backend runs a parallel range-for of up to about 512 indices on one thread
# (measured: 64, 256 and 513 heavy iterations used one of two threads, 1,024 both; loop_config
# changes nothing). The lanes' block loop therefore gives each block THREAD_GRAIN indices
# (simd_kernels). The packed kernel does not: the same spreading there (each instance at the
# first of THREAD_GRAIN indices) ran batches of 16-64 at 1.25-1.5x wall-clock on two threads
# but made every instance about 8 % slower even with a grain of 1 (measured at batch 1), so it
# was left out (docs/throughput.md, "Threads").
THREAD_GRAIN = 512


@ti.kernel
def step_kernel(n_sub: ti.i32, F: ti.types.ndarray(), I: ti.types.ndarray(), O: ti.types.ndarray(),
                IO: ti.types.ndarray(), st_i: ti.types.ndarray(), st_f: ti.types.ndarray()):
    for bi in range(F.shape[0]):
        o = offsets(O)
        if IO[bi, o[Region.live]] != 0.0 and IO[bi, o[Region.status]] == OK:
            step_instance(n_sub, F, I, IO, st_i, st_f, bi, o)


@ti.func
def step_instance(n_sub: ti.i32, F: ti.template(), I: ti.template(), IO: ti.template(), st_i: ti.template(),
                  st_f: ti.template(), bi: ti.i32, o: ti.template()):
    """One env step of instance bi (its actions already in IO): actuate, n_sub substeps, finish."""
    actuate(F, I, IO, bi, o)
    n_rsurf = I[bi, o[Region.cnt] + Count.n_robot_surface]
    done = 0
    unstable = False
    for _sub in range(n_sub):
        if not unstable:
            contacts(F, I, bi, o, st_i, st_f)
            relax(F, I, bi, o)
            rk4(F, I, bi, o)
            strain_limit(F, I, bi, o)
            rigid_limit(F, I, bi, o)
            P.true_velocity(F, bi, o[Region.pos], o[Region.plast], o[Region.vt], 2 * I[bi, o[Region.cnt] + Count.n_points])
            if self_intersections(F, I, bi, o) > n_rsurf:
                unstable = True
            else:
                done += 1
    finish(F, I, IO, bi, o, done, unstable)
