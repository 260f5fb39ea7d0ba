"""A stored design's animation frames: computed on Ray, bounded, shared and cached (``get_frames``).

A few designs are computed at once (``frame_jobs``) and up to ``frame_queue`` wait their turn (429 with
``Retry-After`` beyond); requests for a design already computing or waiting share that one job (a client
that goes away does not cancel it); no worker thread is held meanwhile. Frames of a stored design never
change, so answers are cached by (run, its creation time, eval id, every).
"""

from __future__ import annotations

import asyncio
import logging
import threading
from collections import OrderedDict
from collections.abc import Awaitable, Callable

import anyio
from fastapi import HTTPException

from . import queries

logger = logging.getLogger(__name__)

CACHE_SIZE = 64  # responses
CACHE_BYTES = 64 * 1024 * 1024  # and bytes (a 1000-step design at every=1 is a few MB)
RETRY_S = 2
TIMEOUT_S = 300.0

# (task, body, actions, every) -> {"world": [...], "frames": [...]} of workers.frames.rollout_frames
FrameSource = Callable[[str, list, list, int], Awaitable[dict]]


class FrameCache:
    """Least-recently-used cache of serialised frame responses, bounded in entries and bytes."""

    def __init__(self, size: int = CACHE_SIZE, max_bytes: int = CACHE_BYTES):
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


def ray_source(manager) -> FrameSource:
    """The frames of :func:`workers.frames.rollout_frames` as a Ray task, awaited on the event loop."""

    async def frames(task: str, body: list, actions: list, every: int) -> dict:
        await anyio.to_thread.run_sync(manager.connection)  # open already for the coordinator's own manager
        from workers.frames import submit_frames

        ref = submit_frames(task, body, actions, every)
        return await asyncio.wait_for(asyncio.wrap_future(ref.future()), TIMEOUT_S)

    return frames


class FrameJobs:
    """The frame jobs of one app: at most ``jobs`` computing, at most ``queue`` computing or waiting."""

    def __init__(self, jobs: int, queue: int, cache: FrameCache | None = None):
        self.cache = cache if cache is not None else FrameCache()
        self.limit = max(1, int(queue))
        self._slots = asyncio.Semaphore(max(1, int(jobs)))
        self._jobs: dict[tuple, asyncio.Future] = {}  # key -> the task computing it

    def _refuse_if_full(self, waiting: str) -> None:
        if len(self._jobs) >= self.limit:
            raise HTTPException(429, f"{len(self._jobs)} animations are {waiting}; try again in a moment",
                                headers={"Retry-After": str(RETRY_S)})

    async def get(self, reader, created_at: str, eval_id: int, every: int, task: str, source: FrameSource) -> bytes:
        """The serialised response of one design's frames (404 if it has none to replay, 503 if Ray failed)."""
        key = (reader.run_id, created_at, eval_id, every)
        if (hit := self.cache.get(key)) is not None:
            return hit
        job = self._jobs.get(key)
        if job is None:
            self._refuse_if_full("being computed or waiting")
            row = await anyio.to_thread.run_sync(queries.design, reader, eval_id)
            if row is None:
                raise HTTPException(404, f"run {reader.run_id!r} has no real evaluation {eval_id}")
            if row["status"] != "ok" or row["actions"] is None:
                raise HTTPException(404, f"evaluation {eval_id} of run {reader.run_id!r} failed: "
                                         "it has no a* to replay")
            job = self._jobs.get(key)  # another request may have started it meanwhile
            if job is None:
                self._refuse_if_full("being computed")
                job = asyncio.ensure_future(self._compute(reader.run_id, eval_id, task, row, every, key, source))
                self._jobs[key] = job
                job.add_done_callback(lambda _: self._jobs.pop(key, None))
        try:
            return await asyncio.shield(job)  # a client that goes away does not cancel the shared job
        except HTTPException:
            raise
        except Exception as exc:
            raise HTTPException(503, f"the frames could not be computed on Ray: {type(exc).__name__}",
                                headers={"Retry-After": str(RETRY_S)}) from None

    async def _compute(self, run_id: str, eval_id: int, task: str, row: dict, every: int, key: tuple,
                       source: FrameSource) -> bytes:
        """One design's frames (when a slot is free), serialised and cached."""
        from workers.manager import RayUnavailableError

        try:
            async with self._slots:
                geometry = await source(task, row["body"], row["actions"], every)
        except RayUnavailableError as exc:
            raise HTTPException(503, str(exc), headers={"Retry-After": str(RETRY_S * 5)}) from None
        except Exception:
            logger.exception("frames of %s/%s", run_id, eval_id)
            raise
        frames = geometry["frames"]
        body = queries.dumps({"run_id": run_id, "eval_id": eval_id, "task": task, "every": every,
                              "steps": frames[-1]["step"] if frames else 0, "world": geometry["world"],
                              "frames": frames}).encode()
        self.cache.put(key, body)
        return body
