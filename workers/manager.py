"""RunManager: many runs' outer loops in one driver process, one thread each, on one Ray connection.

Used by the coordinator (``aiea serve``: every run launched over REST) and by ``aiea study run``
(the members of a study, several at once). Each run gets its own :class:`RayEvaluator` (its own
``cancel`` event and stats) but all share the process's Ray connection and one simulator actor
pool, so ten concurrent runs do not start ten pools.

- :meth:`launch` creates the run folder (status ``pending``, lease held) before it returns, so
  the run is listed at once; the run starts when one of ``max_concurrent`` slots is free.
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

Listeners (:meth:`subscribe`) get ``(run_id, event)`` for every progress event, from the run's
thread; they must be quick (the coordinator only wakes its event streams).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from aiea_service.archive import LeaseHeldError, RunWriter, list_runs
from aiea_service.config import RunConfig
from aiea_service.runs import create_run, drive_run

logger = logging.getLogger(__name__)

Listener = Callable[[str, dict], None]


@dataclass
class RunHandle:
    run_id: str
    config: RunConfig
    cancel: threading.Event = field(default_factory=threading.Event)
    thread: threading.Thread | None = None
    state: str = "queued"  # queued | running | done
    summary: object = None  # RunSummary when done
    error: str | None = None
    evaluator: object = None


class RunManager:
    """Runs in threads of this process.

    :param root: the archive.
    :param evaluator_factory: ``factory(manager) -> evaluator`` for each run (default: a
        :class:`RayEvaluator` sharing this manager's connection and simulator pool).
    :param max_concurrent: runs driven at once (the rest wait, ``pending``).
    :param ray_options: RayEvaluator keyword arguments (num_cpus, num_gpus, pool_size, local_cpus, ...).
    """

    def __init__(self, root: str | Path, *, evaluator_factory: Callable | None = None, max_concurrent: int = 4,
                 ray_options: dict | None = None):
        self.root = Path(root)
        self.ray_options = dict(ray_options or {})
        self.evaluator_factory = evaluator_factory or _ray_evaluator
        self.max_concurrent = max(1, int(max_concurrent))
        self._slots = threading.Semaphore(self.max_concurrent)
        self._lock = threading.RLock()
        self._handles: dict[str, RunHandle] = {}
        self._listeners: list[Listener] = []
        self._connection = None
        self._pool = None
        self._closed = False
        self._detaching = threading.Event()
        if evaluator_factory is None:
            # Connect now, from the constructing (long-lived) thread: a private local Ray's node
            # processes get PR_SET_PDEATHSIG, so they die with the *thread* that started them;
            # started from a run's thread, the cluster would vanish when that run ends.
            self.connection()

    # -- shared Ray resources (used by the default evaluator factory) ---------------------------
    def connection(self):
        with self._lock:
            if self._connection is None:
                from . import cluster

                opts = self.ray_options
                self._connection = cluster.connect(num_cpus=opts.get("local_cpus"), headroom=1)
            return self._connection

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
        """Create the run (``pending``) and queue it; returns its id."""
        writer = create_run(config, self.root)
        self._start(writer, config)
        return writer.run_id

    def resume(self, run_id: str) -> str:
        """Take over ``run_id`` (LeaseHeldError while another writer is live) and queue it."""
        with self._lock:
            h = self._handles.get(run_id)
            if h is not None and h.state != "done":
                return run_id
        writer = RunWriter.open(run_id, root=self.root)
        if writer.manifest.status == "completed":
            writer.close()
            return run_id
        self._start(writer, RunConfig(**writer.manifest.config))
        return run_id

    def resume_orphans(self) -> list[str]:
        """Resume every unfinished run of the archive whose writer is gone; returns their ids."""
        out = []
        for info in list_runs(self.root):
            if info.status in ("pending", "running") and not info.writer_live:
                try:
                    out.append(self.resume(info.run_id))
                except LeaseHeldError:
                    continue  # someone else took it over just now
                except Exception as exc:  # one broken run must not stop the others
                    logger.warning("cannot resume %s: %s", info.run_id, exc)
        return out

    def _start(self, writer: RunWriter, config: RunConfig) -> None:
        h = RunHandle(writer.run_id, config)
        with self._lock:
            if self._closed:
                writer.close()
                raise RuntimeError("the run manager is shut down")
            self._handles[h.run_id] = h
        h.thread = threading.Thread(target=self._drive, args=(h, writer), name=f"run-{h.run_id}", daemon=True)
        h.thread.start()

    def _drive(self, h: RunHandle, writer: RunWriter) -> None:
        with self._slots:
            if h.cancel.is_set():  # cancelled (or the manager detached) while queued
                try:
                    if not self._detaching.is_set():
                        writer.set_status("cancelled", summary={"reason": "cancelled before it started"})
                finally:
                    writer.close()
                h.state = "done"
                if not self._detaching.is_set():
                    self._emit(h.run_id, {"event": "status", "status": "cancelled"})
                return
            h.state = "running"
            self._emit(h.run_id, {"event": "status", "status": "running"})
            try:
                try:
                    h.evaluator = self.evaluator_factory(self)
                    h.evaluator.cancel = h.cancel
                except BaseException as exc:  # no evaluator: the run fails (resumable), its lease is released
                    try:
                        writer.set_status("failed", error=f"no evaluator: {type(exc).__name__}: {exc}")
                    finally:
                        writer.close()
                    raise
                h.summary = drive_run(writer, h.evaluator, lambda e: self._emit(h.run_id, e),
                                      should_stop=h.cancel.is_set, detached=self._detaching.is_set)
                status = h.summary.status
            except BaseException as exc:  # drive_run already marked the run failed in its manifest
                h.error, status = f"{type(exc).__name__}: {exc}", "failed"
                if self._detaching.is_set():
                    status = "running"  # stopped by the detach itself: nothing was recorded
                else:
                    logger.error("run %s failed: %s", h.run_id, h.error)
            finally:
                if h.evaluator is not None and hasattr(h.evaluator, "close"):
                    h.evaluator.close()
                h.state = "done"
            self._emit(h.run_id, {"event": "status", "status": status})

    def cancel(self, run_id: str) -> bool:
        """Ask a run of this manager to stop; False if this manager is not driving it."""
        with self._lock:
            h = self._handles.get(run_id)
        if h is None or h.state == "done":
            return False
        h.cancel.set()
        return True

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
            left = None if end is None else max(0.0, end - time.monotonic())
            if h.thread is not None:
                h.thread.join(left)
                if h.thread.is_alive():
                    return False
        return True

    def close(self, cancel: bool = True, timeout: float = 30.0, detach: bool = False) -> None:
        """Stop accepting runs, cancel (or wait for) the active ones, release Ray.

        ``detach``: stop them without recording a cancellation (they stay ``running``/``pending``
        for the next manager's :meth:`resume_orphans`).
        """
        with self._lock:
            self._closed = True
            handles = list(self._handles.values())
        if detach:
            self._detaching.set()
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
        if self._connection is not None:
            self._connection.close()
            self._connection = None


def _no_auto_connect() -> None:
    try:
        import ray._private.auto_init_hook as auto_init  # private: Ray has no public switch for this

        auto_init.enable_auto_connect = False
    except ImportError:
        pass


def _ray_evaluator(manager: RunManager):
    from .evaluator import RayEvaluator

    opts = {k: v for k, v in manager.ray_options.items() if k in ("num_cpus", "num_gpus", "max_retries")}
    manager.connection()
    return RayEvaluator(pool=manager.shared_pool(), **opts)
