"""What every command of the ``aiea`` command line shares: its one-line error and its JSON output."""

from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any, TypeVar

T = TypeVar("T")


class CliError(Exception):
    """Bad input to a command: ``main`` prints ``aiea: error: <message>`` and exits with status 2."""


def print_json(obj: Any) -> None:
    print(json.dumps(obj))


def archive_errors(fn: Callable[[], T]) -> T:
    """``fn()``, with an archive error (no such run, a damaged one, a live writer) as a CliError."""
    from ..archive import ArchiveError

    try:
        return fn()
    except ArchiveError as exc:
        raise CliError(str(exc)) from None


def check_archive(archive: str) -> None:
    """Refuse an archive this process must not write into (a relative one under a Ray job)."""
    from workers.cluster import in_ray_job  # no Ray import

    from ..archive.location import archive_problem

    problem = archive_problem(archive, in_ray_job())
    if problem:
        raise CliError(problem)
