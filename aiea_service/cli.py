"""The ``aiea`` command line (contract in docs/contracts.md).

Heavy libraries (Taichi) are imported only after the input has been validated, so bad
input fails fast with one line and exit status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


class CliError(Exception):
    pass


def _print_json(obj) -> None:
    print(json.dumps(obj))


def cmd_tasks(args) -> int:
    from .tasks import TASKS

    rows = [t.summary() for t in TASKS.values()]
    if args.json:
        _print_json(rows)
    else:
        print(f"{'id':24s} {'difficulty':10s} {'max_steps':>9s} {'budget':>6s}")
        for r in rows:
            print(f"{r['id']:24s} {r['difficulty']:10s} {r['max_steps']:9d} {r['budget']:6d}")
    return 0


def cmd_task_info(args) -> int:
    from .sim.voxels import actuator_count
    from .tasks import get_task
    from .tasks.replay import check_body_fits, load_body, robot_points

    spec = _task(args.task, get_task)
    body = load_body(args.body)
    check_body_fits(spec, body)
    n = robot_points(body)
    info = {"task": spec.id, "obs_dim": spec.obs_dim(n), "act_dim": actuator_count(body),
            "max_steps": spec.max_steps, "robot_points": n, "difficulty": spec.difficulty, "budget": spec.budget}
    if args.json:
        _print_json(info)
    else:
        for k, v in info.items():
            print(f"{k}: {v}")
    return 0


def _task(task_id, get_task):
    try:
        return get_task(task_id)
    except KeyError as exc:
        raise CliError(str(exc)) from None


def cmd_replay(args) -> int:
    from .tasks.replay import load_manifest, make_case, replay

    if args.manifest:
        if args.task or args.body or args.actions:
            raise CliError("give either --manifest or TASK --body --actions, not both")
        cases = load_manifest(args.manifest)
    else:
        if not (args.task and args.body and args.actions):
            raise CliError("replay needs TASK --body BODY.json --actions A.npy (or --manifest M.json)")
        cases = [make_case(args.task, args.body, args.actions, args.seed)]
    results = replay(cases, arch=args.arch)
    if args.json:
        _print_json(results if args.manifest else results[0])
    else:
        for c, r in zip(cases, results):
            end = "terminated" if r["terminated"] else ("truncated" if r["truncated"] else "actions ended")
            print(f"{c.task.id}: return {r['return']:.4f} over {r['steps']} steps ({end}), "
                  f"final com ({r['com'][-1][0]:.3f}, {r['com'][-1][1]:.3f})")
    return 0


def cmd_render(args) -> int:
    from .render import render_rollout
    from .tasks.replay import make_case

    if Path(args.out).suffix.lower() not in (".png", ".gif"):
        raise CliError(f"--out must end in .png or .gif, got {args.out}")
    case = make_case(args.task, args.body, args.actions, args.seed)
    info = render_rollout(case.task.id, case.body, case.actions, args.out, every=args.every, seed=args.seed)
    if args.json:
        _print_json(info)
    else:
        print(f"wrote {info['out']} ({info['frames']} frame(s), {info['steps']} steps)")
    return 0


def cmd_demo(args) -> int:
    """The main job at this stage: replay EvoGym's speed_bot with a sinusoid gait and draw it."""
    from .demo import demo_body, sine_gait
    from .render import render_rollout
    from .sim.voxels import actuator_count
    from .tasks.replay import make_case, replay

    if Path(args.out).suffix.lower() not in (".png", ".gif"):
        raise CliError(f"--out must end in .png or .gif, got {args.out}")
    body = demo_body(args.robot)
    case = make_case(args.task, body, sine_gait(actuator_count(body), args.steps))
    result = replay([case])[0]
    info = render_rollout(case.task.id, case.body, case.actions, args.out)
    out = {"task": case.task.id, "robot": args.robot, "return": result["return"], "steps": result["steps"],
           "final_com": result["com"][-1], "picture": info["out"]}
    if args.json:
        _print_json(out)
    else:
        print(f"{args.robot} on {case.task.id}: return {out['return']:.3f} in {out['steps']} steps, "
              f"final com x {out['final_com'][0]:.3f}; picture: {info['out']}")
    return 0


def cmd_bench(args) -> int:
    if args.what not in ("sim", "ppo"):
        raise CliError(f"unknown benchmark {args.what!r} (available: sim, ppo)")
    from .tasks import get_task

    _task(args.task, get_task)
    if args.what == "ppo":
        return _bench_ppo(args)
    if args.batch < 1 or args.steps < 1:
        raise CliError("--batch and --steps must be positive")
    from .bench import bench_sim

    out = bench_sim(args.task, args.batch, args.steps, seed=args.seed, arch=args.arch, threads=args.threads,
                    layout=args.layout)
    if args.json:
        _print_json(out)
    else:
        print(f"{out['task']} batch {out['batch']} ({out['layout']}): {out['env_steps_per_s']:.0f} env-steps/s "
              f"(wall {out['wall_s']:.2f} s, cpu {out['cpu_s']:.2f} s, first step {out['compile_s']:.2f} s, "
              f"load {out['loadavg'][0]:.2f})")
    return 0


class Progress:
    """One status line on stderr: generation, real evaluations used / budget, best so far."""

    def __init__(self, budget: int, enabled: bool = True):
        self.budget, self.enabled = budget, enabled
        self.tty = sys.stderr.isatty()
        self.used, self.best, self.generation = 0, None, 0

    def __call__(self, event: dict) -> None:
        if event.get("event") == "evaluation":
            self.used += 1
            if event.get("fitness") is not None and (self.best is None or event["fitness"] > self.best):
                self.best = event["fitness"]
        elif event.get("event") == "generation":
            self.used, self.generation = event["evals_used"], event["generation"]
        if not self.enabled:
            return
        width = 24
        done = int(width * min(self.used, self.budget) / max(self.budget, 1))
        best = "-" if self.best is None else f"{self.best:.4f}"
        line = (f"gen {self.generation:3d} [{'#' * done}{'.' * (width - done)}] {self.used}/{self.budget} real "
                f"evals, best {best}")
        if self.tty:
            print("\r" + line, end="", file=sys.stderr, flush=True)
        elif event.get("event") == "generation":
            print(line, file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.enabled and self.tty:
            print(file=sys.stderr)


def _int_list(text: str | None) -> tuple[int, ...]:
    if not text:
        return ()
    try:
        return tuple(int(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise CliError(f"--audit takes comma-separated generation numbers, got {text!r}") from None


def _config_from_args(args):
    from pydantic import ValidationError

    from .config import RunConfig

    fields = dict(task=args.task, algorithm=args.algorithm, seed=args.seed, pop_size=args.pop_size,
                  max_evals=args.max_evals, ppo_updates=args.ppo_updates, ppo_envs=args.ppo_envs,
                  ppo_steps=args.ppo_steps, eval_every=args.eval_every, variant=args.variant, run_id=args.run_id,
                  audit=_int_list(args.audit))
    if args.ppo_engine is not None:  # else RunConfig's default engine
        fields["ppo_engine"] = args.ppo_engine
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
        _print_json(out)
    else:
        best = "-" if out["best_reward"] is None else f"{out['best_reward']:.4f} (eval {out['best_eval_id']})"
        print(f"run {out['run_id']}: {out['status']}, {out['evals_used']}/{out['budget']} real evaluations, "
              f"best {best}; archive {out['archive']}")
    return 0 if summary.status == "completed" else 1


def _archive_errors(fn):
    from .archive import ArchiveError

    try:
        return fn()
    except ArchiveError as exc:
        raise CliError(str(exc)) from None


def _evaluator(args):
    """The run's evaluator: Ray (the default; workers/) or, with --local, this process (None)."""
    from workers.job import archive_problem  # no Ray import

    problem = archive_problem(args.archive)
    if problem:
        raise CliError(problem)
    if args.ppo_group_size is not None and args.ppo_group_size < 1:
        raise CliError("--ppo-group-size must be >= 1")
    if args.local:
        if args.ppo_group_size is None:
            return None
        from .evolution.evaluator import LocalEvaluator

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


def cmd_run(args) -> int:
    from .runs import start_run

    config = _config_from_args(args)
    evaluator = _evaluator(args)
    progress = Progress(config.budget(), enabled=not args.quiet)
    try:
        summary = _archive_errors(lambda: start_run(config, args.archive, evaluator=evaluator, on_progress=progress))
    finally:
        progress.close()
        _close(evaluator)
    return _summary_out(summary, args)


def cmd_resume(args) -> int:
    from .runs import resume_run

    evaluator = _evaluator(args)
    progress = Progress(0, enabled=not args.quiet)
    try:
        summary = _archive_errors(lambda: resume_run(args.run_id, args.archive, evaluator=evaluator,
                                                     on_progress=progress))
    finally:
        progress.close()
        _close(evaluator)
    return _summary_out(summary, args)


def cmd_verify(args) -> int:
    from .runs import verify_run

    rows = _archive_errors(lambda: verify_run(args.run_id, args.archive))
    bad = [r for r in rows if not r["ok"]]
    if args.json:
        _print_json({"run_id": args.run_id, "checked": len(rows), "mismatches": bad})
    else:
        print(f"{args.run_id}: {len(rows) - len(bad)}/{len(rows)} stored a* replay to their recorded reward")
        for r in bad:
            print(f"  eval {r['eval_id']}: recorded {r['recorded']:.6f}, replayed {r['replayed']:.6f}")
    return 0 if not bad else 1


def cmd_accuracy(args) -> int:
    from .archive import RunReader
    from .evolution.accuracy import accuracy_from_rows

    def read():
        reader = RunReader(args.run_id, root=args.archive)
        return reader.table().to_pylist(), reader.manifest().config.get("algorithm")

    rows, algorithm = _archive_errors(read)
    acc = accuracy_from_rows(rows, algorithm)
    if args.json:
        _print_json([a.as_json() for a in acc])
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


def cmd_report(args) -> int:
    from .runs import run_report

    rep = _archive_errors(lambda: run_report(args.run_id, args.archive))
    if args.json:
        _print_json(rep)
    else:
        print(f"{rep['run_id']}: {rep['status']}, {rep['real_evaluations']} real evaluations, best {rep['best_reward']}")
        print("  best after N evaluations: " + ", ".join(f"{k}: {v:.4f}" for k, v in rep["best_after"].items()))
        print("  CPU seconds by phase: " + ", ".join(f"{k[:-6]} {v:.1f}" for k, v in rep["cpu_s_by_phase"].items()))
        print("  env steps by phase: " + ", ".join(f"{k[:-10]} {v}" for k, v in rep["env_steps_by_phase"].items()))
    return 0


def cmd_runs(args) -> int:
    from .archive import list_runs

    runs = _archive_errors(lambda: list_runs(args.archive))
    rows = [{"run_id": r.run_id, "status": r.status, "rows": r.rows, "writer_live": r.writer_live,
             "updated_at": r.updated_at, "problem": r.problem} for r in runs]
    if args.json:
        _print_json(rows)
    else:
        for r in rows:
            live = " (writer live)" if r["writer_live"] else ""
            print(f"{r['run_id']:48s} {r['status'] or '?':10s} {r['rows']:6d} rows{live}"
                  + (f"  {r['problem']}" if r["problem"] else ""))
    return 0


def _run_flags(s) -> None:
    # Upper bounds live in RunConfig (aiea_service.config.LIMITS): a flag past one gets its reason.
    from .evolution.registry import NAMES as ALGORITHM_NAMES  # the algorithm registry (no Taichi)

    s.add_argument("--algorithm", default="aiea", help=f"{' | '.join(ALGORITHM_NAMES)} (default aiea)")
    s.add_argument("--seed", type=int, default=0, help="run seed; every evaluation derives its own (default 0)")
    s.add_argument("--pop-size", type=int, default=20, help="population per generation (default 20, the paper's)")
    s.add_argument("--max-evals", type=int, default=None, help="real evaluations (default: the task's paper budget)")
    s.add_argument("--ppo-updates", type=int, default=None, help="PPO updates per training (default: episode length)")
    s.add_argument("--ppo-envs", type=int, default=1, help="parallel copies of the body per training (default 1)")
    s.add_argument("--ppo-steps", type=int, default=128, help="steps per env per PPO update (default 128, EvoGym's)")
    s.add_argument("--eval-every", type=int, default=50,
                   help="PPO updates between deterministic evaluation episodes (default 50)")
    s.add_argument("--variant", default="paper", help="paper | code (AIEA: the authors' released code) | mutants (BO); default paper")
    s.add_argument("--run-id", default=None, help="the run's folder name (default: task-algorithm-seed-time-random)")
    s.add_argument("--ppo-engine", choices=["batched", "sb3"], default=None,
                   help="PPO learner: batched (a generation's bodies trained together) or sb3 (one by one); "
                        "default: RunConfig's (stored in the manifest; resume keeps the run's)")
    s.add_argument("--audit", default=None, help="e.g. 2,5: also train every candidate of these generations, "
                                                 "off budget, to measure the surrogate")


def _evaluator_flags(s) -> None:
    s.add_argument("--local", action="store_true", help="train and simulate in this process (no Ray)")
    s.add_argument("--ray-cpus", type=int, default=None, help="CPUs of the private local Ray instance "
                   "(default: all cores; ignored with RAY_ADDRESS or under a Ray job)")
    s.add_argument("--ppo-cpus", type=float, default=1, help="Ray CPUs per PPO training (default 1)")
    s.add_argument("--ppo-gpus", type=float, default=0, help="Ray GPUs per PPO training (default 0)")
    s.add_argument("--pool-size", type=int, default=None,
                   help="simulator actors for surrogate rollouts (default: min(8, CPUs - 1))")
    s.add_argument("--ppo-group-size", type=int, default=None,
                   help="bodies per PPO training group (one Ray task or one local batch); default: batched "
                        "engine: a generation spread evenly over the PPO slots, sb3: 1")


def _bench_ppo(args) -> int:
    if args.envs < 1 or args.updates < 1:
        raise CliError("--envs and --updates must be positive")
    if args.bodies is not None:
        return _bench_ppo_batched(args)
    from .bench import bench_ppo

    out = bench_ppo(args.task, envs=args.envs, updates=args.updates, fast=not args.stock, seed=args.seed)
    if args.json:
        _print_json(out)
    else:
        ms = out["split_ms_per_env_step"]
        print(f"{out['task']} PPO ({out['path']}), {out['envs']} env(s), {out['updates']} updates: "
              f"{out['env_steps_per_s']:.0f} env-steps/s including learning (wall {out['wall_s']:.2f} s, "
              f"cpu {out['cpu_s']:.2f} s, load {out['loadavg'][0]:.2f})")
        print(f"  ms per env step: simulator {ms['simulator']:.3f}, policy {ms['policy']:.3f}, "
              f"other {ms['other']:.3f}, training {ms['training']:.3f} ({out['train_ms_per_update']:.1f} ms/update)")
    return 0


def _bench_ppo_batched(args) -> int:
    if args.bodies < 1:
        raise CliError("--bodies must be positive")
    if args.stock:
        raise CliError("--stock is SB3's single-body path; it does not combine with --bodies")
    from .bench import bench_ppo_batched

    out = bench_ppo_batched(args.task, bodies=args.bodies, updates=args.updates, seed=args.seed, envs=args.envs)
    if args.json:
        _print_json(out)
    else:
        ms = out["split_ms_per_env_step"]
        print(f"{out['task']} PPO (batched), {out['bodies']} bodies x {out['envs']} env(s), {out['updates']} updates: "
              f"{out['env_steps_per_s']:.0f} body-steps/s including learning (wall {out['wall_s']:.2f} s, "
              f"cpu {out['cpu_s']:.2f} s, load {out['loadavg'][0]:.2f})")
        print(f"  ms per body-step: simulator {ms['simulator']:.3f}, policy {ms['policy']:.3f}, "
              f"other {ms['other']:.3f}, learner {ms['learner']:.3f} ({out['learner_ms_per_update']:.1f} ms/update)")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="aiea", description="Evolve voxel soft robots fast (AIEA over EvoGym tasks).")
    sub = p.add_subparsers(dest="command", required=True)

    s = sub.add_parser("tasks", help="list the task catalogue")
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_tasks)

    s = sub.add_parser("task-info", help="observation/action sizes of a body in a task")
    s.add_argument("task")
    s.add_argument("--body", required=True, help="BODY.json: 2-D list of voxel codes, row 0 = top")
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_task_info)

    s = sub.add_parser("replay", help="open-loop replay of action matrices (batched)")
    s.add_argument("task", nargs="?")
    s.add_argument("--body")
    s.add_argument("--actions", help="A.npy: float (T, n_actuators) in env actuator order")
    s.add_argument("--manifest", help="JSON list of {task, body, actions[, seed]}; paths relative to it")
    s.add_argument("--seed", type=int, default=None,
                   help="reset-time draws (Catcher-v0, BidirectionalWalker-v0) as after random.seed(SEED) in EvoGym")
    s.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "auto"])
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_replay)

    s = sub.add_parser("render", help="headless PNG (last frame) or GIF of an open-loop rollout")
    s.add_argument("task")
    s.add_argument("--body", required=True)
    s.add_argument("--actions", required=True)
    s.add_argument("--out", required=True)
    s.add_argument("--every", type=int, default=4, help="GIF: one frame every N steps")
    s.add_argument("--seed", type=int, default=None, help="reset-time draws, as for replay")
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_render)

    s = sub.add_parser("run", help="one evolutionary run into the archive (progress on stderr)")
    s.add_argument("--task", required=True, help="EvoGym task id, e.g. Walker-v0 (`aiea tasks` lists them)")
    _run_flags(s)
    _evaluator_flags(s)
    s.add_argument("--archive", default="aiea-runs", help="run archive folder (default ./aiea-runs)")
    s.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    s.add_argument("--json", action="store_true", help="print the final summary as JSON")
    s.set_defaults(fn=cmd_run)

    s = sub.add_parser("resume", help="resume an interrupted run from its archive folder")
    s.add_argument("run_id")
    _evaluator_flags(s)
    s.add_argument("--archive", default="aiea-runs")
    s.add_argument("--quiet", action="store_true")
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_resume)

    s = sub.add_parser("verify", help="replay every stored a* of a run and check its reward")
    s.add_argument("run_id")
    s.add_argument("--archive", default="aiea-runs")
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_verify)

    s = sub.add_parser("accuracy", help="surrogate accuracy (Kendall tau, survivors' ranks) of audited generations")
    s.add_argument("run_id")
    s.add_argument("--archive", default="aiea-runs")
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_accuracy)

    s = sub.add_parser("report", help="a run's best-so-far and its CPU time by phase")
    s.add_argument("run_id")
    s.add_argument("--archive", default="aiea-runs")
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_report)

    s = sub.add_parser("runs", help="list the runs in an archive")
    s.add_argument("--archive", default="aiea-runs")
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_runs)

    s = sub.add_parser("demo", help="replay a demo robot with a sinusoid gait and write a picture")
    s.add_argument("--task", default="Walker-v0")
    s.add_argument("--robot", default="speed_bot", choices=["speed_bot", "carry_bot"])
    s.add_argument("--steps", type=int, default=500)
    s.add_argument("--out", default="demo.gif")
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_demo)

    s = sub.add_parser("bench", help="throughput benchmarks (sim: the batched simulator; ppo: PPO training)")
    s.add_argument("what", choices=["sim", "ppo"])
    s.add_argument("--task", default="Walker-v0")
    s.add_argument("--batch", type=int, default=64, help="sim: instances stepped together")
    s.add_argument("--steps", type=int, default=200, help="sim: env steps")
    s.add_argument("--layout", default="auto", choices=["auto", "packed", "simd"],
                   help="sim: simulator layout (auto: lanes where every instance fits, else packed)")
    s.add_argument("--envs", type=int, default=1, help="ppo: envs per training")
    s.add_argument("--updates", type=int, default=20, help="ppo: timed PPO updates (after one untimed)")
    s.add_argument("--stock", action="store_true", help="ppo: SB3's stock path (fast_collect and fused_adam off)")
    s.add_argument("--bodies", type=int, default=None, help="ppo: train this many bodies together (batched PPO); "
                   "env_steps_per_s is then body-steps/s")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--threads", type=int, default=None)
    s.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "auto"])
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_bench)

    from . import cli_study

    cli_study.add_parser(sub)

    s = sub.add_parser("serve", help="the coordinator: REST API, live event streams and the dashboard")
    s.add_argument("--host", default="127.0.0.1", help="bind address (default loopback only)")
    s.add_argument("--port", type=int, default=8000, help="TCP port (default 8000; 0: any free one)")
    s.add_argument("--archive", default="aiea-runs", help="run archive folder (default ./aiea-runs)")
    s.add_argument("--max-concurrent", type=int, default=2, help="runs driven at once (default 2; the rest wait, "
                                                                  "pending)")
    s.add_argument("--ray-cpus", type=int, default=None, help="CPUs of the private local Ray instance")
    s.add_argument("--demo", action="store_true", help="launch a short demo run to watch at start")
    try:
        from api.serve import add_safety_arguments
    except ImportError:  # the coordinator's extras are missing: cmd_serve says so
        pass
    else:
        add_safety_arguments(s)
    s.set_defaults(fn=cmd_serve)
    return p


def cmd_serve(args) -> int:
    if not (0 <= args.port <= 65535) or args.max_concurrent < 1:
        raise CliError("--port must be 0-65535 and --max-concurrent >= 1")
    try:
        from api.serve import ServeError, serve
    except ImportError as exc:
        raise CliError(f"the coordinator needs fastapi and uvicorn ({exc})") from None
    if args.max_pending is not None and args.max_pending < 0:
        raise CliError("--max-pending must be >= 0")
    try:
        serve(args.host, args.port, args.archive, max_concurrent=args.max_concurrent, ray_cpus=args.ray_cpus,
              demo=args.demo, allowed_host=args.allowed_host, access_log=args.access_log,
              max_pending=args.max_pending)
    except ServeError as exc:
        raise CliError(str(exc)) from None
    return 0


def main(argv: list[str] | None = None) -> int:
    from .tasks.replay import InputError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        if args.command == "study":
            from . import cli_study

            return cli_study.run(args)
        return args.fn(args)
    except (CliError, InputError) as exc:
        print(f"aiea: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("aiea: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into head & co.
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
