"""The archive's index of runs: every run folder's parsed manifest, kept current without re-reading them.

A listing of the archive (the coordinator's ``GET /api/runs``, polled hard by dashboards) used to parse
every manifest per request: with 2,000 runs that is seconds of CPU each time. :class:`RunIndex` keeps
each run's parsed :class:`Manifest` (or why it is damaged) keyed by the manifest file's identity
(inode, size, mtime): a refresh is one folder listing and one ``stat`` per run, and only a manifest
whose identity changed is read again. Every manifest write is a rename of a new file
(``write_manifest``), so its inode changes even when size and mtime happen to agree; a manifest
edited in place changes its mtime. The sorted order (newest first) is recomputed only when a run
appears, goes, or changes its creation time, so a page costs what its runs cost.

Refreshes are single-flight: while one thread refreshes, the others wait for it and use its result
(a refresh that *started* after they asked), so a flood of listings costs one refresh at a time,
and every answer still reflects the archive as it was when it was asked for.

A folder whose manifest names another run (a copied folder) is damaged, not a second listing of
that run. A manifest that cannot be read for a reason of the moment (no descriptors left: see
``manifest.transient_os_error``) keeps its last good entry instead of turning damaged.
"""

from __future__ import annotations

import os
import threading
from dataclasses import dataclass
from pathlib import Path

from .errors import ArchiveError
from .manifest import Manifest, read_manifest, transient_os_error
from .names import MANIFEST, check_name


@dataclass(frozen=True)
class IndexEntry:
    """One run folder: its manifest, or why it cannot be listed as a run (``damage``)."""

    run_id: str  # the folder's name
    manifest: Manifest | None
    damage: str | None
    key: tuple[int, int, int]  # the manifest file's (inode, size, mtime_ns) when it was read

    @property
    def created_at(self) -> str:
        return self.manifest.created_at if self.manifest is not None else ""


def _key(st: os.stat_result) -> tuple[int, int, int]:
    return st.st_ino, st.st_size, st.st_mtime_ns


def read_entry(run_dir: Path, key: tuple[int, int, int]) -> IndexEntry:
    """The entry of one run folder (its manifest parsed; damaged if that fails or it names another run).

    Raises FileNotFoundError if the manifest went away, and a transient OSError as it is."""
    name = run_dir.name
    try:
        m = read_manifest(run_dir / MANIFEST)
    except ArchiveError as exc:
        return IndexEntry(name, None, str(exc), key)
    if m.run_id != name:
        return IndexEntry(name, None, f"{name}/{MANIFEST} names run {m.run_id!r}, not {name!r} (a copied run "
                                      "folder? give the copy its own run id, or remove it)", key)
    return IndexEntry(name, m, None, key)


class RunIndex:
    """Every run folder of ``root``; :meth:`entries` refreshes and returns them, newest first."""

    def __init__(self, root: str | Path):
        self.root = Path(root)
        self._entries: dict[str, IndexEntry] = {}
        self._order: list[IndexEntry] = []
        self._lock = threading.Lock()  # guards the state below
        self._done = threading.Condition(self._lock)
        self._refreshing = False
        self._generation = 0  # refreshes finished so far
        self.reads = 0  # manifests parsed (benchmarks and tests look at it)

    def entries(self) -> list[IndexEntry]:
        """The archive's runs as of now (a refresh that started after this call), newest first."""
        with self._lock:
            wanted = self._generation + (2 if self._refreshing else 1)  # a refresh already under way started too early
            while self._refreshing and self._generation < wanted:
                self._done.wait()
            if self._generation >= wanted:
                return self._order
            self._refreshing = True
        try:
            order = self._refresh()
        finally:
            with self._lock:
                self._refreshing = False
                self._generation += 1
                self._done.notify_all()
        return order

    def get(self, run_id: str) -> IndexEntry | None:
        return self._entries.get(run_id)

    def _refresh(self) -> list[IndexEntry]:
        old = self._entries
        new: dict[str, IndexEntry] = {}
        changed = False
        try:
            names = [e.name for e in os.scandir(self.root) if not e.name.startswith(".")]
        except FileNotFoundError:
            names = []
        except OSError as exc:
            if transient_os_error(exc):
                return self._order  # no descriptor to list with: the last listing stands
            raise
        for name in names:
            try:
                check_name(name)
            except ValueError:
                continue
            run_dir = self.root / name
            try:
                st = os.stat(run_dir / MANIFEST)
            except FileNotFoundError:
                continue  # a folder without manifest is no run (yet)
            except OSError as exc:
                if name in old and transient_os_error(exc):
                    new[name] = old[name]
                continue
            key = _key(st)
            entry = old.get(name)
            if entry is None or entry.key != key:
                try:
                    entry = read_entry(run_dir, key)
                    self.reads += 1
                except FileNotFoundError:
                    continue
                except OSError as exc:
                    if not transient_os_error(exc):
                        entry = IndexEntry(name, None, f"{name}/{MANIFEST} cannot be read: {exc.strerror or exc}",
                                           key)
                    elif name in old:
                        entry = old[name]  # keep the last good one; read again next time
                    else:
                        continue
                if old.get(name) is None or old[name].created_at != entry.created_at:
                    changed = True
            new[name] = entry
        if changed or len(new) != len(old) or new.keys() != old.keys():
            order = sorted(new.values(), key=lambda e: (_sort_time(e), e.run_id), reverse=True)
        else:
            order = [new[e.run_id] for e in self._order]  # same runs, same order: only the entries changed
        with self._lock:
            self._entries, self._order = new, order
        return order


def _sort_time(e: IndexEntry) -> str:
    from datetime import UTC, datetime

    at = e.created_at
    if not at:  # damaged: the folder's time
        try:
            return datetime.fromtimestamp(e.key[2] / 1e9, UTC).isoformat(timespec="microseconds")
        except (OverflowError, ValueError, OSError):
            return ""
    try:
        return datetime.fromisoformat(at).astimezone(UTC).isoformat(timespec="microseconds")
    except (TypeError, ValueError):
        return ""


_indexes: dict[str, RunIndex] = {}
_indexes_lock = threading.Lock()


def run_index(root: str | Path) -> RunIndex:
    """The process's index of the archive at ``root`` (one per archive, shared by every caller)."""
    key = os.path.abspath(root)
    with _indexes_lock:
        idx = _indexes.get(key)
        if idx is None:
            idx = _indexes[key] = RunIndex(root)
        return idx
