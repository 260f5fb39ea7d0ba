"""BatchSimulator: many EvoGym instances (world + body) stepped together.

Usage::

    sim = BatchSimulator([world_a, world_b, ...])   # worlds with a robot placed in each
    sim.reset()
    sim.step(actions)            # (B, max_actuators) float, NaN padding beyond each width
    state = sim.state()          # numpy views of the last good snapshot of every instance

Everything here is numpy in and out; Taichi lives in ``kernels``. Nothing in ``step`` loops
over instances in Python.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from . import kernels as K
from .layout import C, InstanceLayout, build_instance, pack
from .world import World

SUBSTEPS = 30


@dataclass
class SimState:
    """Per-instance state after the last successful env step (snapshot), numpy copies."""

    pos: np.ndarray  # (B, NP, 2) point positions, simulator units (voxel = 0.1)
    vel: np.ndarray  # (B, NP, 2) RK4 point velocities
    status: np.ndarray  # (B,) 0 ok, 1 unstable (self-intersection abort), 2 failed (exploded)
    live: np.ndarray  # (B,) bool: instance still being stepped


class BatchSimulator:
    """Batched Taichi re-implementation of EvoGym's physics.

    :param worlds: one World per instance, each with exactly one robot placed in it.
    :param arch: ``cpu``, ``cuda`` or ``auto`` (Taichi is initialised once per process; the
        first simulator decides the arch).
    :param threads: CPU threads for Taichi (first simulator in the process decides).
    """

    def __init__(self, worlds: list[World], arch: str = "cpu", threads: int | None = None):
        if not worlds:
            raise ValueError("a simulator needs at least one instance")
        t0 = time.perf_counter()
        self.instances: list[InstanceLayout] = [build_instance(w) for w in worlds]
        self.arrays = pack(self.instances)
        self.arch = K.init(arch, threads)
        self.batch = len(worlds)
        a = self.arrays
        self.counts = a.counts
        self.n_actuators = a.counts[:, C["n_actuators"]].copy()
        self.max_actuators = int(max(1, self.n_actuators.max()))
        self.n_points = a.counts[:, C["n_points"]].copy()
        self.n_robot_points = a.counts[:, C["n_robot_points"]].copy()
        import taichi as ti

        def nd(arr: np.ndarray):
            dtype = ti.f64 if arr.dtype == np.float64 else ti.i32
            out = ti.ndarray(dtype, arr.shape)
            out.from_numpy(np.ascontiguousarray(arr, dtype=np.float64 if dtype == ti.f64 else np.int32))
            return out

        def zeros(shape, dtype=np.float64):
            return nd(np.zeros(shape, dtype=dtype))

        b, npt = a.pos0.shape[:2]
        ns = a.spring_ab.shape[1]
        nv = a.dyn_voxels.shape[1]
        self._counts = nd(a.counts)
        self._pos0 = nd(a.pos0)
        self._fixed = nd(a.fixed)
        self._sab = nd(a.spring_ab)
        self._sf = nd(a.spring_f)
        self._dv = nd(a.dyn_voxels)
        self._rigid = nd(a.rigid_edges)
        self._act = nd(a.act_edges)
        self._st_i = nd(a.static_i)
        self._st_f = nd(a.static_f)
        self._pos = zeros((b, npt, 2))
        self._vel = zeros((b, npt, 2))
        self._vt = zeros((b, npt, 2))
        self._plast = zeros((b, npt, 2))
        self._snap_pos = zeros((b, npt, 2))
        self._snap_vel = zeros((b, npt, 2))
        self._sgoal = zeros((b, ns))
        self._srest = zeros((b, ns))
        self._fc = zeros((b, npt, 2))
        self._frc = zeros((b, npt, 2))
        self._ps = zeros((b, npt, 2))
        self._vs = zeros((b, npt, 2))
        self._acc_p = zeros((b, npt, 2))
        self._acc_v = zeros((b, npt, 2))
        self._bbox = zeros((b, nv, 4))
        self._sc = zeros((b, 2, 4, 4))
        self._sci = zeros((b, 2, 4), np.int32)
        self._status = zeros((b,), np.int32)
        self._done = zeros((b,), np.int32)
        self._actions = zeros((b, self.max_actuators))
        self._live = zeros((b,), np.int32)
        self._live_np = np.zeros(b, dtype=np.int32)
        self._state_cache: SimState | None = None
        self.setup_s = time.perf_counter() - t0
        self.reset()

    # ------------------------------------------------------------------ control
    def reset(self, mask: np.ndarray | None = None) -> None:
        """Restore the chosen instances (default all) to their initial state and make them live."""
        m = np.ones(self.batch, dtype=np.int32) if mask is None else np.asarray(mask, dtype=bool).astype(np.int32)
        if m.shape != (self.batch,):
            raise ValueError(f"reset mask must have shape ({self.batch},), got {m.shape}")
        mask_nd = self._upload_i32(m)
        K.reset_kernel(mask_nd, self._counts, self._pos0, self._pos, self._vel, self._vt, self._plast,
                       self._snap_pos, self._snap_vel, self._status, self._sf, self._sgoal)
        self._live_np = np.where(m.astype(bool), 1, self._live_np).astype(np.int32)
        self._state_cache = None

    def step(self, actions: np.ndarray, live: np.ndarray | None = None) -> np.ndarray:
        """Advance every live instance by one env step (30 substeps); return the status array.

        ``actions``: (B, A) with A >= each instance's actuator count; values are clipped to
        [0.6, 1.6] like EvoGym. Instances that are unstable or failed stop being stepped.
        """
        acts = np.asarray(actions, dtype=np.float64)
        if acts.ndim != 2 or acts.shape[0] != self.batch or acts.shape[1] < self.max_actuators:
            raise ValueError(f"actions must have shape ({self.batch}, >= {self.max_actuators}), got {acts.shape}")
        if live is not None:
            self._live_np = (self._live_np & np.asarray(live, dtype=bool)).astype(np.int32)
        self._actions.from_numpy(np.ascontiguousarray(acts[:, : self.max_actuators]))
        self._live.from_numpy(self._live_np)
        K.step_kernel(SUBSTEPS, self._live, self._counts, self._actions, self._pos, self._vel, self._vt,
                      self._plast, self._snap_pos, self._snap_vel, self._fixed, self._sab, self._sf,
                      self._sgoal, self._srest, self._dv, self._rigid, self._act, self._st_i, self._st_f,
                      self._fc, self._frc, self._ps, self._vs, self._acc_p, self._acc_v, self._bbox,
                      self._sc, self._sci, self._status, self._done)
        self._state_cache = None
        status = self._status.to_numpy()
        self._live_np = (self._live_np & (status == K.OK)).astype(np.int32)
        return status

    # ------------------------------------------------------------------ state
    def state(self) -> SimState:
        if self._state_cache is None:
            self._state_cache = SimState(
                pos=self._snap_pos.to_numpy(),
                vel=self._snap_vel.to_numpy(),
                status=self._status.to_numpy(),
                live=self._live_np.astype(bool),
            )
        return self._state_cache

    def object_mask(self, name: str) -> np.ndarray:
        """(B, NP) float mask of the points of object ``name`` (0 where an instance lacks it)."""
        npt = self.arrays.pos0.shape[1]
        mask = np.zeros((self.batch, npt))
        for b, inst in enumerate(self.instances):
            try:
                lo, hi = inst.object_range(name)
            except KeyError:
                continue
            mask[b, lo:hi] = 1.0
        return mask

    def object_com(self, name: str, pos: np.ndarray | None = None) -> np.ndarray:
        """(B, 2) unweighted mean of the object's points (all masses are 1)."""
        mask = self._mask_cached(name)
        p = self.state().pos if pos is None else pos
        return (p * mask[..., None]).sum(axis=1) / np.maximum(mask.sum(axis=1), 1)[:, None]

    def _mask_cached(self, name: str) -> np.ndarray:
        cache = self.__dict__.setdefault("_masks", {})
        if name not in cache:
            cache[name] = self.object_mask(name)
        return cache[name]

    def _upload_i32(self, arr: np.ndarray):
        import taichi as ti

        out = ti.ndarray(ti.i32, arr.shape)
        out.from_numpy(np.ascontiguousarray(arr, dtype=np.int32))
        return out
