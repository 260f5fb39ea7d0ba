"""A stored evaluation's export (``aiea export``'s files, zipped) as a Ray task: the dashboard's download.

The coordinator never runs the simulator or loads a policy itself: it reads the row and the stored
policy from the archive and asks Ray for the zip (the GIF is an open-loop replay). Like the
animation frames (workers/frames.py) the task reserves no CPU: one short rollout per click.
"""

from __future__ import annotations

import ray


def export_zip(task: str, run_id: str, row: dict, policy: bytes, arch: str = "cpu") -> bytes:
    """The export of one evaluation as a zip with the files under ``<run_id>-eval<id>/`` (a plain function)."""
    from aiea_service.export import build_export, zip_files
    from aiea_service.sim import kernels

    kernels.init(arch, threads=1)  # once per worker process
    files = build_export(task, run_id, row, policy, gif=True)
    return zip_files(files, folder=f"{run_id}-eval{row['eval_id']}")


export_task = ray.remote(num_cpus=0, max_retries=1)(export_zip)


def submit_export(task: str, run_id: str, row: dict, policy: bytes) -> ray.ObjectRef:
    """Start :func:`export_zip` on the connected cluster; await ``ref.future()`` (the coordinator)."""
    return export_task.remote(task, run_id, row, policy)
