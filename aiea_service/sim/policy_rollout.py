"""A whole PPO rollout of a group of bodies in one kernel launch (packed layout).

``rollout_kernel`` runs, for every body of a group and every env step of a rollout, what the
numpy collection (``control/batched/rollout.py``) does between two simulator launches: the
actor's forward pass (64-64 tanh MLP, float32, the body's own weights), the exploration noise
(drawn beforehand by the caller, per body), the clip to the policy box and the action offset,
the 30 substeps (``kernels.step_instance``, the packed step's own code), the task's
observation and reward, the autoreset, and VecNormalize's running observation and reward
statistics. Values and log-probabilities are left to the caller, in one batch afterwards.

Parallel over bodies, serial inside one: a body's envs and steps run in one thread, so its
numbers never depend on its companions, slot or the thread count. Taichi's CPU backend keeps
a parallel range of up to about 512 indices on one thread (kernels.THREAD_GRAIN), so each body
owns GRAIN loop indices and only the first does the work: a group of two already uses both cores.

Only tasks whose observation, reward and ending have an in-kernel form are supported
(``fused_task``); the others keep the numpy collection.
"""


from dataclasses import dataclass

import taichi as ti

from . import kernels as K
from .kernels import offsets, reset_instance, step_instance
from .layout import Count, Region

GRAIN = K.THREAD_GRAIN
EPS = 1e-8  # VecNormalize's epsilon
CLIP_REWARD = 10.0  # VecNormalize's clip_reward

# Per-instance rollout state R (f64): steps into the episode, discounted return of the reward
# normalisation, and the robot's centre of mass of the current snapshot.
R_T, R_RET, R_CX, R_CY = range(4)
N_R = 4

# Observation components with an in-kernel form; reward kinds.
OBS_VEL_COM_REL_POS = 0
REWARD_WALK_TO = 0


@dataclass(frozen=True)
class FusedTask:
    """What the kernel needs of a task: observation and reward kind, goal and bonus, episode length."""

    obs_kind: int
    reward_kind: int
    goal_x: float
    bonus: float
    max_steps: int


def fused_task(spec) -> FusedTask | None:
    """The in-kernel form of ``spec``, or None when its observation or reward has none."""
    reward = getattr(spec.reward, "fused", None)
    plain = (spec.init_state is None and spec.on_reset is None and spec.obs_state is None
             and spec.scene_variants is None and not spec.uses)
    if not plain or reward is None or tuple(spec.observation) != ("vel_com", "rel_pos"):
        return None
    kind, goal_x, bonus = reward
    if kind != "walk_to":
        return None
    return FusedTask(OBS_VEL_COM_REL_POS, REWARD_WALK_TO, float(goal_x), float(bonus), int(spec.max_steps))


@ti.func
def robot_com(IO: ti.template(), bi: ti.i32, o: ti.template(), n_robot: ti.i32):
    """Mean of the robot's snapshot points (the robot's points come first)."""
    sx = 0.0
    sy = 0.0
    for i in range(n_robot):
        sx += IO[bi, o[Region.snap_pos] + 2 * i]
        sy += IO[bi, o[Region.snap_pos] + 2 * i + 1]
    return ti.Vector([sx / n_robot, sy / n_robot])


@ti.func
def observe(IO: ti.template(), X: ti.template(), bi: ti.i32, o: ti.template(), n_robot: ti.i32,
            obs_pad: ti.i32):
    """Raw observation of instance bi into X[bi]: vel_com (2), then rel_pos (all x, then all y)."""
    c = robot_com(IO, bi, o, n_robot)
    vx = 0.0
    vy = 0.0
    for i in range(n_robot):
        vx += IO[bi, o[Region.snap_vel] + 2 * i]
        vy += IO[bi, o[Region.snap_vel] + 2 * i + 1]
    X[bi, 0] = vx / n_robot
    X[bi, 1] = vy / n_robot
    for i in range(n_robot):
        X[bi, 2 + i] = IO[bi, o[Region.snap_pos] + 2 * i] - c[0]
        X[bi, 2 + n_robot + i] = IO[bi, o[Region.snap_pos] + 2 * i + 1] - c[1]
    for j in range(2 + 2 * n_robot, obs_pad):
        X[bi, j] = 0.0


@ti.func
def policy_mean(W: ti.template(), Z: ti.template(), dims: ti.template(), obs: ti.template(), t: ti.i32,
                bi: ti.i32, g: ti.i32, obs_pad: ti.i32, act_pad: ti.i32, h1: ti.i32, h2: ti.i32):
    """The actor's mean for obs[t, bi] (float32, like the numpy policy): two tanh layers and the
    linear head, weights of body g laid out w0 (obs_pad x h1), b0, w1 (h1 x h2), b1, wa (h2 x
    act_pad), ba, std (act_pad) in W[g]. Hidden activations go to Z[bi]; the mean to Z[bi, h1 + h2:]."""
    n_obs = dims[g, 0]
    n_act = dims[g, 1]
    o_b0 = obs_pad * h1
    o_w1 = o_b0 + h1
    o_b1 = o_w1 + h1 * h2
    o_wa = o_b1 + h2
    o_ba = o_wa + h2 * act_pad
    for j in range(h1):
        acc = W[g, o_b0 + j]
        for i in range(n_obs):
            acc += obs[t, bi, i] * W[g, i * h1 + j]
        Z[bi, j] = ti.tanh(acc)
    for j in range(h2):
        acc = W[g, o_b1 + j]
        for i in range(h1):
            acc += Z[bi, i] * W[g, o_w1 + i * h2 + j]
        Z[bi, h1 + j] = ti.tanh(acc)
    for k in range(n_act):
        acc = W[g, o_ba + k]
        for i in range(h2):
            acc += Z[bi, h1 + i] * W[g, o_wa + i * act_pad + k]
        Z[bi, h1 + h2 + k] = acc


@ti.func
def act(W: ti.template(), Z: ti.template(), dims: ti.template(), obs: ti.template(), noise: ti.template(),
        act_out: ti.template(), mean_out: ti.template(), IO: ti.template(), t: ti.i32, bi: ti.i32, g: ti.i32,
        o: ti.template(), low: ti.f32, high: ti.f32, offset: ti.f64, obs_pad: ti.i32, act_pad: ti.i32, h1: ti.i32,
        h2: ti.i32):
    """Instance bi's action at step t: the actor's mean plus std x noise (stored unclipped, as SB3's
    buffer keeps it), clipped to the policy box, offset into the env's range, into IO; live."""
    policy_mean(W, Z, dims, obs, t, bi, g, obs_pad, act_pad, h1, h2)
    o_std = obs_pad * h1 + h1 + h1 * h2 + h2 + h2 * act_pad + act_pad
    for a in range(act_pad):
        act_out[t, bi, a] = ti.cast(0.0, ti.f32)
        mean_out[t, bi, a] = ti.cast(0.0, ti.f32)
    for a in range(dims[g, 1]):
        m = Z[bi, h1 + h2 + a]
        x = m + W[g, o_std + a] * noise[t, bi, a]
        mean_out[t, bi, a] = m
        act_out[t, bi, a] = x
        env_a = ti.cast(ti.min(ti.max(x, low), high), ti.f64) + offset
        IO[bi, o[Region.actions] + a] = ti.min(ti.max(env_a, 0.6), 1.6)
    IO[bi, o[Region.live]] = 1.0


@ti.func
def after_step(IO: ti.template(), R: ti.template(), X: ti.template(), rew: ti.template(), flags: ti.template(),
               t: ti.i32, bi: ti.i32, o: ti.template(), n_robot: ti.i32, goal_x: ti.f64, bonus: ti.f64,
               max_steps: ti.i32, obs_pad: ti.i32) -> ti.i32:
    """Reward, ending and raw observation of instance bi after its step t; returns its flags
    (1 done, 2 time-limit truncation, 4 terminated). A done instance's observation is kept as
    the terminal one (X[bi, obs_pad:]) for the caller to reset it."""
    status = ti.cast(IO[bi, o[Region.status]], ti.i32)
    x0 = R[bi, R_CX]
    com = robot_com(IO, bi, o, n_robot)
    R[bi, R_CX] = com[0]
    R[bi, R_CY] = com[1]
    # walk_to: com x progress, +bonus and done past the goal; -3 and done if unstable or exploded
    r = com[0] - x0
    goal = com[0] > goal_x
    if goal:
        r += bonus
    if status != K.OK:
        r += -3.0
    R[bi, R_T] += 1.0
    terminated = goal or (status != K.OK)
    truncated = R[bi, R_T] >= max_steps
    fl = 0
    if terminated or truncated:
        fl = 1
        if truncated and not terminated:
            fl |= 2
        if terminated:
            fl |= 4
    flags[t, bi] = fl
    rew[t, bi] = ti.cast(r, ti.f32)
    observe(IO, X, bi, o, n_robot, obs_pad)
    if fl != 0:
        for c in range(obs_pad):
            X[bi, obs_pad + c] = X[bi, c]  # the terminal observation, normalised in normalise_body
    return fl


@ti.func
def after_reset(IO: ti.template(), R: ti.template(), X: ti.template(), bi: ti.i32, o: ti.template(),
                n_robot: ti.i32, obs_pad: ti.i32):
    """A reset instance's new episode: step count, centre of mass and first observation."""
    R[bi, R_T] = 0.0
    com = robot_com(IO, bi, o, n_robot)
    R[bi, R_CX] = com[0]
    R[bi, R_CY] = com[1]
    observe(IO, X, bi, o, n_robot, obs_pad)


@ti.func
def normalise_body(g: ti.i32, t: ti.i32, n_envs: ti.i32, S: ti.template(), R: ti.template(), X: ti.template(),
                   obs: ti.template(), rew: ti.template(), flags: ti.template(), term: ti.template(),
                   gamma: ti.f64, clip_obs: ti.f64, obs_pad: ti.i32, norm_obs: ti.i32, norm_rew: ti.i32):
    """VecNormalize for body g after step t: its running statistics updated with its envs' raw
    observations and discounted returns (RunningMeanStd's arithmetic), then the normalised
    observation (obs[t + 1]), terminal observation and reward."""
    if norm_obs != 0:
        cnt = S[g, 2 * obs_pad]
        for c in range(obs_pad):
            bm = 0.0
            for e in range(n_envs):
                bm += X[g * n_envs + e, c]
            bm /= n_envs
            bv = 0.0
            if n_envs > 1:
                for e in range(n_envs):
                    d = X[g * n_envs + e, c] - bm
                    bv += d * d
                bv /= n_envs
            delta = bm - S[g, c]
            tot = cnt + n_envs
            new_mean = S[g, c] + delta * n_envs / tot
            m2 = S[g, obs_pad + c] * cnt + bv * n_envs + delta * delta * cnt * n_envs / (cnt + n_envs)
            S[g, obs_pad + c] = m2 / (cnt + n_envs)
            S[g, c] = new_mean
        S[g, 2 * obs_pad] = cnt + n_envs
    for e in range(n_envs):
        bi = g * n_envs + e
        for c in range(obs_pad):
            v = X[bi, c]
            tv = X[bi, obs_pad + c]
            if norm_obs != 0:
                sd = ti.sqrt(S[g, obs_pad + c] + EPS)
                v = ti.min(ti.max((v - S[g, c]) / sd, -clip_obs), clip_obs)
                tv = ti.min(ti.max((tv - S[g, c]) / sd, -clip_obs), clip_obs)
            obs[t + 1, bi, c] = ti.cast(v, ti.f32)
            if flags[t, bi] != 0:
                term[t, bi, c] = ti.cast(tv, ti.f32)
    o_ret = 2 * obs_pad + 1
    if norm_rew != 0:
        rm = 0.0
        for e in range(n_envs):
            bi = g * n_envs + e
            R[bi, R_RET] = R[bi, R_RET] * gamma + ti.cast(rew[t, bi], ti.f64)
            rm += R[bi, R_RET]
        rm /= n_envs
        rv = 0.0
        if n_envs > 1:
            for e in range(n_envs):
                d = R[g * n_envs + e, R_RET] - rm
                rv += d * d
            rv /= n_envs
        cnt = S[g, o_ret + 2]
        delta = rm - S[g, o_ret]
        tot = cnt + n_envs
        new_mean = S[g, o_ret] + delta * n_envs / tot
        m2 = S[g, o_ret + 1] * cnt + rv * n_envs + delta * delta * cnt * n_envs / (cnt + n_envs)
        S[g, o_ret + 1] = m2 / (cnt + n_envs)
        S[g, o_ret] = new_mean
        S[g, o_ret + 2] = cnt + n_envs
        scale = ti.sqrt(S[g, o_ret + 1] + EPS)
        for e in range(n_envs):
            bi = g * n_envs + e
            rr = ti.cast(rew[t, bi], ti.f64) / scale
            rew[t, bi] = ti.cast(ti.min(ti.max(rr, -CLIP_REWARD), CLIP_REWARD), ti.f32)
    for e in range(n_envs):
        bi = g * n_envs + e
        if flags[t, bi] != 0:
            R[bi, R_RET] = 0.0


@ti.kernel
def rollout_kernel(n_steps: ti.i32, n_envs: ti.i32, n_sub: ti.i32, F: ti.types.ndarray(), I: ti.types.ndarray(),
                   O: ti.types.ndarray(), IO: ti.types.ndarray(), st_i: ti.types.ndarray(), st_f: ti.types.ndarray(),
                   W: ti.types.ndarray(), dims: ti.types.ndarray(), noise: ti.types.ndarray(),
                   R: ti.types.ndarray(), S: ti.types.ndarray(), X: ti.types.ndarray(), Z: ti.types.ndarray(),
                   obs: ti.types.ndarray(), act_out: ti.types.ndarray(), mean_out: ti.types.ndarray(),
                   rew: ti.types.ndarray(), flags: ti.types.ndarray(), term: ti.types.ndarray(),
                   fcfg: ti.types.ndarray(), icfg: ti.types.ndarray()):
    """``n_steps`` env steps of every body's ``n_envs`` envs, packed layout.

    obs[0] holds each instance's normalised observation on entry; obs[t] is the policy's input
    at step t, and obs[n_steps] the last observation on exit. Per step t: act_out (unclipped
    action), mean_out, rew (normalised reward), flags (1 done, 2 time-limit truncation, 4
    terminated) and term (normalised terminal observation where done). S[g]: obs mean, obs var
    (obs_pad each), obs count, return mean, return var, return count. X (B, 2 obs_pad) f64 and
    Z (B, h1 + h2 + act_pad) f32 are scratch. fcfg: low, high, offset, gamma, clip_obs,
    goal_x, bonus; icfg: obs_pad, act_pad, h1, h2, max_steps, normalize_obs, normalize_reward.
    """
    low, high, offset = ti.cast(fcfg[0], ti.f32), ti.cast(fcfg[1], ti.f32), fcfg[2]
    gamma, clip_obs, goal_x, bonus = fcfg[3], fcfg[4], fcfg[5], fcfg[6]
    obs_pad, act_pad, h1, h2, max_steps = icfg[0], icfg[1], icfg[2], icfg[3], icfg[4]
    norm_obs, norm_rew = icfg[5], icfg[6]
    n_bodies = W.shape[0]
    for k in range(n_bodies * GRAIN):
        if k % GRAIN == 0:
            g = k // GRAIN
            o = offsets(O)
            for t in range(n_steps):
                for e in range(n_envs):
                    bi = g * n_envs + e
                    n_robot = I[bi, o[Region.cnt] + Count.n_robot_points]
                    act(W, Z, dims, obs, noise, act_out, mean_out, IO, t, bi, g, o, low, high, offset, obs_pad,
                        act_pad, h1, h2)
                    step_instance(n_sub, F, I, IO, st_i, st_f, bi, o)
                    if after_step(IO, R, X, rew, flags, t, bi, o, n_robot, goal_x, bonus, max_steps, obs_pad) != 0:
                        reset_instance(F, I, IO, bi, o)
                        after_reset(IO, R, X, bi, o, n_robot, obs_pad)
                normalise_body(g, t, n_envs, S, R, X, obs, rew, flags, term, gamma, clip_obs, obs_pad, norm_obs,
                               norm_rew)
