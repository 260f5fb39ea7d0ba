"""A design's rollout frames (the dashboard's animation) as a Ray task.

The coordinator never runs the simulator itself: it asks Ray for the frames of a stored design
(its body replaying its a* open loop, as ``aiea verify`` does) and caches the answer.

The task reserves :data:`FRAME_CPUS` of a CPU: with none reserved, anonymous animation requests
took about 0.9 CPU beside PPO that Ray believed it had to itself. A quarter is
accounted for, so Ray's scheduler sees the work, yet it still fits beside a generation of PPO
trainings: the private instance's headroom CPU (``workers.cluster``) holds the simulator pool's
0.25-CPU actors and these tasks, so a dashboard click does not queue behind every training; the
coordinator runs at most ``--frame-jobs`` (4) of them at once, i.e. one CPU.
"""

from __future__ import annotations

import numpy as np
import ray


def rollout_frames(task: str, body: list, actions: list, every: int, arch: str = "cpu") -> dict:
    """The body of the task (a plain function: callable without Ray for debugging):
    ``{"world": [polygon, ...], "frames": [{step, robot_com, polygons}, ...]}``, the static
    (all-FIXED) world objects once in ``world`` and only the moving objects in each frame."""
    from aiea_service.render import rollout_geometry
    from aiea_service.sim import kernels

    kernels.init(arch, threads=1)  # once per worker process
    return rollout_geometry(task, np.asarray(body, dtype=np.int8), np.asarray(actions, dtype=np.float64),
                            every=every, split_static=True)


FRAME_CPUS = 0.25
frames_task = ray.remote(num_cpus=FRAME_CPUS, max_retries=2)(rollout_frames)


def submit_frames(task: str, body: list, actions: list, every: int) -> ray.ObjectRef:
    """Start :func:`rollout_frames` on the connected cluster; await ``ref.future()`` (the coordinator)."""
    return frames_task.remote(task, body, actions, every)

