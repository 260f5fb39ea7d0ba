"""Server-Sent Events from the archive: one run's evaluations and generations, and the runs list.

**Event ids.** A run's events have a canonical order that depends only on its folder: the
evaluation batch files in sequence order (``batch-NNNNNN-*.parquet``), their real/audit rows in
file order, and each entry of the manifest's generation log placed right before batch file number
``batches`` (after the files 0..batches-1 that were committed when the generation ended). An
event's id is its 1-based position in that order, so ids are the same for every reader, after a
coordinator restart, and for runs that ``aiea run`` or a Ray job writes; ``Last-Event-ID: N`` gets
exactly the events after the N-th.

**Snapshots stay prefixes.** A poll lists the batch files *before* reading the manifest, and holds
back a generation entry until all the files it counts are listed. Files are committed in sequence
order and a generation entry is written after the files it counts, so every file listed is preceded
by all the generation entries that belong before it, and the next poll only ever appends.

**No worker threads held.** Streams are async generators: each poll does its short blocking read in
a worker thread (``anyio.to_thread``) and then sleeps on the event loop. The run manager's listener
(called from run threads) wakes the streams of a run early through ``loop.call_soon_threadsafe``.

**One scan, however many streams** (:class:`FeedHub`). All streams of one run share one poller
(:class:`Feed`) that reads the run's folder once per poll; all runs-list streams share one
poller that scans the archive once per poll. A poller runs while it has streams and stops
with the last one, so 100 open streams cost what one does.

**Bounded.** :class:`StreamLimits` caps open streams overall and per client address (429 with
``Retry-After`` beyond). A damaged run's stream sends one ``error`` event (``{"detail": ...}``
naming the bad file) and ends, with a long ``retry:`` so a browser does not reconnect in a loop.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import AsyncIterator, Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import anyio

from aiea_service.archive import ArchiveError, Manifest, RunReader
from aiea_service.archive.lease import read_lease
from aiea_service.archive.manifest import TERMINAL, transient_os_error
from aiea_service.archive.names import LEASE, MANIFEST

from . import queries
from .models import RunSummary

POLL_S = 0.5
KEEPALIVE_S = 15.0
KEEPALIVE = ": keep-alive\n\n"
MAX_STREAMS = 256
MAX_STREAMS_PER_CLIENT = 32
ERROR_RETRY_MS = 3_600_000  # after an `error` event: a browser waits an hour before it reconnects
MAX_EVENT_ID = 2**62


@dataclass(frozen=True)
class RunEvent:
    id: int
    event: str  # evaluation | generation
    data: dict[str, Any]


def sse(event: str, data: Any, id: int | None = None) -> str:
    """One event in the text/event-stream wire format."""
    head = f"id: {id}\nevent: {event}\n" if id is not None else f"event: {event}\n"
    return f"{head}data: {queries.dumps(data)}\n\n"


def event_id(value: str | None) -> int:
    """A ``Last-Event-ID`` as sent: a bad one (negative, not an integer, huge) means "from the start"."""
    v = (value or "").strip()
    if not (v.isascii() and v.isdigit()) or len(v) > 19:  # str.isdigit() accepts '²' and '٣', int() refuses '²'
        return 0
    n = int(v)
    return n if n <= MAX_EVENT_ID else 0


def error_event(detail: str) -> str:
    return f"retry: {ERROR_RETRY_MS}\nevent: error\ndata: {queries.dumps({'detail': detail})}\n\n"


def client_key(address: str) -> str:
    """Whose allowance a connection uses: its IPv4 address, or its IPv6 /64 (one host can hold a whole /64)."""
    import ipaddress

    try:
        ip = ipaddress.ip_address(address)
    except ValueError:
        return address
    if ip.version == 6:
        if ip.ipv4_mapped is not None:
            return str(ip.ipv4_mapped)
        return str(ipaddress.ip_network(f"{ip}/64", strict=False))
    return str(ip)


class StreamLimits:
    """Open event streams: overall, per client, and a share kept for clients that show the API token.

    Anonymous streams may take at most ``total - reserved`` slots and ``per_client`` per client (IPv4
    address or IPv6 /64); streams opened with the token (``?token=``: the operator's dashboard) are
    held to the overall limit only, so neither one client nor a crowd behind one proxy address can lock
    the operator out.
    """

    def __init__(self, total: int = MAX_STREAMS, per_client: int = MAX_STREAMS_PER_CLIENT,
                 reserved: int | None = None):
        self.total, self.per_client = total, per_client
        self.reserved = total // 8 if reserved is None else reserved
        self.open: dict[str, int] = {}
        self.anonymous = 0

    def count(self) -> int:
        return sum(self.open.values())

    def acquire(self, client: str, trusted: bool = False) -> Callable[[], None] | str:
        """A release function, or why the stream is refused."""
        key = client_key(client)
        if self.count() >= self.total:
            return f"{self.total} event streams are open (the server's limit)"
        if not trusted:
            if self.open.get(key, 0) >= self.per_client:
                return f"{self.per_client} event streams are open from {client} (the per-client limit)"
            if self.anonymous >= self.total - self.reserved:
                return (f"{self.anonymous} event streams without the API token are open (the limit for those; "
                        f"{self.reserved} are kept for clients that send ?token=)")
            self.anonymous += 1
        self.open[key] = self.open.get(key, 0) + 1
        done = False

        def release() -> None:
            nonlocal done
            if not done:
                done = True
                self.open[key] -= 1
                if not self.open[key]:
                    del self.open[key]
                if not trusted:
                    self.anonymous -= 1
        return release


class Feed:
    """One poller shared by the streams of one key (a run id, or :data:`Notifier.ALL` for the runs list).

    ``fetch`` runs in a worker thread once per poll (or when the notifier wakes the key); ``update``
    (on the event loop) folds its result into the feed's state. ``version`` counts polls; a stream
    waits for a version newer than the one it has seen.
    """

    def __init__(self, hub: FeedHub, key: str | None, fetch: Callable[[], Any]):
        self.hub, self.key, self.fetch = hub, key, fetch
        self.value: Any = None
        self.error: BaseException | None = None
        self.version = 0
        self.users = 0
        self._new = asyncio.Event()
        self.task: asyncio.Task | None = None

    def update(self, value: Any) -> None:
        self.value = value

    async def _loop(self) -> None:
        with self.hub.notifier.waiter(self.key) as wake:
            while self.users > 0:
                try:
                    self.update(await anyio.to_thread.run_sync(self.fetch))
                    self.error = None
                except Exception as exc:  # damaged or vanished: every stream of the feed reports it
                    self.error = exc
                self.version += 1
                new, self._new = self._new, asyncio.Event()
                new.set()
                if self.users <= 0:
                    break
                await self.hub.notifier.sleep(wake, self.hub.poll)
        if self.hub.feeds.get(self.key) is self:
            del self.hub.feeds[self.key]

    async def wait(self, seen: int, timeout: float) -> bool:
        """Wait (at most ``timeout``) for a poll newer than ``seen``; True if there is one."""
        if self.version > seen:
            return True
        new = self._new
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(new.wait(), timeout)
        return self.version > seen


class RunsFeed(Feed):
    """The runs list: every run's latest summary, and the poll at which each last changed."""

    def __init__(self, hub: FeedHub, root: Path, managed: Callable[[], set[str]]):
        super().__init__(hub, Notifier.ALL, lambda: _summaries(root, managed(), self.known))
        self.known: dict[str, tuple] = {}
        self.summaries: dict[str, dict] = {}
        self.changed_at: dict[str, int] = {}

    def update(self, value: tuple[dict[str, tuple], list[dict]]) -> None:
        sigs, changed = value
        for s in changed:
            data = RunSummary(**s).model_dump(mode="json")
            if data != self.summaries.get(s["run_id"]):
                self.summaries[s["run_id"]] = data
                self.changed_at[s["run_id"]] = self.version + 1
        self.known = {**self.known, **sigs}
        for gone in set(self.known) - set(sigs):
            self.known.pop(gone)
            self.summaries.pop(gone, None)
            self.changed_at.pop(gone, None)


class FeedHub:
    """The feeds of one app (or one test)."""

    def __init__(self, notifier: Notifier, poll: float = POLL_S):
        self.notifier, self.poll = notifier, poll
        self.feeds: dict[str | None, Feed] = {}

    @contextlib.asynccontextmanager
    async def use(self, key: str | None, make: Callable[[], Feed]):
        feed = self.feeds.get(key)
        if feed is None:
            feed = self.feeds[key] = make()
        feed.users += 1
        if feed.task is None:
            feed.task = asyncio.ensure_future(feed._loop())
        try:
            yield feed
        finally:
            feed.users -= 1
            if feed.users <= 0:
                feed._new.set()


# --------------------------------------------------------------------------- one run

def canonical_events(reader: RunReader) -> tuple[Manifest, list[RunEvent]]:
    """The run's events so far in canonical order (see the module docstring), and the manifest read."""
    files = queries.batch_files(reader)  # before the manifest: see "Snapshots stay prefixes"
    manifest = reader.manifest()
    top = max((s for s, _ in files if s != math.inf), default=-1)
    gens = sorted((g for g in manifest.generations if int(g.get("batches", 0)) <= top + 1),
                  key=lambda g: (int(g.get("batches", 0)), int(g.get("generation", 0))))
    items: list[tuple[str, dict]] = []
    gi = 0
    for seq, path in files:
        while gi < len(gens) and int(gens[gi].get("batches", 0)) <= seq:
            items.append(("generation", _generation(gens[gi])))
            gi += 1
        items += [("evaluation", _evaluation(r)) for r in queries.real_rows(path)]
    items += [("generation", _generation(g)) for g in gens[gi:]]
    return manifest, [RunEvent(i, name, data) for i, (name, data) in enumerate(items, 1)]


def _evaluation(r: dict) -> dict:
    return {k: r[k] for k in ("eval_id", "generation", "kind", "status", "real_reward", "body")}


def _generation(g: dict) -> dict:
    return {"generation": g.get("generation"), "evals_used": g.get("evals_used"), "budget": g.get("budget"),
            "best_reward": queries.finite(g.get("best_reward"))}


def status_of(manifest: Manifest, events: list[RunEvent]) -> dict[str, Any]:
    rows = [e.data for e in events if e.event == "evaluation"]
    best, _ = queries.best_of(rows)
    return {"status": manifest.status, "evals_used": sum(r["kind"] == "real" for r in rows),
            "budget": queries.config_budget(manifest.config), "best_reward": best}


class Notifier:
    """Wakes event streams when the run manager reports progress (from any thread)."""

    ALL = None  # key of the runs-list streams: woken by every run

    def __init__(self) -> None:
        self._loop: asyncio.AbstractEventLoop | None = None
        self._waiters: dict[str | None, set[asyncio.Event]] = {}

    def bind(self, loop: asyncio.AbstractEventLoop | None) -> None:
        self._loop = loop

    def listener(self, run_id: str, event: dict) -> None:
        """The manager's listener: must be quick, runs in the run's thread."""
        loop = self._loop
        if loop is None:
            return
        with contextlib.suppress(RuntimeError):  # the loop closed meanwhile
            loop.call_soon_threadsafe(self._wake, run_id)

    def _wake(self, run_id: str) -> None:
        for key in (run_id, self.ALL):
            for ev in self._waiters.get(key, ()):
                ev.set()

    @contextlib.contextmanager
    def waiter(self, key: str | None) -> Iterator[asyncio.Event]:
        ev = asyncio.Event()
        self._waiters.setdefault(key, set()).add(ev)
        try:
            yield ev
        finally:
            self._waiters[key].discard(ev)

    @staticmethod
    async def sleep(wake: asyncio.Event, timeout: float) -> None:
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(wake.wait(), timeout)
        wake.clear()


async def run_stream(reader: RunReader, after: int, notifier: Notifier, *, poll: float = POLL_S,
                     keepalive: float = KEEPALIVE_S, hub: FeedHub | None = None,
                     unrecorded: Callable[[str], dict | None] | None = None) -> AsyncIterator[str]:
    """Events after the ``after``-th, then live ones; ends once the run is terminal and all was sent.

    The ``status`` event (no id) follows the events of the same poll, so a client that closes the
    stream on a terminal status has seen everything before it. A damaged run gets one ``error``
    event and the stream ends; a fault of the moment (no descriptors left) is no damage: the stream
    stays open and the next poll tries again. ``unrecorded(run_id)``: a final status the coordinator
    could not write yet (a full disk), sent as the run's status at once.
    """
    hub = hub or FeedHub(notifier, poll)
    sent, last_status, quiet_since, seen = after, None, time.monotonic(), 0
    async with hub.use(reader.run_id, lambda: Feed(hub, reader.run_id, lambda: canonical_events(reader))) as feed:
        while True:
            if not await feed.wait(seen, max(0.05, keepalive - (time.monotonic() - quiet_since))):
                chunk, quiet_since = _chunk([], quiet_since, keepalive)
                if chunk:
                    yield chunk
                continue
            seen = feed.version
            if feed.error is not None:
                if transient_os_error(feed.error):  # no descriptors right now: not the run's damage, not final
                    continue
                yield error_event(f"run {reader.run_id!r} is damaged: {queries.damage_of(reader, feed.error)}")
                return
            manifest, events = feed.value
            out = [sse(e.event, e.data, e.id) for e in events[sent:]]
            sent = max(sent, len(events))
            status = status_of(manifest, events)
            note = unrecorded(reader.run_id) if unrecorded is not None and manifest.status not in TERMINAL else None
            if note is not None:  # failed in memory; the disk refused the write (full): say so now
                status = {**status, "status": note["status"], "error": queries.client_error(note["error"])}
            if status != last_status:
                out.append(sse("status", status))
                last_status = status
            chunk, quiet_since = _chunk(out, quiet_since, keepalive)
            if chunk:
                yield chunk
            if status["status"] in TERMINAL:
                return


def _chunk(out: list[str], quiet_since: float, keepalive: float) -> tuple[str | None, float]:
    """What to send now (the events, or a keep-alive comment after ``keepalive`` quiet seconds), and
    the new start of the quiet time."""
    now = time.monotonic()
    if out:
        return "".join(out), now
    if now - quiet_since >= keepalive:
        return KEEPALIVE, now
    return None, quiet_since


# --------------------------------------------------------------------------- the runs list

def _stat(path: Path) -> tuple[int, int] | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return st.st_mtime_ns, st.st_size


def _signature(run_dir: Path, managed: bool, note: dict | None = None) -> tuple:
    """Changes whenever a run's summary can have changed: manifest, new batches, lease, manager, a final status
    not written yet (``note``)."""
    lease = _stat(run_dir / LEASE)
    live = None
    if lease is not None:
        info = read_lease(run_dir)
        live = info is not None and info.stale_reason() is None  # expires without the file changing
    return _stat(run_dir / MANIFEST), _stat(run_dir / "evaluations"), lease, live, managed, \
        None if note is None else note.get("at")


def _summaries(root: Path, managed: set[str], known: dict[str, tuple]) -> tuple[dict[str, tuple], list[dict]]:
    """New signatures of every run, and the summaries of the runs whose signature changed (a damaged
    run's summary says ``damaged`` and why)."""
    sigs, changed = {}, []
    notes = getattr(managed, "unrecorded", {})
    for d in queries.run_dirs(root):
        sig = _signature(d, d.name in managed, notes.get(d.name))
        sigs[d.name] = sig
        if known.get(d.name) != sig:
            try:
                reader = RunReader(d.name, root)
            except ArchiveError:
                continue  # removed meanwhile
            changed.append(queries.summarise_or_damaged(reader, managed))
    return sigs, changed


async def runs_stream(root: Path, managed: Callable[[], set[str]], notifier: Notifier, *, poll: float = POLL_S,
                      keepalive: float = KEEPALIVE_S, hub: FeedHub | None = None) -> AsyncIterator[str]:
    """``run`` events (a RunSummary) whenever a run's summary changes; on connect, every unfinished run.

    Never ends (the runs list has no terminal state); the server closes it on shutdown.
    """
    hub = hub or FeedHub(notifier, poll)
    quiet_since, seen, first = time.monotonic(), 0, True
    async with hub.use(Notifier.ALL, lambda: RunsFeed(hub, root, managed)) as feed:
        while True:
            if not await feed.wait(seen, max(0.05, keepalive - (time.monotonic() - quiet_since))):
                chunk, quiet_since = _chunk([], quiet_since, keepalive)
                if chunk:
                    yield chunk
                continue
            if first:  # every unfinished run (a damaged one included: the list shows why)
                out = [sse("run", d) for d in feed.summaries.values() if d["status"] not in TERMINAL]
                first = False
            else:
                out = [sse("run", feed.summaries[r]) for r, v in feed.changed_at.items()
                       if v > seen and r in feed.summaries]
            seen = feed.version
            chunk, quiet_since = _chunk(out, quiet_since, keepalive)
            if chunk:
                yield chunk


# --------------------------------------------------------------------------- one app's event machinery

@dataclass
class EventHub:
    """What an app's streams share: the notifier the run manager wakes, the feeds (one poller per run and one
    for the runs list) and the stream limits (:class:`api.settings.Settings` gives the numbers)."""

    notifier: Notifier
    feeds: FeedHub
    streams: StreamLimits
    poll: float = POLL_S
    keepalive: float = KEEPALIVE_S

    @classmethod
    def create(cls, *, poll: float = POLL_S, keepalive: float = KEEPALIVE_S, max_streams: int = MAX_STREAMS,
               max_streams_per_client: int = MAX_STREAMS_PER_CLIENT) -> EventHub:
        notifier = Notifier()
        return cls(notifier, FeedHub(notifier, poll), StreamLimits(max_streams, max_streams_per_client), poll,
                   keepalive)

    def run(self, reader: RunReader, after: int,
            unrecorded: Callable[[str], dict | None] | None = None) -> AsyncIterator[str]:
        """:func:`run_stream` of one run over this hub."""
        return run_stream(reader, after, self.notifier, poll=self.poll, keepalive=self.keepalive, hub=self.feeds,
                          unrecorded=unrecorded)

    def runs(self, root: Path, managed: Callable[[], set[str]]) -> AsyncIterator[str]:
        """:func:`runs_stream` of the archive over this hub."""
        return runs_stream(root, managed, self.notifier, poll=self.poll, keepalive=self.keepalive, hub=self.feeds)
