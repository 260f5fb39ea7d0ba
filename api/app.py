"""The coordinator: a FastAPI app over the run archive and a RunManager (docs/api-contract.md).

- Reads (GET) come from the archive folders (:mod:`api.queries`, :mod:`api.events`), so runs launched
  by ``aiea run`` or a Ray job on the same archive are listed and streamed like the coordinator's own;
  they are read-only here (cancel: 409).
- Writes (POST, bearer token) go to the :class:`workers.manager.RunManager`, which drives each run's
  outer loop in a thread of this process and its PPO trainings and rollouts on Ray. This process never
  runs a simulator or PPO itself: even a design's animation frames are a Ray task (:mod:`workers.frames`).
- Startup resumes the archive's orphans (unfinished runs whose writer died). Shutdown cancels
  nothing: runs stay ``running`` on disk, their leases expire with this process, and the next start
  resumes them from the archive.
"""

import asyncio
import logging
import math
import threading
from collections import OrderedDict
from collections.abc import Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any, Literal

import anyio
from fastapi import APIRouter, Body, Depends, FastAPI, Header, HTTPException, Query, Request, Response
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, StreamingResponse
from fastapi.staticfiles import StaticFiles
from starlette.background import BackgroundTask

from aiea_service.archive import (
    ArchiveError,
    InvalidNameError,
    LeaseHeldError,
    RunExistsError,
    RunNotFoundError,
    RunReader,
    check_name,
    lease_live,
)
from aiea_service.archive.manifest import RUN_STATUSES, TERMINAL, code_version
from aiea_service.config import ALGORITHMS, RunConfig
from aiea_service.sim.voxels import ACTUATORS, BodyError, actuator_count, as_body

from . import events, queries, routes_algorithms
from .models import (
    Best,
    BodyCheck,
    BodyValidation,
    ErrorDetail,
    EvaluationPage,
    Frames,
    GenerationStats,
    Health,
    Report,
    RunAction,
    RunDetail,
    RunList,
    RunSummary,
    TaskInfo,
)
from .security import BodyLimit, HostCheck, SecurityHeaders, allowed_hosts, require_token, resolve_token

logger = logging.getLogger(__name__)

STATIC = Path(__file__).parent / "static"
MAX_BODY_BYTES = 64 * 1024  # a RunConfig or a body is well under 1 KiB
FRAME_CACHE_SIZE = 64  # responses
FRAME_CACHE_BYTES = 64 * 1024 * 1024  # and bytes (a 1000-step design at every=1 is a few MB)
FRAME_JOBS = 4  # frame computations running on Ray at once; the others wait (no thread held)
FRAME_QUEUE = 64  # distinct designs computing or waiting; more get 429 + Retry-After
FRAME_RETRY_S = 2
FRAME_TIMEOUT_S = 300.0
PENDING_RETRY_S = 30
RUN_ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$"  # archive.names.check_name (which also refuses "..")
REPORT_SUFFIXES = {".md": "text/markdown; charset=utf-8", ".html": "text/html; charset=utf-8", ".png": "image/png",
                   ".json": "application/json", ".svg": "image/svg+xml", ".csv": "text/csv; charset=utf-8",
                   ".txt": "text/plain; charset=utf-8"}
# Report files are served from the dashboard's origin: whatever a page (or an SVG) holds, it runs no script,
# loads nothing but the report's own files and cannot be framed; nothing is content-sniffed.
REPORT_HEADERS = {"Content-Security-Policy": "default-src 'none'; img-src 'self'; style-src 'unsafe-inline'; "
                                             "base-uri 'none'; form-action 'none'; frame-ancestors 'none'",
                  "X-Content-Type-Options": "nosniff"}
RUN_EXAMPLE = {"task": "Walker-v0", "algorithm": "aiea", "seed": 0, "pop_size": 4, "max_evals": 8, "ppo_updates": 10}
BODY_EXAMPLE = {"body": [[3, 3, 3, 3, 3], [3, 3, 3, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3], [3, 3, 0, 3, 3]],
                "task": "Walker-v0"}
SHUTDOWN_GRACE_S = 5.0  # in-flight Ray calls notice a cancel within ~0.5 s
SSE_HEADERS = {"Cache-Control": "no-cache", "X-Accel-Buffering": "no"}

RunId = Annotated[str, PathParam(pattern=RUN_ID_PATTERN, max_length=128, description="run id (the folder name)")]


def _errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    return {c: {"model": ErrorDetail} for c in codes}


# --------------------------------------------------------------------------- coordinator-owned run manager

def _own_manager(root: Path, max_concurrent: int, ray_options: dict | None, max_pending: int | None):
    from workers.manager import MAX_PENDING, RunManager

    # The default (Ray) manager connects in its constructor, i.e. from this long-lived startup
    # thread: a private local Ray's processes die with the thread that started them.
    return RunManager(root, max_concurrent=max_concurrent, ray_options=ray_options,
                      max_pending=MAX_PENDING if max_pending is None else max_pending)


class _FrameCache:
    """Least-recently-used cache of serialised frame responses, bounded in entries and bytes; keyed by
    the design (run, its creation time, eval id) and ``every`` (frames of a stored design never change)."""

    def __init__(self, size: int = FRAME_CACHE_SIZE, max_bytes: int = FRAME_CACHE_BYTES):
        self.size = size
        self.max_bytes = max_bytes
        self.bytes = 0
        self._items: OrderedDict[tuple, bytes] = OrderedDict()
        self._lock = threading.Lock()

    def __len__(self) -> int:
        return len(self._items)

    def get(self, key: tuple) -> bytes | None:
        with self._lock:
            if key in self._items:
                self._items.move_to_end(key)
                return self._items[key]
        return None

    def put(self, key: tuple, value: bytes) -> None:
        if len(value) > self.max_bytes:
            return
        with self._lock:
            old = self._items.pop(key, None)
            self.bytes += len(value) - (len(old) if old is not None else 0)
            self._items[key] = value
            while len(self._items) > self.size or self.bytes > self.max_bytes:
                _, dropped = self._items.popitem(last=False)
                self.bytes -= len(dropped)


async def _ray_frames(manager, task: str, body: list, actions: list, every: int) -> dict:
    """``{"world": [...], "frames": [...]}`` of :func:`workers.frames.rollout_frames`, awaited on the event
    loop (no worker thread is held while Ray computes)."""
    await anyio.to_thread.run_sync(manager.connection)  # open already for the coordinator's own manager
    from workers.frames import submit_frames

    ref = submit_frames(task, body, actions, every)
    return await asyncio.wait_for(asyncio.wrap_future(ref.future()), FRAME_TIMEOUT_S)


def _finite_json(value: Any) -> Any:
    """``value`` with non-finite floats as strings (a 422 echoes the input, and JSON has no NaN)."""
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    if isinstance(value, dict):
        return {k: _finite_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite_json(v) for v in value]
    return value


# --------------------------------------------------------------------------- the app

def create_app(archive_root: str | Path, manager=None, token: str | None = None, *, max_concurrent: int = 2,
               ray_options: dict | None = None, on_startup: Callable[[FastAPI], None] | None = None,
               max_body_size: int = MAX_BODY_BYTES, poll_s: float = events.POLL_S,
               keepalive_s: float = events.KEEPALIVE_S, max_pending: int | None = None,
               allowed_host: list[str] | tuple[str, ...] = (), max_streams: int = events.MAX_STREAMS,
               max_streams_per_client: int = events.MAX_STREAMS_PER_CLIENT, frame_jobs: int = FRAME_JOBS,
               frame_queue: int = FRAME_QUEUE) -> FastAPI:
    """The coordinator app.

    :param archive_root: the run archive (``aiea run --archive``'s folder).
    :param manager: a RunManager to use (tests); by default the app makes one on startup (Ray
        evaluator, ``max_concurrent`` runs at once, ``ray_options``) and lets it go on shutdown.
    :param token: the bearer token of POSTs (default ``$AIEA_API_TOKEN``, else generated: ``app.state.token``).
    :param on_startup: called with the app once the manager is up and orphans are resumed (``serve(demo=True)``).
    :param allowed_host: Host names accepted besides loopback and IP literals (plus ``$AIEA_ALLOWED_HOSTS``).
    """
    root = Path(archive_root)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        state = app.state
        state.notifier.bind(asyncio.get_running_loop())
        owned = state.manager is None
        if owned:
            state.manager = _own_manager(root, max_concurrent, ray_options, max_pending)
        state.manager.subscribe(state.notifier.listener)
        resumed = await anyio.to_thread.run_sync(state.manager.resume_orphans)
        if resumed:
            logger.info("resumed %d orphaned run(s): %s", len(resumed), ", ".join(resumed))
        if on_startup is not None:
            on_startup(app)
        try:
            yield
        finally:
            state.notifier.bind(None)
            if owned:  # cancel nothing: the runs stay running on disk and the next start resumes them
                state.manager.close(detach=True, timeout=SHUTDOWN_GRACE_S)  # on the thread that connected Ray
                state.manager = None

    # /docs and /redoc of FastAPI load Swagger UI / ReDoc from a CDN: the page at /docs is our own
    # (api/static/docs.html, no third-party script on the origin that holds the token).
    app = FastAPI(title="aiea-service coordinator", version=code_version(), lifespan=lifespan,
                  docs_url=None, redoc_url=None,
                  description="Evolve voxel soft robots with AIEA: launch runs, follow them live, read the archive.")
    app.add_middleware(BodyLimit, max_bytes=max_body_size)
    app.add_middleware(SecurityHeaders)
    app.add_middleware(HostCheck, allowed=allowed_hosts(allowed_host))  # outermost: before anything else runs
    app.state.root = root
    app.state.token = resolve_token(token)
    app.state.manager = manager
    app.state.notifier = events.Notifier()
    app.state.feeds = events.FeedHub(app.state.notifier, poll_s)
    app.state.streams = events.StreamLimits(max_streams, max_streams_per_client)
    app.state.frames = _FrameCache()
    app.state.frame_jobs = {}  # key -> asyncio.Task computing it (one job per design and every)
    frame_limit = max(1, int(frame_queue))
    frame_slots = asyncio.Semaphore(max(1, int(frame_jobs)))

    def damaged(request: Request, exc: BaseException) -> JSONResponse:
        """A run's folder could not be read: JSON 500 naming the bad file (no machine path); the server
        log has the full error. Other runs are not affected."""
        run_id = request.path_params.get("run_id")
        logger.error("damaged data on %s: %s", request.url.path, exc)
        where = None
        if run_id is not None:
            try:
                where = queries.damage_of(RunReader(run_id, root), exc)
            except ArchiveError:
                pass
        detail = (f"run {run_id!r} is damaged: {where}" if where else
                  f"the archive could not be read: {queries.scrub(str(exc), root)}")
        return JSONResponse({"detail": detail}, status_code=500)

    @app.exception_handler(ArchiveError)
    async def _archive_error(request: Request, exc: ArchiveError) -> JSONResponse:
        return await anyio.to_thread.run_sync(damaged, request, exc)

    import pyarrow as pa

    @app.exception_handler(pa.ArrowException)
    async def _arrow_error(request: Request, exc: pa.ArrowException) -> JSONResponse:
        return await anyio.to_thread.run_sync(damaged, request, exc)

    @app.exception_handler(RequestValidationError)
    async def _invalid(request: Request, exc: RequestValidationError) -> JSONResponse:
        """FastAPI's 422 with every value JSON can encode (a body may hold NaN or Infinity, which the
        error's ``input`` echoes)."""
        from fastapi.encoders import jsonable_encoder

        errors = _finite_json(jsonable_encoder(exc.errors(), custom_encoder={float: lambda x: x}))
        for e in errors:  # a ValueError's context object is not JSON: keep its message only
            if isinstance(e.get("ctx"), dict):
                e["ctx"] = {k: str(v) for k, v in e["ctx"].items()}
        return JSONResponse({"detail": errors}, status_code=422)

    def the_manager(request: Request):
        m = request.app.state.manager
        if m is None:
            raise HTTPException(503, "the coordinator is not running (startup has not finished or it is shutting down)")
        return m

    def managed(request: Request) -> set[str]:
        m = request.app.state.manager
        return set(m.active()) if m is not None else set()

    def run_reader(run_id: RunId) -> RunReader:
        try:
            check_name(run_id)
            return RunReader(run_id, root)
        except (InvalidNameError, RunNotFoundError):
            raise HTTPException(404, f"no run {run_id!r} in the archive") from None

    def checked_reader(run_id: RunId) -> RunReader:
        """The run's reader once its manifest reads (a damaged one: the JSON 500 naming the file)."""
        reader = run_reader(run_id)
        reader.manifest()
        return reader

    Reader = Annotated[RunReader, Depends(checked_reader)]
    AnyReader = Annotated[RunReader, Depends(run_reader)]  # the run's own page shows it as damaged
    api = APIRouter(prefix="/api")
    write = [Depends(require_token)]

    # -- meta --------------------------------------------------------------------------------
    @api.get("/health", operation_id="health", tags=["meta"], response_model=Health)
    def health(request: Request) -> dict:
        m = request.app.state.manager
        return {"status": "ok", "version": code_version(), "active_runs": len(m.active()) if m else 0,
                "archive": root.name, "ray": m.ray_status() if m is not None and hasattr(m, "ray_status") else "n/a"}

    @api.get("/tasks", operation_id="list_tasks", tags=["meta"], response_model=list[TaskInfo])
    def list_tasks() -> list[dict]:
        from aiea_service.tasks import TASKS

        return [{"id": t.id, "difficulty": t.difficulty, "max_steps": t.max_steps, "budget": t.budget}
                for t in TASKS.values()]

    @api.post("/bodies/validate", operation_id="validate_body", tags=["meta"], response_model=BodyValidation,
              dependencies=write, responses=_errors(400, 401, 413))
    def validate_body(check: Annotated[BodyCheck, Body(examples=[BODY_EXAMPLE])]) -> dict:
        """Invalid bodies are ``valid: false`` with the reason; only a malformed request is a 422."""
        from aiea_service.tasks import get_task
        from aiea_service.tasks.replay import InputError, check_body_fits, robot_points

        out: dict[str, Any] = {"valid": False, "error": None,
                               "actuators": sum(v in ACTUATORS for row in check.body for v in row)}
        try:
            body = as_body(check.body)
        except (BodyError, ValueError, OverflowError) as exc:
            return out | {"error": str(exc)}
        if check.task is not None:
            spec = get_task(check.task)
            try:
                check_body_fits(spec, body)
            except InputError as exc:
                return out | {"error": str(exc)}
            out |= {"obs_dim": spec.obs_dim(robot_points(body)), "act_dim": actuator_count(body)}
        return out | {"valid": True}

    # -- runs --------------------------------------------------------------------------------
    @api.post("/runs", operation_id="create_run", tags=["runs"], status_code=201, response_model=RunSummary,
              dependencies=write, responses=_errors(400, 401, 409, 413, 429, 503))
    def create_run(request: Request, config: Annotated[RunConfig, Body(examples=[RUN_EXAMPLE])],
                   response: Response) -> dict:
        """Launch a run (status ``pending`` until one of the coordinator's run slots is free)."""
        manager = the_manager(request)
        if config.run_id is not None:
            try:
                check_name(config.run_id)
            except InvalidNameError as exc:
                raise RequestValidationError([{"type": "value_error", "loc": ("body", "run_id"), "msg": str(exc),
                                               "input": config.run_id}]) from None
        from workers.manager import TooManyRunsError

        try:
            run_id = manager.launch(config)
        except (RunExistsError, LeaseHeldError):
            raise HTTPException(409, f"run id {config.run_id!r} is taken; pick another or leave run_id out") from None
        except TooManyRunsError as exc:
            raise HTTPException(429, str(exc), headers={"Retry-After": str(PENDING_RETRY_S)}) from None
        except RuntimeError as exc:  # the manager is shut down
            raise HTTPException(503, str(exc)) from None
        response.headers["Location"] = f"/api/runs/{run_id}"
        return queries.summarise(RunReader(run_id, root), managed(request))

    @api.get("/runs", operation_id="list_runs", tags=["runs"], response_model=RunList)
    def list_runs(request: Request, task: str | None = Query(None, max_length=200),
                  algorithm: Literal[ALGORITHMS] | None = None,
                  status: Literal[(*RUN_STATUSES, queries.DAMAGED)] | None = None,
                  limit: int = Query(100, ge=1, le=1000), offset: int = Query(0, ge=0)) -> dict:
        """Runs of the archive, however they were launched, newest first."""
        return queries.list_summaries(root, managed(request), task=task, algorithm=algorithm, status=status,
                                      limit=limit, offset=offset)

    @api.get("/runs/{run_id}", operation_id="get_run", tags=["runs"], response_model=RunDetail,
             responses=_errors(404))
    def get_run(request: Request, reader: AnyReader) -> dict:
        """The run; a run whose folder cannot be read is ``damaged`` with the reason in ``error``."""
        return queries.summarise_or_damaged(reader, managed(request), detail=True)

    @api.post("/runs/{run_id}/cancel", operation_id="cancel_run", tags=["runs"], status_code=202,
              response_model=RunAction, dependencies=write, responses=_errors(401, 404, 409))
    def cancel_run(request: Request, reader: Reader) -> dict:
        """Stop a run this coordinator drives; what is stored stands (a later resume redoes the generation)."""
        manager = the_manager(request)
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

    @api.post("/runs/{run_id}/resume", operation_id="resume_run", tags=["runs"], status_code=202,
              response_model=RunAction, dependencies=write, responses=_errors(401, 404, 409, 429, 503))
    def resume_run(request: Request, reader: Reader) -> dict:
        """Continue a cancelled, failed or orphaned run from its folder (``resuming``); a no-op if already driven."""
        from workers.manager import TooManyRunsError

        manager = the_manager(request)
        run_id = reader.run_id
        m = reader.manifest()
        h = manager.handle(run_id)
        if h is not None and h.state != "done":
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

    @api.get("/runs/{run_id}/evaluations", operation_id="list_evaluations", tags=["runs"],
             response_model=EvaluationPage, responses=_errors(404))
    def list_evaluations(reader: Reader, kind: Literal["real", "surrogate", "audit"] | None = None,
                         generation: int | None = Query(None, ge=0, le=2**31 - 1),
                         offset: int = Query(0, ge=0), limit: int = Query(100, ge=1, le=1000),
                         sort: Literal[queries.SORT_KEYS] = "candidate_id",
                         order: Literal["asc", "desc"] = "asc") -> dict:
        """Rows of the run (every candidate, real or surrogate), filtered, sorted and paged."""
        return queries.evaluation_page(reader, kind=kind, generation=generation, offset=offset, limit=limit,
                                       sort=sort, order=order)

    @api.get("/runs/{run_id}/best", operation_id="get_best", tags=["runs"], response_model=Best,
             responses=_errors(404))
    def get_best(reader: Reader) -> dict:
        best = queries.best_design(reader)
        if best is None:
            raise HTTPException(404, f"run {reader.run_id!r} has no successful real evaluation yet")
        return best

    @api.get("/runs/{run_id}/generations", operation_id="list_generations", tags=["runs"],
             response_model=list[GenerationStats], responses=_errors(404))
    def list_generations(reader: Reader) -> list[dict]:
        return queries.generation_stats(reader)

    @api.get("/runs/{run_id}/designs/{eval_id}/frames", operation_id="get_frames", tags=["runs"],
             response_model=Frames, responses=_errors(404, 429, 503))
    async def get_frames(request: Request, reader: Reader, eval_id: int = PathParam(ge=0, le=2**62),
                         every: int = Query(4, ge=1, le=50)) -> Response:
        """The stored design replaying its a* (simulated by a Ray task, cached).

        A few designs are computed at once and up to ``frame_queue`` wait their turn (429 with
        ``Retry-After`` beyond); requests for a design already computing or waiting share that one job;
        no worker thread is held meanwhile.
        """
        manager = the_manager(request)
        manifest = await anyio.to_thread.run_sync(reader.manifest)
        key = (reader.run_id, manifest.created_at, eval_id, every)
        cache: _FrameCache = request.app.state.frames
        if (hit := cache.get(key)) is not None:
            return Response(hit, media_type="application/json")
        jobs: dict[tuple, asyncio.Future] = request.app.state.frame_jobs
        job = jobs.get(key)
        if job is None:
            if len(jobs) >= frame_limit:
                raise HTTPException(429, f"{len(jobs)} animations are being computed or waiting; try again in a "
                                         "moment", headers={"Retry-After": str(FRAME_RETRY_S)})
            row = await anyio.to_thread.run_sync(queries.design, reader, eval_id)
            if row is None:
                raise HTTPException(404, f"run {reader.run_id!r} has no real evaluation {eval_id}")
            if row["status"] != "ok" or row["actions"] is None:
                raise HTTPException(404, f"evaluation {eval_id} of run {reader.run_id!r} failed: "
                                         "it has no a* to replay")
            job = jobs.get(key)  # another request may have started it meanwhile
            if job is None:
                if len(jobs) >= frame_limit:
                    raise HTTPException(429, f"{len(jobs)} animations are being computed; try again in a moment",
                                        headers={"Retry-After": str(FRAME_RETRY_S)})
                job = asyncio.ensure_future(_frame_job(manager, reader.run_id, eval_id, manifest.config["task"],
                                                       row, every, key, cache, frame_slots))
                jobs[key] = job
                job.add_done_callback(lambda _: jobs.pop(key, None))
        try:
            body = await asyncio.shield(job)  # a client that goes away does not cancel the shared job
        except HTTPException:
            raise
        except Exception as exc:
            raise HTTPException(503, f"the frames could not be computed on Ray: {type(exc).__name__}",
                                headers={"Retry-After": str(FRAME_RETRY_S)}) from None
        return Response(body, media_type="application/json")

    @api.get("/runs/{run_id}/archive.parquet", operation_id="download_archive", tags=["runs"],
             response_class=Response, responses={
                 200: {"description": "every evaluation row of the run as one Parquet file",
                       "content": {"application/vnd.apache.parquet": {"schema": {"type": "string",
                                                                                 "format": "binary"}}}},
                 **_errors(404)})
    def download_archive(reader: Reader) -> Response:
        data = queries.archive_parquet(reader)
        return Response(data, media_type="application/vnd.apache.parquet",
                        headers={"Content-Disposition": f'attachment; filename="{reader.run_id}.parquet"'})

    # -- event streams ---------------------------------------------------------------------------
    sse_doc = {200: {"description": "text/event-stream", "content": {"text/event-stream": {"schema": {
        "type": "string"}}}}}

    @api.get("/runs/{run_id}/events", operation_id="run_events", tags=["events"], response_class=StreamingResponse,
             responses={**sse_doc, **_errors(404, 429)})
    async def run_events(request: Request, run_id: RunId,
                         last_event_id: str | None = Query(None, max_length=64, description="resume after this "
                                                           "event id (a bad one: from the start)"),
                         last_event_id_header: str | None = Header(None, alias="Last-Event-ID", max_length=64),
                         token: str | None = Query(None, description="accepted (EventSource cannot send headers), "
                                                                     "not required: streams are reads")) -> Response:
        """The run's ``evaluation`` and ``generation`` events (integer ids, resumable) and ``status`` changes.

        The ``Last-Event-ID`` header (what a browser sends when it reconnects by itself) wins over
        ``?last_event_id=`` (the URL it first opened). A damaged run gets one ``error`` event.
        """
        reader = await anyio.to_thread.run_sync(run_reader, run_id)
        raw = last_event_id_header if last_event_id_header is not None else last_event_id
        stream = events.run_stream(reader, events.event_id(raw), request.app.state.notifier, poll=poll_s,
                                   keepalive=keepalive_s, hub=request.app.state.feeds)
        return _limited_stream(request, stream)

    def _limited_stream(request: Request, stream) -> Response:
        release = request.app.state.streams.acquire(request.client.host if request.client else "?")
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

    @api.get("/events", operation_id="all_events", tags=["events"], response_class=StreamingResponse,
             responses={**sse_doc, **_errors(429)})
    async def all_events(request: Request, token: str | None = Query(None, description="accepted, not required")
                         ) -> Response:
        """``run`` events (a RunSummary) whenever a run changes; on connect, every unfinished run."""
        app_ = request.app
        stream = events.runs_stream(root, lambda: set(app_.state.manager.active()) if app_.state.manager else set(),
                                    app_.state.notifier, poll=poll_s, keepalive=keepalive_s, hub=app_.state.feeds)
        return _limited_stream(request, stream)

    # -- reports -------------------------------------------------------------------------------
    @api.get("/reports", operation_id="list_reports", tags=["meta"], response_model=list[Report])
    def list_reports() -> list[dict]:
        """Study reports under ``<archive>/reports/<name>/``: ``url`` is its report.html, else its report.md."""
        return queries.reports(root)

    app.include_router(api)
    app.include_router(routes_algorithms.router)  # GET /api/algorithms (the algorithm registry)

    @app.get("/reports/{name}/{file}", include_in_schema=False)
    def report_file(name: str, file: str) -> FileResponse:
        try:
            check_name(name, "report name")
            check_name(file, "file name")
        except InvalidNameError:
            raise HTTPException(404, "no such report file") from None
        media = REPORT_SUFFIXES.get(Path(file).suffix.lower())
        path = queries.report_path(root, name, file)  # regular files inside reports/ only: no symlinks
        if media is None or path is None:
            raise HTTPException(404, "no such report file")
        return FileResponse(path, media_type=media, headers=REPORT_HEADERS)

    # -- the dashboard -------------------------------------------------------------------------------
    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        page = STATIC / "index.html"
        if not page.is_file():
            raise HTTPException(404, "the dashboard is not installed (api/static/index.html is missing)")
        return FileResponse(page, media_type="text/html; charset=utf-8")

    @app.get("/docs", include_in_schema=False)
    def api_docs() -> FileResponse:
        """The API reference, rendered from /openapi.json by our own script (no CDN)."""
        return FileResponse(STATIC / "docs.html", media_type="text/html; charset=utf-8")

    app.mount("/static", StaticFiles(directory=STATIC, check_dir=False), name="static")
    return app


async def _frame_job(manager, run_id: str, eval_id: int, task: str, row: dict, every: int, key: tuple,
                     cache: _FrameCache, slots: asyncio.Semaphore) -> bytes:
    """Compute one design's frames on Ray (when one of the ``slots`` is free) and cache the serialised response."""
    from workers.manager import RayUnavailableError

    try:
        async with slots:
            geometry = await _ray_frames(manager, task, row["body"], row["actions"], every)
    except RayUnavailableError as exc:
        raise HTTPException(503, str(exc), headers={"Retry-After": str(FRAME_RETRY_S * 5)}) from None
    except Exception:
        logger.exception("frames of %s/%s", run_id, eval_id)
        raise
    frames = geometry["frames"]
    body = queries.dumps({"run_id": run_id, "eval_id": eval_id, "task": task, "every": every,
                          "steps": frames[-1]["step"] if frames else 0, "world": geometry["world"],
                          "frames": frames}).encode()
    cache.put(key, body)
    return body
