"""Simulator throughput: env-steps/s at several batch sizes, compile time, EvoGym side by side.

    python benchmarks/bench_sim.py [--batches 1 16 64 256] [--steps 200]
        [--evogym-python PATH_TO_PY310_WITH_EVOGYM] [--json OUT.json]

Each batch size runs in a fresh process (``aiea bench sim``) so that the figures include
nothing cached in memory; the first run uses an empty Taichi cache to measure a cold
compile. Float64, Walker-v0, random valid 5x5 bodies, uniform random actions. The machine is
shared: CPU time and load average are printed with every figure.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_json(cmd: list[str], env: dict | None = None) -> dict:
    r = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **(env or {})}, cwd=ROOT)
    if r.returncode != 0:
        raise SystemExit(f"command failed: {' '.join(cmd)}\n{r.stderr[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="Walker-v0")
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 16, 64, 256])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--evogym-python", help="python of a venv with evogym==2.0.0 (Python 3.10)")
    ap.add_argument("--json", help="write all figures to this file")
    args = ap.parse_args()

    base = [sys.executable, "-m", "aiea_service", "bench", "sim", "--task", args.task, "--arch", args.arch, "--json"]
    rows = []
    with tempfile.TemporaryDirectory() as cold:
        cold_run = run_json(base + ["--batch", "1", "--steps", "20"], env={"AIEA_TAICHI_CACHE": cold})
    print(f"cold compile (empty Taichi cache): first step {cold_run['compile_s']:.2f} s")
    for b in args.batches:
        steps = max(args.steps if b <= 64 else args.steps // 2, 3000 // b)
        res = run_json(base + ["--batch", str(b), "--steps", str(steps)])
        rows.append(res)
        print(f"batch {b:5d}: {res['env_steps_per_s']:9.0f} env-steps/s  wall {res['wall_s']:6.2f} s  "
              f"cpu {res['cpu_s']:6.2f} s  first step {res['compile_s']:.2f} s  load {res['loadavg'][0]:.2f}")
    peer = None
    if args.evogym_python:
        peer = run_json([args.evogym_python, str(ROOT / "benchmarks" / "evogym_peer.py"), "--task", args.task,
                         "--bodies", "4", "--steps", "500", "--json"])
        print(f"EvoGym 2.0.0 (C++, one process): {peer['env_steps_per_s']:.0f} env-steps/s "
              f"(cpu {peer['cpu_s']:.2f} s, load {peer['loadavg'][0]:.2f})")
        for r in rows:
            print(f"  ratio at batch {r['batch']:5d}: {r['env_steps_per_s'] / peer['env_steps_per_s']:6.1f}x")
    if args.json:
        Path(args.json).write_text(json.dumps({"cold": cold_run, "rows": rows, "evogym": peer}, indent=1))


if __name__ == "__main__":
    main()
