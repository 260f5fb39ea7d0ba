"""The run cost estimate against the CPU a real run takes (docs/first-hour.md, "What will it cost?").

    python benchmarks/estimate_vs_actual.py [--task Walker-v0] [--sizes 4,8,20 8,16,10 8,16,20,1] [--json]

For each size POP,EVALS,UPDATES[,AUDITED_GENERATION] (8,16,20,1 is ``--preset quick``): the estimate ``aiea run`` prints (``estimate_run``: the study
estimator's cost model, this machine's ``--measure`` figures if kept, else the reference ones),
then ``aiea run --local`` of that size in a child process, timed by the child's CPU (user + sys,
``resource.RUSAGE_CHILDREN``) and wall clock. Prints one line per size (and a JSON list with
``--json``). A fresh archive per call; each run is its own process, so its kernel loads are counted.
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time


def measure(task: str, pop: int, evals: int, updates: int, archive: str, audit: tuple[int, ...] = ()) -> dict:
    from aiea_service.config import RunConfig
    from aiea_service.study.estimate import estimate_run

    est = estimate_run(RunConfig(task=task, pop_size=pop, max_evals=evals, ppo_updates=updates, audit=audit))
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    w0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "aiea_service", "run", "--task", task, "--pop-size", str(pop),
                          "--max-evals", str(evals), "--ppo-updates", str(updates), "--local", "--quiet", "--json",
                          "--archive", archive, *(["--audit", ",".join(map(str, audit))] if audit else [])], capture_output=True, text=True, check=True)
    wall = time.perf_counter() - w0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    run = json.loads(out.stdout.strip().splitlines()[-1])
    return {"task": task, "pop_size": pop, "max_evals": evals, "ppo_updates": updates, "audit": list(audit),
            "run_id": run["run_id"],
            "estimate_cpu_s": est["cpu_minutes"] * 60, "actual_cpu_s": cpu, "actual_wall_s": wall,
            "error": est["cpu_minutes"] * 60 / cpu - 1, "cost_source": est["cost_source"]}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--task", default="Walker-v0")
    p.add_argument("--sizes", nargs="+", default=["4,8,20", "8,16,10"], help="POP,EVALS,UPDATES ...")
    p.add_argument("--json", action="store_true")
    args = p.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix="aiea-estimate-") as archive:
        for size in args.sizes:
            pop, evals, updates, *audit = (int(x) for x in size.split(","))
            r = measure(args.task, pop, evals, updates, archive, tuple(audit))
            rows.append(r)
            audited = f", generation {audit[0]} audited" if audit else ""
            print(f"{args.task} pop {pop}, {evals} evals, {updates} updates{audited}: estimate {r['estimate_cpu_s']:.1f} s CPU, "
                  f"actual {r['actual_cpu_s']:.1f} s CPU ({r['error']:+.0%}), {r['actual_wall_s']:.1f} s wall",
                  flush=True)
    if args.json:
        print(json.dumps(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
