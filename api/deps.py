"""What a route can ask for, as ``Annotated`` dependencies (the FastAPI template's ``deps.py``).

Each is a function of the request, so a test swaps it for a fake with ``app.dependency_overrides``
(``app.dependency_overrides[get_optional_manager] = lambda: fake`` gives every route that manager;
``[get_frame_source]`` computes frames without Ray). What they hand out lives on
``app.state``, put there by :func:`api.main.create_app`: the settings, the token, the run manager
(None until startup has finished and again after shutdown), the event hub and the frame jobs.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

from fastapi import Depends, HTTPException, Request
from fastapi import Path as PathParam

from aiea_service.archive import InvalidNameError, RunNotFoundError, RunReader, check_name
from workers.manager import RunManager

from .events import EventHub
from .frames import FrameJobs, FrameSource, ray_source
from .security import require_token
from .settings import Settings

RUN_ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$"  # archive.names.check_name (which also refuses "..")

RunId = Annotated[str, PathParam(pattern=RUN_ID_PATTERN, max_length=128, description="run id (the folder name)")]


async def get_settings(request: Request) -> Settings:  # async: no worker thread (health)
    return request.app.state.settings


SettingsDep = Annotated[Settings, Depends(get_settings)]


async def get_archive_root(settings: SettingsDep) -> Path:
    return settings.archive


ArchiveRoot = Annotated[Path, Depends(get_archive_root)]


async def get_optional_manager(request: Request) -> RunManager | None:
    """The run manager, None while the coordinator starts or shuts down (reads go on without one)."""
    return request.app.state.manager


OptionalManager = Annotated[RunManager | None, Depends(get_optional_manager)]


def get_manager(m: OptionalManager) -> RunManager:
    """The run manager; 503 while the coordinator starts or shuts down."""
    if m is None:
        raise HTTPException(503, "the coordinator is not running (startup has not finished or it is shutting down)")
    return m


ManagerDep = Annotated[RunManager, Depends(get_manager)]


class Managed(set):
    """The ids of the runs this coordinator drives, and (``unrecorded``) the final statuses it could not write
    to the archive yet (a full disk): readers show those instead of the disk's ``running``."""

    unrecorded: dict[str, dict] = {}


def get_active(m: OptionalManager) -> set[str]:
    """The runs this coordinator drives now (a RunSummary's ``managed``); none without a manager."""
    out = Managed(m.active() if m is not None else ())
    unrecorded = getattr(m, "unrecorded", None)
    out.unrecorded = unrecorded() if unrecorded is not None else {}
    return out


ActiveRuns = Annotated[set[str], Depends(get_active)]


def run_reader(run_id: RunId, root: ArchiveRoot) -> RunReader:
    """The run's reader; 404 for a run id the archive does not hold."""
    try:
        check_name(run_id)
        return RunReader(run_id, root)
    except (InvalidNameError, RunNotFoundError):
        raise HTTPException(404, f"no run {run_id!r} in the archive") from None


AnyReader = Annotated[RunReader, Depends(run_reader)]  # a damaged run's own page shows it as damaged


def checked_reader(reader: AnyReader) -> RunReader:
    """The run's reader once its manifest reads (a damaged one: the JSON 500 naming the file)."""
    reader.manifest()
    return reader


ReaderDep = Annotated[RunReader, Depends(checked_reader)]


def get_event_hub(request: Request) -> EventHub:
    return request.app.state.events


EventHubDep = Annotated[EventHub, Depends(get_event_hub)]


def get_frame_jobs(request: Request) -> FrameJobs:
    return request.app.state.frames


FrameJobsDep = Annotated[FrameJobs, Depends(get_frame_jobs)]


def get_frame_source(manager: ManagerDep) -> FrameSource:
    """Where frames are computed: a Ray task of the manager's connection (tests: a stand-in)."""
    return ray_source(manager)


FrameSourceDep = Annotated[FrameSource, Depends(get_frame_source)]

# Every mutating operation: 401 unless the bearer token matches (api.security).
WRITE = [Depends(require_token)]
