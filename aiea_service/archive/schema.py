"""The one Arrow schema of every evaluation file, and the checks rows must pass to be written.

One row per evaluated candidate, real or surrogate (docs/contracts.md, "Archive — contract").
Ids are integers, as the evolution core numbers them: ``candidate_id`` on every row (the
candidate a row is about), ``eval_id`` on real and audit rows only (the real evaluation,
0, 1, ... in the order they use budget; names ``policies/<eval_id>.zip``). A surrogate row
and the real row of the same candidate share ``candidate_id``.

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
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa

from ..body import BodyError, actuator_count, as_body
from .errors import ArchiveCorruptError, InvalidNameError, SchemaError
from .names import check_name

SCHEMA_VERSION = 2
"""Version of the evaluation schema; stored in every file's key-value metadata and in the manifest.

Version 2 added ``reset_seed`` and ``rf_score`` (:data:`ADDED_IN`). Version-1 files and
manifests still read, resume and verify: a reader sees the new columns as null there."""
ADDED_IN = {2: ("reset_seed", "rf_score")}
READABLE_SCHEMA_VERSIONS = (1, 2)

META_VERSION = b"aiea.schema_version"
META_TABLE = b"aiea.table"

KINDS = ("real", "surrogate", "audit")
"""``real``: a PPO training within budget; ``surrogate``: a candidate scored by the surrogate;
``audit``: an off-budget PPO training of a candidate (``--audit``), never a parent."""
REAL_KINDS = ("real", "audit")
ORIGINS = ("init", "mutation", "local_search", "crossover")
EVAL_STATUSES = ("ok", "failed")

BODY_TYPE = pa.list_(pa.list_(pa.int8()))
ACTIONS_TYPE = pa.list_(pa.list_(pa.float32()))
INDEX_LIST_TYPE = pa.list_(pa.int32())
TIMESTAMP_TYPE = pa.timestamp("us", tz="UTC")


@dataclass(frozen=True)
class Column:
    name: str
    type: pa.DataType
    nullable: bool
    check: str  # how a value is checked: name, id, str, enum, int, count, float, seconds, bool, ts, idx, body, actions
    doc: str


_C = Column
COLUMNS: tuple[Column, ...] = (
    _C("run_id", pa.string(), False, "name", "run this row belongs to (equals the folder name)"),
    _C("eval_id", pa.int64(), True, "id",
       "real/audit: id of the real evaluation, unique in the run, names policies/<eval_id>.zip; null on surrogate rows"),
    _C("candidate_id", pa.int64(), False, "id",
       "the candidate this row evaluates: joins a surrogate row to the real/audit row of the same candidate"),
    _C("generation", pa.int32(), False, "count", "generation (0 = initial population)"),
    _C("kind", pa.string(), False, "enum", "real | surrogate | audit"),
    _C("origin", pa.string(), False, "enum", "init | mutation | local_search | crossover"),
    _C("parent_eval_id", pa.int64(), True, "id", "eval id of the (first) parent; null for init"),
    _C("parent2_eval_id", pa.int64(), True, "id", "eval id of the second parent of a crossover; else null"),
    _C("body", BODY_TYPE, False, "body", "voxel codes, rows x columns (row 0 = top), 0 empty .. 4 v-actuator"),
    _C("body_hash", pa.string(), False, "str", "canonical hash of the body (evolution.structures)"),
    _C("matched_eval_id", pa.int64(), True, "id", "surrogate: the really evaluated design whose a* was inherited"),
    _C("match_distance", pa.int32(), True, "count", "surrogate: Hamming distance to the matched design"),
    _C("inherited_columns", INDEX_LIST_TYPE, True, "idx",
       "surrogate: actuator columns (this body's env actuator order) copied from the matched a*"),
    _C("filled_columns", INDEX_LIST_TYPE, True, "idx", "surrogate: actuator columns filled with random draws"),
    _C("surrogate_reward", pa.float64(), True, "float", "surrogate: reward of the inherited action matrix (r-hat)"),
    _C("error_estimate", pa.float64(), True, "float", "surrogate: error estimate e of the matched design (Eq. 7)"),
    _C("score", pa.float64(), True, "float", "the value candidates were ranked by (r-hat + e, a model prediction, ...)"),
    _C("selected", pa.bool_(), True, "bool", "surrogate: chosen for a real evaluation"),
    _C("real_reward", pa.float64(), True, "float", "real/audit with status ok: fitness (best evaluation return)"),
    _C("status", pa.string(), False, "enum", "ok | failed (a failed training has an error and no reward)"),
    _C("error", pa.string(), True, "str", "error message of a failed evaluation"),
    _C("actions", ACTIONS_TYPE, True, "actions",
       "real/audit ok: a*, t x actuators float32, env space, env actuator order; null otherwise"),
    _C("seed", pa.int64(), True, "int", "seed of this evaluation"),
    _C("reset_seed", pa.int64(), True, "int",
       "real/audit ok: seed of the a* episode's reset-time draws (Catcher-v0's drop, BidirectionalWalker-v0's "
       "goals); replays of this a* reset with it. Null in version-1 archives (replayed as before)"),
    _C("rf_score", pa.float64(), True, "float",
       "surrogate rows of audited AIEA generations: the RFEA forest's prediction of the same candidate, fitted "
       "on the run's real evaluations so far (Fig. 13's comparison)"),
    _C("ppo_timesteps", pa.int64(), True, "count", "PPO training timesteps"),
    _C("ppo_env_steps", pa.int64(), True, "count", "env steps of the PPO phase (training + evaluation episodes)"),
    _C("ppo_cpu_s", pa.float64(), True, "seconds",
       "CPU seconds of the PPO phase (ppo_engine batched: the training group's, split evenly)"),
    _C("record_env_steps", pa.int64(), True, "count", "env steps recording a* from the best checkpoint"),
    _C("record_cpu_s", pa.float64(), True, "seconds",
       "CPU seconds recording a* (ppo_engine batched: the training group's, split evenly)"),
    _C("surrogate_env_steps", pa.int64(), True, "count", "env steps of surrogate scoring (inherited rollouts)"),
    _C("surrogate_cpu_s", pa.float64(), True, "seconds", "CPU seconds of surrogate scoring (this row's share)"),
    _C("error_env_steps", pa.int64(), True, "count", "env steps of error estimation (this row's share)"),
    _C("error_cpu_s", pa.float64(), True, "seconds", "CPU seconds of error estimation (this row's share)"),
    _C("wall_s", pa.float64(), True, "seconds", "wall-clock seconds of this evaluation (ppo_engine batched: "
       "its training group's, split evenly over the group; a Ray group's rows share task_id)"),
    _C("worker", pa.string(), True, "str", "who evaluated it (process / actor name)"),
    _C("node_id", pa.string(), True, "str", "Ray node id (null outside Ray)"),
    _C("task_id", pa.string(), True, "str", "Ray task id (null outside Ray)"),
    _C("created_at", TIMESTAMP_TYPE, False, "ts", "when the row was made (UTC); filled by the writer if absent"),
)
COLUMN_NAMES = tuple(c.name for c in COLUMNS)
_BY_NAME = {c.name: c for c in COLUMNS}
_ENUMS = {"kind": KINDS, "origin": ORIGINS, "status": EVAL_STATUSES}
_DEFAULTED = ("run_id", "created_at")  # the writer fills these when a row leaves them out



def _schema(version: int) -> pa.Schema:
    later = {n for v, names in ADDED_IN.items() if v > version for n in names}
    return pa.schema(
        [pa.field(c.name, c.type, nullable=c.nullable, metadata={"description": c.doc})
         for c in COLUMNS if c.name not in later],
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


def _fmt(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


class _Rows:
    """Error messages that say which row and column went wrong."""

    def __init__(self, cols: dict[str, list[Any]]):
        self.cols = cols

    def fail(self, i: int, col: str, msg: str) -> SchemaError:
        ids = [f"{k} {self.cols[k][i]}" for k in ("eval_id", "candidate_id") if _is_int(self.cols[k][i])]
        who = f"row {i}" + (f" ({', '.join(ids)})" if ids else "")
        return SchemaError(f"{who}: column {col!r} {msg}")


def _is_int(v: Any) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool | np.bool_)


def _is_num(v: Any) -> bool:
    return _is_int(v) or isinstance(v, float | np.floating)


def _check_scalar(col: Column, v: Any, i: int, rows: _Rows) -> Any:
    """Type- and range-check one non-null cell; return it in the form pyarrow should get."""
    kind = col.check
    if kind == "name":
        try:
            return check_name(v, col.name.replace("_", " "))
        except InvalidNameError as e:
            raise rows.fail(i, col.name, str(e)) from None
    if kind == "id":
        if not _is_int(v) or v < 0:
            raise rows.fail(i, col.name, f"must be a non-negative integer id, got {_fmt(v)}")
        return int(v)
    if kind in ("str", "enum"):
        if not isinstance(v, str):
            raise rows.fail(i, col.name, f"must be a string, got {_fmt(v)}")
        if kind == "enum" and v not in _ENUMS[col.name]:
            raise rows.fail(i, col.name, f"must be one of {'|'.join(_ENUMS[col.name])}, got {v!r}")
        if col.name == "body_hash" and not v:
            raise rows.fail(i, col.name, "must not be empty")
        return v
    if kind in ("int", "count"):
        if not _is_int(v):
            raise rows.fail(i, col.name, f"must be an integer, got {_fmt(v)}")
        v = int(v)
        if kind == "count" and v < 0:
            raise rows.fail(i, col.name, f"must be >= 0, got {v}")
        return v
    if kind in ("float", "seconds"):
        if not _is_num(v) or not math.isfinite(float(v)):
            raise rows.fail(i, col.name, f"must be a finite number, got {_fmt(v)}")
        if kind == "seconds" and v < 0:
            raise rows.fail(i, col.name, f"must be >= 0, got {v}")
        return float(v)
    if kind == "bool":
        if not isinstance(v, bool | np.bool_):
            raise rows.fail(i, col.name, f"must be true or false, got {_fmt(v)}")
        return bool(v)
    if kind == "ts":
        if not isinstance(v, datetime) or v.tzinfo is None or v.utcoffset() is None:
            raise rows.fail(i, col.name, f"must be a timezone-aware datetime, got {_fmt(v)}")
        return v.astimezone(UTC)
    if kind == "idx":
        arr = np.asarray(v)
        if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
            raise rows.fail(i, col.name, f"must be a list of integer column indices, got {_fmt(v)}")
        if arr.size and arr.min() < 0:
            raise rows.fail(i, col.name, f"has a negative index: {_fmt(v)}")
        return arr.astype(np.int64).tolist()
    if kind == "body":
        try:
            return as_body(v)
        except BodyError as e:
            raise rows.fail(i, col.name, f"is not a valid body: {e}") from None
    if kind == "actions":
        try:
            arr = np.asarray(v, dtype=np.float64)
        except (ValueError, TypeError):
            raise rows.fail(i, col.name, "must be a rectangular 2-D array of numbers") from None
        if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
            raise rows.fail(i, col.name, f"must be a non-empty 2-D (t x actuators) matrix, got shape {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise rows.fail(i, col.name, "contains NaN or infinity")
        return arr.astype(np.float32)
    raise AssertionError(kind)  # pragma: no cover - COLUMNS only uses the kinds above


def _columns_from_rows(rows: Iterable[Mapping[str, Any]]) -> dict[str, list[Any]]:
    rows = list(rows)
    cols: dict[str, list[Any]] = {name: [] for name in COLUMN_NAMES}
    for i, row in enumerate(rows):
        if not isinstance(row, Mapping):
            raise SchemaError(f"row {i} must be a mapping of column name to value, got {type(row).__name__}")
        unknown = set(row) - set(COLUMN_NAMES)
        if unknown:
            hints = []
            for u in sorted(map(str, unknown)):
                near = difflib.get_close_matches(u, COLUMN_NAMES, n=1)
                hints.append(f"{u!r}" + (f" (did you mean {near[0]!r}?)" if near else ""))
            raise SchemaError(f"row {i}: unknown column(s) {', '.join(hints)}")
        for name in COLUMN_NAMES:
            cols[name].append(row.get(name))
    return cols


def _columns_from_table(table: pa.Table) -> dict[str, list[Any]]:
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
        if _BY_NAME[name].check in ("body", "actions"):
            try:
                cols[name] = matrices_from_arrow(c)
            except ValueError as e:
                raise SchemaError(f"column {name!r}: {e}") from None
        else:
            cols[name] = c.to_pylist()
    return cols


def build_table(rows: Iterable[Mapping[str, Any]] | pa.Table, run_id: str,
                now: datetime | None = None) -> pa.Table:
    """Check a batch of rows against the schema and the row rules; return it as an Arrow table.

    ``rows`` is an iterable of dicts (missing nullable columns = null; ``run_id`` and
    ``created_at`` default to the writer's run and ``now``) or a table with exactly the
    evaluation columns. Raises SchemaError naming the row and column at the first problem.

    Row rules (beyond types): ``run_id`` is this run; real and audit rows have an ``eval_id``
    and surrogate rows none (they join their real row by ``candidate_id``); no row key
    (:func:`row_key`) twice in the batch; real and audit rows with status ``ok`` have a
    finite ``real_reward`` and ``actions`` whose width is the body's actuator count;
    ``failed`` rows have an ``error`` message and no reward (a failed training is never
    scored 0); surrogate rows have neither ``actions`` nor ``real_reward`` (their real
    result, if any, is in the real row with the same candidate id).
    """
    cols = _columns_from_table(rows) if isinstance(rows, pa.Table) else _columns_from_rows(rows)
    n = len(cols["candidate_id"])
    if n == 0:
        raise SchemaError("no rows to write")
    now = now or datetime.now(UTC)
    cols["run_id"] = [run_id if v is None else v for v in cols["run_id"]]
    cols["created_at"] = [now if v is None else v for v in cols["created_at"]]
    rows_ = _Rows(cols)
    for col in COLUMNS:
        values = cols[col.name]
        for i, v in enumerate(values):
            if v is None:
                if not col.nullable:
                    hint = "" if col.name not in _DEFAULTED else " (leave it out to get the default)"
                    raise rows_.fail(i, col.name, f"is required{hint}")
                continue
            values[i] = _check_scalar(col, v, i, rows_)
    _check_rows(cols, run_id, rows_)
    arrays = []
    for col in COLUMNS:
        if col.check in ("body", "actions"):
            arrays.append(matrices_to_arrow(cols[col.name], col.type))
        else:
            arrays.append(pa.array(cols[col.name], type=col.type))
    return pa.Table.from_arrays(arrays, schema=EVALUATION_SCHEMA)


def row_key(kind: str, eval_id: int | None, candidate_id: int) -> tuple[str, int]:
    """What identifies a row: a real/audit row its eval id, a surrogate row its candidate id."""
    return ("eval_id", eval_id) if kind in REAL_KINDS else ("candidate_id", candidate_id)


def _check_rows(cols: dict[str, list[Any]], run_id: str, rows: _Rows) -> None:
    seen: dict[tuple, int] = {}
    for i in range(len(cols["candidate_id"])):
        kind, status = cols["kind"][i], cols["status"][i]
        body, actions, reward = cols["body"][i], cols["actions"][i], cols["real_reward"][i]
        if cols["run_id"][i] != run_id:
            raise rows.fail(i, "run_id", f"is {cols['run_id'][i]!r} but this archive writes run {run_id!r}")
        if kind in REAL_KINDS and cols["eval_id"][i] is None:
            raise rows.fail(i, "eval_id", f"is required on a {kind} row")
        key = row_key(kind, cols["eval_id"][i], cols["candidate_id"][i])
        if key in seen:
            raise rows.fail(i, key[0], f"repeats row {seen[key]} of the same batch")
        seen[key] = i
        if status == "failed":
            if not cols["error"][i]:
                raise rows.fail(i, "error", "must hold the error message of a failed evaluation")
            if reward is not None:
                raise rows.fail(i, "real_reward", "must be null for a failed evaluation (failures are never scored)")
        elif kind in REAL_KINDS:
            if reward is None:
                raise rows.fail(i, "real_reward", f"is required for a {kind} evaluation with status ok")
            if actions is None:
                raise rows.fail(i, "actions", f"(a*) is required for a {kind} evaluation with status ok")
        if kind == "surrogate":
            for name in ("eval_id", "actions", "real_reward"):
                if cols[name][i] is not None:
                    raise rows.fail(i, name, "must be null on a surrogate row (the real row holds it)")
        n_act = actuator_count(body)
        if actions is not None and actions.shape[1] != n_act:
            raise rows.fail(i, "actions", f"has {actions.shape[1]} columns but the body has {n_act} actuators")
        for name in ("inherited_columns", "filled_columns"):
            idx = cols[name][i]
            if idx is not None and any(j >= n_act for j in idx):
                raise rows.fail(i, name, f"has an index >= the body's {n_act} actuators: {_fmt(idx)}")
        if cols["origin"][i] == "init" and cols["parent_eval_id"][i] is not None:
            raise rows.fail(i, "parent_eval_id", "must be null for origin 'init'")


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
