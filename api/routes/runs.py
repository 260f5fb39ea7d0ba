"""Runs: launch, list, read, cancel and resume (``/api/runs``).

Reads come from the archive folders, so runs launched by ``aiea run`` or a Ray job on the same archive are
listed like the coordinator's own; they are read-only here (cancel and resume: 409).
"""

import json
from typing import Annotated, Literal

import anyio
from fastapi import APIRouter, Body, HTTPException, Query, Request, Response
from fastapi.exceptions import RequestValidationError

from aiea_service.archive import InvalidNameError, LeaseHeldError, RunExistsError, RunReader, check_name, lease_live
from aiea_service.archive.manifest import RUN_STATUSES, TERMINAL
from aiea_service.config import RunConfig
from aiea_service.evolution.registry import AlgorithmName
from workers.manager import TooManyRunsError

from .. import queries
from ..deps import WRITE, ActiveRuns, AnyReader, ArchiveRoot, ManagerDep, ReaderDep, get_active
from ..errors import responses
from ..models import RunAction, RunDetail, RunList, RunSummary

router = APIRouter(prefix="/runs", tags=["runs"])

PENDING_RETRY_S = 30
RUN_EXAMPLE = {"task": "Walker-v0", "algorithm": "aiea", "seed": 0, "pop_size": 4, "max_evals": 8, "ppo_updates": 10}


@router.post("", operation_id="create_run", status_code=201, response_model=RunSummary, dependencies=WRITE,
             responses=responses(400, 401, 409, 413, 429, 503))
def create_run(manager: ManagerDep, root: ArchiveRoot,
               config: Annotated[RunConfig, Body(examples=[RUN_EXAMPLE])], response: Response) -> dict:
    """Launch a run (status ``pending`` until one of the coordinator's run slots is free)."""
    if config.run_id is not None:
        try:
            check_name(config.run_id)
        except InvalidNameError as exc:
            raise RequestValidationError([{"type": "value_error", "loc": ("body", "run_id"), "msg": str(exc),
                                           "input": config.run_id}]) from None
    try:
        run_id = manager.launch(config)
    except (RunExistsError, LeaseHeldError):
        raise HTTPException(409, f"run id {config.run_id!r} is taken; pick another or leave run_id out") from None
    except TooManyRunsError as exc:
        raise HTTPException(429, str(exc), headers={"Retry-After": str(PENDING_RETRY_S)}) from None
    except RuntimeError as exc:  # the manager is shut down
        raise HTTPException(503, str(exc)) from None
    response.headers["Location"] = f"/api/runs/{run_id}"
    return queries.summarise(RunReader(run_id, root), set(manager.active()))


@router.get("", operation_id="list_runs", response_model=RunList)
async def list_runs(root: ArchiveRoot, request: Request, task: str | None = Query(None, max_length=200),
                    algorithm: AlgorithmName | None = None,
                    status: Literal[(*RUN_STATUSES, queries.DAMAGED)] | None = None,
                    limit: int = Query(100, ge=1, le=1000), offset: int = Query(0, ge=0)) -> Response:
    """Runs of the archive, however they were launched, newest first."""
    active = get_active(request.app.state.manager)

    def page() -> bytes:  # the dashboard polls this hard: summaries come cached and serialised once (issue 30)
        data = queries.list_summaries(root, active, task=task, algorithm=algorithm, status=status, limit=limit,
                                      offset=offset, dump=True)
        return json.dumps(data, separators=(",", ":"), allow_nan=False).encode()

    return Response(await anyio.to_thread.run_sync(page), media_type="application/json")


@router.get("/{run_id}", operation_id="get_run", response_model=RunDetail, responses=responses(404))
def get_run(reader: AnyReader, active: ActiveRuns) -> dict:
    """The run; a run whose folder cannot be read is ``damaged`` with the reason in ``error``."""
    return queries.summarise_or_damaged(reader, active, detail=True)


@router.post("/{run_id}/cancel", operation_id="cancel_run", status_code=202, response_model=RunAction,
             dependencies=WRITE, responses=responses(401, 404, 409))
def cancel_run(reader: ReaderDep, manager: ManagerDep) -> dict:
    """Stop a run this coordinator drives; what is stored stands (a later resume redoes the generation)."""
    run_id = reader.run_id
    if manager.cancel(run_id):
        return {"run_id": run_id, "status": "cancelling"}
    m = reader.manifest()
    if m.status in TERMINAL:
        raise HTTPException(409, f"run {run_id!r} is already {m.status}")
    if lease_live(reader.paths.run_dir):
        raise HTTPException(409, f"run {run_id!r} is driven by another process (a CLI run or a Ray job); "
                                 "stop it there")
    raise HTTPException(409, f"run {run_id!r} is {m.status} on disk but nobody drives it (its writer died); "
                             "resume it first")


@router.post("/{run_id}/resume", operation_id="resume_run", status_code=202, response_model=RunAction,
             dependencies=WRITE, responses=responses(401, 404, 409, 429, 503))
def resume_run(reader: ReaderDep, manager: ManagerDep) -> dict:
    """Continue a cancelled, failed or orphaned run from its folder (``resuming``); a no-op if already driven."""
    run_id = reader.run_id
    m = reader.manifest()
    h = manager.handle(run_id)
    if h is not None and h.state != "done":
        if h.cancel.is_set() and not h.interrupted:  # a cancel in progress: resumed once it is recorded
            manager.resume(run_id)
            return {"run_id": run_id, "status": "resuming"}
        return {"run_id": run_id, "status": m.status}
    if m.status == "completed":
        raise HTTPException(409, f"run {run_id!r} is completed")
    if lease_live(reader.paths.run_dir):
        raise HTTPException(409, f"run {run_id!r} has a live writer elsewhere (a CLI run or a Ray job)")
    try:
        manager.resume(run_id)
    except LeaseHeldError:
        raise HTTPException(409, f"run {run_id!r} was just taken over by another writer") from None
    except TooManyRunsError as exc:
        raise HTTPException(429, str(exc), headers={"Retry-After": str(PENDING_RETRY_S)}) from None
    except RuntimeError as exc:
        raise HTTPException(503, str(exc)) from None
    return {"run_id": run_id, "status": "resuming"}
