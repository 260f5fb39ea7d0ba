"""Taichi kernels of the batched EvoGym physics (the only module that knows Taichi).

One env step of every live instance is one kernel launch: the outer loop over instances is
parallel, and each instance runs its 30 substeps serially inside one thread, in the order of
docs/evogym-physics.md §3: contacts -> rest-length relaxation -> RK4 -> strain-limiting projection ->
finite-difference velocity -> self-intersection check. Because an instance never shares a
thread or an accumulator with another one, its trajectory is bit-identical whatever else is
in the batch, its slot, the batch size and the thread count (no float atomics anywhere).

All arrays are Taichi ndarrays passed as arguments, so kernels compile once per process (and
are kept in Taichi's offline cache) whatever the bodies, the batch size or the task.
"""



import contextlib
import os
import sys
import threading

os.environ.setdefault("ENABLE_TAICHI_HEADER_PRINT", "0")  # keep stdout clean for --json output
import taichi as ti  # noqa: E402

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
        kwargs = dict(default_fp=ti.f64, default_ip=ti.i32, fast_math=False, log_level=ti.WARN,
                      offline_cache=True, random_seed=0)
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


vec2 = ti.types.vector(2, ti.f64)
ivec4 = ti.types.vector(4, ti.i32)

# Per-instance packed arrays: every instance owns one row of F (float state and constants),
# one row of I (topology, counts) and one row of IO (actions in; status and snapshot out).
# Few kernel arguments keep the launch cheap (Taichi pays per array argument).
F_REGIONS = ("pos", "vel", "vt", "plast", "fc", "frc", "ps", "vs", "accp", "accv", "pos0",
             "l0", "k", "goal", "rest", "bbox")
I_REGIONS = ("cnt", "fixed", "sab", "dv", "rigid", "act")
IO_REGIONS = ("actions", "live", "status", "done", "snap_pos", "snap_vel")
OFF = {name: i for i, name in enumerate(F_REGIONS + I_REGIONS + IO_REGIONS)}
N_OFF = len(OFF)
# columns of the counts region
NP, NS, NV, NW, NR, NE, NACT, WLD, NRP, NPCAP = range(10)
N_COUNTS = 10


@ti.func
def cross2(a: vec2, b: vec2) -> ti.f64:
    return a[0] * b[1] - a[1] * b[0]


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
def get2(F: ti.template(), bi: ti.i32, o: ti.i32, i: ti.i32) -> vec2:
    return vec2(F[bi, o + 2 * i], F[bi, o + 2 * i + 1])


@ti.func
def add2(F: ti.template(), bi: ti.i32, o: ti.i32, i: ti.i32, v: vec2):
    F[bi, o + 2 * i] += v[0]
    F[bi, o + 2 * i + 1] += v[1]


@ti.func
def resolve_pair(F: ti.template(), bi: ti.i32, o_pos: ti.i32, o_vt: ti.i32, o_fc: ti.i32, n_points: ti.i32,
                 mid: ivec4, rid: ivec4, mmask: ti.i32, rmask: ti.i32, w: ti.f64,
                 rx0: ti.f64, ry0: ti.f64, rx1: ti.f64, ry1: ti.f64):
    """Penalty contact of the corners of voxel M against voxel R (spec §3.1).

    A voxel is given by its corner point ids (TL, TR, BR, BL) into the position and true
    velocity regions; ids >= n_points are points of all-fixed objects (never moving, zero
    velocity, receiving no force). (rx0, ry0, rx1, ry1) is R's box: a corner outside it is
    not inside R.
    """
    for ci in range(4):
        pid = mid[ci]
        p = get2(F, bi, o_pos, pid)
        inside = False
        if rx0 <= p[0] and p[0] <= rx1 and ry0 <= p[1] and p[1] <= ry1:
            shared = False
            for cj in range(4):
                if rid[cj] == pid:
                    shared = True
            if not shared:
                # EvoGym's Boxel::point_in_boxel, in its sign-product form (boundaries count).
                tl = get2(F, bi, o_pos, rid[0]) - p
                tr = get2(F, bi, o_pos, rid[1]) - p
                br = get2(F, bi, o_pos, rid[2]) - p
                bl = get2(F, bi, o_pos, rid[3]) - p
                ca = cross2(tl, tr)
                cb = cross2(tr, br)
                cc = cross2(br, tl)
                inside = cc * ca >= 0.0 and cc * cb >= 0.0
                if not inside:
                    inside = cc * cross2(tl, bl) >= 0.0 and cc * cross2(bl, br) >= 0.0
        if inside:
            # Edges of M incident to corner ci: TL top+left, TR top+right, BR bottom+right, BL bottom+left.
            e1 = 0
            if ci >= 2:
                e1 = 2
            e2 = 1
            if ci == 0 or ci == 3:
                e2 = 3
            m1a, m1b = edge_ends(e1, mmask)
            m2a, m2b = edge_ends(e2, mmask)
            a1 = get2(F, bi, o_pos, mid[m1a])
            b1 = get2(F, bi, o_pos, mid[m1b])
            a2 = get2(F, bi, o_pos, mid[m2a])
            b2 = get2(F, bi, o_pos, mid[m2b])
            best = -1
            best_d = 0.0
            for e in range(4):
                if (rmask >> e) & 1:
                    # A surface edge of R runs from corner e to corner e+1 (TL, TR, BR, BL order).
                    ra = get2(F, bi, o_pos, rid[e])
                    rb = get2(F, bi, o_pos, rid[(e + 1) % 4])
                    if segments_intersect(a1, b1, ra, rb) or segments_intersect(a2, b2, ra, rb):
                        d = dist_point_line(p, ra, rb)
                        if best < 0 or d < best_d:
                            best = e
                            best_d = d
            if best >= 0:
                pa = rid[best]
                pb = rid[(best + 1) % 4]
                ra = get2(F, bi, o_pos, pa)
                rb = get2(F, bi, o_pos, pb)
                slope = rb - ra
                nraw = vec2(-slope[1], slope[0])
                n = nraw / ti.sqrt(nraw[0] * nraw[0] + nraw[1] * nraw[1])
                normal_force = n * K_OBJ * (D_OFFSET + best_d)
                vp = get2(F, bi, o_vt, pid)
                va = get2(F, bi, o_vt, pa)
                vb = get2(F, bi, o_vt, pb)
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
                if pid < n_points:
                    add2(F, bi, o_fc, pid, w * (normal_force + damp_p + friction))
                if pa < n_points:
                    add2(F, bi, o_fc, pa, -w * (normal_force / 2 + damp_a / 2 + friction / 2))
                if pb < n_points:
                    add2(F, bi, o_fc, pb, -w * (normal_force / 2 + damp_b / 2 + friction / 2))


@ti.func
def boxes_overlap(F: ti.template(), bi: ti.i32, o_bb: ti.i32, i: ti.i32, j: ti.i32) -> bool:
    a = o_bb + 4 * i
    b = o_bb + 4 * j
    return not (F[bi, a] > F[bi, b + 2] or F[bi, a + 2] < F[bi, b]
                or F[bi, a + 1] > F[bi, b + 3] or F[bi, a + 3] < F[bi, b + 1])


@ti.func
def stage_forces(F: ti.template(), I: ti.template(), bi: ti.i32, n_points: ti.i32, n_springs: ti.i32,
                 O: ti.template()):
    """Force on every point at an RK4 stage state (ps, vs) into frc (spec §3.3)."""
    o_ps = O[OFF["ps"]]
    o_vs = O[OFF["vs"]]
    o_frc = O[OFF["frc"]]
    o_fc = O[OFF["fc"]]
    o_sab = O[OFF["sab"]]
    o_rest = O[OFF["rest"]]
    o_k = O[OFF["k"]]
    # Point terms first (drag, gravity, frozen contact forces, ground), then the springs'
    # scatter-add: the same terms EvoGym sums, in one fewer pass over the points.
    for i in range(n_points):
        fx = F[bi, o_vs + 2 * i] * (-DRAG) + F[bi, o_fc + 2 * i]
        fy = F[bi, o_vs + 2 * i + 1] * (-DRAG) + (-GRAVITY) + F[bi, o_fc + 2 * i + 1]
        y = F[bi, o_ps + 2 * i + 1]
        if y < 0:
            ng = y * (-K_GROUND)
            fy += ng
            fx += (-10.0 * MU) * (ng * ti.tanh(F[bi, o_vs + 2 * i] * ng * MU))
        F[bi, o_frc + 2 * i] = fx
        F[bi, o_frc + 2 * i + 1] = fy
    for s in range(n_springs):
        a = I[bi, o_sab + 2 * s]
        b = I[bi, o_sab + 2 * s + 1]
        dx = F[bi, o_ps + 2 * a] - F[bi, o_ps + 2 * b]
        dy = F[bi, o_ps + 2 * a + 1] - F[bi, o_ps + 2 * b + 1]
        dist = ti.sqrt(dx * dx + dy * dy)
        mag = (dist - F[bi, o_rest + s]) * F[bi, o_k + s] / dist
        F[bi, o_frc + 2 * a] -= dx * mag
        F[bi, o_frc + 2 * a + 1] -= dy * mag
        F[bi, o_frc + 2 * b] += dx * mag
        F[bi, o_frc + 2 * b + 1] += dy * mag


@ti.kernel
def reset_kernel(F: ti.types.ndarray(), I: ti.types.ndarray(), O: ti.types.ndarray(), IO: ti.types.ndarray(),
                 mask: ti.types.ndarray()):
    for bi in range(F.shape[0]):
        if mask[bi] != 0:
            o_cnt = O[OFF["cnt"]]
            n2 = 2 * I[bi, o_cnt + NP]
            for i in range(n2):
                x = F[bi, O[OFF["pos0"]] + i]
                F[bi, O[OFF["pos"]] + i] = x
                F[bi, O[OFF["plast"]] + i] = x
                F[bi, O[OFF["vel"]] + i] = 0.0
                F[bi, O[OFF["vt"]] + i] = 0.0
                IO[bi, O[OFF["snap_pos"]] + i] = x
                IO[bi, O[OFF["snap_vel"]] + i] = 0.0
            for s in range(I[bi, o_cnt + NS]):
                F[bi, O[OFF["goal"]] + s] = F[bi, O[OFF["l0"]] + s]
            IO[bi, O[OFF["status"]]] = OK


@ti.kernel
def set_rows_kernel(F: ti.types.ndarray(), I: ti.types.ndarray(), newF: ti.types.ndarray(),
                    newI: ti.types.ndarray(), idx: ti.types.ndarray()):
    for r in range(idx.shape[0]):
        b = idx[r]
        for c in range(F.shape[1]):
            F[b, c] = newF[r, c]
        for c in range(I.shape[1]):
            I[b, c] = newI[r, c]


@ti.kernel
def step_kernel(n_sub: ti.i32, F: ti.types.ndarray(), I: ti.types.ndarray(), O: ti.types.ndarray(),
                IO: ti.types.ndarray(), st_i: ti.types.ndarray(), st_f: ti.types.ndarray()):
    for bi in range(F.shape[0]):
        o_cnt = O[OFF["cnt"]]
        o_status = O[OFF["status"]]
        if IO[bi, O[OFF["live"]]] != 0.0 and IO[bi, o_status] == OK:
            o_pos = O[OFF["pos"]]
            o_vel = O[OFF["vel"]]
            o_vt = O[OFF["vt"]]
            o_plast = O[OFF["plast"]]
            o_fc = O[OFF["fc"]]
            o_frc = O[OFF["frc"]]
            o_ps = O[OFF["ps"]]
            o_vs = O[OFF["vs"]]
            o_accp = O[OFF["accp"]]
            o_accv = O[OFF["accv"]]
            o_l0 = O[OFF["l0"]]
            o_goal = O[OFF["goal"]]
            o_rest = O[OFF["rest"]]
            o_bb = O[OFF["bbox"]]
            o_fixed = O[OFF["fixed"]]
            o_sab = O[OFF["sab"]]
            o_dv = O[OFF["dv"]]
            o_rigid = O[OFF["rigid"]]
            o_act = O[OFF["act"]]
            o_actions = O[OFF["actions"]]
            n_points = I[bi, o_cnt + NP]
            n_springs = I[bi, o_cnt + NS]
            n_dyn = I[bi, o_cnt + NV]
            n_rsurf = I[bi, o_cnt + NW]
            wid = I[bi, o_cnt + WLD]
            rp_off = I[bi, o_cnt + NRP]
            np_cap = I[bi, o_cnt + NPCAP]
            gh = st_i.shape[1]
            gw = st_i.shape[2]
            # Actuation (spec §4): L_goal = L0 * mean of the (clipped) actions driving the edge.
            for e in range(I[bi, o_cnt + NE]):
                sid = I[bi, o_act + 3 * e]
                a1 = I[bi, o_act + 3 * e + 1]
                a2 = I[bi, o_act + 3 * e + 2]
                total = 0.0 + ti.min(ti.max(IO[bi, o_actions + a1], 0.6), 1.6)
                cnt = 1.0
                if a2 >= 0:
                    total += ti.min(ti.max(IO[bi, o_actions + a2], 0.6), 1.6)
                    cnt = 2.0
                F[bi, o_goal + sid] = total * (F[bi, o_l0 + sid] / cnt)
            done = 0
            unstable = False
            for _sub in range(n_sub):
                if not unstable:
                    # 1. contacts from positions and true velocities at the start of the substep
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
                        cx0 = ti.max(ti.cast(ti.floor(bx0 * 10.0), ti.i32) - 1, 0)
                        cx1 = ti.min(ti.cast(ti.floor(bx1 * 10.0), ti.i32) + 1, gw - 1)
                        cy0 = ti.max(ti.cast(ti.floor(by0 * 10.0), ti.i32) - 1, 0)
                        cy1 = ti.min(ti.cast(ti.floor(by1 * 10.0), ti.i32) + 1, gh - 1)
                        ncx = ti.max(cx1 - cx0 + 1, 0)
                        ncy = ti.max(cy1 - cy0 + 1, 0)
                        if not (bx0 > -1e6 and bx1 < 1e6 and by0 > -1e6 and by1 < 1e6):
                            ncx = 0  # NaN or runaway box: float->int casts are undefined; no grid window
                            ncy = 0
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
                                    sx0 = st_f[wid, cy, cx, 0]
                                    sy0 = st_f[wid, cy, cx, 1]
                                    sx1 = st_f[wid, cy, cx, 2]
                                    sy1 = st_f[wid, cy, cx, 3]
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
                    # 2. rest-length relaxation (this is how actuation acts)
                    for s in range(n_springs):
                        a = I[bi, o_sab + 2 * s]
                        b = I[bi, o_sab + 2 * s + 1]
                        dx = F[bi, o_pos + 2 * a] - F[bi, o_pos + 2 * b]
                        dy = F[bi, o_pos + 2 * a + 1] - F[bi, o_pos + 2 * b + 1]
                        dist = ti.sqrt(dx * dx + dy * dy)
                        F[bi, o_rest + s] = dist + (F[bi, o_goal + s] - dist) * RELAX
                    # 3. RK4 over dt with contact forces and rest lengths frozen
                    for i in range(2 * n_points):
                        F[bi, o_ps + i] = F[bi, o_pos + i]
                        F[bi, o_vs + i] = F[bi, o_vel + i]
                    for stage in range(4):
                        stage_forces(F, I, bi, n_points, n_springs, O)
                        weight = 1.0
                        if stage == 1 or stage == 2:
                            weight = 2.0
                        nxt = 0.5
                        if stage >= 2:
                            nxt = 1.0
                        for i in range(2 * n_points):
                            kp = F[bi, o_vs + i] * DT
                            kv = F[bi, o_frc + i] * DT
                            if stage == 0:
                                F[bi, o_accp + i] = kp
                                F[bi, o_accv + i] = kv
                            else:
                                F[bi, o_accp + i] = F[bi, o_accp + i] + weight * kp
                                F[bi, o_accv + i] = F[bi, o_accv + i] + weight * kv
                            F[bi, o_ps + i] = F[bi, o_pos + i] + kp * nxt
                            F[bi, o_vs + i] = F[bi, o_vel + i] + kv * nxt
                    for i in range(n_points):
                        if I[bi, o_fixed + i] == 0:
                            for k in ti.static(range(2)):
                                F[bi, o_pos + 2 * i + k] += F[bi, o_accp + 2 * i + k] / 6
                                F[bi, o_vel + 2 * i + k] += F[bi, o_accv + 2 * i + k] / 6
                    # 4a. strain limiting of every spring (Jacobi: corrections from the same
                    # positions). Violations are rare, so first look, then correct if needed.
                    violated = False
                    for s in range(n_springs):
                        a = I[bi, o_sab + 2 * s]
                        b = I[bi, o_sab + 2 * s + 1]
                        dx = F[bi, o_pos + 2 * a] - F[bi, o_pos + 2 * b]
                        dy = F[bi, o_pos + 2 * a + 1] - F[bi, o_pos + 2 * b + 1]
                        stress = ti.sqrt(dx * dx + dy * dy) / F[bi, o_l0 + s]
                        if stress > 1 + STRAIN or stress < 1 - STRAIN:
                            violated = True
                    if violated:
                        for i in range(2 * n_points):
                            F[bi, o_frc + i] = 0.0
                        for s in range(n_springs):
                            a = I[bi, o_sab + 2 * s]
                            b = I[bi, o_sab + 2 * s + 1]
                            l0 = F[bi, o_l0 + s]
                            dx = F[bi, o_pos + 2 * a] - F[bi, o_pos + 2 * b]
                            dy = F[bi, o_pos + 2 * a + 1] - F[bi, o_pos + 2 * b + 1]
                            dist = ti.sqrt(dx * dx + dy * dy)
                            stress = dist / l0
                            mag = 0.0
                            if stress > 1 + STRAIN:
                                mag = (dist - l0 * (1 + STRAIN)) / (dist * 2)
                            if stress < 1 - STRAIN:
                                mag = (dist - l0 * (1 - STRAIN)) / (dist * 2)
                            if mag != 0.0:
                                cx = dx * mag * 0.8
                                cy = dy * mag * 0.8
                                if I[bi, o_fixed + a] == 0:
                                    F[bi, o_frc + 2 * a] -= cx
                                    F[bi, o_frc + 2 * a + 1] -= cy
                                if I[bi, o_fixed + b] == 0:
                                    F[bi, o_frc + 2 * b] += cx
                                    F[bi, o_frc + 2 * b + 1] += cy
                        for i in range(2 * n_points):
                            F[bi, o_pos + i] += F[bi, o_frc + i]
                    # 4b. rigid voxels' edges, sequentially (ignores fixed flags, as EvoGym does)
                    for r in range(I[bi, o_cnt + NR]):
                        s = I[bi, o_rigid + r]
                        a = I[bi, o_sab + 2 * s]
                        b = I[bi, o_sab + 2 * s + 1]
                        l0 = F[bi, o_l0 + s]
                        dx = F[bi, o_pos + 2 * a] - F[bi, o_pos + 2 * b]
                        dy = F[bi, o_pos + 2 * a + 1] - F[bi, o_pos + 2 * b + 1]
                        dist = ti.sqrt(dx * dx + dy * dy)
                        stress = dist / l0
                        mag = 0.0
                        if not stress < 1 + STRAIN_RIGID:
                            mag = (dist - l0 * (1 + STRAIN_RIGID)) / (dist * 2)
                        if not stress > 1 - STRAIN_RIGID:
                            mag = mag + (dist - l0 * (1 - STRAIN_RIGID)) / (dist * 2)
                        if mag != 0.0:
                            F[bi, o_pos + 2 * a] -= dx * mag * 0.5
                            F[bi, o_pos + 2 * a + 1] -= dy * mag * 0.5
                            F[bi, o_pos + 2 * b] += dx * mag * 0.5
                            F[bi, o_pos + 2 * b + 1] += dy * mag * 0.5
                    # 5. finite-difference ("true") velocity, used only by contacts
                    for i in range(2 * n_points):
                        F[bi, o_vt + i] = (F[bi, o_pos + i] - F[bi, o_plast + i]) / DT
                        F[bi, o_plast + i] = F[bi, o_pos + i]
                    # 6. robot self-intersection check on the start-of-substep boxes (spec §3.6)
                    hits = 0
                    for i in range(n_rsurf):
                        for j in range(i + 1, n_rsurf):
                            if boxes_overlap(F, bi, o_bb, i, j):
                                if (ti.abs(I[bi, o_dv + 8 * i + 6] - I[bi, o_dv + 8 * j + 6]) > 1
                                        or ti.abs(I[bi, o_dv + 8 * i + 7] - I[bi, o_dv + 8 * j + 7]) > 1):
                                    hits += 2
                    if hits > n_rsurf:
                        unstable = True
                    else:
                        done += 1
            IO[bi, O[OFF["done"]]] = done
            if unstable:
                IO[bi, o_status] = UNSTABLE
            else:
                finite = True
                for i in range(2 * n_points):
                    if not (ti.abs(F[bi, o_pos + i]) < 1e6) or not (ti.abs(F[bi, o_vel + i]) < 1e9):
                        finite = False
                if finite:
                    o_sp = O[OFF["snap_pos"]]
                    o_sv = O[OFF["snap_vel"]]
                    for i in range(2 * n_points):
                        IO[bi, o_sp + i] = F[bi, o_pos + i]
                        IO[bi, o_sv + i] = F[bi, o_vel + i]
                else:
                    IO[bi, o_status] = FAILED
