"""Kernel launches without Taichi's per-call Python argument handling.

Calling a ``@ti.kernel`` runs, in Python, for every call: the template-instance lookup over all
arguments, a type dispatch per argument and the compiled-kernel cache lookup. For the step
kernel that is about 80 µs of the 130 µs a launch costs before any physics (measured on a
2-vCPU AMD EPYC, a one-instance Walker-v0 batch with 0 substeps: 130 → 50 µs per
launch; docs/throughput.md), a fifth to a third of a one-instance env step. ``Launcher`` takes the normal path once
(which compiles or loads the kernel and checks the arguments), keeps the compiled kernel, and
then sets each argument on a fresh launch context directly, by the kind the first call had:
an int, a Taichi ndarray or a C-contiguous numpy array. The kernel and its inputs are the same,
so the results are bit for bit the same (tests/sim/test_launch.py).

It uses Taichi 1.7.4's internals (``Kernel.ensure_compiled``, ``compiled_kernels``,
``make_launch_context``, ``Program.compile_kernel``/``launch_kernel``), pinned in
pyproject.toml. Where they are missing, or with ``AIEA_FAST_LAUNCH=0``, calls take Taichi's
normal path.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import numpy as np

INT, NDARRAY, NUMPY = range(3)


def enabled() -> bool:
    return os.environ.get("AIEA_FAST_LAUNCH", "1") != "0"


class Launcher:
    """Launch ``kernel`` (a ``@ti.kernel`` without templates or return value) with arguments of
    the kinds its first call had."""

    def __init__(self, kernel: Callable) -> None:
        self.kernel = kernel
        self._ready = False
        self.fast = False

    def __call__(self, *args: Any) -> None:
        if self._ready:
            if self.fast:
                self._launch(args)
            else:
                self.kernel(*args)
            return
        self.kernel(*args)  # the normal path: compiles or loads, checks every argument
        self._ready = True
        self.fast = enabled() and self._prepare(args)

    def _prepare(self, args: tuple) -> bool:
        try:
            from taichi.lang import impl
            from taichi.lang._ndarray import Ndarray

            kinds = []
            for v in args:
                if isinstance(v, (bool, np.bool_)):
                    return False
                if isinstance(v, (int, np.integer)):
                    kinds.append(INT)
                elif isinstance(v, Ndarray):
                    kinds.append(NDARRAY)
                elif isinstance(v, np.ndarray) and v.flags.c_contiguous:
                    kinds.append(NUMPY)
                else:
                    return False
            primal = self.kernel._primal
            t_kernel = primal.compiled_kernels[primal.ensure_compiled(*args)]
            prog = impl.get_runtime().prog
            self._data = prog.compile_kernel(prog.config(), prog.get_device_caps(), t_kernel)
        except Exception:  # another Taichi: its normal path
            return False
        self._kinds = tuple(kinds)
        self._t_kernel = t_kernel
        self._prog = prog
        return True

    def _launch(self, args: tuple) -> None:
        if len(args) != len(self._kinds):
            raise TypeError(f"{len(self._kinds)} arguments needed, {len(args)} given")
        ctx = self._t_kernel.make_launch_context()
        for i, (kind, v) in enumerate(zip(self._kinds, args)):
            if kind == INT:
                ctx.set_arg_int((i,), int(v))
            elif kind == NDARRAY:
                ctx.set_arg_ndarray((i,), v.arr)
            else:  # the array Taichi reads and writes in place (copies to and from a GPU)
                if not v.flags.c_contiguous:
                    raise ValueError("the numpy argument must stay C-contiguous")
                ctx.set_arg_external_array_with_shape((i,), int(v.ctypes.data), v.nbytes, v.shape, 0)
        self._prog.launch_kernel(self._data, ctx)
