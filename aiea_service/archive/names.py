"""Names and folder layout of the archive (the on-disk contract in docs/contracts.md).

Run ids and eval ids become path components (``<root>/<run_id>/``,
``policies/<eval_id>.zip``), so both are checked here before any path is built: a run id
with a separator, ``..``, or a leading dot could escape the run folder or hide a file, and
an eval id is a non-negative integer (the evolution core numbers real evaluations 0, 1, ...).
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import InvalidNameError

DEFAULT_ROOT = Path("aiea-runs")
ROOT_ENV = "AIEA_ARCHIVE"
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,127}")
_RULE = "1-128 characters from letters, digits, '.', '_' and '-', starting with a letter or digit, without '..'"

MANIFEST = "manifest.json"
EVALUATIONS = "evaluations"
POLICIES = "policies"
LEASE = "lease.json"
LEASE_LOCK = ".lease.lock"
STAGING = ".staging"  # temp files of writes in flight (same filesystem as the run, outside evaluations/)
TMP_PREFIX = ".inprogress-"  # hidden: pyarrow, DuckDB and polars globs of *.parquet all skip it
TMP_SUFFIX = ".tmp"


def check_name(name: object, what: str = "run id") -> str:
    """Return ``name`` if it is a safe single path component, else raise InvalidNameError."""
    if not isinstance(name, str):
        raise InvalidNameError(f"{what} must be a string, got {type(name).__name__}")
    if not _NAME.fullmatch(name) or ".." in name:
        shown = name if len(name) <= 80 else name[:77] + "..."
        raise InvalidNameError(f"invalid {what} {shown!r}: use {_RULE} (no path separators)")
    return name


def default_root() -> Path:
    """The archive root: ``$AIEA_ARCHIVE`` if set, else ``./aiea-runs`` (the contract default)."""
    return Path(os.environ.get(ROOT_ENV) or DEFAULT_ROOT)


def check_eval_id(value: object, what: str = "eval id") -> int:
    """Return ``value`` as an int if it is a non-negative integer id, else raise InvalidNameError."""
    if not isinstance(value, int | np.integer) or isinstance(value, bool | np.bool_) or value < 0:
        raise InvalidNameError(f"{what} must be a non-negative integer, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class RunPaths:
    """Every path of one run folder, built from a checked run id."""

    root: Path
    run_id: str

    def __post_init__(self) -> None:
        check_name(self.run_id, "run id")
        object.__setattr__(self, "root", Path(self.root))

    @property
    def run_dir(self) -> Path:
        return self.root / self.run_id

    @property
    def manifest(self) -> Path:
        return self.run_dir / MANIFEST

    @property
    def evaluations(self) -> Path:
        return self.run_dir / EVALUATIONS

    @property
    def policies(self) -> Path:
        return self.run_dir / POLICIES

    @property
    def staging(self) -> Path:
        return self.run_dir / STAGING

    @property
    def lease(self) -> Path:
        return self.run_dir / LEASE

    def policy(self, eval_id: int) -> Path:
        return self.policies / f"{check_eval_id(eval_id)}.zip"


def committed_files(evaluations_dir: Path) -> list[Path]:
    """The committed evaluation files of a run, in write order (temp files excluded)."""
    if not evaluations_dir.is_dir():
        return []
    return sorted(p for p in evaluations_dir.iterdir()
                  if p.suffix == ".parquet" and not p.name.startswith((".", "_")) and p.is_file())
