"""Simulator throughput: env-steps/s at several batch sizes, compile time, EvoGym side by side.

    python benchmarks/bench_sim.py [--batches 1 16 64 256 1024] [--steps 200]
        [--layouts packed simd] [--evogym-python PATH_TO_PY310_WITH_EVOGYM] [--json OUT.json]

Each batch size and layout runs in a fresh process (``aiea bench sim --layout``), the layouts
of one batch size one after the other, so that the figures include nothing cached in memory;
the first runs use an empty Taichi cache to measure a cold compile of each layout. Float64,
Walker-v0, random valid 5x5 bodies, uniform random actions. The machine may be shared: CPU
time and load average are printed with every figure, and env-steps per CPU second (steps/cpu)
is the figure that load disturbs least.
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
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 16, 64, 256, 1024])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--layouts", nargs="+", default=["packed", "simd"], choices=["packed", "simd", "auto"])
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--evogym-python", help="python of a venv with evogym==2.0.0 (Python 3.10)")
    ap.add_argument("--json", help="write all figures to this file")
    args = ap.parse_args()

    base = [sys.executable, "-m", "aiea_service", "bench", "sim", "--task", args.task, "--arch", args.arch, "--json"]
    rows = []
    colds = {}
    for lay in args.layouts:
        with tempfile.TemporaryDirectory() as cold:
            colds[lay] = run_json(base + ["--layout", lay, "--batch", "1", "--steps", "20"],
                                  env={"AIEA_TAICHI_CACHE": cold})
        print(f"cold compile {lay:6s} (empty Taichi cache): first step {colds[lay]['compile_s']:.2f} s")
    cold_run = colds[args.layouts[0]]
    for b in args.batches:
        steps = max(args.steps if b <= 64 else args.steps // 2, 3000 // b, 3)
        by = {}
        for lay in args.layouts:
            res = run_json(base + ["--layout", lay, "--batch", str(b), "--steps", str(steps)])
            rows.append(res)
            by[lay] = res
            print(f"batch {b:5d} {lay:6s} ({res['layout']:6s}): {res['env_steps_per_s']:9.0f} env-steps/s "
                  f"{res['env_steps'] / res['cpu_s']:9.0f} steps/cpu  wall {res['wall_s']:6.2f} s  "
                  f"cpu {res['cpu_s']:6.2f} s  load {res['loadavg'][0]:.2f}")
        if "packed" in by and "simd" in by:
            p, q = by["packed"], by["simd"]
            print(f"            simd / packed: {q['env_steps_per_s'] / p['env_steps_per_s']:5.2f}x wall, "
                  f"{(q['env_steps'] / q['cpu_s']) / (p['env_steps'] / p['cpu_s']):5.2f}x per cpu-s")
    peer = None
    if args.evogym_python:
        peer = run_json([args.evogym_python, str(ROOT / "benchmarks" / "evogym_peer.py"), "--task", args.task,
                         "--bodies", "4", "--steps", "500", "--json"])
        print(f"EvoGym 2.0.0 (C++, one process): {peer['env_steps_per_s']:.0f} env-steps/s "
              f"(cpu {peer['cpu_s']:.2f} s, load {peer['loadavg'][0]:.2f})")
        for r in rows:
            print(f"  ratio at batch {r['batch']:5d} {r['layout']:6s}: "
                  f"{r['env_steps_per_s'] / peer['env_steps_per_s']:6.1f}x wall, "
                  f"{(r['env_steps'] / r['cpu_s']) / (peer['env_steps'] / peer['cpu_s']):6.1f}x per cpu-s")
    if args.json:
        Path(args.json).write_text(json.dumps({"cold": cold_run, "colds": colds, "rows": rows, "evogym": peer},
                                              indent=1))


if __name__ == "__main__":
    main()
