"""Abuse the coordinator the way issue 13's probe did, and time a cheap route meanwhile.

Starts a real ``aiea serve`` (private local Ray, loopback only, port chosen by the OS) on a fresh
archive holding one real run (``aiea run --local``: 2 PPO trainings of a few updates), then for
``--flood-s`` seconds keeps

- ``--frames`` clients each holding one request for a design animation open (each a different
  ``every=``, so each is a Ray task; the next one asked as soon as the last is answered);
- ``--streams`` ``/api/events`` streams open, spread over 4 loopback source addresses (127.0.0.2-5,
  so the per-client cap applies as it would to 4 browsers);

and measures ``GET /api/tasks`` (one at a time, every 50 ms) before the flood (baseline) and during
it: p50/p99 latency and every 5xx answered by any route. Targets: p99 during the flood < 200 ms and
no 5xx. Bounded: a fixed number of clients, ``--flood-s`` seconds, and a hard alarm; the server is
stopped (its process group) at the end.

    .venv/bin/python benchmarks/api_abuse.py [--frames 50] [--streams 100] [--flood-s 20] [--json]

Absolute times depend on the machine's load: compare the flood's figures with the baseline printed
beside them (same process, same minute).
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import httpx

REPO = Path(__file__).resolve().parents[1]
AIEA = [sys.executable, "-m", "aiea_service"]
HARD_LIMIT_S = 600


def seed_archive(root: Path) -> str:
    """One real, finished run (2 real evaluations of 4 PPO updates each) to animate."""
    cmd = [*AIEA, "run", "--task", "Walker-v0", "--pop-size", "2", "--max-evals", "2", "--ppo-updates", "4",
           "--eval-every", "4", "--local", "--quiet", "--json", "--run-id", "abuse-target", "--archive", str(root)]
    subprocess.run(cmd, check=True, cwd=REPO, stdout=subprocess.DEVNULL, timeout=300)
    return "abuse-target"


def start_server(root: Path, token: str) -> tuple[subprocess.Popen, str]:
    env = {**os.environ, "AIEA_API_TOKEN": token, "PYTHONUNBUFFERED": "1"}
    env.pop("RAY_ADDRESS", None)
    proc = subprocess.Popen([*AIEA, "serve", "--host", "127.0.0.1", "--port", "0", "--archive", str(root),
                             "--max-concurrent", "1"], cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    end = time.monotonic() + 180
    for line in proc.stdout:
        m = re.search(r"listening on (http://127\.0\.0\.1:\d+)", line)
        if m:
            return proc, m.group(1)
        if time.monotonic() > end:
            break
    stop_server(proc)
    raise RuntimeError("aiea serve did not start")


def stop_server(proc: subprocess.Popen) -> None:
    if proc.poll() is not None:
        return
    os.killpg(proc.pid, signal.SIGINT)  # its own session: only what it started
    try:
        proc.wait(30)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(10)


async def measure(base: str, seconds: float, codes: Counter) -> list[float]:
    out = []
    async with httpx.AsyncClient(base_url=base, timeout=30) as c:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            t0 = time.perf_counter()
            r = await c.get("/api/tasks")
            out.append((time.perf_counter() - t0) * 1000)
            codes[r.status_code] += 1
            await asyncio.sleep(0.05)
    return out


async def frame_client(c: httpx.AsyncClient, run_id: str, every: int, end: float, codes: Counter) -> None:
    """Keep one uncached animation request open at a time: design 0 at ``every``, then design 1, ..."""
    eval_id = 0
    while time.monotonic() < end:
        try:
            r = await c.get(f"/api/runs/{run_id}/designs/{eval_id % 2}/frames",
                            params={"every": every if eval_id < 2 else 1 + (every + eval_id) % 50})
            codes[r.status_code] += 1
            eval_id += 1
            if r.status_code == 429:  # the queue is full: come back when told
                await asyncio.sleep(float(r.headers.get("Retry-After", "1")))
            else:
                await asyncio.sleep(0.2)  # a click, not a loop
        except httpx.HTTPError as exc:
            codes[type(exc).__name__] += 1
            await asyncio.sleep(1.0)


async def stream_client(c: httpx.AsyncClient, end: float, codes: Counter, opened: list) -> None:
    try:
        async with c.stream("GET", "/api/events", timeout=httpx.Timeout(30, read=None)) as s:
            codes[s.status_code] += 1
            if s.status_code == 200:
                opened.append(1)
                async for _ in s.aiter_raw():
                    if time.monotonic() >= end:
                        break
    except httpx.HTTPError as exc:
        codes[type(exc).__name__] += 1


def pct(xs: list[float], q: float) -> float:
    return statistics.quantiles(xs, n=100)[q - 1] if len(xs) >= 2 else (xs[0] if xs else float("nan"))


async def flood(base: str, run_id: str, frames: int, streams: int, seconds: float) -> dict:
    baseline_codes: Counter = Counter()
    baseline = await measure(base, 5.0, baseline_codes)
    end = time.monotonic() + seconds
    frame_codes: Counter = Counter()
    stream_codes: Counter = Counter()
    opened: list = []
    sources = [f"127.0.0.{i}" for i in range(2, 6)]
    clients = [httpx.AsyncClient(base_url=base, timeout=60, limits=httpx.Limits(max_connections=None),
                                 transport=httpx.AsyncHTTPTransport(local_address=src)) for src in sources]
    frame_http = httpx.AsyncClient(base_url=base, timeout=60, limits=httpx.Limits(max_connections=frames + 5))
    try:
        tasks = [asyncio.create_task(stream_client(clients[i % len(clients)], end, stream_codes, opened))
                 for i in range(streams)]
        tasks += [asyncio.create_task(frame_client(frame_http, run_id, 1 + i % 50, end, frame_codes))
                  for i in range(frames)]
        await asyncio.sleep(min(3.0, seconds / 4))  # let the flood build up
        during_codes: Counter = Counter()
        during = await measure(base, max(1.0, end - time.monotonic()), during_codes)
        await asyncio.wait(tasks, timeout=30)
        for t in tasks:
            t.cancel()
    finally:
        for c in [*clients, frame_http]:
            await c.aclose()
    all_codes = baseline_codes + during_codes + frame_codes + stream_codes
    five = sum(n for code, n in all_codes.items() if isinstance(code, int) and code >= 500)
    return {
        "baseline_ms": {"n": len(baseline), "p50": pct(baseline, 50), "p99": pct(baseline, 99)},
        "flood_ms": {"n": len(during), "p50": pct(during, 50), "p99": pct(during, 99)},
        "streams_open": len(opened), "stream_answers": dict(stream_codes), "frame_answers": dict(frame_codes),
        "tasks_answers": dict(during_codes), "server_errors_5xx": five,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=50)
    ap.add_argument("--streams", type=int, default=100)
    ap.add_argument("--flood-s", type=float, default=20.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if not (1 <= args.frames <= 200 and 1 <= args.streams <= 200 and 1 <= args.flood_s <= 120):
        ap.error("--frames and --streams 1-200, --flood-s 1-120 (this stays a bounded local check)")
    signal.signal(signal.SIGALRM, lambda *_: (_ for _ in ()).throw(TimeoutError("api_abuse: hard time limit")))
    signal.alarm(HARD_LIMIT_S)
    with tempfile.TemporaryDirectory(prefix="aiea-abuse-") as tmp:
        root = Path(tmp) / "archive"
        t0 = time.monotonic()
        run_id = seed_archive(root)
        seeded = time.monotonic() - t0
        proc, base = start_server(root, token="abuse-token")
        try:
            # warm: the first animation starts Ray's worker and compiles the simulator
            httpx.get(f"{base}/api/runs/{run_id}/designs/0/frames", params={"every": 4}, timeout=300)
            result = asyncio.run(flood(base, run_id, args.frames, args.streams, args.flood_s))
        finally:
            stop_server(proc)
    result.update(frames=args.frames, streams=args.streams, flood_s=args.flood_s, seed_s=round(seeded, 1),
                  target={"flood_p99_ms": 200, "server_errors_5xx": 0})
    ok = result["flood_ms"]["p99"] < 200 and result["server_errors_5xx"] == 0
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        b, f = result["baseline_ms"], result["flood_ms"]
        print(f"GET /api/tasks  baseline p50 {b['p50']:.1f} ms  p99 {b['p99']:.1f} ms  (n={b['n']})")
        print(f"GET /api/tasks  flood    p50 {f['p50']:.1f} ms  p99 {f['p99']:.1f} ms  (n={f['n']}) "
              f"with {args.frames} frame clients and {result['streams_open']}/{args.streams} streams open")
        print(f"frame answers {result['frame_answers']}  stream answers {result['stream_answers']}")
        print(f"5xx: {result['server_errors_5xx']}  -> {'OK' if ok else 'MISSED'} (target p99 < 200 ms, 0 5xx)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
