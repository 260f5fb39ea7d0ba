"""Exact float64 states of the packed kernel after N env steps, recorded from the code before
the kernels were split into one function per phase (see aiea_service/sim/kernels.py).

The fidelity suite allows 1e-3, and the lane layout is checked only against the packed kernel
(tests/sim/simd_cases.py), so neither catches a reordering of floating-point operations inside
a phase. These digests do: any change of a single bit in any position, velocity or status of
these runs fails them. The runs are short but pass through every phase: ground and terrain
contacts, robot self-contacts, a package (object-object contacts), rigid voxels, and long
stretches of the extreme actions 0.6 / 1.6 that push actuators past the 25 % strain limit.
"""

import hashlib
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from aiea_service.body import random_body
from aiea_service.sim.simulator import BatchSimulator
from aiea_service.sim.world import place_robot
from aiea_service.tasks.runner import TaskBatch

# task, bodies' seed, number of bodies, steps -> sha256 of (positions, velocities, statuses)
# over every step, and float.hex of three coordinates of the last snapshot.
PINNED = {
    ('Walker-v0', 31, 6, 60): ('3c2e10789521512d91768613b48b2610508515bdea15cc44657b2f5668a9664a', ['0x1.22c4305a94b83p-2', '0x1.0b6d51a7c7685p-1', '0x1.96f2c0be4e0d1p-2']),
    ('Carrier-v0', 32, 3, 50): ('e3600eaa3b4c88c8f6a2147fa28aae9cef3ef4f3be148f45800ad5cdfbd346e4', ['0x1.0c49d2354d164p-1', '0x1.33af3a61f3ba1p-1', '0x1.b7152228b15e7p-2']),
    ('Climber-v0', 33, 3, 40): ('ccc1619a15dfd845fd408400b3c094f6490ac6a2177e44fbe0f6c92afcf35872', ['0x1.ddca4dbf72ac2p-2', '0x1.3119dbbd074e1p-1', '0x1.c0f95c86d7746p-4']),
    ('UpStepper-v0', 34, 4, 40): ('a0dacf4119984658df1690eda30e2ad1e70176efa1d48c23e688625734216259', ['0x1.e564ecf302a50p-5', '0x1.1118bc79cca43p-1', '0x1.5a7cf6b4c05d7p-3']),
}


def bang_bang(t: int, width: int) -> np.ndarray:
    """0.6 or 1.6 held for 8 steps, shifted by 3 steps from one actuator to the next."""
    return np.where(((t + 3 * np.arange(width)) // 8) % 2 == 0, 1.6, 0.6)


def run(task: str, seed: int, n: int, steps: int, layout: str = "packed") -> tuple[str, list[str], BatchSimulator]:
    rng = np.random.default_rng(seed)
    tb = TaskBatch(task, [random_body(rng) for _ in range(n)])
    sim = BatchSimulator([place_robot(tb.spec.base_world(r), b, *tb.spec.anchor) for b, r in zip(tb.bodies, tb.rngs)],
                         layout=layout)
    assert sim.layout == layout
    sim.reset()
    h = hashlib.sha256()
    for t in range(steps):
        status = sim.step(np.repeat(bang_bang(t, sim.max_actuators)[None], n, 0))
        st = sim.state()
        for arr in (st.pos, st.vel, status.astype(np.int64)):
            h.update(np.ascontiguousarray(arr).tobytes())
    pos = sim.state().pos
    picks = [float(pos[0, 0, 0]).hex(), float(pos[-1, 1, 1]).hex(), float(pos[n // 2, 2, 0]).hex()]
    return h.hexdigest(), picks, sim


@pytest.mark.parametrize("case", sorted(PINNED))
def test_packed_kernel_bits_are_pinned(case):
    digest, picks, _ = run(*case)
    want_digest, want_picks = PINNED[case]
    assert picks == want_picks
    assert digest == want_digest


# The lane layout holds every world above but Carrier's (a package: tests/sim/simd_cases.py). It
# runs in a process of its own, for the reason given in tests/sim/test_simd.py.
SIMD_SCRIPT = """
from tests.sim.test_pinned_states import PINNED, run
for case in sorted(PINNED):
    if case[0] != "Carrier-v0":
        digest, picks, _ = run(*case, layout="simd")
        print(case, digest, picks)
"""


def test_lane_layout_bits_are_pinned():
    proc = subprocess.run([sys.executable, "-c", SIMD_SCRIPT], capture_output=True, text=True, timeout=1800,
                          cwd=Path(__file__).parents[2])
    assert proc.returncode == 0, proc.stderr[-3000:]
    got = [line for line in proc.stdout.splitlines() if line.startswith("(")]
    want = [f"{case} {PINNED[case][0]} {PINNED[case][1]}" for case in sorted(PINNED) if case[0] != "Carrier-v0"]
    assert got == want
