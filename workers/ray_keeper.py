"""The coordinator's Ray connection, kept alive: join (or start), watch, and rejoin (or restart) after a loss.

One :class:`RayKeeper` per default :class:`workers.manager.RunManager`, with one thread of its own:

- **Start.** A private local Ray (no ``RAY_ADDRESS``) is started at once on the constructing thread
  (its node processes die with the thread that started them, so that must be a long-lived one). A
  cluster named by ``RAY_ADDRESS`` is joined from the keeper's thread; while it does not answer the
  keeper says so in the log (and in ``/api/health``'s ``ray``), the coordinator serves reads, launches
  get 503, and joining is retried with backoff. It never starts a private instance instead.
- **Watch.** Every :data:`CHECK_S` the keeper opens a TCP connection to the cluster's GCS; after
  :data:`LOST_AFTER` failures in a row Ray is lost.
- **Loss.** The runs being driven are interrupted (stopped without recording anything: they stay
  ``running`` on disk, resumable, never ``failed``), Ray is shut down in this process and restarted
  (private) or rejoined (``RAY_ADDRESS``), then the interrupted runs are resumed. Each step is logged.
- **Leftovers.** The private instance's session folder is recorded in ``<archive>/.coordinator-ray.json``;
  the next start ends what a killed coordinator left of it (Ray's agents keep fixed ports), and a clean
  shutdown ends whatever of it is still running.

Ray's core worker exits the whole process when its GCS has been unreachable for
``gcs_rpc_server_reconnect_timeout_s`` (60 s by default); the keeper raises that for this process (the
environment variable must be set before ``ray.init``) so that it, not Ray, decides what happens.
"""

from __future__ import annotations

import errno
import logging
import os
import socket
import threading
import time

from aiea_service.archive import LeaseHeldError

logger = logging.getLogger(__name__)

CHECK_S = 2.0
LOST_AFTER = 3
RETRY_S = (1.0, 2.0, 5.0, 10.0, 30.0)  # backoff between attempts to (re)connect
RECONNECT_ENV = "RAY_gcs_rpc_server_reconnect_timeout_s"
SESSION_RECORD = ".coordinator-ray.json"  # in the archive: the private Ray session of the coordinator using it


# errno values of a connect() that say nothing about the far end: this process or machine is short of
# something (descriptors, memory, buffers, ephemeral ports) or the call was interrupted
LOCAL_ERRNOS = frozenset({errno.EMFILE, errno.ENFILE, errno.ENOMEM, errno.ENOBUFS, errno.EADDRNOTAVAIL,
                          errno.EAGAIN, errno.EINTR})


def gcs_reachable(address: str, timeout: float = 1.0) -> bool | None:
    """Whether something accepts TCP connections at ``host:port`` (cheap: no Ray call, never blocks long).

    True: it answered. False: the connection failed (refused, timed out, unreachable, unknown name).
    None: this process could not even try (no descriptor left: EMFILE, no memory, no ephemeral port):
    that is no news about Ray, and the keeper must not count it as a failure (issue 30: ~20,000 idle
    HTTP connections made every check fail with EMFILE, which read as "Ray lost").
    """
    host, _, port = address.rpartition(":")
    try:
        infos = socket.getaddrinfo(host.strip("[]") or "127.0.0.1", int(port), type=socket.SOCK_STREAM)
    except ValueError:
        return False
    except socket.gaierror as exc:
        return None if exc.errno in (socket.EAI_MEMORY, getattr(socket, "EAI_SYSTEM", None)) else False
    except OSError as exc:
        return None if exc.errno in LOCAL_ERRNOS else False
    for family, kind, proto, _, addr in infos:
        try:
            sock = socket.socket(family, kind, proto)
        except OSError:
            return None  # no socket to try with (EMFILE, ENOMEM, ...)
        try:
            sock.settimeout(timeout)
            sock.connect(addr)
            return True
        except TimeoutError:
            continue
        except OSError as exc:
            if exc.errno in LOCAL_ERRNOS:
                return None
            continue
        finally:
            sock.close()
    return False


class RayKeeper:
    def __init__(self, manager, check_s: float = CHECK_S, lost_after: int = LOST_AFTER):
        self.manager = manager
        self.check_s = check_s
        self.lost_after = lost_after
        self.status = "connecting"  # connecting | connected | unreachable | lost | closed
        self.reason = ""
        self.gcs_address: str | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._interrupted: set[str] = set()
        self._lock = threading.Lock()
        self._failures = 0
        self._cannot_check_logged = False

    # -- state seen by the manager and the API -------------------------------------------------
    def ready(self) -> bool:
        return self.status == "connected"

    def unavailable_reason(self) -> str:
        return f"Ray is not available ({self.status}{': ' + self.reason if self.reason else ''}); retrying"

    def interrupted(self, run_id: str) -> None:
        """A run thread stopped because Ray was lost: resume it once Ray is back."""
        with self._lock:
            self._interrupted.add(run_id)

    # -- life cycle ----------------------------------------------------------------------------
    def start(self) -> None:
        from .cluster import LOCAL, resolve_address

        os.environ.setdefault(RECONNECT_ENV, str(7 * 24 * 3600))
        address = resolve_address()
        if address == LOCAL:
            self._connect()  # on this (long-lived, constructing) thread; raises if Ray cannot start at all
        else:
            self.reason = f"joining the Ray cluster at RAY_ADDRESS={address}"
        self._thread = threading.Thread(target=self._run, name="ray-keeper", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self.status = "closed"

    def close_connection(self) -> None:
        self.stop()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=10)
        m = self.manager
        with m._lock:
            conn, m._connection = m._connection, None
        if conn is not None:
            session = cluster_session() if conn.private else None
            conn.close()
            if session:  # a clean shutdown leaves nothing of the private instance behind
                from . import cluster

                cluster.reap_session(session)
                (m.root / SESSION_RECORD).unlink(missing_ok=True)

    # -- the keeper's thread ---------------------------------------------------------------------
    def _connect(self) -> None:
        """Connect by the cluster policy and publish the connection to the manager."""
        import ray

        from . import cluster

        address = cluster.resolve_address()
        if address not in (cluster.LOCAL, "auto") and gcs_reachable(address) is False:
            raise ConnectionError(f"the Ray cluster at RAY_ADDRESS={address} does not answer")
        record = self.manager.root / SESSION_RECORD
        if address == cluster.LOCAL:
            cluster.reap_recorded(record)  # agents a killed coordinator left behind hold the ports we need
        conn = cluster.connect(num_cpus=self.manager.ray_options.get("local_cpus"), headroom=1)
        if conn.private:
            cluster.record_session(record)
        try:
            self.gcs_address = ray.get_runtime_context().gcs_address
        except Exception:  # noqa: BLE001 - without it the keeper cannot watch, but runs still work
            self.gcs_address = None
        with self.manager._lock:
            self.manager._connection = conn
        self.status, self.reason = "connected", ""
        logger.info("Ray: connected: %s (GCS %s)", conn.describe(), self.gcs_address)  # which Ray: deployments check

    def _connect_until_done(self) -> bool:
        attempt = 0
        while not self._stop.is_set():
            try:
                self._connect()
                return True
            except Exception as exc:  # noqa: BLE001 - any failure to start or join is retried
                wait = RETRY_S[min(attempt, len(RETRY_S) - 1)]
                self.status, self.reason = "unreachable", f"{type(exc).__name__}: {exc}"
                logger.warning("Ray: cannot connect (%s); serving reads, retrying in %.0f s", self.reason, wait)
                attempt += 1
                self._stop.wait(wait)
        return False

    def _run(self) -> None:
        if not self.ready() and not self._connect_until_done():
            return
        self._after_connect()
        self._failures = 0
        while not self._stop.wait(self.check_s):
            if self.check_once():
                self._recover()
            elif self._interrupted and self.ready():  # a resume that failed (e.g. EMFILE): try again
                self._after_connect()

    def check_once(self) -> bool:
        """One health check; True when Ray is to be treated as lost (``lost_after`` failures in a row). A check
        that could not be made (no descriptor left) counts neither way."""
        if self.gcs_address is None:
            return False
        answer = gcs_reachable(self.gcs_address)
        if answer is None:
            if not self._cannot_check_logged:
                logger.warning("Ray: cannot check the GCS now (no descriptor or memory left in this process); "
                               "not counted as a loss")
                self._cannot_check_logged = True
            return False
        self._cannot_check_logged = False
        if answer:
            self._failures = 0
            return False
        self._failures += 1
        if self._failures < self.lost_after:
            return False
        self._failures = 0
        return True

    def _recover(self) -> None:
        m = self.manager
        self.status, self.reason = "lost", f"GCS {self.gcs_address} unreachable"
        ids = m.interrupt_all()
        logger.warning("Ray: lost (%s); interrupting %d run(s) (they stay resumable): %s", self.reason, len(ids),
                       ", ".join(ids) or "none")
        m.wait(ids, timeout=60)
        with m._lock:
            m._pool = None  # its actors died with the cluster
            conn, m._connection = m._connection, None
        logger.warning("Ray: shutting down this process's connection")
        self._shutdown_quietly(conn)
        logger.warning("Ray: reconnecting")
        if self._connect_until_done():
            self._after_connect()

    def _after_connect(self) -> None:
        """Resume what Ray's absence held up: interrupted runs, then the queue (and orphans, at first start)."""
        m = self.manager
        with self._lock:
            ids, self._interrupted = sorted(self._interrupted), set()
        for run_id in ids:
            try:
                m.resume(run_id, beyond_cap=True)
                logger.info("Ray: resumed interrupted run %s", run_id)
            except LeaseHeldError:
                logger.info("Ray: interrupted run %s is driven by another writer now", run_id)
            except Exception as exc:  # noqa: BLE001 - one run must not stop the others
                logger.warning("Ray: cannot resume interrupted run %s: %s; trying again in %g s", run_id, exc,
                               self.check_s)
                with self._lock:  # never left `running` with nobody driving it: retried at the next check
                    self._interrupted.add(run_id)
        m.dispatch()

    @staticmethod
    def _shutdown_quietly(conn=None) -> None:
        """Close the lost connection (only one this keeper opened: never someone else's Ray)."""
        if conn is None:
            return
        try:
            conn.close()
        except Exception as exc:  # noqa: BLE001
            logger.warning("Ray: shutdown after the loss failed: %s", exc)


def cluster_session() -> str | None:
    from . import cluster

    return cluster.private_session_dir()


def wait_ready(keeper: RayKeeper, timeout: float) -> bool:
    """Block until the keeper is connected (tests, scripts)."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if keeper.ready():
            return True
        time.sleep(0.05)
    return keeper.ready()
