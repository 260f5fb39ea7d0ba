"""The lane layout as a backend (backend.Backend): blocks of LANES instances in SIMD lanes."""

from __future__ import annotations

import numpy as np
import taichi as ti

from . import simd_kernels as SK
from .launch import Launcher
from .layout import InstanceLayout, Plan, Region
from .packed_backend import PackedRows, to_device
from .policy_rollout_lanes import lanes_rollout_kernel
from .simd_layout import LANES, Lane, lane_of, pack_lanes, put_lane, put_terrain_band


def lanes_of(instances: list[InstanceLayout], plan: Plan) -> list[Lane] | None:
    """Every instance in lane form, or None when one of them does not fit the dense topology."""
    lanes = [lane_of(inst, plan) for inst in instances]
    return None if any(ln is None for ln in lanes) else lanes


def _to_lanes(arr: np.ndarray):
    """A Taichi ndarray of LANES-vectors holding ``arr`` (last axis: the lanes)."""
    out = ti.Vector.ndarray(LANES, ti.f64 if arr.dtype == np.float64 else ti.i32, arr.shape[:-1])
    out.from_numpy(np.ascontiguousarray(arr))
    return out


class LanesBackend:
    """simd_kernels' step and reset kernels over the lane arrays (F, I, the static points S), at
    most MAX_BLOCKS blocks per launch, and policy_rollout_lanes' rollout kernel. The packed rows
    are kept in step too (replace), for the rollout's counts."""

    layout = "simd"

    def __init__(self, rows: PackedRows, plan: Plan, lanes: list[Lane], io: np.ndarray):
        SK.allocate_fields()  # after Taichi's init, before any lane kernel compiles
        self.rows, self.plan, self.io = rows, plan, io
        F, I, S = pack_lanes(lanes, plan.capacity["NSTAT"])
        put_terrain_band(F, I, plan.static_i, plan.static_f)
        self.F, self.I, self.S = _to_lanes(F), _to_lanes(I), _to_lanes(S)
        occ = plan.static_i[..., 0] != 0  # (W, GH, GW)
        cols = np.arange(occ.shape[2])
        rows_lr = np.stack([np.where(occ, cols, occ.shape[2]).min(axis=2), np.where(occ, cols, -1).max(axis=2)],
                           axis=-1)
        self.st_r = to_device(rows_lr.astype(np.int32))  # occupied columns of every static row (lo > hi: none)
        self.n_blocks = F.shape[0]
        # the IO columns the lane kernels take as arguments (their offsets vary with the batch)
        self._io_cols = tuple(int(plan.offsets[r]) for r in (Region.actions, Region.live, Region.status,
                                                              Region.done, Region.snap_pos, Region.snap_vel))
        self.step_launch = Launcher(SK.step_kernel)  # launch.py: Taichi's per-call work once

    def _launches(self):
        """(first block, blocks) of every launch: at most MAX_BLOCKS blocks each (the scratch slots)."""
        for b0 in range(0, self.n_blocks, SK.MAX_BLOCKS):
            yield b0, min(SK.MAX_BLOCKS, self.n_blocks - b0)

    def reset(self, mask: np.ndarray) -> None:
        _, _, o_status, _, o_sp, o_sv = self._io_cols
        SK.reset_kernel(self.F, self.I, self.io, mask, o_status, o_sp, o_sv)

    def step(self, n_sub: int) -> None:
        r = self.rows
        for b0, nb in self._launches():
            self.step_launch(n_sub, self.F, self.I, self.S, self.io, r.st_i, r.st_f, self.st_r, b0, nb,
                             *self._io_cols)

    def replace(self, index: np.ndarray, instances: list[InstanceLayout]) -> None:
        self.rows.replace(index, instances)
        lanes = [lane_of(inst, self.plan) for inst in instances]
        if any(ln is None for ln in lanes):
            raise ValueError("a replacement world does not fit the lane layout it was reserved for")
        F, I, S = self.F.to_numpy(), self.I.to_numpy(), self.S.to_numpy()
        for i, ln in zip(index, lanes):
            put_lane(F, I, S, int(i), ln)
        put_terrain_band(F, I, self.plan.static_i, self.plan.static_f)
        self.F.from_numpy(F)
        self.I.from_numpy(I)
        self.S.from_numpy(S)

    def rollout(self, n_steps: int, n_envs: int, n_sub: int, arrays: tuple) -> None:
        r = self.rows
        for b0, nb in self._launches():
            lanes_rollout_kernel(n_steps, n_envs, n_sub, self.F, self.I, self.S, self.io, r.st_i, r.st_f, self.st_r,
                                 r.O, r.I, b0, nb, *arrays)
