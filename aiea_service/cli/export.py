"""``aiea export RUN_ID [--eval ID] --out OUT``: a run's best robot (or one eval id) as files for use elsewhere."""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import CliError, archive_errors, print_json


def cmd_export(args: argparse.Namespace) -> int:
    if args.eval is not None and args.eval < 0:
        raise CliError(f"--eval takes a non-negative eval id, got {args.eval}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CliError(f"--out {out} exists and is not a folder")
    from ..export import export_run

    meta = archive_errors(lambda: export_run(args.run_id, args.archive, out, eval_id=args.eval,
                                             gif=not args.no_gif))
    meta["out"] = str(out.resolve())
    if args.json:
        print_json(meta)
    else:
        print(f"exported eval {meta['eval_id']} of {meta['run_id']} ({meta['task']}, fitness {meta['fitness']:.4f}) "
              f"to {meta['out']}: {', '.join(meta['files'])}")
        print(f"  load it: stable_baselines3.PPO.load('{out / 'policy.zip'}'); "
              f"in EvoGym 2.0: python {out / 'run_in_evogym.py'}")
    return 0


def add_parser(sub) -> None:
    s = sub.add_parser("export", help="a run's best robot (or one eval id): body, a*, a plain SB3 policy, "
                                      "its normalisation statistics, a GIF and an EvoGym script")
    s.add_argument("run_id")
    s.add_argument("--eval", type=int, default=None, help="eval id to export (default: the run's best)")
    s.add_argument("--archive", default="aiea-runs")
    s.add_argument("--out", required=True, help="folder to write (made if missing; files in it are replaced)")
    s.add_argument("--no-gif", action="store_true", help="skip the GIF (a replay of the whole episode)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_export)
