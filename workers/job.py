"""The ``ray job submit`` entrypoint: ``python -m workers.job run|resume ...`` = ``aiea run|resume ...``.

    ray job submit --address http://HEAD:8265 --working-dir . -- \\
        python -m workers.job run --task Walker-v0 --max-evals 30 --archive /data/aiea-runs

(``python -m`` because a job's PATH need not hold the ``aiea`` console script.) Inside a job the
run joins the job's cluster (``RAY_ADDRESS`` is set by the job supervisor) and this process is
the driver: it submits the PPO tasks, drives the simulator pool and writes the archive.

The archive must be an **absolute** path outside the job's working directory: a job runs in a
temporary copy of ``--working-dir`` that Ray deletes later, so a relative ``--archive`` (the
default ``aiea-runs`` included) is refused with a clear message instead of silently writing the
run into that copy (the rule: ``aiea_service.archive.location``). Where the archive lives on a
cluster: deploy/README.md.

This module checks the archive and then becomes ``python -m aiea_service`` (``os.execv``: the same
process, so the job supervisor's signals and logs reach the run): it never imports the command
line, which is the composition root above this layer. Nothing here imports Ray.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from aiea_service.archive.location import archive_problem

from .cluster import in_ray_job, job_submission_id

COMMANDS = ("run", "resume")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        print("usage: python -m workers.job run|resume [aiea run/resume flags]  (see `aiea run --help`)",
              file=sys.stderr)
        return 2
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--archive", default="aiea-runs")
    known, _ = pre.parse_known_args(argv[1:])
    job = in_ray_job()
    problem = archive_problem(known.archive, job)
    if problem:
        print(f"aiea: error: {problem}", file=sys.stderr)
        return 2
    if job:
        print(f"workers.job: Ray job {job_submission_id() or '?'}, archive {Path(known.archive).resolve()}",
              file=sys.stderr, flush=True)
    sys.stdout.flush()
    os.execv(sys.executable, [sys.executable, "-m", "aiea_service", *argv])
    return 0  # not reached: execv replaces this process


if __name__ == "__main__":
    sys.exit(main())
