"""BatchSimulator: many EvoGym instances (world + body) stepped together.

Usage::

    sim = BatchSimulator([world_a, world_b, ...])   # worlds with a robot placed in each
    sim.reset()
    sim.step(actions)            # (B, max_actuators) float, NaN padding beyond each width
    state = sim.state()          # numpy views of the last good snapshot of every instance

Everything here is numpy in and out; Taichi lives in the layout's backend (backend.py: packed
or lanes, the same bits). Nothing in ``step`` loops over instances in Python.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass

import numpy as np

from . import kernel_cache
from . import kernels as K
from .backend import Backend, open_backend
from .layout import N_COUNTS, Count, InstanceLayout, Region, build_instance, pack
from .simd_layout import LANES
from .world import World

SUBSTEPS = 30
LAYOUTS = ("auto", "packed", "simd")
# What layout=None means (TaskBatch builds its simulator that way; bench sets it, and
# AIEA_SIM_LAYOUT=auto|simd|packed sets it for a whole process and the Ray workers it starts).
# auto by default: the same bits either way, and the lanes are about 2x per CPU second from 8
# instances on (docs/throughput.md, "Simulator: packed vs lanes"). Their cold compile (about a minute) happens once per
# machine, code version and thread count, in kernel_cache's clean-exiting child (Taichi writes its
# offline cache only at a clean exit, which Ray workers never make).
DEFAULT_LAYOUT = os.environ.get("AIEA_SIM_LAYOUT", "auto")
# "auto" runs the lane layout from SIMD_FROM_BATCH instances on (where every instance fits it),
# unless padding the last block to 8 lanes would add more than SIMD_MAX_PADDING of empty work,
# and the packed kernel otherwise. Measured with benchmarks/sim_layouts_ab.py (lanes / packed
# per CPU second): batch 4 0.88x, 8 1.52x, 12 (16 lanes) 1.23x, 16 1.58x, 64 1.57x.
SIMD_FROM_BATCH = 8
SIMD_MAX_PADDING = 0.4


def auto_layout(batch: int) -> str:
    lanes = -(-batch // LANES) * LANES
    return "simd" if batch >= SIMD_FROM_BATCH and lanes <= (1 + SIMD_MAX_PADDING) * batch else "packed"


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
    :param layout: ``packed`` (one instance per thread, its own packed topology), ``simd``
        (blocks of 8 instances in SIMD lanes over one dense 5x5 topology; instances that do
        not fit it, e.g. worlds with packages or bodies over 5x5, make the batch packed) or
        ``auto`` (``auto_layout``: by batch size, on the CPU; packed on a GPU), None
        (``DEFAULT_LAYOUT``, ``auto`` unless ``AIEA_SIM_LAYOUT`` says otherwise). Both layouts give
        the same bits; ``self.layout`` says which one runs.
    """

    def __init__(self, worlds: list[World], arch: str = "cpu", threads: int | None = None,
                 reserve: list[World] = (), layout: str | None = None):
        if not worlds:
            raise ValueError("a simulator needs at least one instance")
        layout = layout or DEFAULT_LAYOUT
        if layout not in LAYOUTS:
            raise ValueError(f"unknown layout {layout!r}; choose {', '.join(LAYOUTS)}")
        t0 = time.perf_counter()
        self.instances: list[InstanceLayout] = [build_instance(w) for w in worlds]
        reserved = [build_instance(w) for w in reserve]
        self.arrays = pack(self.instances, reserved)
        self.arch = K.init(arch, threads)
        if layout == "auto":  # lanes are a CPU layout: a GPU runs one instance per thread
            layout = auto_layout(len(worlds)) if self.arch == "cpu" else "packed"
        self.batch = len(worlds)
        a = self.arrays
        cnt = a.I[:, a.offsets[Region.cnt]: a.offsets[Region.cnt] + N_COUNTS]
        self.counts = cnt.copy()
        self.n_actuators = cnt[:, Count.n_actuators].copy()
        self.max_actuators = int(max(1, self.n_actuators.max()))
        self.n_points = cnt[:, Count.n_points].copy()
        self.n_robot_points = cnt[:, Count.n_robot_points].copy()
        self.capacity = dict(a.capacity)
        # IO stays a numpy array: Taichi reads and writes it in place on the CPU (and copies
        # it to and from the device on a GPU), so a step needs no separate transfers.
        self.io = a.IO
        self._o = {r.name: int(a.offsets[r]) for r in Region}
        self._np2 = 2 * a.capacity["NP"]
        self._live_np = np.zeros(self.batch, dtype=bool)
        self.backend: Backend = open_backend(layout, a, self.instances + reserved, self.batch, self.io)
        self.layout = self.backend.layout
        # Before the first launch: a clean-exiting child fills Taichi's offline cache once per
        # machine and code version, as Ray workers never write it (kernel_cache).
        t1 = time.perf_counter()
        self.kernel_cache = kernel_cache.ensure_compiled(self.arch, self.layout)
        self.kernel_cache_s = time.perf_counter() - t1  # a cold compile, when the child ran
        self.setup_s = t1 - t0
        self.reset()

    def replace(self, index: list[int], worlds: list[World]) -> None:
        """Give instances ``index`` new worlds (same robot; world reserved at construction, e.g.
        Catcher-v0's randomly placed package and pegs) and reset them."""
        insts = [build_instance(w) for w in worlds]
        idx = np.asarray(index, dtype=np.int32)
        self.backend.replace(idx, insts)
        for i, inst in zip(index, insts):
            self.instances[i] = inst
        self.__dict__.pop("_masks", None)
        mask = np.zeros(self.batch, dtype=bool)
        mask[idx] = True
        self.reset(mask)

    def _io(self, name: str, width: int) -> np.ndarray:
        o = self._o[name]
        return self.io[:, o: o + width]

    # ------------------------------------------------------------------ control
    def reset(self, mask: np.ndarray | None = None) -> None:
        """Restore the chosen instances (default all) to their initial state and make them live."""
        m = np.ones(self.batch, dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
        if m.shape != (self.batch,):
            raise ValueError(f"reset mask must have shape ({self.batch},), got {m.shape}")
        self.backend.reset(m.astype(np.int32))
        self._live_np = self._live_np | m

    def step(self, actions: np.ndarray, live: np.ndarray | None = None) -> np.ndarray:
        """Advance every live instance by one env step (30 substeps); return the status array.

        ``actions``: (B, A) with A >= the largest actuator count; values are clipped to
        [0.6, 1.6] like EvoGym. Instances that become unstable or fail stop being stepped.
        """
        acts = np.asarray(actions, dtype=np.float64)
        if acts.ndim != 2 or acts.shape[0] != self.batch or acts.shape[1] < self.max_actuators:
            raise ValueError(f"actions must have shape ({self.batch}, >= {self.max_actuators}), got {acts.shape}")
        if live is not None:
            self._live_np = self._live_np & np.asarray(live, dtype=bool)
        o = self._o["actions"]
        self.io[:, o: o + self.max_actuators] = acts[:, : self.max_actuators]
        self.io[:, self._o["live"]] = self._live_np
        self.backend.step(SUBSTEPS)
        status = self.io[:, self._o["status"]].astype(np.int32)
        self._live_np = self._live_np & (status == K.OK)
        return status

    # ------------------------------------------------------------------ state
    def state(self) -> SimState:
        """Snapshot after the last successful step of every instance (copies)."""
        npt = self.capacity["NP"]
        return SimState(
            pos=self._io("snap_pos", self._np2).reshape(self.batch, npt, 2).copy(),
            vel=self._io("snap_vel", self._np2).reshape(self.batch, npt, 2).copy(),
            status=self.io[:, self._o["status"]].astype(np.int32),
            live=self._live_np.copy(),
        )

    def snapshot_pos(self) -> np.ndarray:
        """(B, NP, 2) view (no copy) of the snapshot positions."""
        return self._io("snap_pos", self._np2).reshape(self.batch, self.capacity["NP"], 2)

    def object_mask(self, name: str) -> np.ndarray:
        """(B, NP) float mask of the points of object ``name`` (0 where an instance lacks it)."""
        mask = np.zeros((self.batch, self.capacity["NP"]))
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
        p = self.snapshot_pos() if pos is None else pos
        return (p * mask[..., None]).sum(axis=1) / np.maximum(mask.sum(axis=1), 1)[:, None]

    def _mask_cached(self, name: str) -> np.ndarray:
        cache = self.__dict__.setdefault("_masks", {})
        if name not in cache:
            cache[name] = self.object_mask(name)
        return cache[name]
