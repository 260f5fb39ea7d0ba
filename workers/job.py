"""The ``ray job submit`` entrypoint: ``python -m workers.job run|resume ...`` = ``aiea run|resume ...``.

    ray job submit --address http://HEAD:8265 --working-dir . -- \\
        python -m workers.job run --task Walker-v0 --max-evals 30 --archive /data/aiea-runs

(``python -m`` because a job's PATH need not hold the ``aiea`` console script.) Inside a job the
run joins the job's cluster (``RAY_ADDRESS`` is set by the job supervisor) and this process is
the driver: it submits the PPO tasks, drives the simulator pool and writes the archive.

The archive must be an **absolute** path outside the job's working directory: a job runs in a
temporary copy of ``--working-dir`` that Ray deletes later, so a relative ``--archive`` (the
default ``aiea-runs`` included) is refused with a clear message instead of silently writing the
run into that copy. Where the archive lives on a cluster: deploy/README.md.

Nothing here imports Ray at module level (``aiea_service.cli`` uses :func:`archive_problem`).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from .cluster import in_ray_job, job_submission_id

COMMANDS = ("run", "resume")


def archive_problem(archive: str | os.PathLike, environ=None, cwd: str | os.PathLike | None = None) -> str | None:
    """Why ``archive`` must not be used by this process (None: fine). Only a Ray job is restricted."""
    if not in_ray_job(environ):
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


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        print("usage: python -m workers.job run|resume [aiea run/resume flags]  (see `aiea run --help`)",
              file=sys.stderr)
        return 2
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--archive", default="aiea-runs")
    known, _ = pre.parse_known_args(argv[1:])
    problem = archive_problem(known.archive)
    if problem:
        print(f"aiea: error: {problem}", file=sys.stderr)
        return 2
    if in_ray_job():
        print(f"workers.job: Ray job {job_submission_id() or '?'}, archive {Path(known.archive).resolve()}",
              file=sys.stderr, flush=True)
    from aiea_service.cli import main as aiea_main

    return aiea_main(argv)


if __name__ == "__main__":
    sys.exit(main())
