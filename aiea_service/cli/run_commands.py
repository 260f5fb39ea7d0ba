"""The run commands of the ``aiea`` command line: ``run``, ``resume``, ``verify``, ``accuracy``, ``report``, ``runs``.

``run`` and ``resume`` build the run's evaluator here: Ray's (``workers/``, the default) or this
process's (``--local``); this is where the domain meets the Ray layer (see ``aiea_service.cli``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import CliError, archive_errors, check_archive, print_json
from .progress import Progress


def _int_list(text: str | None) -> tuple[int, ...]:
    if not text:
        return ()
    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise CliError(f"--audit takes comma-separated generation numbers, got {text!r}") from None


def _config_from_args(args):
    from pydantic import ValidationError

    from ..config import RunConfig

    fields = dict(task=args.task, algorithm=args.algorithm, seed=args.seed, pop_size=args.pop_size,
                  max_evals=args.max_evals, ppo_updates=args.ppo_updates, ppo_envs=args.ppo_envs,
                  ppo_steps=args.ppo_steps, eval_every=args.eval_every, variant=args.variant, run_id=args.run_id,
                  audit=_int_list(args.audit))
    if args.ppo_engine is not None:  # else RunConfig's default engine
        fields["ppo_engine"] = args.ppo_engine
    if getattr(args, "ppo_rollout", None) is not None:  # else RunConfig's default rollout
        fields["ppo_rollout"] = args.ppo_rollout
    try:
        return RunConfig(**fields)
    except ValidationError as exc:
        err = exc.errors()[0]
        where = ".".join(str(x) for x in err.get("loc", ())) or "config"
        raise CliError(f"{where.replace('_', '-')}: {err['msg'].removeprefix('Value error, ')}") from None


def _summary_out(summary, args) -> int:
    out = {"run_id": summary.run_id, "status": summary.status, "evals_used": summary.evals_used,
           "budget": summary.budget, "best_reward": summary.best_reward, "best_eval_id": summary.best_eval_id,
           "archive": str(Path(args.archive).resolve())}
    if args.json:
        print_json(out)
    else:
        best = "-" if out["best_reward"] is None else f"{out['best_reward']:.4f} (eval {out['best_eval_id']})"
        print(f"run {out['run_id']}: {out['status']}, {out['evals_used']}/{out['budget']} real evaluations, "
              f"best {best}; archive {out['archive']}")
    return 0 if summary.status == "completed" else 1


def _evaluator(args):
    """The run's evaluator: Ray (the default; workers/) or, with --local, this process (None)."""
    check_archive(args.archive)
    if args.ppo_group_size is not None and args.ppo_group_size < 1:
        raise CliError("--ppo-group-size must be >= 1")
    if args.local:
        if args.ppo_group_size is None:
            return None
        from ..evolution.evaluator import LocalEvaluator

        return LocalEvaluator(group_size=args.ppo_group_size)
    if (args.ray_cpus is not None and args.ray_cpus < 1) or (args.pool_size is not None and args.pool_size < 1) \
            or args.ppo_cpus <= 0 or args.ppo_gpus < 0:
        raise CliError("--ray-cpus and --pool-size must be >= 1, --ppo-cpus > 0, --ppo-gpus >= 0")
    try:
        from workers.evaluator import RayEvaluator
    except ImportError as exc:
        raise CliError(f"the Ray evaluator needs ray[default] ({exc}); install it or pass --local") from None
    return RayEvaluator(num_cpus=args.ppo_cpus, num_gpus=args.ppo_gpus, pool_size=args.pool_size,
                        local_cpus=args.ray_cpus, group_size=args.ppo_group_size)


def _close(evaluator) -> None:
    if evaluator is not None:
        evaluator.close()


def cmd_run(args: argparse.Namespace) -> int:
    from ..runs import start_run

    config = _config_from_args(args)
    evaluator = _evaluator(args)
    progress = Progress(config.budget(), enabled=not args.quiet)
    try:
        summary = archive_errors(lambda: start_run(config, args.archive, evaluator=evaluator, on_progress=progress))
    finally:
        progress.close()
        _close(evaluator)
    return _summary_out(summary, args)


def cmd_resume(args: argparse.Namespace) -> int:
    from ..runs import resume_run

    evaluator = _evaluator(args)
    progress = Progress(0, enabled=not args.quiet)
    try:
        summary = archive_errors(lambda: resume_run(args.run_id, args.archive, evaluator=evaluator,
                                                     on_progress=progress))
    finally:
        progress.close()
        _close(evaluator)
    return _summary_out(summary, args)


def cmd_verify(args: argparse.Namespace) -> int:
    from ..runs import verify_run

    rows = archive_errors(lambda: verify_run(args.run_id, args.archive))
    bad = [r for r in rows if not r["ok"]]
    if args.json:
        print_json({"run_id": args.run_id, "checked": len(rows), "mismatches": bad})
    else:
        print(f"{args.run_id}: {len(rows) - len(bad)}/{len(rows)} stored a* replay to their recorded reward")
        for r in bad:
            print(f"  eval {r['eval_id']}: recorded {r['recorded']:.6f}, replayed {r['replayed']:.6f}")
    return 0 if not bad else 1


def cmd_accuracy(args: argparse.Namespace) -> int:
    from ..archive import RunReader
    from ..evolution.accuracy import accuracy_from_rows

    def read():
        reader = RunReader(args.run_id, root=args.archive)
        return reader.table().to_pylist(), reader.manifest().config.get("algorithm")

    rows, algorithm = archive_errors(read)
    acc = accuracy_from_rows(rows, algorithm)
    if args.json:
        print_json([a.as_json() for a in acc])
    elif not acc:
        print(f"{args.run_id}: no audited generations (start a run with --audit 2,5 ...)")
    else:
        def tau(v):
            return "—" if v is None or v != v else f"{v:+.3f}"  # None or NaN

        for a in acc:  # both surrogates on the same candidates (Fig. 13)
            print(f"generation {a.generation}, {a.candidates} audited candidates: Kendall tau "
                  f"inheritance {tau(a.tau_inheritance)}, RF {tau(a.tau_rf)}; survivors' true ranks "
                  f"inheritance {a.survivor_rank_inheritance or '—'}, RF {a.survivor_rank_rf or '—'}")
    return 0


def cmd_report(args: argparse.Namespace) -> int:
    from ..runs import run_report

    rep = archive_errors(lambda: run_report(args.run_id, args.archive))
    if args.json:
        print_json(rep)
    else:
        print(f"{rep['run_id']}: {rep['status']}, {rep['real_evaluations']} real evaluations, best {rep['best_reward']}")
        print("  best after N evaluations: " + ", ".join(f"{k}: {v:.4f}" for k, v in rep["best_after"].items()))
        print("  CPU seconds by phase: " + ", ".join(f"{k[:-6]} {v:.1f}" for k, v in rep["cpu_s_by_phase"].items()))
        print("  env steps by phase: " + ", ".join(f"{k[:-10]} {v}" for k, v in rep["env_steps_by_phase"].items()))
    return 0


def cmd_runs(args: argparse.Namespace) -> int:
    from ..archive import list_runs

    runs = archive_errors(lambda: list_runs(args.archive))
    rows = [{"run_id": r.run_id, "status": r.status, "rows": r.rows, "writer_live": r.writer_live,
             "updated_at": r.updated_at, "problem": r.problem} for r in runs]
    if args.json:
        print_json(rows)
    else:
        for r in rows:
            live = " (writer live)" if r["writer_live"] else ""
            print(f"{r['run_id']:48s} {r['status'] or '?':10s} {r['rows']:6d} rows{live}"
                  + (f"  {r['problem']}" if r["problem"] else ""))
    return 0

