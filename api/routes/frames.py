"""``GET /api/runs/{run_id}/designs/{eval_id}/frames``: a stored design replaying its a* (api.frames)."""

import anyio
from fastapi import APIRouter, Query, Response
from fastapi import Path as PathParam

from ..deps import FrameJobsDep, FrameSourceDep, ReaderDep
from ..errors import responses
from ..models import Frames

router = APIRouter(prefix="/runs/{run_id}/designs", tags=["runs"])


@router.get("/{eval_id}/frames", operation_id="get_frames", response_model=Frames,
            responses=responses(404, 429, 503))
async def get_frames(reader: ReaderDep, source: FrameSourceDep, jobs: FrameJobsDep,
                     eval_id: int = PathParam(ge=0, le=2**62), every: int = Query(4, ge=1, le=50)) -> Response:
    """The stored design replaying its a* (simulated by a Ray task, cached).

    A few designs are computed at once and up to ``frame_queue`` wait their turn (429 with
    ``Retry-After`` beyond); requests for a design already computing or waiting share that one job;
    no worker thread is held meanwhile.
    """
    manifest = await anyio.to_thread.run_sync(reader.manifest)
    body = await jobs.get(reader, manifest.created_at, eval_id, every, manifest.config["task"], source)
    return Response(body, media_type="application/json")
