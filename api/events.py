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
from aiea_service.archive.manifest import TERMINAL
from aiea_service.archive.names import LEASE, MANIFEST

from . import queries
from .models import RunSummary

POLL_S = 0.5
KEEPALIVE_S = 15.0
KEEPALIVE = ": keep-alive\n\n"


@dataclass(frozen=True)
class RunEvent:
    id: int
    event: str  # evaluation | generation
    data: dict[str, Any]


def sse(event: str, data: Any, id: int | None = None) -> str:
    """One event in the text/event-stream wire format."""
    head = f"id: {id}\nevent: {event}\n" if id is not None else f"event: {event}\n"
    return f"{head}data: {queries.dumps(data)}\n\n"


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
                     keepalive: float = KEEPALIVE_S) -> AsyncIterator[str]:
    """Events after the ``after``-th, then live ones; ends once the run is terminal and all was sent.

    The ``status`` event (no id) follows the events of the same poll, so a client that closes the
    stream on a terminal status has seen everything before it.
    """
    sent, last_status, quiet_since = after, None, time.monotonic()
    with notifier.waiter(reader.run_id) as wake:
        while True:
            manifest, events = await anyio.to_thread.run_sync(canonical_events, reader)
            out = [sse(e.event, e.data, e.id) for e in events[sent:]]
            sent = max(sent, len(events))
            status = status_of(manifest, events)
            if status != last_status:
                out.append(sse("status", status))
                last_status = status
            chunk, quiet_since = _chunk(out, quiet_since, keepalive)
            if chunk:
                yield chunk
            if manifest.status in TERMINAL:
                return
            await notifier.sleep(wake, poll)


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


def _signature(run_dir: Path, managed: bool) -> tuple:
    """Changes whenever a run's summary can have changed: manifest, new batches, lease, manager."""
    lease = _stat(run_dir / LEASE)
    live = None
    if lease is not None:
        info = read_lease(run_dir)
        live = info is not None and info.stale_reason() is None  # expires without the file changing
    return _stat(run_dir / MANIFEST), _stat(run_dir / "evaluations"), lease, live, managed


def _summaries(root: Path, managed: set[str], known: dict[str, tuple],
               unfinished_only: bool = False) -> tuple[dict[str, tuple], list[dict]]:
    """New signatures of every run, and the summaries of the runs whose signature changed
    (``unfinished_only``: of those not in a terminal status, which is all a new client needs)."""
    sigs, changed = {}, []
    for d in queries.run_dirs(root):
        sig = _signature(d, d.name in managed)
        sigs[d.name] = sig
        if known.get(d.name) != sig:
            try:
                reader = RunReader(d.name, root)
                manifest = reader.manifest()
                if unfinished_only and manifest.status in TERMINAL:
                    continue
                changed.append(queries.summarise(reader, managed, manifest))
            except (ArchiveError, OSError, ValueError):
                continue  # half-created or damaged: retried on the next change
    return sigs, changed


async def runs_stream(root: Path, managed: Callable[[], set[str]], notifier: Notifier, *, poll: float = POLL_S,
                      keepalive: float = KEEPALIVE_S) -> AsyncIterator[str]:
    """``run`` events (a RunSummary) whenever a run's summary changes; on connect, every unfinished run.

    Never ends (the runs list has no terminal state); the server closes it on shutdown.
    """
    known: dict[str, tuple] = {}
    last: dict[str, dict] = {}
    first = True
    quiet_since = time.monotonic()
    with notifier.waiter(Notifier.ALL) as wake:
        while True:
            sigs, changed = await anyio.to_thread.run_sync(_summaries, root, managed(), known, first)
            out = []
            for s in changed:
                data = RunSummary(**s).model_dump(mode="json")
                if data != last.get(s["run_id"]):
                    last[s["run_id"]] = data
                    out.append(sse("run", data))
            known.update(sigs)
            for gone in set(known) - set(sigs):
                known.pop(gone)
                last.pop(gone, None)
            first = False
            chunk, quiet_since = _chunk(out, quiet_since, keepalive)
            if chunk:
                yield chunk
            await notifier.sleep(wake, poll)
