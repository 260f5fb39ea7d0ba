"""Fault scenarios on real separate network hosts (deploy/testbed/): the scenario table.

    sudo .venv/bin/python benchmarks/testbed_faults.py                       # 0,1,2,3,5,4,6
    sudo .venv/bin/python benchmarks/testbed_faults.py --only 0,2 --json out.json
    sudo .venv/bin/python benchmarks/testbed_faults.py --ray-defaults        # Ray's own timeouts only

Needs root (network + mount namespaces). One testbed (head + 2 worker hosts) serves all the
scenarios, one after the other; scenario 0 (an undisturbed run over REST and one by `ray job
submit`) is the reference every later archive is compared with. Columns: survived (archive
check + same content as the baseline + the run went on within 60 s of the fault's end),
wall-clock of the run, seconds from the fault's end to the next stored evaluation, retries
Ray made (state API), the testbed's deadline resubmits (coordinator log), what REST showed
during the fault, rows lost, manual steps. Times are from a machine shared with other jobs.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "deploy" / "testbed"))

from scenarios import SCENARIOS, run_scenarios  # noqa: E402
from testbed import FAST_DETECTION, Testbed, have_privileges  # noqa: E402


def table(rows: list[dict]) -> str:
    head = ("| scenario | survived | run wall s | fault s | go on after fault s | Ray retries | deadline resubmits "
            "| REST during fault | rows lost | same as baseline | manual steps |\n|" + " --- |" * 11)
    out = [head]
    for r in rows:
        a = r.get("archive", {})
        rest = r.get("rest_during_fault") or {}
        shown = "/".join(rest.get("statuses", [])) or "-"
        if rest.get("errors"):
            shown += f" (error: {rest['errors'][0][:60]})"
        out.append(f"| {r.get('scenario')} | {'yes' if r.get('survived') else 'NO'} | {r.get('wall_s', '-')} | "
                   f"{r.get('fault_s', '-')} | {r.get('go_on_after_fault_s', '-')} | {r.get('ray_retries', '-')} | "
                   f"{r.get('deadline_resubmits', '-')} | {shown} | {a.get('rows_lost', '-')} | "
                   f"{(r.get('comparison') or {}).get('same_as_baseline', '-')} | {r.get('manual_steps', '-')} |")
        if r.get("error"):
            out.append(f"|   error: {r['error'][:200]} |")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default="0,1,2,3,5,4,6")
    ap.add_argument("--json", default=None)
    ap.add_argument("--ray-defaults", action="store_true", help="no --system-config (Ray's own failure timeouts)")
    ap.add_argument("--no-deadline", action="store_true", help="the coordinator without training deadlines")
    ap.add_argument("--no-baseline", action="store_true", help="skip scenario 0 (no archive comparisons)")
    ap.add_argument("--keep", action="store_true", help="keep the testbed folder (logs, archive) afterwards")
    args = ap.parse_args()
    why = have_privileges()
    if why:
        print(f"testbed_faults: error: {why}", file=sys.stderr)
        return 2
    which = args.only.split(",")
    if which[0] != "0" and not args.no_baseline:
        which.insert(0, "0")  # every comparison needs the baseline
    bad = [k for k in which if k not in SCENARIOS]
    if bad:
        print(f"testbed_faults: error: unknown scenario(s) {bad}; known: {sorted(SCENARIOS)}", file=sys.stderr)
        return 2
    t0 = time.monotonic()
    tb = Testbed(system_config=None if args.ray_defaults else FAST_DETECTION,
                 deadline_factor=0 if args.no_deadline else None, keep=args.keep)
    try:
        tb.up()
        rows = run_scenarios(which, tb, log=lambda r: print(json.dumps(r, default=str), flush=True))
    finally:
        tb.close()
    print(f"\nRay system config: {'defaults' if args.ray_defaults else json.dumps(FAST_DETECTION)}; "
          f"training deadlines {'off' if args.no_deadline else 'on'}; "
          f"total {time.monotonic() - t0:.0f} s")
    print(table(rows))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1, default=str))
    return 0 if all(r.get("survived") for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
