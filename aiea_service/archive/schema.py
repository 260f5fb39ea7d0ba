"""The one Arrow schema of every evaluation file, derived from the row model, and the batch checks.

The columns, their types and descriptions are declared once, in :class:`.rows.EvaluationRow`
(docs/contracts.md, "Archive — contract"); this module turns them into the Arrow schema of each
readable version and checks a batch of rows with the row models before it is written.

Matrices (``body``, ``actions``) are stored as plain nested lists, ``list<list<int8>>`` and
``list<list<float32>>``, row-major (outer list = rows), rather than as a fixed-size list or
the ``fixed_shape_tensor`` extension type: every reader we promise (pyarrow, pandas, DuckDB,
polars) maps nested lists to a native 2-D value without knowing an extension type, a* has a
different shape per body (t x number of actuators) so it cannot be fixed-size anyway, and
bodies of another size than 5x5 need no schema change. Writes check that every matrix is
rectangular, so :func:`as_matrix` / :func:`matrices_from_arrow` can turn a stored value back
into a 2-D numpy array without guessing.

Validation happens entirely in memory (:func:`build_table`), so a bad batch raises
``SchemaError`` before the archive folder is touched.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from .errors import ArchiveCorruptError, SchemaError
from .rows import (
    ACTIONS_TYPE,
    BODY_TYPE,
    EVAL_STATUSES,
    INDEX_LIST_TYPE,
    KINDS,
    MATRIX_TYPES,
    ORIGINS,
    REAL_KINDS,
    TIMESTAMP_TYPE,
    EvaluationRow,
    column_info,
    row_label,
    validate_row,
)

__all__ = [
    "ACTIONS_TYPE", "BODY_TYPE", "COLUMNS", "COLUMN_NAMES", "EVALUATION_SCHEMA", "EVAL_STATUSES", "INDEX_LIST_TYPE",
    "KINDS", "ORIGINS", "REAL_KINDS", "SCHEMA_VERSION", "TIMESTAMP_TYPE", "actions_array", "as_matrix", "body_array",
    "build_table", "check_file_schema", "columns", "file_schema_version", "matrices_from_arrow", "matrices_to_arrow",
    "row_key",
]

SCHEMA_VERSION = 3
"""Version of the evaluation schema; stored in every file's key-value metadata and in the manifest.

Version 2 added ``reset_seed`` and ``rf_score``, version 3 ``error_column`` and ``error_additive``
(their ``Col.added_in``). Older files and manifests still read, resume and verify: a reader sees
the new columns as null there."""
READABLE_SCHEMA_VERSIONS = (1, 2, 3)

META_VERSION = b"aiea.schema_version"
META_TABLE = b"aiea.table"


@dataclass(frozen=True)
class Column:
    """One column as :class:`.rows.EvaluationRow` declares it."""

    name: str
    type: pa.DataType
    nullable: bool
    doc: str
    added_in: int


COLUMNS: tuple[Column, ...] = tuple(Column(n, c.type, nullable, c.doc, c.added_in) for n, c, nullable in column_info())
COLUMN_NAMES = tuple(c.name for c in COLUMNS)
_BY_NAME = {c.name: c for c in COLUMNS}


def columns(*names: str) -> list[str]:
    """Column names for a read, checked against the row model (a misspelt name fails where it is written)."""
    unknown = [n for n in names if n not in _BY_NAME]
    if unknown:
        raise KeyError(f"not evaluation columns: {', '.join(unknown)}")
    return list(names)


def _schema(version: int) -> pa.Schema:
    return pa.schema(
        [pa.field(c.name, c.type, nullable=c.nullable, metadata={"description": c.doc})
         for c in COLUMNS if c.added_in <= version],
        metadata={META_VERSION: str(version).encode(), META_TABLE: b"evaluations"},
    )


EVALUATION_SCHEMA = _schema(SCHEMA_VERSION)
"""The schema of every file under ``<run>/evaluations/`` (with its version as key-value metadata)."""
_READABLE = {v: _schema(v) for v in READABLE_SCHEMA_VERSIONS}


# --------------------------------------------------------------------------- numpy <-> Arrow matrices


def matrices_to_arrow(mats: Sequence[np.ndarray | None], type_: pa.ListType) -> pa.ListArray:
    """Nested-list Arrow array of 2-D matrices (None = null) without a per-element Python loop."""
    value_type = type_.value_type.value_type
    np_dtype = value_type.to_pandas_dtype()
    n_rows = [0 if m is None else m.shape[0] for m in mats]
    outer = np.zeros(len(mats) + 1, np.int64)
    outer[1:] = np.cumsum(n_rows)
    widths = np.concatenate([np.full(m.shape[0], m.shape[1], np.int64) for m in mats if m is not None] or
                            [np.zeros(0, np.int64)])
    inner = np.zeros(len(widths) + 1, np.int64)
    inner[1:] = np.cumsum(widths)
    values = np.concatenate([np.ascontiguousarray(m, np_dtype).ravel() for m in mats if m is not None] or
                            [np.zeros(0, np_dtype)])
    if outer[-1] > 2**31 - 1 or inner[-1] > 2**31 - 1:
        raise SchemaError("batch too large: split it into smaller write batches")
    rows = pa.ListArray.from_arrays(pa.array(inner, pa.int32()), pa.array(values, value_type))
    mask = pa.array([m is None for m in mats], pa.bool_())
    return pa.ListArray.from_arrays(pa.array(outer, pa.int32()), rows, type=type_, mask=mask)


def matrices_from_arrow(column: pa.Array | pa.ChunkedArray, dtype: Any = None) -> list[np.ndarray | None]:
    """Stored nested-list matrices back to 2-D numpy arrays (None for nulls).

    Raises ValueError for a ragged value (rows of different lengths); written matrices are
    always rectangular.
    """
    chunks = column.chunks if isinstance(column, pa.ChunkedArray) else [column]
    out: list[np.ndarray | None] = []
    for chunk in chunks:
        outer = chunk.offsets.to_numpy()  # absolute positions in chunk.values, slicing included
        rows = chunk.values
        inner = rows.offsets.to_numpy()
        values = rows.values.to_numpy(zero_copy_only=False)
        if dtype is not None:
            values = values.astype(dtype, copy=False)
        valid = chunk.is_valid().to_numpy(zero_copy_only=False)
        for i in range(len(chunk)):
            if not valid[i]:
                out.append(None)
                continue
            r0, r1 = outer[i], outer[i + 1]
            lengths = np.diff(inner[r0:r1 + 1])
            if len(lengths) and (lengths != lengths[0]).any():
                raise ValueError(f"value {i} is not rectangular (rows of lengths {sorted(set(lengths.tolist()))})")
            width = int(lengths[0]) if len(lengths) else 0
            out.append(values[inner[r0]:inner[r1]].reshape(r1 - r0, width))
    return out


def as_matrix(value: Any, dtype: Any = None) -> np.ndarray | None:
    """One stored matrix cell, as any reader hands it back, to a 2-D numpy array.

    Accepts a pyarrow list scalar, a nested Python list (DuckDB, ``to_pylist``), a pandas cell
    (numpy object array of row arrays) or a polars Series of rows; None stays None.
    """
    if isinstance(value, pa.Scalar):
        value = value.as_py()
    if value is None:
        return None
    if isinstance(value, np.ndarray) and value.dtype == object:  # pandas: an array of row arrays
        value = [np.asarray(r) for r in value]
    elif hasattr(value, "to_list") and not isinstance(value, np.ndarray):  # polars Series
        value = value.to_list()
    arr = np.asarray(value, dtype=dtype)
    if arr.ndim != 2:
        raise ValueError(f"expected a 2-D matrix, got shape {arr.shape}")
    return arr


def body_array(value: Any) -> np.ndarray:
    """A stored body cell as a 2-D int8 numpy array."""
    arr = as_matrix(value, np.int8)
    if arr is None:
        raise ValueError("body is null")
    return arr


def actions_array(value: Any) -> np.ndarray | None:
    """A stored a* cell as a 2-D float32 numpy array (None for rows without a*)."""
    return as_matrix(value, np.float32)


# --------------------------------------------------------------------------- validation


def _rows_from_mappings(rows: Iterable[Mapping[str, Any] | EvaluationRow]) -> list[dict[str, Any] | EvaluationRow]:
    out: list[dict[str, Any] | EvaluationRow] = []
    for i, row in enumerate(rows):
        if isinstance(row, EvaluationRow):  # checked when it was made (the models are frozen)
            out.append(row)
            continue
        if not isinstance(row, Mapping):
            raise SchemaError(f"row {i} must be a mapping of column name to value, got {type(row).__name__}")
        unknown = set(row) - set(COLUMN_NAMES)
        if unknown:
            hints = []
            for u in sorted(map(str, unknown)):
                near = difflib.get_close_matches(u, COLUMN_NAMES, n=1)
                hints.append(f"{u!r}" + (f" (did you mean {near[0]!r}?)" if near else ""))
            raise SchemaError(f"row {i}: unknown column(s) {', '.join(hints)}")
        out.append(dict(row))
    return out


def _rows_from_table(table: pa.Table) -> list[dict[str, Any]]:
    have = {f.name: f.type for f in table.schema}
    problems = [f"missing column {n!r}" for n in COLUMN_NAMES if n not in have]
    problems += [f"unknown column {n!r}" for n in have if n not in _BY_NAME]
    problems += [f"column {n!r} has type {t}, expected {_BY_NAME[n].type}"
                 for n, t in have.items() if n in _BY_NAME and not t.equals(_BY_NAME[n].type)]
    if problems:
        raise SchemaError("table does not match the evaluation schema: " + "; ".join(problems))
    cols: dict[str, list[Any]] = {}
    for name in COLUMN_NAMES:
        c = table.column(name)
        if _BY_NAME[name].type in MATRIX_TYPES:
            try:
                cols[name] = matrices_from_arrow(c)
            except ValueError as e:
                raise SchemaError(f"column {name!r}: {e}") from None
        else:
            cols[name] = c.to_pylist()
    return [dict(zip(COLUMN_NAMES, values)) for values in zip(*(cols[n] for n in COLUMN_NAMES))]


def build_table(rows: Iterable[Mapping[str, Any] | EvaluationRow] | pa.Table, run_id: str,
                now: datetime | None = None) -> pa.Table:
    """Check a batch of rows with the row models; return it as an Arrow table of the evaluation schema.

    ``rows`` is an iterable of row models or dicts (missing nullable columns = null; ``run_id``
    and ``created_at`` default to the writer's run and ``now``) or a table with exactly the
    evaluation columns. Raises SchemaError naming the row and column at the first problem.

    Row rules (beyond types, see :mod:`.rows`): ``run_id`` is this run; real and audit rows have
    an ``eval_id`` and surrogate rows none (they join their real row by ``candidate_id``); no
    row key (:func:`row_key`) twice in the batch; real and audit rows with status ``ok`` have a
    finite ``real_reward`` and ``actions`` whose width is the body's actuator count; ``failed``
    rows have an ``error`` message and no reward (a failed training is never scored 0);
    surrogate rows have neither ``actions`` nor ``real_reward`` (their real result, if any, is
    in the real row with the same candidate id).
    """
    data = _rows_from_table(rows) if isinstance(rows, pa.Table) else _rows_from_mappings(rows)
    if not data:
        raise SchemaError("no rows to write")
    now = now or datetime.now(UTC)
    models: list[EvaluationRow] = []
    seen: dict[tuple, int] = {}
    for i, row in enumerate(data):
        if isinstance(row, EvaluationRow):
            m = row
        else:
            for name, default in (("run_id", run_id), ("created_at", now)):
                if row.get(name) is None:
                    row[name] = default
            m = validate_row(i, row)
        who = row_label(i, {"eval_id": m.eval_id, "candidate_id": m.candidate_id})
        if m.run_id != run_id:
            raise SchemaError(f"{who}: column 'run_id' is {m.run_id!r} but this archive writes run {run_id!r}")
        key = m.key()
        if key in seen:
            raise SchemaError(f"{who}: column {key[0]!r} repeats row {seen[key]} of the same batch")
        seen[key] = i
        models.append(m)
    arrays = []
    for col in COLUMNS:
        values = [getattr(m, col.name) for m in models]
        arrays.append(matrices_to_arrow(values, col.type) if col.type in MATRIX_TYPES
                      else pa.array(values, type=col.type))
    return pa.Table.from_arrays(arrays, schema=EVALUATION_SCHEMA)


def row_key(kind: str, eval_id: int | None, candidate_id: int) -> tuple[str, int]:
    """What identifies a row: a real/audit row its eval id, a surrogate row its candidate id."""
    return ("eval_id", eval_id) if kind in REAL_KINDS else ("candidate_id", candidate_id)


def file_schema_version(schema: pa.Schema) -> int | None:
    """The schema version recorded in a file's key-value metadata (None if absent)."""
    raw = (schema.metadata or {}).get(META_VERSION)
    try:
        return int(raw) if raw is not None else None
    except ValueError:
        return None


def check_file_schema(path: Path, schema: pa.Schema) -> None:
    """Refuse a file written with another schema (version or columns); older readable versions pass."""
    version = file_schema_version(schema)
    if version not in _READABLE:
        raise ArchiveCorruptError(f"{path} has schema version {version!r}, expected one of "
                                  f"{READABLE_SCHEMA_VERSIONS}")
    if not schema.equals(_READABLE[version], check_metadata=False):
        raise ArchiveCorruptError(f"{path} does not have the evaluation schema (version {version})")
