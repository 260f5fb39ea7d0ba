"""Where an archive may live: a driver that runs as a Ray job must not write into the job's working
directory, a temporary copy of ``--working-dir`` that Ray deletes later (deploy/README.md).

Pure path logic: whether this process is a Ray job is the caller's to say (``workers.cluster.in_ray_job``).
"""

from __future__ import annotations

import os
from pathlib import Path


def archive_problem(archive: str | os.PathLike, in_job: bool, cwd: str | os.PathLike | None = None) -> str | None:
    """Why ``archive`` must not be used by this process (None: fine). Only a Ray job is restricted:
    a relative path, or one inside the job's working directory ``cwd`` (default: the current one)."""
    if not in_job:
        return None
    path = Path(archive).expanduser()
    if not path.is_absolute():
        return (f"--archive {str(archive)!r} is a relative path, and this run is a Ray job: it would be written "
                "into the job's temporary working directory, which Ray deletes. Give an absolute path on the "
                "driver's node or a mounted volume, e.g. --archive /data/aiea-runs (see deploy/README.md)")
    work = Path(cwd or os.getcwd()).resolve()
    real = path.resolve()
    if real == work or work in real.parents:
        return (f"--archive {str(archive)!r} is inside the Ray job's temporary working directory ({work}), "
                "which Ray deletes; give an absolute path outside it, e.g. /data/aiea-runs (see deploy/README.md)")
    return None
