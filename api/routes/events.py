"""Server-Sent Events: one run's evaluations and generations, and the runs list (api.events does the work).

Streams are reads: they accept a token (EventSource cannot send headers) but do not require one.
"""

from collections.abc import AsyncIterator

import anyio
from fastapi import APIRouter, Header, HTTPException, Query, Request, Response
from fastapi.responses import StreamingResponse
from starlette.background import BackgroundTask

from .. import events
from ..deps import ArchiveRoot, EventHubDep, RunId, get_active, run_reader
from ..errors import responses
from ..security import token_matches

router = APIRouter(tags=["events"])

SSE_HEADERS = {"Cache-Control": "no-cache", "X-Accel-Buffering": "no"}
SSE_DOC = {200: {"description": "text/event-stream", "content": {"text/event-stream": {"schema": {
    "type": "string"}}}}}


def limited_stream(request: Request, hub: events.EventHub, stream: AsyncIterator[str],
                   token: str | None = None) -> Response:
    """The stream as a response, counted against the open-stream limits (429 beyond); one opened with the
    API token may use the slots kept for the operator (api.events.StreamLimits)."""
    trusted = token_matches(token, request.app.state.token)
    release = hub.streams.acquire(request.client.host if request.client else "?", trusted)
    if isinstance(release, str):
        raise HTTPException(429, f"too many event streams: {release}; close some, or poll",
                            headers={"Retry-After": "10"})

    async def guarded():
        try:
            async for chunk in stream:
                yield chunk
        finally:
            release()
            await stream.aclose()

    return StreamingResponse(guarded(), media_type="text/event-stream", headers=SSE_HEADERS,
                             background=BackgroundTask(release))


@router.get("/runs/{run_id}/events", operation_id="run_events", response_class=StreamingResponse,
            responses={**SSE_DOC, **responses(404, 429)})
async def run_events(request: Request, run_id: RunId, root: ArchiveRoot, hub: EventHubDep,
                     last_event_id: str | None = Query(None, max_length=64, description="resume after this "
                                                       "event id (a bad one: from the start)"),
                     last_event_id_header: str | None = Header(None, alias="Last-Event-ID", max_length=64),
                     token: str | None = Query(None, description="accepted (EventSource cannot send headers), "
                                                                 "not required: streams are reads")) -> Response:
    """The run's ``evaluation`` and ``generation`` events (integer ids, resumable) and ``status`` changes.

    The ``Last-Event-ID`` header (what a browser sends when it reconnects by itself) wins over
    ``?last_event_id=`` (the URL it first opened). A damaged run gets one ``error`` event.
    """
    # not a dependency: a malformed query is a 422 before an unknown run is a 404
    reader = await anyio.to_thread.run_sync(run_reader, run_id, root)
    raw = last_event_id_header if last_event_id_header is not None else last_event_id
    manager = request.app.state.manager
    unrecorded = getattr(manager, "unrecorded", None)
    return limited_stream(request, hub, hub.run(reader, events.event_id(raw), unrecorded), token)


@router.get("/events", operation_id="all_events", response_class=StreamingResponse,
            responses={**SSE_DOC, **responses(429)})
async def all_events(request: Request, root: ArchiveRoot, hub: EventHubDep,
                     token: str | None = Query(None, description="accepted, not required")) -> Response:
    """``run`` events (a RunSummary) whenever a run changes; on connect, every unfinished run."""
    return limited_stream(request, hub, hub.runs(root, lambda: get_active(request.app.state.manager)),  # each poll
                          token)
