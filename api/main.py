"""The coordinator app: a FastAPI app over the run archive and a RunManager (docs/api-contract.md).

- Reads (GET) come from the archive folders (:mod:`api.queries`, :mod:`api.events`), so runs launched
  by ``aiea run`` or a Ray job on the same archive are listed and streamed like the coordinator's own.
- Writes (POST, bearer token) go to the :class:`workers.manager.RunManager`, which drives each run's
  outer loop in a thread of this process and its PPO trainings and rollouts on Ray. This process never
  runs a simulator or PPO itself: even a design's animation frames are a Ray task (:mod:`api.frames`).
- Startup (the lifespan) makes the manager, whose Ray keeper connects or joins, and resumes the
  archive's orphans (unfinished runs whose writer died). Shutdown cancels nothing: runs stay
  ``running`` on disk, their leases expire with this process, and the next start resumes them.

Routes live in :mod:`api.routes` (one module per resource), what they ask for in :mod:`api.deps`,
the settings in :mod:`api.settings`.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager

import anyio
from fastapi import FastAPI
from fastapi.staticfiles import StaticFiles

from aiea_service.archive.manifest import code_version
from workers.manager import RunManager

from . import errors
from .events import EventHub
from .frames import FrameJobs
from .middleware import BodyLimit, HostCheck, SecurityHeaders, allowed_hosts
from .routes import api_router, site_router
from .routes.pages import STATIC
from .security import AuthThrottle, resolve_token
from .settings import Settings

logger = logging.getLogger(__name__)

SHUTDOWN_GRACE_S = 5.0  # in-flight Ray calls notice a cancel within ~0.5 s


def own_manager(settings: Settings) -> RunManager:
    """The coordinator's RunManager: Ray evaluator, ``max_concurrent`` runs at once, ``max_pending`` waiting.

    It connects in its constructor, i.e. from the long-lived startup thread: a private local Ray's
    processes die with the thread that started them."""
    ray_options = {"local_cpus": settings.ray_cpus} if settings.ray_cpus else None
    return RunManager(settings.archive, max_concurrent=settings.max_concurrent, ray_options=ray_options,
                      max_pending=settings.max_pending)


@asynccontextmanager
async def lifespan(app: FastAPI) -> AsyncIterator[None]:
    state = app.state
    state.events.notifier.bind(asyncio.get_running_loop())
    # Blocking reads (sync routes, event-stream polls) share this many worker threads: a read flood then
    # queues on the event loop instead of 40 threads fighting the loop for the GIL (health stays fast).
    anyio.to_thread.current_default_thread_limiter().total_tokens = state.settings.worker_threads
    owned = state.manager is None
    if owned:
        state.manager = own_manager(state.settings)
    state.manager.subscribe(state.events.notifier.listener)
    resumed = await anyio.to_thread.run_sync(state.manager.resume_orphans)
    if resumed:
        logger.info("resumed %d orphaned run(s): %s", len(resumed), ", ".join(resumed))
    if hasattr(state.manager, "watch_orphans"):  # and later: runs another coordinator's crash leaves behind
        state.manager.watch_orphans(state.settings.orphan_check_s)
    if state.on_startup is not None:
        state.on_startup(app)
    try:
        yield
    finally:
        state.events.notifier.bind(None)
        if owned:  # cancel nothing: the runs stay running on disk and the next start resumes them
            state.manager.close(detach=True, timeout=SHUTDOWN_GRACE_S)  # on the thread that connected Ray
            state.manager = None


def create_app(settings: Settings | None = None, *, manager: RunManager | None = None,
               on_startup: Callable[[FastAPI], None] | None = None) -> FastAPI:
    """The coordinator app.

    :param settings: archive, token, limits (default: ``Settings()``, from ``AIEA_*`` variables).
    :param manager: a RunManager to use (tests); by default the app makes one on startup (Ray evaluator,
        ``settings.max_concurrent`` runs at once) and lets it go on shutdown.
    :param on_startup: called with the app once the manager is up and orphans are resumed (``serve``'s notes).
    """
    settings = settings if settings is not None else Settings()
    app = FastAPI(title="aiea-service coordinator", version=code_version(), lifespan=lifespan,
                  docs_url=None, redoc_url=None,  # /docs is our own page (api/routes/pages.py)
                  description="Evolve voxel soft robots with AIEA: launch runs, follow them live, read the archive.")
    app.add_middleware(BodyLimit, max_bytes=settings.max_body_size)
    app.add_middleware(SecurityHeaders)
    app.add_middleware(HostCheck, allowed=allowed_hosts(settings.allowed_hosts))  # outermost: runs first
    errors.add_handlers(app)
    app.state.settings = settings
    app.state.token = resolve_token(settings.token)  # generated when none is set: serve prints it
    app.state.auth_throttle = AuthThrottle(settings.auth_failures_per_client, settings.auth_failures_total)
    app.state.manager = manager
    app.state.on_startup = on_startup
    app.state.events = EventHub.create(poll=settings.poll_s, keepalive=settings.keepalive_s,
                                       max_streams=settings.max_streams,
                                       max_streams_per_client=settings.max_streams_per_client)
    app.state.frames = FrameJobs(settings.frame_jobs, settings.frame_queue)
    app.include_router(api_router)
    app.include_router(site_router)
    app.mount("/static", StaticFiles(directory=STATIC, check_dir=False), name="static")
    return app
