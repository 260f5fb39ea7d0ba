"""The evaluation row: one pydantic model per row kind, the single definition of the archive's columns.

One row per evaluated candidate, real or surrogate (docs/contracts.md, "Archive — contract").
Ids are integers, as the evolution core numbers them: ``candidate_id`` on every row (the
candidate a row is about), ``eval_id`` on real and audit rows only (the real evaluation,
0, 1, ... in the order they use budget; names ``policies/<eval_id>.zip``). A surrogate row
and the real row of the same candidate share ``candidate_id``.

:class:`EvaluationRow` declares every column, in file order, with its Arrow type and
description (:class:`Col`); the Arrow schema (``schema.EVALUATION_SCHEMA``), the run store's
rows and the REST API's evaluation fields are derived from it. :class:`RealRow`,
:class:`SurrogateRow` and :class:`AuditRow` add each kind's rules. Values are checked as the
archive has always checked them: no float for an integer, no bool for a number, finite
numbers, timezone-aware times, rectangular matrices, valid bodies.
"""

from __future__ import annotations

import math
import types
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Annotated, Any, ClassVar, Literal, Union, get_args, get_origin

import numpy as np
import pyarrow as pa
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, ValidationError, model_validator

from ..body import BodyError, actuator_count, as_body
from .errors import InvalidNameError, SchemaError
from .names import check_name

KINDS = ("real", "surrogate", "audit")
"""``real``: a PPO training within budget; ``surrogate``: a candidate scored by the surrogate;
``audit``: an off-budget PPO training of a candidate (``--audit``), never a parent."""
REAL_KINDS = ("real", "audit")
ORIGINS = ("init", "mutation", "local_search", "crossover")
EVAL_STATUSES = ("ok", "failed")

BODY_TYPE = pa.list_(pa.list_(pa.int8()))
ACTIONS_TYPE = pa.list_(pa.list_(pa.float32()))
MATRIX_TYPES = (BODY_TYPE, ACTIONS_TYPE)
INDEX_LIST_TYPE = pa.list_(pa.int32())
TIMESTAMP_TYPE = pa.timestamp("us", tz="UTC")


@dataclass(frozen=True)
class Col:
    """A column's Arrow type and description; ``added_in``: the schema version that added it."""

    type: pa.DataType
    doc: str
    added_in: int = 1


class RowRuleError(ValueError):
    """A rule between columns of one row broke; ``column`` is the one to blame."""

    def __init__(self, column: str, message: str):
        super().__init__(message)
        self.column = column


# --------------------------------------------------------------------------- value checks (None passes: nullability
# is the field's type)


def _fmt(v: Any) -> str:
    s = repr(v)
    return s if len(s) <= 60 else s[:57] + "..."


def _is_int(v: Any) -> bool:
    return isinstance(v, int | np.integer) and not isinstance(v, bool | np.bool_)


def _checked(check):
    def run(v: Any) -> Any:
        return None if v is None else check(v)
    return BeforeValidator(run)


def _name(v: Any) -> str:
    try:
        return check_name(v, "run id")
    except InvalidNameError as e:
        raise ValueError(str(e)) from None


def _id(v: Any) -> int:
    if not _is_int(v) or v < 0:
        raise ValueError(f"must be a non-negative integer id, got {_fmt(v)}")
    return int(v)


def _int(v: Any) -> int:
    if not _is_int(v):
        raise ValueError(f"must be an integer, got {_fmt(v)}")
    return int(v)


def _count(v: Any) -> int:
    v = _int(v)
    if v < 0:
        raise ValueError(f"must be >= 0, got {v}")
    return v


def _float(v: Any) -> float:
    if not (_is_int(v) or isinstance(v, float | np.floating)) or not math.isfinite(float(v)):
        raise ValueError(f"must be a finite number, got {_fmt(v)}")
    return float(v)


def _seconds(v: Any) -> float:
    v = _float(v)
    if v < 0:
        raise ValueError(f"must be >= 0, got {v}")
    return v


def _str(v: Any) -> str:
    if not isinstance(v, str):
        raise ValueError(f"must be a string, got {_fmt(v)}")
    return v


def _non_empty(v: Any) -> str:
    if not _str(v):
        raise ValueError("must not be empty")
    return v


def _one_of(values: tuple[str, ...]):
    def check(v: Any) -> str:
        if _str(v) not in values:
            raise ValueError(f"must be one of {'|'.join(values)}, got {v!r}")
        return v
    return check


def _bool(v: Any) -> bool:
    if not isinstance(v, bool | np.bool_):
        raise ValueError(f"must be true or false, got {_fmt(v)}")
    return bool(v)


def _time(v: Any) -> datetime:
    if not isinstance(v, datetime) or v.tzinfo is None or v.utcoffset() is None:
        raise ValueError(f"must be a timezone-aware datetime, got {_fmt(v)}")
    return v.astimezone(UTC)


def _indices(v: Any) -> list[int]:
    arr = np.asarray(v)
    if arr.ndim != 1 or (arr.size and not np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"must be a list of integer column indices, got {_fmt(v)}")
    if arr.size and arr.min() < 0:
        raise ValueError(f"has a negative index: {_fmt(v)}")
    return arr.astype(np.int64).tolist()


def _body(v: Any) -> np.ndarray:
    try:
        return as_body(v)
    except BodyError as e:
        raise ValueError(f"is not a valid body: {e}") from None


def _actions(v: Any) -> np.ndarray:
    try:
        arr = np.asarray(v, dtype=np.float64)
    except (ValueError, TypeError):
        raise ValueError("must be a rectangular 2-D array of numbers") from None
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise ValueError(f"must be a non-empty 2-D (t x actuators) matrix, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("contains NaN or infinity")
    return arr.astype(np.float32)


RunId = Annotated[str, _checked(_name)]
Id = Annotated[int, _checked(_id)]
Int = Annotated[int, _checked(_int)]
Count = Annotated[int, _checked(_count)]
Float = Annotated[float, _checked(_float)]
Seconds = Annotated[float, _checked(_seconds)]
Str = Annotated[str, _checked(_str)]
Bool = Annotated[bool, _checked(_bool)]
Time = Annotated[datetime, _checked(_time)]
Indices = Annotated[list[int], _checked(_indices)]
Body = Annotated[np.ndarray, _checked(_body)]
Actions = Annotated[np.ndarray, _checked(_actions)]


# --------------------------------------------------------------------------- the rows


class EvaluationRow(BaseModel):
    """Every column of an evaluation file, in file order. Use a kind's model (:data:`ROW_MODELS`) for a row."""

    model_config = ConfigDict(extra="forbid", frozen=True, arbitrary_types_allowed=True)
    KIND: ClassVar[str | None] = None

    run_id: Annotated[RunId, Col(pa.string(), "run this row belongs to (equals the folder name)")]
    eval_id: Annotated[Id | None, Col(pa.int64(), "real/audit: id of the real evaluation, unique in the run, names "
                                                  "policies/<eval_id>.zip; null on surrogate rows")] = None
    candidate_id: Annotated[Id, Col(pa.int64(), "the candidate this row evaluates: joins a surrogate row to the "
                                                "real/audit row of the same candidate")]
    generation: Annotated[Count, Col(pa.int32(), "generation (0 = initial population)")]
    kind: Annotated[Str, _checked(_one_of(KINDS)), Col(pa.string(), "real | surrogate | audit")]
    origin: Annotated[Str, _checked(_one_of(ORIGINS)), Col(pa.string(), "init | mutation | local_search | crossover")]
    parent_eval_id: Annotated[Id | None, Col(pa.int64(), "eval id of the (first) parent; null for init")] = None
    parent2_eval_id: Annotated[Id | None, Col(pa.int64(), "eval id of the second parent of a crossover; "
                                                          "else null")] = None
    body: Annotated[Body, Col(BODY_TYPE, "voxel codes, rows x columns (row 0 = top), 0 empty .. 4 v-actuator")]
    body_hash: Annotated[Str, _checked(_non_empty),
                         Col(pa.string(), "canonical hash of the body (evolution.structures)")]
    matched_eval_id: Annotated[Id | None, Col(pa.int64(), "surrogate: the really evaluated design whose a* was "
                                                          "inherited")] = None
    match_distance: Annotated[Count | None, Col(pa.int32(), "surrogate: Hamming distance to the matched "
                                                            "design")] = None
    inherited_columns: Annotated[Indices | None, Col(INDEX_LIST_TYPE, "surrogate: actuator columns (this body's env "
                                                     "actuator order) copied from the matched a*")] = None
    filled_columns: Annotated[Indices | None, Col(INDEX_LIST_TYPE, "surrogate: actuator columns filled with random "
                                                                   "draws")] = None
    surrogate_reward: Annotated[Float | None, Col(pa.float64(), "surrogate: reward of the inherited action matrix "
                                                                "(r-hat)")] = None
    error_estimate: Annotated[Float | None, Col(pa.float64(), "surrogate: error estimate e of the matched design "
                                                              "(Eq. 7)")] = None
    score: Annotated[Float | None, Col(pa.float64(), "the value candidates were ranked by (r-hat + e, a model "
                                                     "prediction, ...)")] = None
    selected: Annotated[Bool | None, Col(pa.bool_(), "surrogate: chosen for a real evaluation")] = None
    real_reward: Annotated[Float | None, Col(pa.float64(), "real/audit with status ok: fitness (best evaluation "
                                                           "return)")] = None
    status: Annotated[Str, _checked(_one_of(EVAL_STATUSES)),
                      Col(pa.string(), "ok | failed (a failed training has an error and no reward)")]
    error: Annotated[Str | None, Col(pa.string(), "error message of a failed evaluation")] = None
    actions: Annotated[Actions | None, Col(ACTIONS_TYPE, "real/audit ok: a*, t x actuators float32, env space, env "
                                                         "actuator order; null otherwise")] = None
    seed: Annotated[Int | None, Col(pa.int64(), "seed of this evaluation")] = None
    reset_seed: Annotated[Int | None, Col(
        pa.int64(), "real/audit ok: seed of the a* episode's reset-time draws (Catcher-v0's drop, "
        "BidirectionalWalker-v0's goals); replays of this a* reset with it. Null in version-1 archives (replayed as "
        "before)", added_in=2)] = None
    rf_score: Annotated[Float | None, Col(
        pa.float64(), "surrogate rows of audited AIEA generations: the RFEA forest's prediction of the same "
        "candidate, fitted on the run's real evaluations so far (Fig. 13's comparison)", added_in=2)] = None
    error_column: Annotated[Float | None, Col(
        pa.float64(), "surrogate rows of audited AIEA-family generations: e of the matched design under Eq. 7's "
        "column reading (column j replaced by random actions), from its own error stream", added_in=3)] = None
    error_additive: Annotated[Float | None, Col(
        pa.float64(), "surrogate rows of audited AIEA-family generations: e of the matched design under Eq. 7's "
        "additive reading (random numbers added to column j), from the same stream", added_in=3)] = None
    ppo_timesteps: Annotated[Count | None, Col(pa.int64(), "PPO training timesteps")] = None
    ppo_env_steps: Annotated[Count | None, Col(pa.int64(), "env steps of the PPO phase (training + evaluation "
                                                           "episodes)")] = None
    ppo_cpu_s: Annotated[Seconds | None, Col(pa.float64(), "CPU seconds of the PPO phase (ppo_engine batched: the "
                                                           "training group's, split evenly)")] = None
    record_env_steps: Annotated[Count | None, Col(pa.int64(), "env steps recording a* from the best "
                                                              "checkpoint")] = None
    record_cpu_s: Annotated[Seconds | None, Col(pa.float64(), "CPU seconds recording a* (ppo_engine batched: the "
                                                              "training group's, split evenly)")] = None
    surrogate_env_steps: Annotated[Count | None, Col(pa.int64(), "env steps of surrogate scoring (inherited "
                                                                 "rollouts)")] = None
    surrogate_cpu_s: Annotated[Seconds | None, Col(pa.float64(), "CPU seconds of surrogate scoring (this row's "
                                                                 "share)")] = None
    error_env_steps: Annotated[Count | None, Col(pa.int64(), "env steps of error estimation (this row's "
                                                             "share)")] = None
    error_cpu_s: Annotated[Seconds | None, Col(pa.float64(), "CPU seconds of error estimation (this row's "
                                                             "share)")] = None
    wall_s: Annotated[Seconds | None, Col(pa.float64(), "wall-clock seconds of this evaluation (ppo_engine batched: "
                                                        "its training group's, split evenly over the group; a Ray "
                                                        "group's rows share task_id)")] = None
    worker: Annotated[Str | None, Col(pa.string(), "who evaluated it (process / actor name)")] = None
    node_id: Annotated[Str | None, Col(pa.string(), "Ray node id (null outside Ray)")] = None
    task_id: Annotated[Str | None, Col(pa.string(), "Ray task id (null outside Ray)")] = None
    created_at: Annotated[Time, Col(TIMESTAMP_TYPE, "when the row was made (UTC); filled by the writer if absent")] \
        = Field(default_factory=lambda: datetime.now(UTC))

    @model_validator(mode="after")
    def _row_rules(self) -> EvaluationRow:
        self._kind_rules()
        if self.status == "failed":
            if not self.error:
                raise RowRuleError("error", "must hold the error message of a failed evaluation")
            if self.real_reward is not None:
                raise RowRuleError("real_reward", "must be null for a failed evaluation (failures are never scored)")
        n_act = actuator_count(self.body)
        if self.actions is not None and self.actions.shape[1] != n_act:
            raise RowRuleError("actions", f"has {self.actions.shape[1]} columns but the body has {n_act} actuators")
        for name in ("inherited_columns", "filled_columns"):
            idx = getattr(self, name)
            if idx is not None and any(j >= n_act for j in idx):
                raise RowRuleError(name, f"has an index >= the body's {n_act} actuators: {_fmt(idx)}")
        if self.origin == "init" and self.parent_eval_id is not None:
            raise RowRuleError("parent_eval_id", "must be null for origin 'init'")
        return self

    def _kind_rules(self) -> None:
        """The rules of this row's kind (subclasses)."""

    @classmethod
    def of(cls, **fields: Any) -> EvaluationRow:
        """A row of this kind from its fields (None = null); SchemaError, in the archive's words, if it is bad."""
        return validate_row(None, fields | {"kind": cls.KIND})

    def key(self) -> tuple[str, int]:
        """What identifies the row in its run (``schema.row_key``)."""
        return ("eval_id", self.eval_id) if self.kind in REAL_KINDS else ("candidate_id", self.candidate_id)


class _TrainedRow(EvaluationRow):
    def _kind_rules(self) -> None:
        if self.eval_id is None:
            raise RowRuleError("eval_id", f"is required on a {self.kind} row")
        if self.status == "ok":
            if self.real_reward is None:
                raise RowRuleError("real_reward", f"is required for a {self.kind} evaluation with status ok")
            if self.actions is None:
                raise RowRuleError("actions", f"(a*) is required for a {self.kind} evaluation with status ok")


class RealRow(_TrainedRow):
    """A PPO training within budget: an ``eval_id``; with status ok a reward and its a*, failed an error."""

    KIND: ClassVar[str] = "real"
    kind: Literal["real"] = "real"


class AuditRow(_TrainedRow):
    """An off-budget PPO training of a candidate (``--audit``): a real row that is never a parent."""

    KIND: ClassVar[str] = "audit"
    kind: Literal["audit"] = "audit"


class SurrogateRow(EvaluationRow):
    """A candidate scored by the surrogate: no eval id, reward or a* (its real row, if any, holds them)."""

    KIND: ClassVar[str] = "surrogate"
    kind: Literal["surrogate"] = "surrogate"

    def _kind_rules(self) -> None:
        for name in ("eval_id", "actions", "real_reward"):
            if getattr(self, name) is not None:
                raise RowRuleError(name, "must be null on a surrogate row (the real row holds it)")


ROW_MODELS: dict[str, type[EvaluationRow]] = {m.KIND: m for m in (RealRow, SurrogateRow, AuditRow)}


_DEFAULTED = ("run_id", "created_at")  # the writer fills these when a row leaves them out


def row_label(i: int | None, data: Mapping[str, Any]) -> str:
    """How errors name a row: ``row 3 (eval_id 7, candidate_id 9)``."""
    ids = [f"{k} {data[k]}" for k in ("eval_id", "candidate_id") if _is_int(data.get(k))]
    return ("row" if i is None else f"row {i}") + (f" ({', '.join(ids)})" if ids else "")


def _problem(e: ValidationError) -> tuple[str, str]:
    """(column, message) of the first problem pydantic found, in the archive's words."""
    err = e.errors()[0]
    cause = (err.get("ctx") or {}).get("error")
    if isinstance(cause, RowRuleError):
        return cause.column, str(cause)
    column = str(err["loc"][0]) if err["loc"] else "?"
    if err["type"] == "missing":
        hint = " (leave it out to get the default)" if column in _DEFAULTED else ""
        return column, f"is required{hint}"
    return column, str(cause) if isinstance(cause, ValueError) else err["msg"]


def validate_row(i: int | None, data: Mapping[str, Any]) -> EvaluationRow:
    """Row ``i`` of a batch (column -> value, None = null) as its kind's model; SchemaError naming row and column."""
    present = {k: v for k, v in data.items() if v is not None}
    kind = present.get("kind")
    model = ROW_MODELS.get(kind) if isinstance(kind, str) else None
    if model is None:
        problem = ("is required" if kind is None else f"must be a string, got {_fmt(kind)}"
                   if not isinstance(kind, str) else f"must be one of {'|'.join(KINDS)}, got {kind!r}")
        raise SchemaError(f"{row_label(i, data)}: column 'kind' {problem}")
    try:
        return model.model_validate(present)
    except ValidationError as e:
        column, message = _problem(e)
        raise SchemaError(f"{row_label(i, data)}: column {column!r} {message}") from None


def _nullable(annotation: Any) -> bool:
    return get_origin(annotation) in (types.UnionType, Union) and type(None) in get_args(annotation)


def column_info() -> list[tuple[str, Col, bool]]:
    """``(name, Col, nullable)`` of every column in file order, read off :class:`EvaluationRow`
    (nullable: its type admits None)."""
    out = []
    for name, field in EvaluationRow.model_fields.items():
        (col,) = [m for m in field.metadata if isinstance(m, Col)]
        out.append((name, col, _nullable(field.annotation)))
    return out
