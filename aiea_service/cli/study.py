"""``aiea study run|status|report|estimate``: the comparison of algorithms over a grid of runs."""

from __future__ import annotations

import argparse
import json
import sys
import time

from .common import CliError, check_archive


def _spec(args):
    from pydantic import ValidationError

    from ..study.spec import load_study

    try:
        return load_study(args.study, concurrent=getattr(args, "concurrent", None))
    except (FileNotFoundError, ValueError) as exc:
        if isinstance(exc, ValidationError):
            err = exc.errors()[0]
            where = ".".join(str(x) for x in err.get("loc", ())) or "study"
            raise CliError(f"{args.study}: {where}: {err['msg'].removeprefix('Value error, ')}") from None
        if isinstance(exc, FileNotFoundError):
            from difflib import get_close_matches

            from ..study.spec import PRESETS

            close = get_close_matches(str(args.study), list(PRESETS), n=1)
            if close:  # `study run smal`: a preset's name mistyped, not a missing file
                raise CliError(f"{exc}; did you mean {close[0]}?") from None
        raise CliError(str(exc)) from None


def _seeds(args):
    """``--seeds`` (a shard) as a tuple, checked against the study; None when not given."""
    from ..study.export import ShardError, parse_seeds

    text = getattr(args, "seeds", None)
    if text is None:
        return None
    try:
        return parse_seeds(text)
    except ShardError as exc:
        raise CliError(str(exc)) from None


def _shard_seeds(args, spec):
    seeds = _seeds(args)
    if seeds is not None:
        unknown = sorted(set(seeds) - set(spec.seeds))
        if unknown:
            raise CliError(f"--seeds: study {spec.name} has no seed {', '.join(map(str, unknown))} "
                           f"(its seeds: {min(spec.seeds)}-{max(spec.seeds)})" if len(spec.seeds) > 1 else
                           f"--seeds: study {spec.name} has no seed {', '.join(map(str, unknown))}")
    return seeds


def _status(spec, archive, seeds=None):
    from ..study.runner import StudyConfigMismatch, study_status

    try:
        return study_status(spec, archive, seeds)
    except StudyConfigMismatch as exc:
        raise CliError(str(exc)) from None


def _line(st) -> str:
    best = "-" if st.best_reward is None else f"{st.best_reward:.4f}"
    return f"{st.run_id:48s} {st.status:10s} {st.evals_used:4d}/{st.budget:<4d} best {best}"


def measured_seconds_per_update(task: str = "Walker-v0", updates: int = 4) -> float:
    """One PPO update of 128 steps at 1 env on this machine, learning included (a short bench)."""
    from ..bench import bench_ppo

    out = bench_ppo(task, envs=1, updates=updates)
    return 128 / out["env_steps_per_s"]


def measured_update_cost(task: str = "Walker-v0", groups: tuple[int, ...] = (1, 12), updates: int = 3,
                         rollout: str = "kernel"):
    """The batched engine's cost per body per update at a few group sizes, fitted to a + b / G."""
    from ..bench import bench_ppo_batched
    from ..study.estimate import UpdateCost

    points = {}
    for g in groups:
        out = bench_ppo_batched(task, bodies=g, updates=updates, rollout=rollout)
        points[g] = out["cpu_s"] / (updates * g)  # CPU seconds: the study's own, whatever else loads the machine
    return UpdateCost.fit(points)


def _update_cost(args, spec):
    """--update-cost A,B, else --seconds-per-update S (flat), else --measure (a short PPO bench of the
    engine, kept for this machine), else this machine's last measurement or the reference figures."""
    from ..study.estimate import UpdateCost, default_cost, store_cost

    if getattr(args, "update_cost", None):
        try:
            a, b = (float(x) for x in args.update_cost.split(","))
        except ValueError:
            raise CliError(f"--update-cost takes PER_BODY_S,PER_GROUP_S (two numbers), not {args.update_cost!r}") from None
        if a < 0 or b < 0 or a + b <= 0:
            raise CliError("--update-cost: seconds are >= 0 and not both 0")
        return UpdateCost(a, b), "given (--update-cost)"
    if args.seconds_per_update is not None:
        if args.seconds_per_update <= 0:
            raise CliError("--seconds-per-update must be positive")
        return args.seconds_per_update, "given (--seconds-per-update)"
    if getattr(args, "cost_from", None):
        return _cost_from(args.cost_from, spec)
    engine = _engine(spec)
    if getattr(args, "measure", False):  # ~25 s: Taichi's kernels compile for two batch sizes, then 3 updates each
        cost = (UpdateCost(measured_seconds_per_update()) if engine == "sb3" else
                measured_update_cost(rollout="numpy" if engine == "batched-numpy" else "kernel"))
        path = store_cost(engine, cost)
        return cost, f"measured now (kept in {path})"
    return default_cost(engine)


def _cost_from(folder: str, spec):
    """The cost model fitted to the trainings in a study's committed data (``*.parquet`` rows)."""
    from pathlib import Path

    import pyarrow.parquet as pq

    from ..study.estimate import cost_from_rows
    from ..tasks import get_task

    files = sorted(Path(folder).glob("*.parquet"))
    if not files:
        raise CliError(f"--cost-from: no Parquet files in {folder}")
    rows = [r for f in files for r in pq.read_table(f).to_pylist()]
    equivalents = {}  # per member: its trainings' updates plus evaluation-episode steps, in updates
    for cfg in spec.members():
        updates, task = cfg.updates(), get_task(cfg.task)
        every = min(cfg.eval_every, updates)
        evals = updates // every + (1 if updates % every else 0)
        equivalents[cfg.run_id] = cfg.ppo_envs * updates + evals * task.max_steps / cfg.ppo_steps
    try:
        cost, n = cost_from_rows(rows, equivalents)
    except ValueError as exc:
        raise CliError(f"--cost-from: {exc}") from None
    return cost, f"fitted to {n} trainings in {folder} (their PPO and a* recording CPU)"


def _engine(spec) -> str:
    """The cost model's name of the study's engine and rollout (estimate.cost_key)."""
    from ..config import RunConfig
    from ..study.estimate import cost_key

    return cost_key(spec.ppo_engine or RunConfig.model_fields["ppo_engine"].default,
                    spec.ppo_rollout or RunConfig.model_fields["ppo_rollout"].default)


def _estimate(args, spec) -> dict:
    import os

    from ..study.estimate import REFERENCE_OVERHEAD_S, REFERENCE_ROLLOUT_S, REFERENCE_STARTUP_S
    from ..study.runner import estimate_cpu_hours

    cores, slots = getattr(args, "cores", None), getattr(args, "slots", None)
    cores = (os.cpu_count() or 1) if cores is None else cores
    slots = 1 if slots is None else slots
    if cores < 1 or slots < 1:
        raise CliError("--cores and --slots must be positive")
    overhead = getattr(args, "overhead_s", None)
    if overhead is not None and overhead < 0:
        raise CliError("--overhead-s must be >= 0")
    if overhead is None:  # measured: a 12-body batched generation's fixed share ~0.2 s/body; sb3 ~2 s
        overhead = REFERENCE_OVERHEAD_S[_engine(spec)]
    cost, source = _update_cost(args, spec)
    seeds = _shard_seeds(args, spec)
    est = estimate_cpu_hours(spec, cost, overhead_s=overhead, cores=cores, slots=slots,
                             rollout_s_per_step=REFERENCE_ROLLOUT_S, startup_s=REFERENCE_STARTUP_S, seeds=seeds)
    est["cost_source"] = source
    est["seeds"] = list(seeds) if seeds is not None else None
    est["cpu_minutes"], est["wall_minutes"] = est["cpu_hours"] * 60, est["wall_hours"] * 60
    return est


def cmd_estimate(args: argparse.Namespace) -> int:
    spec = _spec(args)
    est = _estimate(args, spec)
    if args.json:
        print(json.dumps(est, indent=2))
    else:
        _print_estimate(spec, est)
    return 0


def _print_estimate(spec, est) -> None:
    from ..study.estimate import minutes

    members = len(spec.members(tuple(est["seeds"])) if est.get("seeds") is not None else spec.members())
    c = est["update_cost"]
    if est["engine"] == "batched":
        how = (f"{c['per_body_s'] * 1000:.0f} ms + {c['per_group_s'] * 1000:.0f} ms / G per body per PPO update of "
               f"{spec.ppo_steps} steps (batched engine, G = group size)")
    else:
        how = f"{est['seconds_per_update'] * 1000:.0f} ms per PPO update of {spec.ppo_steps} steps (sb3 engine)"
    print(f"study {spec.name}: {members} runs, {est['trainings']} PPO trainings (budgets + audits), "
          f"~{minutes(est['cpu_hours'])} CPU, ~{minutes(est['wall_hours'])} wall-clock at {est['parallel']} "
          f"member(s) at once on {est['cores']} core(s) (longest member {minutes(est['longest_member_h'])})",
          file=sys.stderr)
    print(f"  cost model: {how}, evaluation episodes + {est['overhead_s']:.2f} s per training; figures: "
          f"{est['cost_source']}", file=sys.stderr)
    per = sorted({(v["updates"], round(v["cpu_h"] * 3600 / max(1, v["trainings"]))) for v in est["per_task"].values()})
    print("  seconds per training: " + ", ".join(f"{s:.0f} s ({u} updates)" for u, s in per), file=sys.stderr)
    print("  per algorithm: " + ", ".join(f"{a} {v['trainings']} trainings {minutes(v['cpu_h'])} CPU"
                                        for a, v in est["per_algorithm"].items()), file=sys.stderr)


def cmd_run(args: argparse.Namespace) -> int:
    from workers.manager import RunManager

    from ..study.runner import run_study

    spec = _spec(args)
    check_archive(args.archive)
    seeds = _shard_seeds(args, spec)
    statuses = _status(spec, args.archive, seeds)
    todo = [s for s in statuses if s.status != "completed"]
    _print_estimate(spec, _estimate(args, spec))
    print(f"{len(statuses) - len(todo)} of {len(statuses)} members already completed; running {len(todo)}",
          file=sys.stderr)
    if args.dry_run or not todo:
        return 0
    t0 = time.perf_counter()
    done = [len(statuses) - len(todo)]
    options = {"local_cpus": args.ray_cpus, "num_cpus": args.ppo_cpus}
    factory, broker = None, None
    if args.local:
        from ..evolution.evaluator import LocalEvaluator

        factory = lambda manager: LocalEvaluator()  # noqa: E731
    if args.broker:  # one evaluator for all members, their generations' trainings in shared batches
        factory, broker = _brokered(factory, args.local)

    def member_done(st) -> None:
        done[0] += 1
        print(f"[{done[0]}/{len(statuses)}] {_line(st)}  ({time.perf_counter() - t0:.0f} s)", file=sys.stderr,
              flush=True)

    manager = RunManager(args.archive, evaluator_factory=factory, max_concurrent=spec.concurrent,
                         ray_options={k: v for k, v in options.items() if v is not None})
    try:
        final = run_study(spec, args.archive, manager, on_member=member_done, seeds=seeds)
    finally:
        manager.close(cancel=True)
        if broker:
            broker[0].close()
            print(f"training broker: {len(broker[0].batches)} batches, "
                  f"{sum(len(b) > 1 for b in broker[0].batches)} of them shared by several members", file=sys.stderr)
    bad = [s for s in final if s.status != "completed"]
    print(f"study {spec.name}: {len(final) - len(bad)}/{len(final)} completed in {time.perf_counter() - t0:.0f} s",
          file=sys.stderr)
    if args.json:
        print(json.dumps([s.to_json() for s in final], indent=2))
    return 0 if not bad else 1


def _brokered(factory, local: bool):
    """``(factory, holder)``: members' evaluators from one TrainingBroker, made on first use
    (the Ray evaluator needs the manager's connection); ``holder[0]`` is the broker once made."""
    import threading

    from ..study.broker import TrainingBroker

    holder: list = []
    lock = threading.Lock()

    def member(manager):
        with lock:
            if not holder:
                if local:
                    from ..evolution.evaluator import LocalEvaluator

                    holder.append(TrainingBroker(LocalEvaluator(), exclusive=True))
                else:
                    from workers.manager import ray_evaluator

                    holder.append(TrainingBroker(ray_evaluator(manager)))
            return holder[0].member()

    return member, holder


def cmd_status(args: argparse.Namespace) -> int:
    spec = _spec(args)
    statuses = _status(spec, args.archive, _shard_seeds(args, spec))
    if args.json:
        print(json.dumps([s.to_json() for s in statuses], indent=2))
        return 0
    counts: dict[str, int] = {}
    for st in statuses:
        counts[st.status] = counts.get(st.status, 0) + 1
        print(_line(st))
    print(f"study {spec.name}: " + ", ".join(f"{v} {k}" for k, v in sorted(counts.items())))
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..study.export import ShardError
    from ..study.report import write_report

    spec = _spec(args)
    if args.data:  # the committed shards alone, no archive
        out = Path(args.out) if args.out else Path(args.data).parent
        try:
            path = write_report(spec, None, out, data_dir=args.data)
        except (ShardError, OSError) as exc:
            raise CliError(str(exc)) from None
        print(str(path))
        return 0
    _status(spec, args.archive)  # refuses a changed study
    out = Path(args.out) if args.out else Path(args.archive) / "reports" / spec.name
    path = write_report(spec, args.archive, out)
    print(str(path))
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ..study.export import ShardError, export_shard

    spec = _spec(args)
    check_archive(args.archive)
    seeds = _shard_seeds(args, spec)
    if seeds is None:
        raise CliError("study export needs --seeds (the shard's seeds, e.g. 0-3)")
    out = Path(args.out) if args.out else Path("docs") / "studies" / spec.name / "data"
    try:
        parquet, meta = export_shard(spec, args.archive, seeds, out)
    except ShardError as exc:
        raise CliError(str(exc)) from None
    size = parquet.stat().st_size + meta.stat().st_size
    print(f"{parquet} ({parquet.stat().st_size / 1024:.0f} KiB), {meta} ({meta.stat().st_size / 1024:.0f} KiB): "
          f"{size / 1024:.0f} KiB in all", file=sys.stderr)
    if args.json:
        print(json.dumps({"parquet": str(parquet), "meta": str(meta), "bytes": size}))
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser("study", help="a grid of task x algorithm x seed runs, and its comparison report")
    ss = p.add_subparsers(dest="study_command", required=True)

    def common(s, concurrent=False):
        s.add_argument("study", help="a study file (YAML/JSON) or a preset: small | walker6 | paper | paper-walker | "
                                      "paper-walker16")
        s.add_argument("--archive", default="aiea-runs")
        s.add_argument("--json", action="store_true")
        if concurrent:
            s.add_argument("--concurrent", type=int, default=None, help="members run at once (default: the study's)")

    def cost_options(s):
        s.add_argument("--seconds-per-update", type=float, default=None,
                       help="cost estimate: flat seconds per PPO update per body (default: this machine's "
                            "--measure figures, else the reference figures)")
        s.add_argument("--update-cost", default=None, metavar="PER_BODY_S,PER_GROUP_S",
                       help="cost estimate, batched engine: seconds per body per update = PER_BODY_S + "
                            "PER_GROUP_S / group size")
        s.add_argument("--overhead-s", type=float, default=None, help="cost estimate: seconds per training "
                       "besides its updates and evaluation episodes (default: batched 0.25, sb3 2)")
        s.add_argument("--cores", type=int, default=None, help="cost estimate: wall-clock over this many cores "
                       "(default: this machine's)")
        s.add_argument("--cost-from", default=None, metavar="DIR",
                       help="cost estimate: fit the cost model to the trainings in a study's committed data "
                            "(e.g. docs/studies/paper-walker16/data), i.e. what its runs actually paid")
        s.add_argument("--measure", action="store_true", help="cost estimate: time a short PPO bench of the "
                       "study's engine on this machine first (25 s to 2 min: kernel compiles) and keep the figures for later "
                       "estimates")
        s.add_argument("--slots", type=int, default=None, help="cost estimate: PPO groups one member's generation "
                       "is split into (default 1: one group, as on a 2-CPU machine)")

    def shard(s, what):
        s.add_argument("--seeds", default=None, metavar="SEEDS",
                       help=f"{what} only the members of these seeds, a shard (e.g. 0-3 or 0,2,5)")

    s = ss.add_parser("run", help="run every member not yet completed (resumes interrupted ones)")
    common(s, concurrent=True)
    shard(s, "run")
    s.add_argument("--local", action="store_true", help="train in this process (no Ray)")
    s.add_argument("--broker", action="store_true", help="train the generations of members running at once in "
                   "shared batched groups (one evaluator for all; results as without)")
    s.add_argument("--ray-cpus", type=int, default=None)
    s.add_argument("--ppo-cpus", type=float, default=None)
    cost_options(s)
    s.add_argument("--dry-run", action="store_true", help="print the estimate and the members left, run nothing")
    s.set_defaults(fn=cmd_run)

    s = ss.add_parser("status", help="each member's status, evaluations and best reward")
    common(s)
    shard(s, "show")
    s.set_defaults(fn=cmd_status)

    s = ss.add_parser("report", help="Markdown report with PNG figures (default: ARCHIVE/reports/NAME)")
    common(s)
    s.add_argument("--out", default=None, help="default: ARCHIVE/reports/NAME, or with --data the folder above it")
    s.add_argument("--data", default=None, metavar="DIR",
                   help="build from a study's committed shards in DIR (e.g. docs/studies/NAME/data), not the archive")
    s.set_defaults(fn=cmd_report)

    s = ss.add_parser("export", help="a finished shard's compact results as committed data (Parquet + JSON)")
    common(s)
    shard(s, "export")
    s.add_argument("--out", default=None, help="default: docs/studies/NAME/data")
    s.set_defaults(fn=cmd_export)

    s = ss.add_parser("estimate", help="CPU-hours and wall-clock of a study's trainings")
    common(s, concurrent=True)
    cost_options(s)
    shard(s, "price")
    s.set_defaults(fn=cmd_estimate)
