"""What BatchSimulator asks of a layout (``Backend``), and the choice between the two.

A backend steps the instances' physics in its own arrays; it shares with the simulator the IO
rows (layout.IO_REGIONS, one numpy row per instance: actions and live flags in, status and
snapshot out), which Taichi reads and writes in place. Two implementations, the same bits:

- ``packed_backend.PackedBackend`` (``packed``): one instance per thread over its own packed
  rows (layout.py, kernels.py).
- ``lanes_backend.LanesBackend`` (``simd``): blocks of LANES instances in SIMD lanes over one
  dense 5x5 topology (simd_layout.py, simd_kernels.py), for batches whose every instance fits it.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from . import kernels as K
from .lanes_backend import LanesBackend, lanes_of
from .launch import Launcher
from .layout import BatchArrays, InstanceLayout
from .packed_backend import PackedBackend, PackedRows


class Backend(Protocol):
    """One layout's kernels over a batch. Every call launches kernels; none returns data (the
    results are in the IO rows)."""

    layout: str  # "packed" or "simd" (BatchSimulator.layout)
    step_launch: Launcher  # the step kernel's launcher (launch.py)

    def reset(self, mask: np.ndarray) -> None:
        """Instances where ``mask`` (B,) int32 is non-zero back to their initial state, status OK."""

    def step(self, n_sub: int) -> None:
        """One env step (``n_sub`` substeps) of every live instance whose status is OK, its
        actions already in the IO rows: actuate, the substeps, finish (status, snapshot)."""

    def replace(self, index: np.ndarray, instances: list[InstanceLayout]) -> None:
        """Instances ``index`` (int32) get new layouts (worlds reserved at construction); no reset."""

    def rollout(self, n_steps: int, n_envs: int, n_sub: int, arrays: tuple) -> None:
        """``n_steps`` env steps of the PPO rollout kernel of this layout (policy_rollout), with
        ``arrays`` its arguments after the simulator's (W, dims, noise, ... icfg)."""


def open_backend(layout: str, arrays: BatchArrays, instances: list[InstanceLayout], batch: int,
                 io: np.ndarray) -> Backend:
    """The ``simd`` backend when asked for, on Taichi's own thread (the lanes step in Taichi
    fields, which another thread may not touch: it aborts the process) and where every instance
    of ``instances`` (the batch's, then the reserved ones) fits the lanes; ``packed`` otherwise."""
    rows = PackedRows(arrays)
    if layout == "simd" and K.on_init_thread():
        lanes = lanes_of(instances, arrays.plan)
        if lanes is not None:
            return LanesBackend(rows, arrays.plan, lanes[:batch], io)
    return PackedBackend(rows, io)
