"""The packed layout as a backend (backend.Backend): one instance per thread over its own rows."""

from __future__ import annotations

import numpy as np
import taichi as ti

from . import kernels as K
from .launch import Launcher
from .layout import BatchArrays, InstanceLayout, pack_rows
from .policy_rollout import rollout_kernel


def to_device(arr: np.ndarray):
    """A Taichi ndarray holding ``arr`` (float64 or int32)."""
    out = ti.ndarray(ti.f64 if arr.dtype == np.float64 else ti.i32, arr.shape)
    out.from_numpy(np.ascontiguousarray(arr))
    return out


class PackedRows:
    """The packed rows of a batch in Taichi ndarrays: F, I, the offsets O and the static grid.

    Both backends keep them: the lanes read the packed counts (I) in their rollout."""

    def __init__(self, arrays: BatchArrays):
        self.plan = arrays.plan
        self.F = to_device(arrays.F)
        self.I = to_device(arrays.I)
        self.O = to_device(np.asarray(arrays.offsets))
        self.st_i = to_device(arrays.plan.static_i)
        self.st_f = to_device(arrays.plan.static_f)

    def replace(self, index: np.ndarray, instances: list[InstanceLayout]) -> None:
        F, I = pack_rows(self.plan, instances)
        K.set_rows_kernel(self.F, self.I, F, I, index)


class PackedBackend:
    """kernels.py's step, reset and set-rows kernels, and policy_rollout's rollout kernel."""

    layout = "packed"

    def __init__(self, rows: PackedRows, io: np.ndarray):
        self.rows, self.io = rows, io
        self.step_launch = Launcher(K.step_kernel)  # launch.py: Taichi's per-call work once

    def reset(self, mask: np.ndarray) -> None:
        r = self.rows
        K.reset_kernel(r.F, r.I, r.O, self.io, mask)

    def step(self, n_sub: int) -> None:
        r = self.rows
        self.step_launch(n_sub, r.F, r.I, r.O, self.io, r.st_i, r.st_f)

    def replace(self, index: np.ndarray, instances: list[InstanceLayout]) -> None:
        self.rows.replace(index, instances)

    def rollout(self, n_steps: int, n_envs: int, n_sub: int, arrays: tuple) -> None:
        r = self.rows
        rollout_kernel(n_steps, n_envs, n_sub, r.F, r.I, r.O, self.io, r.st_i, r.st_f, *arrays)
