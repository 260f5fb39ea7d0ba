"""Abuse the coordinator the way issues 13 and 30's probes did, and time cheap routes meanwhile.

Starts a real ``aiea serve`` (private local Ray, loopback only, port chosen by the OS) on a fresh
archive holding one real run (``aiea run --local``: 2 PPO trainings of a few updates) and
``--runs`` copies of it (2,000 by default: issue 30's read flood), then runs these phases, each for
``--flood-s`` seconds, measuring ``GET /api/health`` and ``GET /api/tasks`` (one at a time, every
50 ms) before (baseline) and during each:

- ``frames`` (issue 13): ``--frames`` clients each holding one request for a design animation open,
  and ``--streams`` ``/api/events`` streams from 4 loopback source addresses;
- ``connections`` (issue 30 item 1): ``--idle`` silent TCP connections opened and held (none sends
  a request); the server caps them and cuts the silent ones after its header deadline;
- ``reads`` (issue 30 item 2): 40 clients each asking ``GET /api/runs`` pages (100 runs, a random
  offset) back to back; plus one cold ``limit=1000`` page timed before the flood;
- ``launches`` (issue 30 item 6): 74 simultaneous ``POST /api/runs`` against the pending cap (32):
  how many were accepted and how many waited at most (then all are cancelled).

It prints p50/p99 of both routes per phase, every 5xx, and the server's open descriptors at the end.
Targets: p99 < 200 ms during every flood, no 5xx, the cap kept. Bounded: fixed client counts,
``--flood-s`` seconds per phase, a hard alarm; loopback only; the server is stopped (its process
group) at the end.

    .venv/bin/python benchmarks/api_abuse.py [--runs 2000] [--phases frames,connections,reads,launches]
                                             [--frames 50] [--streams 100] [--idle 3000] [--flood-s 20] [--json]

Absolute times depend on the machine's load: compare each flood's figures with the baseline printed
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
            import threading

            # keep reading its output, or a full pipe would block the server's logging
            threading.Thread(target=lambda: [None for _ in proc.stdout], daemon=True).start()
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


def copy_runs(root: Path, source: str, n: int) -> None:
    """``n`` copies of the ``source`` run folder, each its own run (run id and creation time rewritten)."""
    import shutil
    from datetime import UTC, datetime, timedelta

    src = root / source
    manifest = json.loads((src / "manifest.json").read_text())
    t0 = datetime.now(UTC)
    for i in range(n):
        run_id = f"copy-{i:05d}"
        dst = root / run_id
        shutil.copytree(src, dst, ignore=shutil.ignore_patterns("lease.json", ".lease.lock", ".staging"))
        at = (t0 - timedelta(seconds=i)).isoformat(timespec="microseconds")
        (dst / "manifest.json").write_text(json.dumps({**manifest, "run_id": run_id, "created_at": at,
                                                       "updated_at": at}))


async def measure(base: str, seconds: float, codes: Counter) -> dict[str, list[float]]:
    """``/api/health`` and ``/api/tasks`` in turn, one at a time, every 50 ms: latencies in ms per route."""
    out: dict[str, list[float]] = {"health": [], "tasks": []}
    async with httpx.AsyncClient(base_url=base, timeout=30) as c:
        end = time.monotonic() + seconds
        i = 0
        while time.monotonic() < end:
            route = ("health", "tasks")[i % 2]
            i += 1
            t0 = time.perf_counter()
            try:
                r = await c.get(f"/api/{route}")
                codes[r.status_code] += 1
            except httpx.HTTPError as exc:
                codes[type(exc).__name__] += 1
            out[route].append((time.perf_counter() - t0) * 1000)
            await asyncio.sleep(0.05)
    return out


def summary(lat: dict[str, list[float]]) -> dict:
    return {route: {"n": len(xs), "p50": pct(xs, 50), "p99": pct(xs, 99)} for route, xs in lat.items()}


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


def pct(xs: list[float], q: int) -> float:
    return statistics.quantiles(xs, n=100)[q - 1] if len(xs) >= 2 else (xs[0] if xs else float("nan"))


async def during(base: str, seconds: float, load) -> tuple[dict, Counter, dict]:
    """Run ``load(end)`` (a coroutine returning extra figures) and measure the cheap routes meanwhile."""
    end = time.monotonic() + seconds
    task = asyncio.create_task(load(end))
    await asyncio.sleep(min(3.0, seconds / 4))  # let the flood build up
    codes: Counter = Counter()
    lat = await measure(base, max(1.0, end - time.monotonic()), codes)
    extra = await asyncio.wait_for(task, timeout=60)
    return summary(lat), codes, extra


async def phase_frames(base: str, run_id: str, frames: int, streams: int, seconds: float) -> dict:
    async def load(end: float) -> dict:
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
            await asyncio.wait(tasks, timeout=max(1.0, end - time.monotonic()) + 30)
            for t in tasks:
                t.cancel()
        finally:
            for c in [*clients, frame_http]:
                await c.aclose()
        return {"streams_open": len(opened), "stream_answers": dict(stream_codes), "frame_answers": dict(frame_codes)}
    return await during(base, seconds, load)


async def phase_connections(base: str, idle: int, seconds: float) -> tuple:
    host, port = base.removeprefix("http://").rsplit(":", 1)

    async def load(end: float) -> dict:
        held, refused, failed = [], 0, 0
        for _ in range(idle):  # opened as fast as the server accepts them, then left silent
            try:
                r, w = await asyncio.wait_for(asyncio.open_connection(host, int(port)), 5)
                held.append((r, w))
            except (OSError, TimeoutError):
                failed += 1
        cut = 0
        while time.monotonic() < end:
            await asyncio.sleep(0.5)
        for r, _ in held:
            try:
                data = await asyncio.wait_for(r.read(64), 0.01)
            except (TimeoutError, OSError):
                continue
            if data.startswith(b"HTTP/1.1 503"):
                refused += 1
            elif data == b"":
                cut += 1
        for _, w in held:
            w.close()
        return {"idle_opened": len(held), "open_failed": failed, "told_503_and_closed": refused,
                "closed_by_deadline": cut}
    return await during(base, seconds, load)


async def phase_reads(base: str, clients: int, seconds: float, total_runs: int) -> tuple:
    import random

    async def load(end: float) -> dict:
        codes: Counter = Counter()
        times: list[float] = []

        async def reader(i: int) -> None:
            rng = random.Random(i)
            async with httpx.AsyncClient(base_url=base, timeout=60) as c:
                while time.monotonic() < end:
                    t0 = time.perf_counter()
                    try:
                        r = await c.get("/api/runs", params={"limit": 100,
                                                             "offset": rng.randrange(max(1, total_runs - 100))})
                        codes[r.status_code] += 1
                    except httpx.HTTPError as exc:
                        codes[type(exc).__name__] += 1
                    times.append((time.perf_counter() - t0) * 1000)
        await asyncio.gather(*(reader(i) for i in range(clients)))
        return {"runs_pages": len(times), "runs_page_p50_ms": pct(times, 50), "runs_page_p99_ms": pct(times, 99),
                "runs_answers": dict(codes)}
    return await during(base, seconds, load)


async def phase_launches(base: str, token: str, n: int = 74) -> dict:
    auth = {"Authorization": f"Bearer {token}"}
    cfg = {"task": "Walker-v0", "algorithm": "aiea", "pop_size": 2, "max_evals": 2, "ppo_updates": 1}
    async with httpx.AsyncClient(base_url=base, timeout=60, limits=httpx.Limits(max_connections=None)) as c:
        rs = await asyncio.gather(*(c.post("/api/runs", json=cfg, headers=auth) for _ in range(n)),
                                  return_exceptions=True)
        codes = Counter(r.status_code if isinstance(r, httpx.Response) else type(r).__name__ for r in rs)
        pending = (await c.get("/api/runs", params={"status": "pending", "limit": 1000})).json()["total"]
        ids = [r.json()["run_id"] for r in rs if isinstance(r, httpx.Response) and r.status_code == 201]
        await asyncio.gather(*(c.post(f"/api/runs/{i}/cancel", headers=auth) for i in ids), return_exceptions=True)
    return {"launches": n, "answers": dict(codes), "pending_after": pending}


def open_fds(pid: int) -> int | None:
    try:
        return len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return None


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=2000, help="copies of the seeded run in the archive")
    ap.add_argument("--phases", default="frames,connections,reads,launches")
    ap.add_argument("--frames", type=int, default=50)
    ap.add_argument("--streams", type=int, default=100)
    ap.add_argument("--idle", type=int, default=3000, help="silent connections of the connections phase")
    ap.add_argument("--readers", type=int, default=40)
    ap.add_argument("--flood-s", type=float, default=20.0)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    phases = [p.strip() for p in args.phases.split(",") if p.strip()]
    if not (1 <= args.frames <= 200 and 1 <= args.streams <= 200 and 1 <= args.flood_s <= 120
            and 0 <= args.runs <= 5000 and 1 <= args.idle <= 20000 and 1 <= args.readers <= 100) or \
            set(phases) - {"frames", "connections", "reads", "launches"}:
        ap.error("--frames/--streams 1-200, --flood-s 1-120, --runs 0-5000, --idle 1-20000, --readers 1-100, "
                 "--phases of frames,connections,reads,launches (this stays a bounded local check)")
    signal.signal(signal.SIGALRM, lambda *_: (_ for _ in ()).throw(TimeoutError("api_abuse: hard time limit")))
    signal.alarm(HARD_LIMIT_S + 60 * len(phases))
    import resource

    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)  # the client side holds --idle sockets too
    resource.setrlimit(resource.RLIMIT_NOFILE, (min(hard, max(soft, args.idle + 1024)), hard))
    result: dict = {"runs_in_archive": args.runs + 1, "phases": {}}
    with tempfile.TemporaryDirectory(prefix="aiea-abuse-") as tmp:
        root = Path(tmp) / "archive"
        t0 = time.monotonic()
        run_id = seed_archive(root)
        copy_runs(root, run_id, args.runs)
        result["seed_s"] = round(time.monotonic() - t0, 1)
        proc, base = start_server(root, token="abuse-token-0123456789")
        try:
            # warm: the first animation starts Ray's worker and compiles the simulator
            httpx.get(f"{base}/api/runs/{run_id}/designs/0/frames", params={"every": 4}, timeout=300)
            t1 = time.perf_counter()
            r = httpx.get(f"{base}/api/runs", params={"limit": 1000}, timeout=300)
            result["cold_limit_1000_ms"] = round((time.perf_counter() - t1) * 1000, 1)
            result["cold_status"] = r.status_code
            base_codes: Counter = Counter()
            result["baseline_ms"] = summary(asyncio.run(measure(base, 5.0, base_codes)))
            five = sum(n for code, n in base_codes.items() if isinstance(code, int) and code >= 500)
            for phase in phases:
                if phase == "frames":
                    lat, codes, extra = asyncio.run(phase_frames(base, run_id, args.frames, args.streams,
                                                                 args.flood_s))
                elif phase == "connections":
                    lat, codes, extra = asyncio.run(phase_connections(base, args.idle, args.flood_s))
                elif phase == "reads":
                    lat, codes, extra = asyncio.run(phase_reads(base, args.readers, args.flood_s, args.runs))
                else:
                    lat, codes, extra = {}, Counter(), asyncio.run(phase_launches(base, "abuse-token-0123456789"))
                extra_codes = [v for k, v in extra.items() if k.endswith("answers")]
                five += sum(n for c in [codes, *extra_codes] for code, n in c.items()
                            if isinstance(code, int) and code >= 500)
                result["phases"][phase] = {"during_ms": lat, "cheap_answers": dict(codes), **extra}
                time.sleep(3)  # let the server settle between phases
            result["server_open_fds_end"] = open_fds(proc.pid)
            result["server_errors_5xx"] = five
        finally:
            stop_server(proc)
    result.update(frames=args.frames, streams=args.streams, idle=args.idle, readers=args.readers,
                  flood_s=args.flood_s, target={"flood_p99_ms": 200, "server_errors_5xx": 0, "pending_cap": 32})
    p99s = [v["p99"] for ph in result["phases"].values() for v in ph["during_ms"].values()]
    launches = result["phases"].get("launches")
    ok = all(p < 200 for p in p99s) and result["server_errors_5xx"] == 0 and \
        (launches is None or launches["pending_after"] <= 32)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"archive: {result['runs_in_archive']} runs; cold GET /api/runs?limit=1000: "
              f"{result['cold_limit_1000_ms']:.0f} ms ({result['cold_status']})")
        for route, v in result["baseline_ms"].items():
            print(f"baseline     /api/{route:<6} p50 {v['p50']:6.1f} ms  p99 {v['p99']:6.1f} ms  (n={v['n']})")
        for phase, ph in result["phases"].items():
            for route, v in ph["during_ms"].items():
                print(f"{phase:<12} /api/{route:<6} p50 {v['p50']:6.1f} ms  p99 {v['p99']:6.1f} ms  (n={v['n']})")
            print(f"{phase:<12} " + ", ".join(f"{k} {v}" for k, v in ph.items() if k not in ("during_ms",)))
        print(f"server open descriptors at the end: {result['server_open_fds_end']}; "
              f"5xx: {result['server_errors_5xx']}  -> {'OK' if ok else 'MISSED'} "
              "(target p99 < 200 ms, 0 5xx, pending <= 32)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
