"""One writer per run: a lease file (``<run>/lease.json``) with pid, host, heartbeat and duration.

Rules:
- Acquire creates the lease file atomically (complete temp file, then ``os.link``, which fails
  if a lease exists), so nobody ever reads a half-written lease.
- A lease is **live** while its heartbeat is younger than its duration and, when the holder is
  on this host (same hostname and boot id), its pid still runs (not a zombie, same process
  start time, so a reused pid does not count). Anything else is **stale** and the next
  writer takes it over.
- Check-then-take-over runs under an ``flock`` of ``<run>/.lease.lock`` so two contenders
  cannot both take over the same stale lease (the kernel drops the flock if a holder dies).
  flock is per host: on a shared filesystem across hosts the heartbeat expiry is what counts
  (and the hosts' clocks must agree to well within the lease duration).
- The holder renews the heartbeat (``heartbeat()``, or a background thread every
  ``duration/4``) and every renewal first checks the lease is still its own (token), so a
  writer that was paused past its expiry and taken over finds out (LeaseLostError) instead of
  writing over the new writer.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import socket
import threading
import time
import uuid
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from .atomic import fsync_path, temp_path
from .errors import LeaseHeldError, LeaseLostError
from .names import LEASE, LEASE_LOCK, TMP_PREFIX, TMP_SUFFIX

DEFAULT_DURATION_S = 60.0


def _boot_id() -> str | None:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return None


def _proc_stat(pid: int) -> tuple[str, str] | None:
    """(state, start time in clock ticks) of a process from /proc, or None if unavailable."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()  # after "pid (comm) "; comm may hold spaces
    return fields[0], fields[19]


def _pid_running(pid: int, start: str | None) -> bool:
    """Whether ``pid`` is a running (non-zombie) process, and the same one if ``start`` is known."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # exists, owned by someone else
    stat = _proc_stat(pid)
    if stat is None:
        return True  # no /proc: trust kill(0)
    state, started = stat
    if state in ("Z", "X"):
        return False
    return start is None or started == start


HOST = socket.gethostname()
BOOT_ID = _boot_id()


def _iso(t: float) -> str:
    return datetime.fromtimestamp(t, UTC).isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class LeaseInfo:
    """The content of a lease file."""

    token: str
    run_id: str
    pid: int
    host: str
    boot_id: str | None
    pid_start: str | None
    acquired_at: float  # unix seconds
    heartbeat_at: float  # unix seconds
    duration_s: float

    @property
    def expires_at(self) -> float:
        return self.heartbeat_at + self.duration_s

    def to_json(self) -> dict[str, Any]:
        return {**asdict(self), "heartbeat_utc": _iso(self.heartbeat_at), "expires_utc": _iso(self.expires_at)}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> LeaseInfo:
        return cls(**{k: data[k] for k in cls.__dataclass_fields__})

    def stale_reason(self, now: float | None = None) -> str | None:
        """Why this lease no longer protects its writer (None while it is live)."""
        now = time.time() if now is None else now
        if now > self.expires_at:
            return f"its heartbeat is {now - self.heartbeat_at:.1f} s old (lease {self.duration_s:g} s)"
        if self.host == HOST:
            if self.boot_id and BOOT_ID and self.boot_id != BOOT_ID:
                return "this host rebooted since"
            if not _pid_running(self.pid, self.pid_start):
                return f"pid {self.pid} is no longer running"
        return None


def read_lease(run_dir: Path) -> LeaseInfo | None:
    """The run's lease, or None if there is none. An unreadable lease file reads as a dead one."""
    path = Path(run_dir) / LEASE
    try:
        return LeaseInfo.from_json(json.loads(path.read_text()))
    except FileNotFoundError:
        return None
    except (OSError, ValueError, KeyError, TypeError):
        # Leases are only ever written whole, so this is outside damage: report it as expired.
        return LeaseInfo("corrupt", "?", -1, "?", None, None, 0.0, 0.0, 0.0)


def lease_live(run_dir: Path) -> bool:
    """Whether some writer currently holds the run's lease."""
    info = read_lease(run_dir)
    return info is not None and info.stale_reason() is None


@contextlib.contextmanager
def _flock(run_dir: Path) -> Iterator[None]:
    fd = os.open(Path(run_dir) / LEASE_LOCK, os.O_CREAT | os.O_RDWR, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


def _write_new(path: Path, info: LeaseInfo, replace: bool) -> None:
    tmp = temp_path(path)
    try:
        with open(tmp, "w") as f:
            json.dump(info.to_json(), f)
            f.flush()
            os.fsync(f.fileno())
        if replace:
            os.replace(tmp, path)
        else:
            os.link(tmp, path)  # atomic create-if-absent; FileExistsError if another lease appeared
    finally:
        tmp.unlink(missing_ok=True)
    fsync_path(path.parent)


class Lease:
    """A held lease on one run folder; create it with :meth:`acquire`."""

    def __init__(self, run_dir: Path, info: LeaseInfo, took_over: LeaseInfo | None = None):
        self.run_dir = Path(run_dir)
        self.path = self.run_dir / LEASE
        self.info = info
        self.took_over = took_over  # the stale lease this one replaced, if any
        self._lost: str | None = None
        self._released = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.last_error: OSError | None = None  # last failed background renewal (retried next tick)

    @classmethod
    def acquire(cls, run_dir: Path, run_id: str, duration_s: float = DEFAULT_DURATION_S,
                heartbeat_thread: bool = True) -> Lease:
        """Take the run's lease, or take over a stale one; LeaseHeldError while another is live."""
        if not duration_s > 0:
            raise ValueError(f"lease duration must be > 0 s, got {duration_s!r}")
        run_dir = Path(run_dir)
        now = time.time()
        stat = _proc_stat(os.getpid())
        info = LeaseInfo(uuid.uuid4().hex, run_id, os.getpid(), HOST, BOOT_ID, stat[1] if stat else None,
                         now, now, float(duration_s))
        with _flock(run_dir):
            old = read_lease(run_dir)
            if old is not None:
                reason = old.stale_reason()
                if reason is None:
                    me = " (this process)" if (old.pid, old.host) == (os.getpid(), HOST) else ""
                    raise LeaseHeldError(
                        f"run {run_id!r} is being written by pid {old.pid}{me} on host {old.host} (last heartbeat "
                        f"{max(0.0, now - old.heartbeat_at):.1f} s ago, lease expires in "
                        f"{max(0.0, old.expires_at - now):.1f} s unless renewed); stop that writer or wait "
                        "for its lease to expire")
            try:
                _write_new(run_dir / LEASE, info, replace=old is not None)
            except FileExistsError:
                raise LeaseHeldError(f"run {run_id!r}: another writer took the lease at the same moment") from None
            for leftover in run_dir.glob(f"{TMP_PREFIX}{LEASE}.*{TMP_SUFFIX}"):  # from a writer killed mid-acquire
                leftover.unlink(missing_ok=True)
        lease = cls(run_dir, info, took_over=old)
        if heartbeat_thread:
            lease._start_thread()
        return lease

    # ------------------------------------------------------------------ holding

    def _owned(self) -> bool:
        cur = read_lease(self.run_dir)
        return cur is not None and cur.token == self.info.token

    def check(self) -> None:
        """Raise LeaseLostError unless this lease is still held (call before every write)."""
        if self._released:
            raise LeaseLostError(f"run {self.info.run_id!r}: the lease was released (writer closed)")
        if self._lost:
            raise LeaseLostError(self._lost)
        if not self._owned():
            self._lost = f"run {self.info.run_id!r}: the lease was taken over or removed by someone else"
            raise LeaseLostError(self._lost)

    def heartbeat(self) -> None:
        """Renew the lease for another ``duration_s``; LeaseLostError if it is no longer ours."""
        if self._released:
            raise LeaseLostError(f"run {self.info.run_id!r}: the lease was released (writer closed)")
        with _flock(self.run_dir):
            if not self._owned():
                self._lost = f"run {self.info.run_id!r}: the lease was taken over or removed by someone else"
                raise LeaseLostError(self._lost)
            info = LeaseInfo(**{**asdict(self.info), "heartbeat_at": time.time()})
            _write_new(self.path, info, replace=True)
            self.info = info

    def release(self) -> None:
        """Give the lease up (removes the file if it is still ours); safe to call twice."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join()
        if self._released:
            return
        self._released = True
        with _flock(self.run_dir):
            if self._owned():
                self.path.unlink()
                fsync_path(self.run_dir)

    def _start_thread(self) -> None:
        interval = self.info.duration_s / 4

        def beat() -> None:
            while not self._stop.wait(interval):
                try:
                    self.heartbeat()
                except LeaseLostError:
                    return
                except OSError as e:  # e.g. a transient filesystem error: retry next tick
                    self.last_error = e

        self._thread = threading.Thread(target=beat, name=f"lease-heartbeat-{self.info.run_id}", daemon=True)
        self._thread.start()

    def __enter__(self) -> Lease:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()
