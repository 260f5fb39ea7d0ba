"""Taichi kernels of the batched EvoGym physics (the only module that knows Taichi).

One env step of every live instance is one kernel launch: the outer loop over instances is
parallel, and each instance runs its 30 substeps serially inside one thread, in the order of
evogym-spec.md §3: contacts -> rest-length relaxation -> RK4 -> strain-limiting projection ->
finite-difference velocity -> self-intersection check. Because an instance never shares a
thread or an accumulator with another one, its trajectory is bit-identical whatever else is
in the batch, its slot, the batch size and the thread count (no float atomics anywhere).

All arrays are Taichi ndarrays passed as arguments, so kernels compile once per process (and
are kept in Taichi's offline cache) whatever the bodies, the batch size or the task.
"""



import os
import threading

import taichi as ti

# Physical constants (evogym-spec.md §5).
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
        os.environ.setdefault("TI_LOG_LEVEL", "warn")
        if arch == "auto":
            try:
                ti.init(arch=ti.gpu, **kwargs)
            except Exception:
                ti.init(arch=ti.cpu, **kwargs)
        else:
            ti.init(arch=archs[arch], **kwargs)
        _arch_name = str(ti.lang.impl.current_cfg().arch).split(".")[-1]
        if _arch_name == "x64" or _arch_name == "arm64":
            _arch_name = "cpu"
        return _arch_name


vec2 = ti.types.vector(2, ti.f64)
mat42 = ti.types.matrix(4, 2, ti.f64)
ivec4 = ti.types.vector(4, ti.i32)

NP, NS, NV, NW, NR, NE, NACT, WLD, NRP = range(9)  # columns of the counts array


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
def sc_pos(sc: ti.template(), bi: ti.i32, v: ti.i32, c: ti.i32) -> vec2:
    return vec2(sc[bi, v, c, 0], sc[bi, v, c, 1])


@ti.func
def sc_vel(sc: ti.template(), bi: ti.i32, v: ti.i32, c: ti.i32) -> vec2:
    return vec2(sc[bi, v, c, 2], sc[bi, v, c, 3])


@ti.func
def add_force(fc: ti.template(), bi: ti.i32, pid: ti.i32, f: vec2):
    if pid >= 0:
        fc[bi, pid, 0] += f[0]
        fc[bi, pid, 1] += f[1]


@ti.func
def resolve_pair(fc: ti.template(), sc: ti.template(), sci: ti.template(), bi: ti.i32,
                 m: ti.i32, r: ti.i32, mmask: ti.i32, rmask: ti.i32, w: ti.f64):
    """Penalty contact of the corners of voxel M (scratch slot m) against voxel R (slot r).

    Scratch slots hold each voxel's corners (TL, TR, BR, BL): position, true velocity, point
    id (-1 for points that are not simulated). Spec §3.1.
    """
    for ci in range(4):
        pid = sci[bi, m, ci]
        shared = False
        if pid >= 0:
            for cj in range(4):
                if sci[bi, r, cj] == pid:
                    shared = True
        p = sc_pos(sc, bi, m, ci)
        inside = False
        if not shared:
            # EvoGym's Boxel::point_in_boxel, in its sign-product form (boundaries count).
            tl = sc_pos(sc, bi, r, 0) - p
            tr = sc_pos(sc, bi, r, 1) - p
            br = sc_pos(sc, bi, r, 2) - p
            bl = sc_pos(sc, bi, r, 3) - p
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
            a1 = sc_pos(sc, bi, m, m1a)
            b1 = sc_pos(sc, bi, m, m1b)
            a2 = sc_pos(sc, bi, m, m2a)
            b2 = sc_pos(sc, bi, m, m2b)
            best = -1
            best_d = 0.0
            for e in range(4):
                if (rmask >> e) & 1:
                    # A surface edge of R runs from corner e to corner e+1 (TL, TR, BR, BL order).
                    ra = sc_pos(sc, bi, r, e)
                    rb = sc_pos(sc, bi, r, (e + 1) % 4)
                    if segments_intersect(a1, b1, ra, rb) or segments_intersect(a2, b2, ra, rb):
                        d = dist_point_line(p, ra, rb)
                        if best < 0 or d < best_d:
                            best = e
                            best_d = d
            if best >= 0:
                ia = best
                ib = (best + 1) % 4
                ra = sc_pos(sc, bi, r, ia)
                rb = sc_pos(sc, bi, r, ib)
                slope = rb - ra
                nraw = vec2(-slope[1], slope[0])
                n = nraw / ti.sqrt(nraw[0] * nraw[0] + nraw[1] * nraw[1])
                normal_force = n * K_OBJ * (D_OFFSET + best_d)
                vp = sc_vel(sc, bi, m, ci)
                va = sc_vel(sc, bi, r, ia)
                vb = sc_vel(sc, bi, r, ib)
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
                add_force(fc, bi, pid, w * (normal_force + damp_p + friction))
                add_force(fc, bi, sci[bi, r, ia], -w * (normal_force / 2 + damp_a / 2 + friction / 2))
                add_force(fc, bi, sci[bi, r, ib], -w * (normal_force / 2 + damp_b / 2 + friction / 2))


@ti.func
def load_dyn(sc: ti.template(), sci: ti.template(), pos: ti.template(), vt: ti.template(),
             dv: ti.template(), bi: ti.i32, slot: ti.i32, i: ti.i32):
    for c in range(4):
        pid = dv[bi, i, c]
        sci[bi, slot, c] = pid
        sc[bi, slot, c, 0] = pos[bi, pid, 0]
        sc[bi, slot, c, 1] = pos[bi, pid, 1]
        sc[bi, slot, c, 2] = vt[bi, pid, 0]
        sc[bi, slot, c, 3] = vt[bi, pid, 1]


@ti.func
def stage_forces(bi: ti.i32, n_points: ti.i32, n_springs: ti.i32,
                 ps: ti.template(), vs: ti.template(), frc: ti.template(), fc: ti.template(),
                 sab: ti.template(), srest: ti.template(), sf: ti.template()):
    """Force on every point at an RK4 stage state (spec §3.3)."""
    for i in range(n_points):
        frc[bi, i, 0] = 0.0
        frc[bi, i, 1] = 0.0
    for s in range(n_springs):
        a = sab[bi, s, 0]
        b = sab[bi, s, 1]
        dx = ps[bi, a, 0] - ps[bi, b, 0]
        dy = ps[bi, a, 1] - ps[bi, b, 1]
        dist = ti.sqrt(dx * dx + dy * dy)
        mag = (dist - srest[bi, s]) * sf[bi, s, 1] / dist
        frc[bi, a, 0] -= dx * mag
        frc[bi, a, 1] -= dy * mag
        frc[bi, b, 0] += dx * mag
        frc[bi, b, 1] += dy * mag
    for i in range(n_points):
        fx = frc[bi, i, 0] + vs[bi, i, 0] * (-DRAG) + fc[bi, i, 0]
        fy = frc[bi, i, 1] + vs[bi, i, 1] * (-DRAG) + (-GRAVITY) + fc[bi, i, 1]
        y = ps[bi, i, 1]
        if y < 0:
            ng = y * (-K_GROUND)
            fy += ng
            fx += (-10.0 * MU) * (ng * ti.tanh(vs[bi, i, 0] * ng * MU))
        frc[bi, i, 0] = fx
        frc[bi, i, 1] = fy


@ti.kernel
def reset_kernel(mask: ti.types.ndarray(), counts: ti.types.ndarray(), pos0: ti.types.ndarray(),
                 pos: ti.types.ndarray(), vel: ti.types.ndarray(), vt: ti.types.ndarray(),
                 plast: ti.types.ndarray(), snap_pos: ti.types.ndarray(), snap_vel: ti.types.ndarray(),
                 status: ti.types.ndarray(), sf: ti.types.ndarray(), sgoal: ti.types.ndarray()):
    for bi in range(mask.shape[0]):
        if mask[bi] != 0:
            for i in range(counts[bi, NP]):
                for k in ti.static(range(2)):
                    pos[bi, i, k] = pos0[bi, i, k]
                    plast[bi, i, k] = pos0[bi, i, k]
                    snap_pos[bi, i, k] = pos0[bi, i, k]
                    vel[bi, i, k] = 0.0
                    vt[bi, i, k] = 0.0
                    snap_vel[bi, i, k] = 0.0
            for s in range(counts[bi, NS]):
                sgoal[bi, s] = sf[bi, s, 0]
            status[bi] = OK


@ti.kernel
def step_kernel(n_sub: ti.i32, live: ti.types.ndarray(), counts: ti.types.ndarray(),
                actions: ti.types.ndarray(),
                pos: ti.types.ndarray(), vel: ti.types.ndarray(), vt: ti.types.ndarray(),
                plast: ti.types.ndarray(), snap_pos: ti.types.ndarray(), snap_vel: ti.types.ndarray(),
                fixed: ti.types.ndarray(), sab: ti.types.ndarray(), sf: ti.types.ndarray(),
                sgoal: ti.types.ndarray(), srest: ti.types.ndarray(), dv: ti.types.ndarray(),
                rigid: ti.types.ndarray(), act: ti.types.ndarray(),
                st_i: ti.types.ndarray(), st_f: ti.types.ndarray(),
                fc: ti.types.ndarray(), frc: ti.types.ndarray(), ps: ti.types.ndarray(),
                vs: ti.types.ndarray(), acc_p: ti.types.ndarray(), acc_v: ti.types.ndarray(),
                bbox: ti.types.ndarray(), sc: ti.types.ndarray(), sci: ti.types.ndarray(),
                status: ti.types.ndarray(), substeps_done: ti.types.ndarray()):
    ti.loop_config(block_dim=1)  # one instance per task: fair split across threads at any batch
    for bi in range(live.shape[0]):
        if live[bi] != 0 and status[bi] == OK:
            n_points = counts[bi, NP]
            n_springs = counts[bi, NS]
            n_dyn = counts[bi, NV]
            n_rsurf = counts[bi, NW]
            wid = counts[bi, WLD]
            rp_off = counts[bi, NRP]
            gh = st_i.shape[1]
            gw = st_i.shape[2]
            # Actuation (spec §4): L_goal = L0 * mean of the actions driving the edge.
            for e in range(counts[bi, NE]):
                sid = act[bi, e, 0]
                a1 = act[bi, e, 1]
                a2 = act[bi, e, 2]
                total = 0.0 + ti.min(ti.max(actions[bi, a1], 0.6), 1.6)
                cnt = 1.0
                if a2 >= 0:
                    total += ti.min(ti.max(actions[bi, a2], 0.6), 1.6)
                    cnt = 2.0
                sgoal[bi, sid] = total * (sf[bi, sid, 0] / cnt)
            done = 0
            unstable = False
            for _sub in range(n_sub):
                if not unstable:
                    # 1. contacts from positions and true velocities at the start of the substep
                    for i in range(n_points):
                        fc[bi, i, 0] = 0.0
                        fc[bi, i, 1] = 0.0
                    for i in range(n_dyn):
                        x0 = pos[bi, dv[bi, i, 0], 0]
                        y0 = pos[bi, dv[bi, i, 0], 1]
                        x1, y1 = x0, y0
                        for c in ti.static(range(1, 4)):
                            px = pos[bi, dv[bi, i, c], 0]
                            py = pos[bi, dv[bi, i, c], 1]
                            x0 = ti.min(x0, px)
                            x1 = ti.max(x1, px)
                            y0 = ti.min(y0, py)
                            y1 = ti.max(y1, py)
                        bbox[bi, i, 0] = x0
                        bbox[bi, i, 1] = y0
                        bbox[bi, i, 2] = x1
                        bbox[bi, i, 3] = y1
                    for i in range(n_dyn):
                        load_dyn(sc, sci, pos, vt, dv, bi, 0, i)
                        mask_i = dv[bi, i, 4]
                        obj_i = dv[bi, i, 5]
                        # Candidates: later dynamic voxels, then static grid cells near this box.
                        cx0 = ti.max(ti.cast(ti.floor(bbox[bi, i, 0] * 10.0), ti.i32) - 1, 0)
                        cx1 = ti.min(ti.cast(ti.floor(bbox[bi, i, 2] * 10.0), ti.i32) + 1, gw - 1)
                        cy0 = ti.max(ti.cast(ti.floor(bbox[bi, i, 1] * 10.0), ti.i32) - 1, 0)
                        cy1 = ti.min(ti.cast(ti.floor(bbox[bi, i, 3] * 10.0), ti.i32) + 1, gh - 1)
                        ncx = ti.max(cx1 - cx0 + 1, 0)
                        ncy = ti.max(cy1 - cy0 + 1, 0)
                        n_later = n_dyn - i - 1
                        for q in range(n_later + ncx * ncy):
                            hit = False
                            mask_j = 0
                            obj_j = -1
                            if q < n_later:
                                j = i + 1 + q
                                if not (bbox[bi, i, 0] > bbox[bi, j, 2] or bbox[bi, i, 2] < bbox[bi, j, 0]
                                        or bbox[bi, i, 1] > bbox[bi, j, 3] or bbox[bi, i, 3] < bbox[bi, j, 1]):
                                    load_dyn(sc, sci, pos, vt, dv, bi, 1, j)
                                    mask_j = dv[bi, j, 4]
                                    obj_j = dv[bi, j, 5]
                                    hit = True
                            else:
                                cell = q - n_later
                                cy = cy0 + cell // ncx
                                cx = cx0 + cell % ncx
                                mask_j = st_i[wid, cy, cx, 0]
                                if mask_j != 0:
                                    sx0 = st_f[wid, cy, cx, 0]
                                    sx1 = sx0
                                    sy0 = st_f[wid, cy, cx, 1]
                                    sy1 = sy0
                                    for c in range(1, 4):
                                        sx0 = ti.min(sx0, st_f[wid, cy, cx, 2 * c])
                                        sx1 = ti.max(sx1, st_f[wid, cy, cx, 2 * c])
                                        sy0 = ti.min(sy0, st_f[wid, cy, cx, 2 * c + 1])
                                        sy1 = ti.max(sy1, st_f[wid, cy, cx, 2 * c + 1])
                                    if not (bbox[bi, i, 0] > sx1 or bbox[bi, i, 2] < sx0
                                            or bbox[bi, i, 1] > sy1 or bbox[bi, i, 3] < sy0):
                                        for c in range(4):
                                            sid = st_i[wid, cy, cx, 2 + c]
                                            if sid >= 0:
                                                sid += rp_off
                                            sci[bi, 1, c] = sid
                                            sc[bi, 1, c, 0] = st_f[wid, cy, cx, 2 * c]
                                            sc[bi, 1, c, 1] = st_f[wid, cy, cx, 2 * c + 1]
                                            sc[bi, 1, c, 2] = 0.0
                                            sc[bi, 1, c, 3] = 0.0
                                        obj_j = st_i[wid, cy, cx, 1]
                                        hit = True
                            if hit:
                                w = 1.0
                                if obj_i == obj_j:
                                    w = 2.0  # EvoGym's tree traversal visits same-object pairs twice
                                for d in range(2):
                                    mm = mask_i
                                    rm = mask_j
                                    if d == 1:
                                        mm = mask_j
                                        rm = mask_i
                                    resolve_pair(fc, sc, sci, bi, d, 1 - d, mm, rm, w)
                    # 2. rest-length relaxation (this is how actuation acts)
                    for s in range(n_springs):
                        a = sab[bi, s, 0]
                        b = sab[bi, s, 1]
                        dx = pos[bi, a, 0] - pos[bi, b, 0]
                        dy = pos[bi, a, 1] - pos[bi, b, 1]
                        dist = ti.sqrt(dx * dx + dy * dy)
                        srest[bi, s] = dist + (sgoal[bi, s] - dist) * RELAX
                    # 3. RK4 over dt with contact forces and rest lengths frozen
                    for i in range(n_points):
                        for k in ti.static(range(2)):
                            ps[bi, i, k] = pos[bi, i, k]
                            vs[bi, i, k] = vel[bi, i, k]
                    for stage in range(4):
                        stage_forces(bi, n_points, n_springs, ps, vs, frc, fc, sab, srest, sf)
                        weight = 1.0
                        if stage == 1 or stage == 2:
                            weight = 2.0
                        nxt = 0.5
                        if stage >= 2:
                            nxt = 1.0
                        for i in range(n_points):
                            for k in ti.static(range(2)):
                                kp = vs[bi, i, k] * DT
                                kv = frc[bi, i, k] * DT
                                if stage == 0:
                                    acc_p[bi, i, k] = kp
                                    acc_v[bi, i, k] = kv
                                else:
                                    acc_p[bi, i, k] = acc_p[bi, i, k] + weight * kp
                                    acc_v[bi, i, k] = acc_v[bi, i, k] + weight * kv
                                ps[bi, i, k] = pos[bi, i, k] + kp * nxt
                                vs[bi, i, k] = vel[bi, i, k] + kv * nxt
                    for i in range(n_points):
                        if fixed[bi, i] == 0:
                            for k in ti.static(range(2)):
                                pos[bi, i, k] += acc_p[bi, i, k] / 6
                                vel[bi, i, k] += acc_v[bi, i, k] / 6
                    # 4a. strain limiting of every spring (Jacobi: corrections from the same positions)
                    for i in range(n_points):
                        frc[bi, i, 0] = 0.0
                        frc[bi, i, 1] = 0.0
                    for s in range(n_springs):
                        a = sab[bi, s, 0]
                        b = sab[bi, s, 1]
                        l0 = sf[bi, s, 0]
                        dx = pos[bi, a, 0] - pos[bi, b, 0]
                        dy = pos[bi, a, 1] - pos[bi, b, 1]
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
                            if fixed[bi, a] == 0:
                                frc[bi, a, 0] -= cx
                                frc[bi, a, 1] -= cy
                            if fixed[bi, b] == 0:
                                frc[bi, b, 0] += cx
                                frc[bi, b, 1] += cy
                    for i in range(n_points):
                        pos[bi, i, 0] += frc[bi, i, 0]
                        pos[bi, i, 1] += frc[bi, i, 1]
                    # 4b. rigid voxels' edges, sequentially (ignores fixed flags, as EvoGym does)
                    for r in range(counts[bi, NR]):
                        s = rigid[bi, r]
                        a = sab[bi, s, 0]
                        b = sab[bi, s, 1]
                        l0 = sf[bi, s, 0]
                        dx = pos[bi, a, 0] - pos[bi, b, 0]
                        dy = pos[bi, a, 1] - pos[bi, b, 1]
                        dist = ti.sqrt(dx * dx + dy * dy)
                        stress = dist / l0
                        mag = 0.0
                        if not stress < 1 + STRAIN_RIGID:
                            mag = (dist - l0 * (1 + STRAIN_RIGID)) / (dist * 2)
                        if not stress > 1 - STRAIN_RIGID:
                            mag = mag + (dist - l0 * (1 - STRAIN_RIGID)) / (dist * 2)
                        if mag != 0.0:
                            pos[bi, a, 0] -= dx * mag * 0.5
                            pos[bi, a, 1] -= dy * mag * 0.5
                            pos[bi, b, 0] += dx * mag * 0.5
                            pos[bi, b, 1] += dy * mag * 0.5
                    # 5. finite-difference ("true") velocity, used only by contacts
                    for i in range(n_points):
                        for k in ti.static(range(2)):
                            vt[bi, i, k] = (pos[bi, i, k] - plast[bi, i, k]) / DT
                            plast[bi, i, k] = pos[bi, i, k]
                    # 6. robot self-intersection check on the start-of-substep boxes (spec §3.6)
                    hits = 0
                    for i in range(n_rsurf):
                        for j in range(i + 1, n_rsurf):
                            if not (bbox[bi, i, 0] > bbox[bi, j, 2] or bbox[bi, i, 2] < bbox[bi, j, 0]
                                    or bbox[bi, i, 1] > bbox[bi, j, 3] or bbox[bi, i, 3] < bbox[bi, j, 1]):
                                if ti.abs(dv[bi, i, 6] - dv[bi, j, 6]) > 1 or ti.abs(dv[bi, i, 7] - dv[bi, j, 7]) > 1:
                                    hits += 2
                    if hits > n_rsurf:
                        unstable = True
                    else:
                        done += 1
            substeps_done[bi] = done
            if unstable:
                status[bi] = UNSTABLE
            else:
                finite = True
                for i in range(n_points):
                    for k in ti.static(range(2)):
                        x = pos[bi, i, k]
                        if not (ti.abs(x) < 1e6) or not (ti.abs(vel[bi, i, k]) < 1e9):
                            finite = False
                if finite:
                    for i in range(n_points):
                        for k in ti.static(range(2)):
                            snap_pos[bi, i, k] = pos[bi, i, k]
                            snap_vel[bi, i, k] = vel[bi, i, k]
                else:
                    status[bi] = FAILED
