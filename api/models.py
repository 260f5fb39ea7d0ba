"""Pydantic models of the REST API's requests and responses (docs/api-contract.md).

The run config itself is :class:`aiea_service.config.RunConfig` (the POST body of ``create_run``), so
the CLI, the REST API and the manifest share one definition. Everything here is a response shape,
except :class:`BodyCheck` (the body of ``validate_body``).
"""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal, get_args, get_origin

from pydantic import BaseModel, ConfigDict, Field, create_model, field_validator

from aiea_service.archive.rows import EvaluationRow
from aiea_service.archive.schema import ACTIONS_TYPE, BODY_TYPE, COLUMNS, EVAL_STATUSES, KINDS, ORIGINS
from aiea_service.body import FIXED

# Bodies are 5x5 in every run; validation itself accepts what the simulator accepts (at most 16 a side),
# and longer lists are refused by the schema before any code sees them.
BodyRow = Annotated[list[int], Field(max_length=16)]
BodyGrid = Annotated[list[BodyRow], Field(max_length=16, description="voxel codes, row 0 = top row (0 empty, "
                                                                      "1 rigid, 2 soft, 3 h-actuator, 4 v-actuator)")]


class ErrorDetail(BaseModel):
    detail: str = Field(description="one clear sentence")


class Health(BaseModel):
    status: Literal["ok"]
    version: str
    active_runs: int = Field(description="runs this coordinator is driving or has queued")
    archive: str = Field(description="the archive folder's name (not its path)")
    ray: str = Field("n/a", description="the Ray connection: connected | connecting | unreachable | lost | n/a")


class TaskInfo(BaseModel):
    id: str
    difficulty: str
    max_steps: int
    budget: int


class BodyCheck(BaseModel):
    model_config = ConfigDict(extra="forbid")

    body: BodyGrid
    task: str | None = Field(None, description="also check the body fits the task's world, and report sizes")

    @field_validator("task")
    @classmethod
    def _known_task(cls, v: str | None) -> str | None:
        if v is not None:
            from aiea_service.tasks import get_task

            try:
                get_task(v)
            except KeyError as exc:
                raise ValueError(str(exc)) from None
        return v


class BodyValidation(BaseModel):
    valid: bool
    error: str | None = Field(description="why the body is invalid (null when valid)")
    actuators: int = Field(description="voxels of code 3 or 4")
    obs_dim: int | None = None
    act_dim: int | None = None


class RunSummary(BaseModel):
    run_id: str
    task: str | None
    algorithm: str | None
    seed: int | None
    status: str = Field(description="pending | running | completed | failed | cancelled (as in the manifest), "
                                    "or damaged (the run's folder cannot be read; `error` says which file)")
    evals_used: int = Field(description="real (PPO) evaluations stored, failed ones included")
    budget: int | None
    best_reward: float | None
    best_eval_id: int | None
    generations: int = Field(description="finished generations (the manifest's generation log)")
    created_at: datetime
    updated_at: datetime
    managed: bool = Field(description="this coordinator drives (or has queued) the run")
    writer_live: bool = Field(description="some process holds the run's lease now")
    error: str | None
    config: dict[str, Any]


class RunDetail(RunSummary):
    history: list[dict[str, Any]] = Field(description="status changes, oldest first")
    summary: dict[str, Any] | None = Field(description="the final summary the run loop recorded, if any")
    attempts: int = Field(description="times the run entered 'running' (1 + resumes)")
    started_at: datetime | None
    finished_at: datetime | None
    best_so_far: list[float | None] = Field(
        description="best real reward after each real evaluation in eval-id order (null before the first success)")


class RunList(BaseModel):
    total: int
    runs: list[RunSummary]


class RunAction(BaseModel):
    run_id: str
    status: str


EVALUATION_FIELDS = ("eval_id", "candidate_id", "generation", "kind", "origin", "parent_eval_id", "body", "status",
                     "real_reward", "surrogate_reward", "error_estimate", "score", "selected", "matched_eval_id",
                     "ppo_timesteps", "wall_s", "worker", "error", "created_at")
"""The archive columns an evaluation page serves, in JSON order (a* and the cost columns stay in the archive)."""


def _json_type(name: str) -> Any:
    """A column's JSON type: the row model's Python type, matrices as nested lists, null where the column is."""
    col = _COLUMNS[name]
    if col.type == BODY_TYPE:
        base: Any = list[list[int]]
    elif col.type == ACTIONS_TYPE:
        base = list[list[float]]
    elif name in _ENUMS:
        base = Literal[_ENUMS[name]]
    else:
        base = _plain(EvaluationRow.model_fields[name].annotation)
    return base | None if col.nullable else base


def _plain(annotation: Any) -> Any:
    """``int`` from ``Optional[Annotated[int, <archive check>]]``: the response states types, it re-checks nothing."""
    args = [a for a in get_args(annotation) if a is not type(None)] or [annotation]
    inner = args[0]
    return get_args(inner)[0] if get_origin(inner) is Annotated else inner


_COLUMNS = {c.name: c for c in COLUMNS}
_ENUMS = {"kind": KINDS, "origin": ORIGINS, "status": EVAL_STATUSES}
_DOCS = {"error": "message of a failed training"}  # where the API words a column its own way

Evaluation = create_model(
    "Evaluation",
    __doc__="One archive row (docs/contracts.md); fields, types and descriptions come from the archive's row model.",
    **{n: (_json_type(n), Field(description=_DOCS.get(n, _COLUMNS[n].doc))) for n in EVALUATION_FIELDS},
)


class EvaluationPage(BaseModel):
    total: int
    offset: int
    limit: int
    items: list[Evaluation]


class Best(BaseModel):
    eval_id: int
    generation: int
    real_reward: float
    body: list[list[int]]
    actuators: int
    steps: int = Field(description="rows of a*")
    actions: list[list[float]] = Field(description="a*, steps x actuators, env space (float32 values)")


class GenerationStats(BaseModel):
    generation: int
    evals_used: int | None
    budget: int | None
    best_reward: float | None
    mean_real: float | None = Field(description="mean reward of the generation's successful real evaluations")
    max_real: float | None
    n_candidates: int
    n_real: int
    n_selected: int
    tau: float | None = Field(description="Kendall tau of score vs real reward over the selected candidates "
                                          "with both; null if fewer than 3 pairs")
    tau_note: str | None = Field(None, description="why tau is null (null when it is not)")
    at: datetime | None


class Polygon(BaseModel):
    corners: list[list[float]] = Field(description="TL, TR, BR, BL in simulator units (voxel edge 0.1)")
    material: int = Field(ge=0, le=FIXED, description="0 empty, 1 rigid, 2 soft, 3 h-act, 4 v-act, 5 fixed/terrain")
    object: str = Field(description="'robot' or a world object name")


class Frame(BaseModel):
    step: int
    robot_com: list[float]
    polygons: list[Polygon] = Field(description="the moving objects' quads at this step (the robot, packages, "
                                                "beams, ...); the static world is in Frames.world")


class Frames(BaseModel):
    run_id: str
    eval_id: int
    task: str
    every: int
    steps: int
    world: list[Polygon] = Field(description="quads of the objects that never move (all-FIXED world objects: "
                                             "ground, terrain), sent once; draw them under every frame")
    frames: list[Frame]


class Report(BaseModel):
    name: str
    url: str
    updated_at: datetime
