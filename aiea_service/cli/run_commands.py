"""The run commands of the ``aiea`` command line: ``run``, ``resume``, ``verify``, ``accuracy``, ``report``, ``runs``.

``run`` and ``resume`` build the run's evaluator here: Ray's (``workers/``, the default) or this
process's (``--local``); this is where the domain meets the Ray layer (see ``aiea_service.cli``).
"""

from __future__ import annotations

import argparse
import sys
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


def _algorithm(name: str) -> str:
    """The registry's name for ``name`` in any case (AIEA, Aiea-noE ...): the registry's names are lower case."""
    from ..evolution.registry import names

    known, low = names(), name.lower()
    if low in known:
        return low
    from difflib import get_close_matches

    close = get_close_matches(low, known, n=1)
    hint = f" (did you mean {close[0]}?)" if close else ""
    raise CliError(f"--algorithm: unknown algorithm {name!r}{hint}; one of {', '.join(known)}")


def _config_from_args(args):
    from pydantic import ValidationError

    from ..config import RunConfig
    from ..presets import preset_fields
    from .config_flags import flag_of, given_fields

    try:
        preset = preset_fields(args.preset or "paper")
    except ValueError as exc:
        raise CliError(f"--preset: {exc}") from None
    fields = {k: preset[k] for k in ("pop_size", "max_evals", "ppo_updates")}  # the preset, then the flags given
    fields.update(given_fields(args, RunConfig))
    fields.update(task=args.task, algorithm=_algorithm(args.algorithm),
                  audit=_int_list(args.audit) if args.audit is not None else preset["audit"])
    try:
        return RunConfig(**fields)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise CliError(f"{flag_of(err.get('loc', ())).removeprefix('--')}: "
                       f"{err['msg'].removeprefix('Value error, ')}") from None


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


def _say(args, line: str) -> None:
    if not args.quiet:
        print(f"aiea {args.command}: {line}", file=sys.stderr, flush=True)


def _interrupted(run_id: str, archive: str) -> int:
    """Ctrl-C: the run stays in its folder, resumable where its last generation ended."""
    print(f"aiea: interrupted: run {run_id} stopped (stored generations kept); continue it with:  "
          f"aiea resume {run_id} --archive {archive}", file=sys.stderr)
    return 130


def _starting_ray(args) -> None:
    if not args.local:
        _say(args, "starting the Ray evaluator (a private local instance unless RAY_ADDRESS is set; a Ray warning "
                   "about token authentication concerns Ray's own cluster auth and is harmless here)")


def cmd_run(args: argparse.Namespace) -> int:
    from ..runs import create_run, drive_run
    from ..study.estimate import estimate_run

    config = _config_from_args(args)
    est = estimate_run(config)
    _say(args, f"{config.task} {config.algorithm}, population {config.pop_size}, {config.budget()} real evaluations "
               f"of {est['ppo_updates']} PPO updates: estimated {est['text']}")
    if est["cpu_minutes"] > 15 and args.preset is None:
        from ..presets import preset_fields

        quick = estimate_run(config.model_copy(update=preset_fields("quick")))
        _say(args, f"(these are the paper's settings; --preset quick would take ~{quick['cpu_minutes']:.1f} min CPU)")
    _starting_ray(args)
    evaluator = _evaluator(args)
    progress = Progress(config.budget(), enabled=not args.quiet)
    writer = None
    try:
        writer = archive_errors(lambda: create_run(config, args.archive))
        _say(args, f"run {writer.run_id} in {Path(args.archive).resolve()}")
        summary = archive_errors(lambda: drive_run(writer, evaluator, on_progress=progress))
    except KeyboardInterrupt:
        progress.close()
        if writer is None:
            raise
        return _interrupted(writer.run_id, args.archive)
    finally:
        progress.close()
        _close(evaluator)
    return _summary_out(summary, args)


def cmd_resume(args: argparse.Namespace) -> int:
    from ..runs import resume_run

    _starting_ray(args)
    evaluator = _evaluator(args)
    progress = Progress(0, enabled=not args.quiet)
    try:
        summary = archive_errors(lambda: resume_run(args.run_id, args.archive, evaluator=evaluator,
                                                     on_progress=progress))
    except KeyboardInterrupt:
        progress.close()
        return _interrupted(args.run_id, args.archive)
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


def _age(stamp: str | None) -> str:
    """'3 min ago', '2 h ago', '4 d ago' from an ISO time (the manifest's), '-' if none."""
    from datetime import UTC, datetime

    if not stamp:
        return "-"
    try:
        then = datetime.fromisoformat(stamp.replace("Z", "+00:00"))
    except ValueError:
        return "-"
    if then.tzinfo is None:
        then = then.replace(tzinfo=UTC)
    s = max(0.0, (datetime.now(UTC) - then).total_seconds())
    for unit, size in (("d", 86400), ("h", 3600), ("min", 60)):
        if s >= size:
            return f"{int(s // size)} {unit} ago"
    return f"{int(s)} s ago"


def _run_line(root: str, info) -> dict:
    """One ``aiea runs`` row: the listing's fields and the run's task, algorithm, evaluations and best."""
    import pyarrow.compute as pc

    from ..archive import ArchiveError, RunReader
    from ..archive.schema import columns

    row = {"run_id": info.run_id, "status": info.status, "rows": info.rows, "writer_live": info.writer_live,
           "updated_at": info.updated_at, "problem": info.problem, "task": None, "algorithm": None,
           "evals_used": None, "budget": None, "best_reward": None}
    if info.problem:
        return row
    try:
        reader = RunReader(info.run_id, root=root)
        config = reader.manifest().config
        t = reader.table(columns("kind", "status", "real_reward"))
        real = t.filter(pc.equal(t.column("kind"), "real"))
        ok = real.filter(pc.equal(real.column("status"), "ok")).column("real_reward")
        best = pc.max(ok).as_py() if len(ok) else None
        from ..config import RunConfig

        budget = RunConfig(**{k: v for k, v in config.items() if k in RunConfig.model_fields}).budget()
    except (ArchiveError, OSError, ValueError, KeyError) as exc:
        row["problem"] = str(exc)
        return row
    row.update(task=config.get("task"), algorithm=config.get("algorithm"), evals_used=real.num_rows, budget=budget,
               best_reward=best)
    return row


def cmd_runs(args: argparse.Namespace) -> int:
    from ..archive import list_runs

    runs = archive_errors(lambda: list_runs(args.archive))
    rows = [_run_line(args.archive, r) for r in runs]
    if args.json:
        print_json(rows)
        return 0
    for r in rows:
        live = " (writer live)" if r["writer_live"] else ""
        if r["problem"]:
            print(f"{r['run_id']:44s} {r['status'] or '?':10s} {r['rows']:6d} rows{live}  {r['problem']}")
            continue
        best = "-" if r["best_reward"] is None else f"{r['best_reward']:.4f}"
        print(f"{r['run_id']:44s} {r['status'] or '?':10s} {r['task']:16s} {r['algorithm']:8s} "
              f"{r['evals_used']:4d}/{r['budget']:<4d} evals  best {best:>8s}  updated {_age(r['updated_at'])}{live}")
    return 0
