"""Compile the simulator's kernels once per machine, in a process that exits cleanly.

Taichi keeps compiled kernels in its offline cache, but it writes that cache only when a
process exits cleanly (measured: a process that compiled the packed kernel left 8 cache files
after a normal exit and none after SIGKILL). Ray workers never exit cleanly, so without this
every run's workers compiled the kernels again: about 5 s for the packed kernel and about a
minute for the lanes. And the cache key includes Taichi's thread count (a process with 1 thread
does not load what a process with 2 compiled), so one warm-up per thread count is needed.

``ensure_compiled`` (called by BatchSimulator before its first launch) therefore looks for a
marker file in the cache directory, named by a key over the simulator's sources, Taichi's
version, the arch, the thread count and the layout. When it is missing, one child process
compiles that layout's kernels and exits cleanly, then the marker is written; a file lock makes
concurrent workers on one machine wait for the first instead of all compiling. A process that
initialised Taichi before the cache was written still loads it at its first launch (measured:
3.3 s instead of 32 s), so the caller just goes on. Any failure here only costs speed: the
caller then compiles in-process (Taichi's own path, slower but always there). ``AIEA_KERNEL_WARMUP=0`` turns it off.

The child, and a command line that fills the cache ahead of time (the test session does, for
both thread counts), are in ``warmup``: ``python -m aiea_service.sim.warmup``.
"""

from __future__ import annotations

import fcntl
import functools
import hashlib
import json
import logging
import os
import subprocess
import sys
import time
from pathlib import Path

log = logging.getLogger(__name__)
SOURCES = Path(__file__).parent  # every kernel, and the constants they compile in, live here
LOCK_WAIT_S = 900.0  # another process compiling the lanes takes about a minute; never block for ever
CHILD_TIMEOUT_S = 1800.0


def enabled() -> bool:
    return os.environ.get("AIEA_KERNEL_WARMUP", "1") != "0"


@functools.cache  # the sources do not change within a process: hash them once
def cache_key(arch: str, threads: int, layout: str) -> str:
    """Changes whenever Taichi would miss its cache for these kernels (sources, version, config)."""
    import taichi as ti

    h = hashlib.sha256()
    for path in sorted(SOURCES.glob("*.py")):
        h.update(path.name.encode())
        h.update(path.read_bytes())
    config = [ti.__version__, arch, int(threads), layout, os.environ.get("AIEA_TAICHI_CFG_OPT", "0")]
    h.update(json.dumps(config).encode())
    return h.hexdigest()[:20]


def cache_dir() -> Path:
    """Taichi's offline cache directory of this process (AIEA_TAICHI_CACHE or Taichi's default)."""
    import taichi as ti

    return Path(ti.lang.impl.current_cfg().offline_cache_file_path)


def configured_threads() -> int:
    """Taichi's CPU thread count in this process (part of its cache key)."""
    import taichi as ti

    return int(ti.lang.impl.current_cfg().cpu_max_num_threads)


def marker(arch: str, threads: int, layout: str) -> Path:
    return cache_dir() / f"aiea-compiled-{layout}-{arch}-t{threads}-{cache_key(arch, threads, layout)}.json"


def ensure_compiled(arch: str, layout: str) -> str:
    """Make sure Taichi's offline cache holds ``layout``'s kernels for this config.

    Returns what happened: ``cached`` (marker present), ``compiled`` (a child compiled them),
    ``off`` (disabled, or inside the child) or ``failed: ...`` (the caller compiles them itself).
    Call after ``kernels.init`` (the cache directory and thread count are Taichi's).
    """
    if not enabled():
        return "off"
    try:
        threads = configured_threads()
        mark = marker(arch, threads, layout)
        if mark.exists():
            return "cached"
        mark.parent.mkdir(parents=True, exist_ok=True)
        with open(mark.with_suffix(".lock"), "a+") as lock:  # one per key: other configs compile meanwhile
            deadline = time.monotonic() + LOCK_WAIT_S
            while True:
                try:
                    fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
                    break
                except BlockingIOError:
                    if time.monotonic() > deadline:
                        return "failed: another process held the compile lock too long"
                    time.sleep(0.5)
            try:
                if mark.exists():  # the process we waited for compiled them
                    return "cached"
                t0 = time.monotonic()
                log.warning("compiling the simulator's %s kernels for this machine (%s, %d thread%s; about %s, "
                            "once: Taichi's offline cache keeps them)", layout, arch, threads,
                            "" if threads == 1 else "s", "a minute" if layout == "simd" else "5 s")
                env = dict(os.environ, AIEA_KERNEL_WARMUP="0", AIEA_TAICHI_CACHE=str(mark.parent))
                cmd = [sys.executable, "-m", "aiea_service.sim.warmup", "--child", "--arch", arch,
                       "--threads", str(threads), "--layout", layout]
                r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=CHILD_TIMEOUT_S)
                if r.returncode != 0:
                    tail = (r.stderr or r.stdout).strip().splitlines()[-1:] or ["no output"]
                    return f"failed: the compiling process exited {r.returncode}: {tail[0]}"
                took = time.monotonic() - t0
                tmp = mark.with_suffix(".tmp")
                tmp.write_text(json.dumps({"arch": arch, "threads": threads, "layout": layout,
                                           "compile_s": round(took, 1), "at": time.time()}))
                os.replace(tmp, mark)
                return "compiled"
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)
    except (OSError, subprocess.SubprocessError) as exc:
        return f"failed: {exc}"
