"""Crash-safe file writes: temp file, fsync, os.replace, fsync the folder.

A reader (or a resumed run) therefore sees either the old file or the complete new one,
never a torn write; an interrupted write leaves only a hidden ``.inprogress-*.tmp`` file,
which the next writer removes. The run writer stages its temp files in ``<run>/.staging/``
(same filesystem, so the rename stays atomic) rather than next to the target: polars
refuses to scan a folder holding any non-Parquet file, so ``evaluations/`` must only ever
hold committed ``.parquet`` files, even mid-write or after a crash.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable
from pathlib import Path

from .names import TMP_PREFIX, TMP_SUFFIX


def temp_path(final: Path, tmp_dir: Path | None = None) -> Path:
    """A unique hidden temp name for ``final`` in ``tmp_dir`` (default: next to it; same filesystem!)."""
    return (tmp_dir or final.parent) / f"{TMP_PREFIX}{final.name}.{uuid.uuid4().hex[:12]}{TMP_SUFFIX}"


def fsync_path(path: Path) -> None:
    """Flush a file's or folder's data and metadata to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_atomic(final: Path, write: Callable[[Path], None], tmp_dir: Path | None = None) -> Path:
    """Let ``write(tmp)`` fill a temp file, then publish it as ``final`` in one rename."""
    final = Path(final)
    tmp = temp_path(final, tmp_dir)
    try:
        write(tmp)
        fsync_path(tmp)
        os.replace(tmp, final)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    fsync_path(final.parent)
    return final


def write_bytes_atomic(final: Path, data: bytes, tmp_dir: Path | None = None) -> Path:
    """Atomically replace ``final`` with ``data``."""
    return write_atomic(final, lambda p: p.write_bytes(data), tmp_dir)


def make_dir(path: Path) -> None:
    """Create a folder (and parents) and make its entry durable in the parent."""
    path = Path(path)
    if path.is_dir():
        return
    path.mkdir(parents=True, exist_ok=True)
    fsync_path(path.parent)


def remove_temp_files(folder: Path, name: str | None = None) -> list[Path]:
    """Delete leftovers of interrupted writes in ``folder`` (only those of ``name`` if given).

    Only the lease holder may call this: it is the only one writing there.
    """
    removed = []
    prefix = TMP_PREFIX + (f"{name}." if name else "")
    if folder.is_dir():
        for p in folder.iterdir():
            if p.name.startswith(prefix) and p.name.endswith(TMP_SUFFIX):
                p.unlink(missing_ok=True)
                removed.append(p)
    if removed:
        fsync_path(folder)
    return removed
