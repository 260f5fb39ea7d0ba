"""The PPO rollout kernel on the lane layout: blocks of 8 instances in SIMD lanes.

The same rollout as ``policy_rollout.rollout_kernel`` and the same per-instance functions
(actor, reward, observation, normalisation: ``policy_rollout``), around the lanes' own step
(``simd_kernels.step_block``) and reset (``reset_block``). The physics gives the same bits in
both layouts, so a body's rollout does too: which layout runs depends only on the group's size
(``BatchSimulator``'s choice), never on the result. A block holds whole bodies (``n_envs``
divides the lane count), so each body's statistics are updated by the one thread that steps it.
Its scratch fields are ``simd_kernels``' (allocated by the lane backend before any launch).
"""

import taichi as ti

from . import simd_kernels as SK
from .kernels import offsets
from .layout import Count, Region
from .policy_rollout import GRAIN, act, after_reset, after_step, normalise_body
from .simd_kernels import ivec, some, vec
from .simd_layout import LANES

LANE_ENVS = tuple(e for e in range(1, LANES + 1) if LANES % e == 0)  # envs per body a block can hold whole


@ti.kernel
def lanes_rollout_kernel(n_steps: ti.i32, n_envs: ti.i32, n_sub: ti.i32, F: ti.types.ndarray(dtype=vec, ndim=2),
                         I: ti.types.ndarray(dtype=ivec, ndim=2), S: ti.types.ndarray(dtype=vec, ndim=2),
                         IO: ti.types.ndarray(), st_i: ti.types.ndarray(), st_f: ti.types.ndarray(),
                         st_r: ti.types.ndarray(), O: ti.types.ndarray(), Ip: ti.types.ndarray(), b0: ti.i32,
                         nb: ti.i32, W: ti.types.ndarray(), dims: ti.types.ndarray(), noise: ti.types.ndarray(),
                         R: ti.types.ndarray(), Sn: ti.types.ndarray(), X: ti.types.ndarray(), Z: ti.types.ndarray(),
                         obs: ti.types.ndarray(), act_out: ti.types.ndarray(), mean_out: ti.types.ndarray(),
                         rew: ti.types.ndarray(), flags: ti.types.ndarray(), term: ti.types.ndarray(),
                         fcfg: ti.types.ndarray(), icfg: ti.types.ndarray()):
    """``n_steps`` env steps of blocks b0 .. b0+nb-1 (nb <= MAX_BLOCKS, block b in scratch slot
    b - b0). Arguments as ``rollout_kernel``'s; F, I, S the lane arrays, Ip the packed counts
    (robot point counts per instance)."""
    low, high, offset = ti.cast(fcfg[0], ti.f32), ti.cast(fcfg[1], ti.f32), fcfg[2]
    gamma, clip_obs, goal_x, bonus = fcfg[3], fcfg[4], fcfg[5], fcfg[6]
    obs_pad, act_pad, h1, h2, max_steps = icfg[0], icfg[1], icfg[2], icfg[3], icfg[4]
    norm_obs, norm_rew = icfg[5], icfg[6]
    n_inst = W.shape[0] * n_envs
    for k in range(nb * GRAIN):
        if k % GRAIN == 0:
            bl = k // GRAIN
            b = b0 + bl
            o = offsets(O)
            for t in range(n_steps):
                for ln in range(LANES):
                    bi = b * LANES + ln
                    if bi < n_inst:
                        act(W, Z, dims, obs, noise, act_out, mean_out, IO, t, bi, bi // n_envs, o, low, high, offset,
                            obs_pad, act_pad, h1, h2)
                SK.step_block(n_sub, F, I, S, IO, st_i, st_f, st_r, b, bl, o[Region.actions], o[Region.live],
                              o[Region.status], o[Region.done], o[Region.snap_pos], o[Region.snap_vel])
                done = ivec(0)
                for ln in range(LANES):
                    bi = b * LANES + ln
                    if bi < n_inst:
                        n_robot = Ip[bi, o[Region.cnt] + Count.n_robot_points]
                        if after_step(IO, R, X, rew, flags, t, bi, o, n_robot, goal_x, bonus, max_steps,
                                      obs_pad) != 0:
                            done[ln] = 1
                if some(done):
                    SK.reset_block(F, I, IO, b, done, o[Region.status], o[Region.snap_pos], o[Region.snap_vel])
                    for ln in range(LANES):
                        if done[ln] != 0:
                            bi = b * LANES + ln
                            after_reset(IO, R, X, bi, o, Ip[bi, o[Region.cnt] + Count.n_robot_points], obs_pad)
                for ln in range(LANES):
                    bi = b * LANES + ln
                    if bi < n_inst and bi % n_envs == 0:
                        normalise_body(bi // n_envs, t, n_envs, Sn, R, X, obs, rew, flags, term, gamma, clip_obs,
                                       obs_pad, norm_obs, norm_rew)
