"""``GET /api/runs/{run_id}/export``: the run's best robot (or one eval id) as ``aiea export``'s files, zipped.

The zip is built by a Ray task (workers/export.py: the GIF replays the design); at most
``EXPORT_JOBS`` at once (429 beyond), and the last few answers are kept (a stored design never changes).
"""

import asyncio
from collections import OrderedDict
from collections.abc import Awaitable, Callable
from typing import Annotated

import anyio
from fastapi import APIRouter, Depends, HTTPException, Query, Request, Response

from aiea_service.export import ExportError, export_inputs

from ..deps import ManagerDep, ReaderDep
from ..errors import responses

router = APIRouter(prefix="/runs/{run_id}", tags=["runs"])

EXPORT_JOBS = 2
CACHE = 8
TIMEOUT_S = 300.0


# (task, run_id, row, stored policy) -> the zip of workers.export.export_zip
ExportSource = Callable[[str, str, dict, bytes], Awaitable[bytes]]


def get_export_source(manager: ManagerDep) -> ExportSource:
    """Where exports are built: a Ray task of the manager's connection (tests: the same function in a thread)."""

    async def build(task: str, run_id: str, row: dict, policy: bytes) -> bytes:
        await anyio.to_thread.run_sync(manager.connection)  # open already for the coordinator's own manager
        from workers.export import submit_export

        ref = submit_export(task, run_id, row, policy)
        return await asyncio.wait_for(asyncio.wrap_future(ref.future()), TIMEOUT_S)

    return build


ExportSourceDep = Annotated[ExportSource, Depends(get_export_source)]


def _state(request: Request):
    st = request.app.state
    if not hasattr(st, "exports"):
        st.exports = {"running": 0, "cache": OrderedDict()}
    return st.exports


@router.get("/export", operation_id="export_run", response_class=Response, responses={
    200: {"description": "a zip of body.json, actions.npy, policy.zip (plain SB3), vecnormalize.json, robot.gif, "
                         "run_in_evogym.py and export.json (as `aiea export` writes them)",
          "content": {"application/zip": {"schema": {"type": "string", "format": "binary"}}}},
    **responses(404, 429, 503)})
async def export_run(request: Request, reader: ReaderDep, source: ExportSourceDep,
                     eval_id: int | None = Query(None, ge=0, le=2**62, description="default: the run's best")) -> Response:
    """The run's best robot (or ``eval_id``) for use elsewhere: load ``policy.zip`` with ``PPO.load``."""
    try:
        task, row, policy = await anyio.to_thread.run_sync(export_inputs, reader, eval_id)
    except ExportError as exc:
        raise HTTPException(404, str(exc)) from None
    manifest = await anyio.to_thread.run_sync(reader.manifest)
    key = (reader.run_id, manifest.created_at, row["eval_id"])
    state = _state(request)
    data = state["cache"].get(key)
    if data is None:
        if state["running"] >= EXPORT_JOBS:
            raise HTTPException(429, "exports are being built; try again in a moment", headers={"Retry-After": "5"})
        state["running"] += 1
        try:
            data = await source(task, reader.run_id, row, policy)
        finally:
            state["running"] -= 1
        state["cache"][key] = data
        while len(state["cache"]) > CACHE:
            state["cache"].popitem(last=False)
    name = f"{reader.run_id}-eval{row['eval_id']}.zip"
    return Response(data, media_type="application/zip", headers={"Content-Disposition": f'attachment; filename="{name}"'})
