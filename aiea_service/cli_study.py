"""``aiea study run|status|report|estimate``: the comparison of algorithms over a grid of runs."""

from __future__ import annotations

import argparse
import json
import sys
import time


class StudyCliError(Exception):
    pass


def _spec(args):
    from pydantic import ValidationError

    from .study.spec import load_study

    try:
        return load_study(args.study, concurrent=getattr(args, "concurrent", None))
    except (FileNotFoundError, ValueError) as exc:
        if isinstance(exc, ValidationError):
            err = exc.errors()[0]
            where = ".".join(str(x) for x in err.get("loc", ())) or "study"
            raise StudyCliError(f"{args.study}: {where}: {err['msg'].removeprefix('Value error, ')}") from None
        raise StudyCliError(str(exc)) from None


def _status(spec, archive):
    from .study.runner import StudyConfigMismatch, study_status

    try:
        return study_status(spec, archive)
    except StudyConfigMismatch as exc:
        raise StudyCliError(str(exc)) from None


def _line(st) -> str:
    best = "-" if st.best_reward is None else f"{st.best_reward:.4f}"
    return f"{st.run_id:48s} {st.status:10s} {st.evals_used:4d}/{st.budget:<4d} best {best}"


def measured_seconds_per_update(task: str = "Walker-v0", updates: int = 4) -> float:
    """One PPO update of 128 steps at 1 env on this machine, learning included (a short bench)."""
    from .bench import bench_ppo

    out = bench_ppo(task, envs=1, updates=updates)
    return 128 / out["env_steps_per_s"]


def cmd_estimate(args) -> int:
    from .study.runner import estimate_cpu_hours

    spec = _spec(args)
    s = args.seconds_per_update or measured_seconds_per_update()
    est = estimate_cpu_hours(spec, s)
    if args.json:
        print(json.dumps(est, indent=2))
    else:
        _print_estimate(spec, est)
    return 0


def _print_estimate(spec, est) -> None:
    members = len(spec.members())
    print(f"study {spec.name}: {members} runs, {est['trainings']} PPO trainings "
          f"(budgets + audits), ~{est['cpu_hours']:.1f} CPU-hours at {est['seconds_per_update'] * 1000:.0f} ms per "
          f"PPO update of {spec.ppo_steps} steps + {est['overhead_s']:.0f} s per training "
          f"(~{est['cpu_hours'] / max(1, spec.concurrent):.1f} h wall at {spec.concurrent} at once, if that many "
          f"cores)", file=sys.stderr)
    per = sorted({(v["updates"], v["cpu_h"] * 3600 / max(1, v["trainings"])) for v in est["per_task"].values()})
    print("  seconds per training: " + ", ".join(f"{s:.0f} s ({u} updates)" for u, s in per), file=sys.stderr)


def cmd_run(args) -> int:
    from workers.job import archive_problem
    from workers.manager import RunManager

    from .study.runner import estimate_cpu_hours, run_study

    spec = _spec(args)
    problem = archive_problem(args.archive)
    if problem:
        raise StudyCliError(problem)
    statuses = _status(spec, args.archive)
    todo = [s for s in statuses if s.status != "completed"]
    s_upd = args.seconds_per_update or measured_seconds_per_update()
    _print_estimate(spec, estimate_cpu_hours(spec, s_upd))
    print(f"{len(statuses) - len(todo)} of {len(statuses)} members already completed; running {len(todo)}",
          file=sys.stderr)
    if args.dry_run or not todo:
        return 0
    t0 = time.perf_counter()
    done = [len(statuses) - len(todo)]
    options = {"local_cpus": args.ray_cpus, "num_cpus": args.ppo_cpus}
    factory = None
    if args.local:
        from .evolution.evaluator import LocalEvaluator

        factory = lambda manager: LocalEvaluator()  # noqa: E731

    def member_done(st) -> None:
        done[0] += 1
        print(f"[{done[0]}/{len(statuses)}] {_line(st)}  ({time.perf_counter() - t0:.0f} s)", file=sys.stderr,
              flush=True)

    manager = RunManager(args.archive, evaluator_factory=factory, max_concurrent=spec.concurrent,
                         ray_options={k: v for k, v in options.items() if v is not None})
    try:
        final = run_study(spec, args.archive, manager, on_member=member_done)
    finally:
        manager.close(cancel=True)
    bad = [s for s in final if s.status != "completed"]
    print(f"study {spec.name}: {len(final) - len(bad)}/{len(final)} completed in {time.perf_counter() - t0:.0f} s",
          file=sys.stderr)
    if args.json:
        print(json.dumps([s.to_json() for s in final], indent=2))
    return 0 if not bad else 1


def cmd_status(args) -> int:
    spec = _spec(args)
    statuses = _status(spec, args.archive)
    if args.json:
        print(json.dumps([s.to_json() for s in statuses], indent=2))
        return 0
    counts: dict[str, int] = {}
    for st in statuses:
        counts[st.status] = counts.get(st.status, 0) + 1
        print(_line(st))
    print(f"study {spec.name}: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    return 0


def cmd_report(args) -> int:
    from pathlib import Path

    from .study.report import write_report

    spec = _spec(args)
    _status(spec, args.archive)  # refuses a changed study
    out = Path(args.out) if args.out else Path(args.archive) / "reports" / spec.name
    path = write_report(spec, args.archive, out)
    print(str(path))
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("study", help="a grid of task x algorithm x seed runs, and its comparison report")
    ss = p.add_subparsers(dest="study_command", required=True)

    def common(s, concurrent=False):
        s.add_argument("study", help="a study file (YAML/JSON) or a preset: small | paper")
        s.add_argument("--archive", default="aiea-runs")
        s.add_argument("--json", action="store_true")
        if concurrent:
            s.add_argument("--concurrent", type=int, default=None, help="members run at once (default: the study's)")

    s = ss.add_parser("run", help="run every member not yet completed (resumes interrupted ones)")
    common(s, concurrent=True)
    s.add_argument("--local", action="store_true", help="train in this process (no Ray)")
    s.add_argument("--ray-cpus", type=int, default=None)
    s.add_argument("--ppo-cpus", type=float, default=None)
    s.add_argument("--seconds-per-update", type=float, default=None,
                   help="for the cost estimate (default: measured with a short PPO bench)")
    s.add_argument("--dry-run", action="store_true", help="print the estimate and the members left, run nothing")
    s.set_defaults(fn=cmd_run)

    s = ss.add_parser("status", help="each member's status, evaluations and best reward")
    common(s)
    s.set_defaults(fn=cmd_status)

    s = ss.add_parser("report", help="Markdown report with PNG figures (default: ARCHIVE/reports/NAME)")
    common(s)
    s.add_argument("--out", default=None)
    s.set_defaults(fn=cmd_report)

    s = ss.add_parser("estimate", help="CPU-hours of a study's trainings")
    common(s)
    s.add_argument("--seconds-per-update", type=float, default=None)
    s.set_defaults(fn=cmd_estimate)


def run(args: argparse.Namespace) -> int:
    try:
        return args.fn(args)
    except StudyCliError as exc:
        raise _cli_error(str(exc)) from None


def _cli_error(msg: str):
    from .cli import CliError

    return CliError(msg)
