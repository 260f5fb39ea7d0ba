"""Parquet archive of a run: manifest, evaluation batches, policies, one writer per run (docs/contracts.md contract).

Layout (``root`` defaults to ``./aiea-runs``, or ``$AIEA_ARCHIVE``)::

    <root>/<run_id>/manifest.json            config, status, seeds, code + schema version, times
    <root>/<run_id>/evaluations/*.parquet    one file per write batch, committed by atomic rename
    <root>/<run_id>/policies/<eval_id>.zip   SB3 policy of a real evaluation
    <root>/<run_id>/lease.json               the current writer (pid, host, heartbeat)

Rows are :class:`RealRow`, :class:`SurrogateRow` and :class:`AuditRow` (or dicts of their
fields); the columns are declared once, in :class:`EvaluationRow` (``rows.py``).
Write with :class:`RunWriter` (``create`` a run or ``open`` it to resume), read with
:class:`RunReader` / :func:`list_runs`, or point any Parquet reader at ``evaluations/``.
"""

from .errors import (
    ArchiveCorruptError,
    ArchiveError,
    DuplicateEvaluationError,
    InvalidNameError,
    LeaseHeldError,
    LeaseLostError,
    RunExistsError,
    RunNotFoundError,
    SchemaError,
    StatusTransitionError,
)
from .lease import Lease, LeaseInfo, lease_live, read_lease
from .manifest import RUN_STATUSES, TRANSITIONS, Manifest, read_manifest
from .names import DEFAULT_ROOT, RunPaths, check_eval_id, check_name, default_root
from .reader import RealEvaluations, RunInfo, RunReader, list_runs, open_run, read_evaluations
from .rows import AuditRow, EvaluationRow, RealRow, SurrogateRow
from .schema import (
    COLUMN_NAMES,
    EVALUATION_SCHEMA,
    KINDS,
    ORIGINS,
    SCHEMA_VERSION,
    actions_array,
    as_matrix,
    body_array,
    build_table,
    columns,
)
from .writer import RunWriter, WriteResult

__all__ = [
    "ArchiveCorruptError", "ArchiveError", "DuplicateEvaluationError", "InvalidNameError", "LeaseHeldError",
    "LeaseLostError", "RunExistsError", "RunNotFoundError", "SchemaError", "StatusTransitionError",
    "Lease", "LeaseInfo", "lease_live", "read_lease",
    "RUN_STATUSES", "TRANSITIONS", "Manifest", "read_manifest",
    "DEFAULT_ROOT", "RunPaths", "check_eval_id", "check_name", "default_root",
    "RealEvaluations", "RunInfo", "RunReader", "list_runs", "open_run", "read_evaluations",
    "AuditRow", "EvaluationRow", "RealRow", "SurrogateRow",
    "COLUMN_NAMES", "EVALUATION_SCHEMA", "KINDS", "ORIGINS", "SCHEMA_VERSION", "actions_array", "as_matrix",
    "body_array", "build_table", "columns",
    "RunWriter", "WriteResult",
]
