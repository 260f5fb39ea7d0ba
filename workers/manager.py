"""RunManager: many runs' outer loops in one driver process, one thread each, on one Ray connection.

Used by the coordinator (``aiea serve``: every run launched over REST) and by ``aiea study run``
(the members of a study, several at once). Each run gets its own :class:`RayEvaluator` (its own
``cancel`` event and stats) but all share the process's Ray connection and one simulator actor
pool, so ten concurrent runs do not start ten pools.

- :meth:`launch` creates the run folder (status ``pending``, lease held) before it returns, so
  the run is listed at once; the run starts when one of ``max_concurrent`` slots is free. At
  most ``max_pending`` runs wait if set (:class:`TooManyRunsError` beyond: the coordinator's 429), and a
  waiting run has no thread of its own: one keeper thread renews the leases of all waiting runs,
  and a run's thread (and its lease's heartbeat thread) starts when it gets its slot.
- :meth:`resume` takes over a run whose writer is gone (stale lease) and drives it to its end.
- :meth:`cancel` sets the run's cancel event: in-flight trainings are cancelled, what is stored
  stands, the status becomes ``cancelled`` (a later resume redoes the interrupted generation).
- :meth:`close` with ``detach=True`` stops the runs without recording anything: they stay
  ``running``/``pending`` with their leases released, for the next manager to resume
  (the coordinator's shutdown: a restart carries on where it stopped).
- :meth:`resume_orphans` resumes every ``pending``/``running`` run of the archive whose lease
  expired (its writer died); runs with a live writer (a CLI run, a Ray job) are left alone.

Build it in a thread that lives as long as the runs (the main thread): it starts a private local
Ray there (see ``__init__``).

**Losing Ray** (the default manager, :mod:`workers.ray_keeper`): a keeper thread watches the
cluster. When it is gone the runs being driven are stopped as *interrupted* (nothing recorded:
they stay ``running`` on disk, resumable, never ``failed``), Ray is restarted (private instance)
or rejoined (``RAY_ADDRESS``, retried until it answers; never replaced by a private instance),
and the interrupted runs are resumed. Each step is logged. Launches meanwhile get
:class:`RayUnavailableError` (the coordinator's 503); reads never need Ray.

Listeners (:meth:`subscribe`) get ``(run_id, event)`` for every progress event, from the run's
thread; they must be quick (the coordinator only wakes its event streams).
"""

from __future__ import annotations

import logging
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from aiea_service.archive import LeaseHeldError, RunWriter, lease_live
from aiea_service.archive.index import run_index
from aiea_service.archive.manifest import TERMINAL
from aiea_service.config import RunConfig, stored_config
from aiea_service.runs import create_run, drive_run

logger = logging.getLogger(__name__)

Listener = Callable[[str, dict], None]
MAX_PENDING = 32  # the coordinator's cap on runs waiting for a slot (each holds a folder and a lease)
FLUSH_S = 2.0  # seconds between tries to write a final status the disk refused


class TooManyRunsError(RuntimeError):
    """``max_pending`` runs are already waiting for a slot."""


class RayUnavailableError(RuntimeError):
    """The Ray cluster is not reachable (yet, or any more); the keeper is retrying."""


@dataclass
class RunHandle:
    run_id: str
    config: RunConfig
    cancel: threading.Event = field(default_factory=threading.Event)
    thread: threading.Thread | None = None
    state: str = "queued"  # queued | running | done
    writer: object = None  # the run's RunWriter while queued
    interrupted: bool = False  # stopped because Ray was lost: resumed once it is back
    resume_after: bool = False  # a resume asked while a cancel was in progress: resumed once it is recorded
    summary: object = None  # evolution.run.RunOutcome when done
    error: str | None = None
    evaluator: object = None


class RunManager:
    """Runs in threads of this process.

    :param root: the archive.
    :param evaluator_factory: ``factory(manager) -> evaluator`` for each run (default: a
        :class:`RayEvaluator` sharing this manager's connection and simulator pool).
    :param max_concurrent: runs driven at once (the rest wait, ``pending``).
    :param ray_options: RayEvaluator keyword arguments (num_cpus, num_gpus, pool_size, local_cpus, ...).
    :param max_pending: runs that may wait for a slot (more: :class:`TooManyRunsError`); None: no cap (a study
        queues all its members; the coordinator caps what clients can queue).
    """

    def __init__(self, root: str | Path, *, evaluator_factory: Callable | None = None, max_concurrent: int = 4,
                 ray_options: dict | None = None, max_pending: int | None = None):
        self.root = Path(root)
        self.ray_options = dict(ray_options or {})
        self.evaluator_factory = evaluator_factory or ray_evaluator
        self.max_concurrent = max(1, int(max_concurrent))
        self.max_pending = None if max_pending is None else max(0, int(max_pending))
        self._queue: deque[RunHandle] = deque()
        self._running = 0
        self._reserved = 0  # places taken by launches whose run folder is being made (see _reserve_room)
        self._unrecorded: dict[str, dict] = {}  # run id -> the final status its driver could not write (disk full)
        self._flusher: threading.Thread | None = None
        self._orphan_watch: threading.Thread | None = None
        self._stop_watch = threading.Event()
        self._queue_keeper: threading.Thread | None = None
        self._queue_wake = threading.Event()
        self._lock = threading.RLock()
        self._handles: dict[str, RunHandle] = {}
        self._listeners: list[Listener] = []
        self._connection = None
        self._pool = None
        self._closed = False
        self._detaching = threading.Event()
        self._keeper = None
        if evaluator_factory is None:
            from .ray_keeper import RayKeeper

            # Connect now, from the constructing (long-lived) thread: a private local Ray's node
            # processes get PR_SET_PDEATHSIG, so they die with the *thread* that started them;
            # started from a run's thread, the cluster would vanish when that run ends. A cluster
            # named by RAY_ADDRESS that does not answer yet is retried by the keeper's thread.
            self._keeper = RayKeeper(self)
            self._keeper.start()

    # -- shared Ray resources (used by the default evaluator factory) ---------------------------
    def connection(self):
        """The Ray connection (RayUnavailableError while the keeper has none)."""
        with self._lock:
            if self._connection is None:
                if self._keeper is not None:
                    raise RayUnavailableError(self._keeper.unavailable_reason())
                from . import cluster

                opts = self.ray_options
                self._connection = cluster.connect(num_cpus=opts.get("local_cpus"), headroom=1)
            return self._connection

    def ray_ready(self) -> bool:
        """Whether runs can start now (always, without a Ray keeper)."""
        return self._keeper is None or self._keeper.ready()

    def ray_status(self) -> str:
        return "n/a" if self._keeper is None else self._keeper.status

    def shared_pool(self):
        with self._lock:
            if self._pool is None:
                import ray

                from .evaluator import pool_cpus_that_fit
                from .sim_pool import SimPool

                self.connection()
                opts = self.ray_options
                cpu = int(ray.cluster_resources().get("CPU", 1))
                size = opts.get("pool_size") or max(1, min(8, cpu - 1))
                self._pool = SimPool(size, num_cpus=pool_cpus_that_fit(size, opts.get("pool_cpus", 0.25),
                                                                      opts.get("num_cpus", 1)))
            return self._pool

    # -- events --------------------------------------------------------------------------------
    def subscribe(self, listener: Listener) -> None:
        self._listeners.append(listener)

    def _emit(self, run_id: str, event: dict) -> None:
        for fn in list(self._listeners):
            try:
                fn(run_id, event)
            except Exception:  # a listener must never break a run
                logger.exception("progress listener failed")

    # -- runs ----------------------------------------------------------------------------------
    def launch(self, config: RunConfig) -> str:
        """Create the run (``pending``) and queue it; returns its id (TooManyRunsError when the queue is full).

        The room is reserved under the lock before the folder is made and given back once the run is queued
        (or its creation failed), so simultaneous launches never take more than ``max_pending`` places."""
        self._reserve_room()
        try:
            writer = create_run(config, self.root, heartbeat_thread=False)
            self._start(writer, config, reserved=True)
        except BaseException:
            self._unreserve()
            raise
        return writer.run_id

    def resume(self, run_id: str, *, beyond_cap: bool = False) -> str:
        """Take over ``run_id`` (LeaseHeldError while another writer is live) and queue it.

        ``beyond_cap``: queue it even past ``max_pending`` (orphans at start, runs interrupted by a Ray loss:
        this manager's own work, not a client's request).
        """
        with self._lock:
            h = self._handles.get(run_id)
            if h is not None and h.state != "done":
                if h.cancel.is_set() and not h.interrupted and not self._detaching.is_set():
                    h.resume_after = True  # cancelling now: its thread resumes it once the cancel is recorded
                return run_id
        reserved = not beyond_cap
        if reserved:
            self._reserve_room()
        try:
            writer = RunWriter.open(run_id, root=self.root, heartbeat_thread=False)
            if writer.manifest.status == "completed":
                writer.close()
                if reserved:
                    self._unreserve()
                return run_id
            try:
                config = stored_config(writer.manifest.config)  # an old manifest (no ppo_engine) is an sb3 run
            except BaseException:
                writer.close()
                raise
            with self._lock:  # a failure not yet written (disk full) is moot: the run goes on, we hold its lease
                self._unrecorded.pop(run_id, None)
            self._start(writer, config, reserved=reserved)
        except BaseException:
            if reserved:
                self._unreserve()
            raise
        return run_id

    def pending(self) -> int:
        with self._lock:
            return len(self._queue)

    def _reserve_room(self) -> None:
        """Take a place for one more run, atomically (TooManyRunsError when none is left).

        Places: the free run slots plus ``max_pending`` waiting places; runs queued or being created
        (reserved, folder not made yet) hold one each."""
        with self._lock:
            if self._closed:
                raise RuntimeError("the run manager is shut down")
            waiting = len(self._queue) + self._reserved
            if self.max_pending is not None and \
                    waiting >= self.max_pending + max(0, self.max_concurrent - self._running):
                raise TooManyRunsError(f"{len(self._queue)} runs are already waiting for a slot "
                                       f"({self._running} running); try again when one has started")
            self._reserved += 1

    def _unreserve(self) -> None:
        with self._lock:
            self._reserved = max(0, self._reserved - 1)

    def resume_orphans(self) -> list[str]:
        """Resume every unfinished run of the archive whose writer is gone; returns their ids.

        The archive's index gives the statuses (no manifest is parsed again unless it changed); runs this
        manager drives, and runs whose final status it could not write yet, are left alone."""
        out = []
        for entry in run_index(self.root).entries():
            m = entry.manifest
            if m is None or m.status not in ("pending", "running"):
                continue
            with self._lock:
                h = self._handles.get(entry.run_id)
                if (h is not None and h.state != "done") or entry.run_id in self._unrecorded:
                    continue
            if h is not None and h.interrupted and self._keeper is not None and not self._keeper.ready():
                continue  # interrupted by a Ray loss: the keeper resumes it once Ray is back
            if lease_live(self.root / entry.run_id):
                continue
            try:
                out.append(self.resume(entry.run_id, beyond_cap=True))
            except LeaseHeldError:
                continue  # someone else took it over just now
            except Exception as exc:  # one broken run must not stop the others
                logger.warning("cannot resume %s: %s", entry.run_id, exc)
        return out

    def _start(self, writer: RunWriter, config: RunConfig, reserved: bool = False) -> None:
        h = RunHandle(writer.run_id, config, writer=writer)
        with self._lock:
            if self._closed:
                writer.close()
                raise RuntimeError("the run manager is shut down")
            self._handles[h.run_id] = h
            self._queue.append(h)  # the reserved place becomes this queue entry, in one step
            if reserved:
                self._reserved -= 1
            if self._queue_keeper is None:
                self._queue_keeper = threading.Thread(target=self._keep_queue, name="run-queue-leases", daemon=True)
                self._queue_keeper.start()
        self.dispatch()

    def dispatch(self) -> None:
        """Start queued runs while slots are free (and Ray is there)."""
        with self._lock:
            while self._queue and self._running < self.max_concurrent and not self._closed and self.ray_ready():
                h = self._queue.popleft()
                self._running += 1
                h.state = "running"
                writer, h.writer = h.writer, None
                writer.lease._start_thread()  # its own heartbeat from now on (a training can outlast a lease)
                h.thread = threading.Thread(target=self._drive, args=(h, writer), name=f"run-{h.run_id}",
                                            daemon=True)
                h.thread.start()

    def _keep_queue(self) -> None:
        """One thread renews the leases of every queued run (they have no threads of their own)."""
        from aiea_service.archive.lease import DEFAULT_DURATION_S

        while not self._closed:
            self._queue_wake.wait(DEFAULT_DURATION_S / 4)
            self._queue_wake.clear()
            with self._lock:
                queued = [(h, h.writer) for h in self._queue if h.writer is not None]
            for h, writer in queued:
                try:
                    writer.heartbeat()
                except Exception as exc:  # lost to another writer: that one drives it now
                    logger.warning("queued run %s lost its lease: %s", h.run_id, exc)
                    self._drop_queued(h, record=None)

    def _drop_queued(self, h: RunHandle, record: str | None) -> bool:
        """Take a queued run off the queue; ``record``: the status to write (None: leave it as it is)."""
        with self._lock:
            if h not in self._queue:
                return False
            self._queue.remove(h)
            writer, h.writer = h.writer, None
            h.state = "done"
        try:
            if record == "cancelled":
                writer.set_status("cancelled", summary={"reason": "cancelled before it started"})
        except Exception as exc:
            logger.warning("cannot record the cancellation of %s: %s", h.run_id, exc)
        finally:
            writer.close()
        if record is not None:
            self._emit(h.run_id, {"event": "status", "status": record})
        return True

    def _drive(self, h: RunHandle, writer: RunWriter) -> None:
        try:
            self._drive_slot(h, writer)
        finally:
            with self._lock:
                self._running -= 1
            if h.interrupted and self._keeper is not None:
                self._keeper.interrupted(h.run_id)
            if h.resume_after and not h.interrupted and not self._closed:
                try:  # a resume arrived during the cancel: honoured now that the cancel is on disk
                    self.resume(h.run_id, beyond_cap=True)
                except Exception as exc:  # noqa: BLE001
                    logger.warning("cannot resume %s after its cancel: %s", h.run_id, exc)
            self.dispatch()

    def _stopping(self, h: RunHandle) -> bool:
        """True when the run stops because its driver goes away (shutdown, or Ray lost), not a cancel."""
        return self._detaching.is_set() or h.interrupted

    def _drive_slot(self, h: RunHandle, writer: RunWriter) -> None:
        self._emit(h.run_id, {"event": "status", "status": "running"})
        try:
            try:
                h.evaluator = self.evaluator_factory(self)
                h.evaluator.cancel = h.cancel
            except RayUnavailableError:  # Ray went away just now: interrupted, resumed when it is back
                h.interrupted = True
                writer.close()
                raise
            except BaseException as exc:  # no evaluator: the run fails (resumable), its lease is released
                try:
                    writer.set_status("failed", error=f"no evaluator: {type(exc).__name__}: {exc}")
                finally:
                    writer.close()
                raise
            h.summary = drive_run(writer, h.evaluator, lambda e: self._emit(h.run_id, e),
                                  should_stop=h.cancel.is_set, detached=lambda: self._stopping(h))
            status = h.summary.status
        except BaseException as exc:  # drive_run already marked the run failed in its manifest
            h.error, status = f"{type(exc).__name__}: {exc}", "failed"
            if self._stopping(h):
                status = "running"  # stopped by the detach itself: nothing was recorded
            else:
                logger.error("run %s failed: %s", h.run_id, h.error)
                if writer.manifest.status not in TERMINAL:  # the failure itself could not be written
                    self._not_written(h.run_id, "failed", h.error)
        finally:
            if h.evaluator is not None and hasattr(h.evaluator, "close"):
                h.evaluator.close()
            h.state = "done"
        self._emit(h.run_id, {"event": "status", "status": status})

    # -- final statuses that could not be written (a full disk) ---------------------------------------
    def unrecorded(self, run_id: str | None = None) -> dict | None | dict[str, dict]:
        """The final status of ``run_id`` that its driver could not write yet (``{"status", "error", "at"}``),
        or None; without ``run_id`` all of them. Readers show it in place of the disk's ``running``."""
        with self._lock:
            if run_id is None:
                return dict(self._unrecorded)
            return self._unrecorded.get(run_id)

    def _not_written(self, run_id: str, status: str, error: str) -> None:
        from aiea_service.archive.manifest import utc_now

        note = f"{error} (not yet written to the archive: it is retried until it is)"
        with self._lock:
            self._unrecorded[run_id] = {"status": status, "error": note, "at": utc_now()}
            if self._flusher is None or not self._flusher.is_alive():
                self._flusher = threading.Thread(target=self._flush_unrecorded, name="run-status-flusher",
                                                 daemon=True)
                self._flusher.start()
        logger.error("run %s is %s but that could not be written (%s); retrying every %g s", run_id, status,
                     error, FLUSH_S)

    def _flush_unrecorded(self) -> None:
        """Write the statuses of :meth:`unrecorded` once the archive takes writes again (space freed)."""
        while not self._closed:
            with self._lock:
                todo = dict(self._unrecorded)
            if not todo:
                return
            for run_id, note in todo.items():
                try:
                    writer = RunWriter.open(run_id, root=self.root, heartbeat_thread=False)
                except LeaseHeldError:  # someone resumed it meanwhile: theirs to record
                    with self._lock:
                        self._unrecorded.pop(run_id, None)
                    continue
                except Exception as exc:  # noqa: BLE001 - still no space (or no descriptors): next round
                    logger.debug("run %s: status still not writable: %s", run_id, exc)
                    continue
                try:
                    if writer.manifest.status not in TERMINAL:
                        writer.set_status(note["status"], error=note["error"].split(" (not yet written")[0])
                    with self._lock:
                        self._unrecorded.pop(run_id, None)
                    logger.info("run %s: its %s status is written now", run_id, note["status"])
                    self._emit(run_id, {"event": "status", "status": note["status"]})
                except Exception as exc:  # noqa: BLE001
                    logger.debug("run %s: status still not writable: %s", run_id, exc)
                finally:
                    writer.close()
            self._stop_watch.wait(FLUSH_S)

    # -- runs orphaned while this manager lives (another coordinator's crash) ---------------------------
    def watch_orphans(self, every_s: float) -> None:
        """Every ``every_s``, resume the archive's unfinished runs whose writer is gone (a coordinator sharing
        the archive crashed, or a resume of this one failed), as :meth:`resume_orphans` does at start."""
        with self._lock:
            if self._orphan_watch is not None:
                return
            self._orphan_watch = threading.Thread(target=self._watch_orphans, args=(every_s,),
                                                  name="orphan-watch", daemon=True)
            self._orphan_watch.start()

    def _watch_orphans(self, every_s: float) -> None:
        while not self._stop_watch.wait(every_s) and not self._closed:
            try:
                resumed = self.resume_orphans()
            except Exception as exc:  # noqa: BLE001 - e.g. no descriptors right now: next round
                logger.warning("looking for orphaned runs failed: %s", exc)
                continue
            if resumed:
                logger.info("resumed %d orphaned run(s): %s", len(resumed), ", ".join(resumed))

    def cancel(self, run_id: str) -> bool:
        """Ask a run of this manager to stop; False if this manager is not driving it."""
        with self._lock:
            h = self._handles.get(run_id)
        if h is None or h.state == "done":
            return False
        h.resume_after = False  # a cancel after a resume-during-cancel: the later wish wins
        h.cancel.set()
        self._drop_queued(h, record="cancelled")  # a queued run is cancelled here and now
        return True

    def interrupt_all(self) -> list[str]:
        """Stop every run being driven without recording anything (Ray was lost); returns their ids."""
        with self._lock:
            hs = [h for h in self._handles.values() if h.state == "running"]
        for h in hs:
            h.interrupted = True
            h.cancel.set()
        return [h.run_id for h in hs]

    def handle(self, run_id: str) -> RunHandle | None:
        with self._lock:
            return self._handles.get(run_id)

    def active(self) -> list[str]:
        with self._lock:
            return [k for k, h in self._handles.items() if h.state != "done"]

    def wait(self, run_ids: list[str] | None = None, timeout: float | None = None) -> bool:
        """Block until the given runs (default: all) are done; False on timeout."""
        import time

        end = None if timeout is None else time.monotonic() + timeout
        with self._lock:
            handles = [self._handles[r] for r in (run_ids or list(self._handles)) if r in self._handles]
        for h in handles:
            while True:  # a queued run has no thread yet: wait for it to get one, then for that to end
                left = None if end is None else max(0.0, end - time.monotonic())
                thread = h.thread
                if thread is not None:
                    thread.join(left)
                    if thread.is_alive():
                        return False
                    break
                if h.state == "done":
                    break
                if left == 0.0:
                    return False
                time.sleep(0.02 if left is None else min(0.02, left))
        return True

    def close(self, cancel: bool = True, timeout: float = 30.0, detach: bool = False) -> None:
        """Stop accepting runs, cancel (or wait for) the active ones, release Ray.

        ``detach``: stop them without recording a cancellation (they stay ``running``/``pending``
        for the next manager's :meth:`resume_orphans`).
        """
        with self._lock:
            self._closed = True
            handles = list(self._handles.values())
            queued = list(self._queue)
        self._queue_wake.set()
        self._stop_watch.set()
        if detach:
            self._detaching.set()
        for h in queued:  # no thread to stop: leave it pending on disk (detach) or record the cancel
            self._drop_queued(h, record=None if detach or not cancel else "cancelled")
        if self._keeper is not None:
            self._keeper.stop()
        if cancel or detach:
            for h in handles:
                h.cancel.set()
        if not self.wait(timeout=timeout):
            _no_auto_connect()  # a thread still inside a Ray call must not silently join some other cluster
        if self._pool is not None:
            try:
                self._pool.close()
            except Exception:
                pass
            self._pool = None
        if self._keeper is not None:
            self._keeper.close_connection()
        elif self._connection is not None:
            self._connection.close()
            self._connection = None


def _no_auto_connect() -> None:
    try:
        import ray._private.auto_init_hook as auto_init  # private: Ray has no public switch for this

        auto_init.enable_auto_connect = False
    except ImportError:
        pass


def ray_evaluator(manager: RunManager):
    """A ``RayEvaluator`` on the manager's connection and shared simulator pool (the default
    evaluator factory; a study's training broker wraps one too)."""
    from .evaluator import RayEvaluator

    opts = {k: v for k, v in manager.ray_options.items() if k in ("num_cpus", "num_gpus", "max_retries")}
    manager.connection()
    return RayEvaluator(pool=manager.shared_pool(), **opts)
