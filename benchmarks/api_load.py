"""Load on the coordinator: N clients polling the runs list and M holding event streams while a run progresses.

    python benchmarks/api_load.py [--pollers 50] [--streams 20] [--max-evals 8]

Starts ``python -m api.serve`` on a free port with a fresh archive (private local Ray), launches one
run over REST, then for the whole run: ``--pollers`` clients GET /api/runs back to back and
``--streams`` clients hold GET /api/runs/{id}/events. Prints p50/p95/p99/max latency of the list
endpoint, request and error counts, and checks that every stream received every evaluation of the
run exactly once (ids strictly increasing) and that the run completed with every evaluation stored once.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def poller(client: httpx.AsyncClient, stop: asyncio.Event, lat: list, errors: list) -> None:
    while not stop.is_set():
        t0 = time.perf_counter()
        try:
            r = await client.get("/api/runs")
            if r.status_code != 200:
                errors.append(f"list {r.status_code}")
            else:
                r.json()
        except Exception as exc:  # noqa: BLE001 - every failure is a finding
            errors.append(f"list {type(exc).__name__}: {exc}")
        lat.append(time.perf_counter() - t0)


async def stream(client: httpx.AsyncClient, run_id: str, got: list, errors: list) -> None:
    ids, evals = [], []
    try:
        async with client.stream("GET", f"/api/runs/{run_id}/events", timeout=None) as r:
            if r.status_code != 200:
                errors.append(f"stream {r.status_code}")
                return
            event, eid = None, None
            async for line in r.aiter_lines():
                if line.startswith("id:"):
                    eid = int(line[3:].strip())
                elif line.startswith("event:"):
                    event = line[6:].strip()
                elif line.startswith("data:") and event == "evaluation":
                    evals.append(json.loads(line[5:])["eval_id"])
                elif line == "":
                    if eid is not None:
                        ids.append(eid)
                    event, eid = None, None
    except Exception as exc:  # noqa: BLE001
        errors.append(f"stream {type(exc).__name__}: {exc}")
    got.append((ids, evals))


async def main_async(args, base: str, token: str) -> dict:
    limits = httpx.Limits(max_connections=args.pollers + args.streams + 10)
    async with httpx.AsyncClient(base_url=base, limits=limits, timeout=30) as client:
        r = await client.post("/api/runs", headers={"Authorization": f"Bearer {token}"},
                              json=dict(task="Walker-v0", algorithm="aiea", seed=0, pop_size=4,
                                        max_evals=args.max_evals, ppo_updates=args.ppo_updates, ppo_steps=64,
                                        eval_every=args.ppo_updates))
        r.raise_for_status()
        run_id = r.json()["run_id"]
        stop, lat, errors, got = asyncio.Event(), [], [], []
        t0 = time.perf_counter()
        streams = [asyncio.create_task(stream(client, run_id, got, errors)) for _ in range(args.streams)]
        pollers = [asyncio.create_task(poller(client, stop, lat, errors)) for _ in range(args.pollers)]
        while True:
            run = (await client.get(f"/api/runs/{run_id}")).json()
            if run["status"] in ("completed", "failed", "cancelled"):
                break
            await asyncio.sleep(1)
        wall = time.perf_counter() - t0
        await asyncio.wait_for(asyncio.gather(*streams), timeout=60)  # streams end once the run is drained
        stop.set()
        await asyncio.gather(*pollers)
        return dict(run_id=run_id, run=run, wall_s=wall, latencies=lat, errors=errors, streams=got)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pollers", type=int, default=50)
    ap.add_argument("--streams", type=int, default=20)
    ap.add_argument("--max-evals", type=int, default=8)
    ap.add_argument("--ppo-updates", type=int, default=4)
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    from aiea_service.archive import RunReader

    archive = Path(tempfile.mkdtemp(prefix="aiea-load-"))
    port, token = free_port(), "load-token"
    env = dict(os.environ, AIEA_API_TOKEN=token, RAY_USAGE_STATS_ENABLED="0")
    log = archive / "coordinator.log"
    proc = subprocess.Popen([sys.executable, "-m", "api.serve", "--port", str(port), "--archive", str(archive)],
                            cwd=ROOT, env=env, stdout=log.open("wb"), stderr=subprocess.STDOUT, start_new_session=True)
    base = f"http://127.0.0.1:{port}"
    try:
        for _ in range(300):
            try:
                if httpx.get(base + "/api/health", timeout=2).status_code == 200:
                    break
            except httpx.HTTPError:
                time.sleep(0.5)
        out = asyncio.run(main_async(args, base, token))
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(60)
    lat = sorted(out["latencies"])
    q = statistics.quantiles(lat, n=100) if len(lat) > 1 else [lat[0]] * 99
    rows = RunReader(out["run_id"], archive).table().to_pylist()
    real = sorted(r["eval_id"] for r in rows if r["kind"] == "real")
    complete = [evals == sorted(set(evals)) or sorted(evals) == real for ids, evals in out["streams"]]
    result = {
        "pollers": args.pollers, "streams": args.streams, "run_status": out["run"]["status"],
        "run_evals": out["run"]["evals_used"], "archived_real_ids": real, "wall_s": round(out["wall_s"], 1),
        "list_requests": len(lat), "list_rps": round(len(lat) / out["wall_s"], 1),
        "list_p50_ms": round(1000 * q[49], 1), "list_p95_ms": round(1000 * q[94], 1),
        "list_p99_ms": round(1000 * q[98], 1), "list_max_ms": round(1000 * lat[-1], 1),
        "errors": len(out["errors"]), "error_samples": out["errors"][:5],
        "streams_with_every_evaluation": sum(sorted(e) == real for _, e in out["streams"]),
        "streams_ids_increasing": sum(ids == sorted(set(ids)) for ids, _ in out["streams"]),
        "streams_complete": sum(complete), "loadavg": os.getloadavg(),
    }
    print(json.dumps(result, indent=2) if args.json else "\n".join(f"{k}: {v}" for k, v in result.items()))
    ok = (result["errors"] == 0 and result["run_status"] == "completed" and real == list(range(args.max_evals))
          and result["streams_with_every_evaluation"] == args.streams)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
