"""Simulator throughput: env-steps/s at several batch sizes, compile time, EvoGym side by side.

    python benchmarks/bench_sim.py [--batches 1 16 64 256 1024] [--steps 200] [--rounds 1] [--threads N]
        [--layouts packed simd] [--evogym-python PATH_TO_PY310_WITH_EVOGYM]
        [--baseline-tree PATH_TO_AN_OLDER_CHECKOUT] [--json OUT.json]

Each batch size and layout runs in a fresh process (``aiea bench sim --layout``), the layouts
of one batch size one after the other, so that the figures include nothing cached in memory;
the first runs use an empty Taichi cache to measure a cold compile of each layout. Float64,
Walker-v0, random valid 5x5 bodies, uniform random actions. The machine may be shared: CPU
time and load average are printed with every figure, and env-steps per CPU second (steps/cpu)
is the figure that load disturbs least.

On a machine whose speed drifts (a shared host: per-CPU rates here moved 15-40 % within an
hour, EvoGym's included), ``--rounds N`` repeats the whole sweep N times, EvoGym once per
round, so every figure has companions measured within a minute of it; the summary gives the
median of each round's ratios. ``--baseline-tree`` adds the packed kernel of another checkout
(e.g. ``git worktree add /tmp/old <commit>``), run from that directory with this Python, as the
layout ``baseline`` (its ``aiea bench sim`` may predate ``--layout``: it is called without, unless
``--baseline-layout`` says which).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run_json(cmd: list[str], env: dict | None = None, cwd: str | Path = ROOT) -> dict:
    r = subprocess.run(cmd, capture_output=True, text=True, env={**os.environ, **(env or {})}, cwd=cwd)
    if r.returncode != 0:
        raise SystemExit(f"command failed: {' '.join(cmd)}\n{r.stderr[-2000:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def _rate(r: dict) -> tuple[float, float]:
    return r["env_steps_per_s"], r["env_steps"] / r["cpu_s"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--task", default="Walker-v0")
    ap.add_argument("--batches", type=int, nargs="+", default=[1, 16, 64, 256, 1024])
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=1, help="repeat the sweep (EvoGym included) this many times")
    ap.add_argument("--layouts", nargs="+", default=["packed", "simd"], choices=["packed", "simd", "auto"])
    ap.add_argument("--arch", default="cpu")
    ap.add_argument("--threads", type=int, help="Taichi CPU threads of every run (default: every core)")
    ap.add_argument("--evogym-python", help="python of a venv with evogym==2.0.0 (Python 3.10)")
    ap.add_argument("--baseline-tree", help="another checkout whose packed kernel runs as layout 'baseline'")
    ap.add_argument("--baseline-layout", choices=["packed", "simd", "auto"],
                    help="pass --layout to the baseline tree's aiea bench sim (default: none, for trees that predate it)")
    ap.add_argument("--json", help="write all figures to this file")
    args = ap.parse_args()
    if args.rounds < 1:
        raise SystemExit("--rounds must be >= 1")
    if args.baseline_tree and not (Path(args.baseline_tree) / "aiea_service").is_dir():
        raise SystemExit(f"--baseline-tree {args.baseline_tree}: no aiea_service package there")

    base = [sys.executable, "-m", "aiea_service", "bench", "sim", "--task", args.task, "--arch", args.arch, "--json"]
    if args.threads:
        base += ["--threads", str(args.threads)]
    layouts = (["baseline"] if args.baseline_tree else []) + list(args.layouts)

    def bench(lay: str, batch: int, steps: int, env: dict | None = None) -> dict:
        if lay == "baseline":
            lay_arg = ["--layout", args.baseline_layout] if args.baseline_layout else []
            return run_json(base + lay_arg + ["--batch", str(batch), "--steps", str(steps)], env=env,
                            cwd=args.baseline_tree)
        return run_json(base + ["--layout", lay, "--batch", str(batch), "--steps", str(steps)], env=env)

    colds = {}
    for lay in layouts:
        with tempfile.TemporaryDirectory() as cold:
            colds[lay] = bench(lay, 1, 20, env={"AIEA_TAICHI_CACHE": cold})
        print(f"cold compile {lay:8s} (empty Taichi cache): first step {colds[lay]['compile_s']:.2f} s")
    rows, peers = [], []
    for rnd in range(args.rounds):
        if args.rounds > 1:
            print(f"-- round {rnd + 1} of {args.rounds}")
        for b in args.batches:
            steps = max(args.steps if b <= 64 else args.steps // 2, 3000 // b, 3)
            by = {}
            for lay in layouts:
                res = bench(lay, b, steps)
                res["round"] = rnd
                res["asked"] = lay
                rows.append(res)
                by[lay] = res
                print(f"batch {b:5d} {lay:8s} ({res.get('layout', 'packed'):6s}): {res['env_steps_per_s']:9.0f} "
                      f"env-steps/s {_rate(res)[1]:9.0f} steps/cpu  wall {res['wall_s']:6.2f} s  "
                      f"cpu {res['cpu_s']:6.2f} s  load {res['loadavg'][0]:.2f}")
            if "packed" in by and "simd" in by:
                (pw, pc), (qw, qc) = _rate(by["packed"]), _rate(by["simd"])
                print(f"            simd / packed: {qw / pw:5.2f}x wall, {qc / pc:5.2f}x per cpu-s")
        if args.evogym_python:
            peer = run_json([args.evogym_python, str(ROOT / "benchmarks" / "evogym_peer.py"), "--task", args.task,
                             "--bodies", "4", "--steps", "500", "--json"])
            peer["round"] = rnd
            peers.append(peer)
            print(f"EvoGym 2.0.0 (C++, one process): {peer['env_steps_per_s']:.0f} env-steps/s "
                  f"(cpu {peer['cpu_s']:.2f} s, load {peer['loadavg'][0]:.2f})")
    summary = _summary(rows, peers, layouts, args.batches, args.rounds)
    if args.json:
        Path(args.json).write_text(json.dumps({"cold": colds[layouts[0]], "colds": colds, "rows": rows,
                                               "evogym": peers[0] if peers else None, "evogym_rounds": peers,
                                               "summary": summary}, indent=1))


def _summary(rows: list[dict], peers: list[dict], layouts: list[str], batches: list[int], rounds: int) -> list[dict]:
    """Median over rounds of each figure and of each within-round ratio (printed and returned)."""
    out = []
    print(f"-- summary: medians over {rounds} round(s); ratios are per round, then the median")
    peer_by = {p["round"]: p for p in peers}
    for b in batches:
        for lay in layouts:
            mine = {r["round"]: r for r in rows if r["batch"] == b and r["asked"] == lay}
            d = {"batch": b, "layout": lay,
                 "steps_per_s": statistics.median(_rate(r)[0] for r in mine.values()),
                 "steps_per_cpu_s": statistics.median(_rate(r)[1] for r in mine.values())}
            for other in ("baseline", "packed"):
                if other != lay and other in layouts:
                    theirs = {r["round"]: r for r in rows if r["batch"] == b and r["asked"] == other}
                    d[f"x_{other}_wall"] = statistics.median(_rate(mine[k])[0] / _rate(theirs[k])[0] for k in mine)
                    d[f"x_{other}_cpu"] = statistics.median(_rate(mine[k])[1] / _rate(theirs[k])[1] for k in mine)
            if peer_by:
                d["x_evogym_wall"] = statistics.median(_rate(mine[k])[0] / _rate(peer_by[k])[0] for k in mine)
                d["x_evogym_cpu"] = statistics.median(_rate(mine[k])[1] / _rate(peer_by[k])[1] for k in mine)
            line = f"batch {b:5d} {lay:8s}: {d['steps_per_s']:8.0f}/s {d['steps_per_cpu_s']:8.0f}/cpu-s"
            for key in ("baseline", "packed", "evogym"):
                if f"x_{key}_wall" in d:
                    line += f" | x {key}: {d[f'x_{key}_wall']:5.2f} wall {d[f'x_{key}_cpu']:5.2f} cpu"
            print(line)
            out.append(d)
    if peers:
        rates = ", ".join(f"{p['env_steps_per_s']:.0f}" for p in peers)
        print(f"EvoGym per round (env-steps/s): {rates}")
    return out


if __name__ == "__main__":
    main()
