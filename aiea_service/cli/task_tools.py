"""The task tools of the ``aiea`` command line: ``tasks``, ``task-info``, ``replay``, ``render``, ``demo``, ``bench``.

Each command validates its input before it imports the simulator, so bad input fails fast with one
line and exit status 2 (docs/contracts.md).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .common import CliError, print_json


def cmd_tasks(args: argparse.Namespace) -> int:
    from ..tasks import TASKS

    rows = [t.summary() for t in TASKS.values()]
    if args.json:
        print_json(rows)
    else:
        print(f"{'id':24s} {'difficulty':10s} {'max_steps':>9s} {'budget':>6s}")
        for r in rows:
            print(f"{r['id']:24s} {r['difficulty']:10s} {r['max_steps']:9d} {r['budget']:6d}")
    return 0


def cmd_task_info(args: argparse.Namespace) -> int:
    from ..body import actuator_count
    from ..tasks import get_task
    from ..tasks.replay import check_body_fits, load_body, robot_points

    spec = _task(args.task, get_task)
    body = load_body(args.body)
    check_body_fits(spec, body)
    n = robot_points(body)
    info = {"task": spec.id, "obs_dim": spec.obs_dim(n), "act_dim": actuator_count(body),
            "max_steps": spec.max_steps, "robot_points": n, "difficulty": spec.difficulty, "budget": spec.budget}
    if args.json:
        print_json(info)
    else:
        for k, v in info.items():
            print(f"{k}: {v}")
    return 0


def _task(task_id, get_task):
    try:
        return get_task(task_id)
    except KeyError as exc:
        raise CliError(str(exc)) from None


def cmd_replay(args: argparse.Namespace) -> int:
    from ..tasks.replay import load_manifest, make_case, replay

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
        print_json(results if args.manifest else results[0])
    else:
        for c, r in zip(cases, results):
            end = "terminated" if r["terminated"] else ("truncated" if r["truncated"] else "actions ended")
            print(f"{c.task.id}: return {r['return']:.4f} over {r['steps']} steps ({end}), "
                  f"final com ({r['com'][-1][0]:.3f}, {r['com'][-1][1]:.3f})")
    return 0


def cmd_render(args: argparse.Namespace) -> int:
    from ..render import render_rollout
    from ..tasks.replay import make_case

    if Path(args.out).suffix.lower() not in (".png", ".gif"):
        raise CliError(f"--out must end in .png or .gif, got {args.out}")
    case = make_case(args.task, args.body, args.actions, args.seed)
    info = render_rollout(case.task.id, case.body, case.actions, args.out, every=args.every, seed=args.seed)
    if args.json:
        print_json(info)
    else:
        print(f"wrote {info['out']} ({info['frames']} frame(s), {info['steps']} steps)")
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
    """The main job at this stage: replay EvoGym's speed_bot with a sinusoid gait and draw it."""
    from ..body import actuator_count
    from ..demo import demo_body, sine_gait
    from ..render import render_rollout
    from ..tasks.replay import make_case, replay

    if Path(args.out).suffix.lower() not in (".png", ".gif"):
        raise CliError(f"--out must end in .png or .gif, got {args.out}")
    body = demo_body(args.robot)
    case = make_case(args.task, body, sine_gait(actuator_count(body), args.steps))
    result = replay([case])[0]
    info = render_rollout(case.task.id, case.body, case.actions, args.out)
    out = {"task": case.task.id, "robot": args.robot, "return": result["return"], "steps": result["steps"],
           "final_com": result["com"][-1], "picture": info["out"]}
    if args.json:
        print_json(out)
    else:
        print(f"{args.robot} on {case.task.id}: return {out['return']:.3f} in {out['steps']} steps, "
              f"final com x {out['final_com'][0]:.3f}; picture: {info['out']}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    if args.what not in ("sim", "ppo"):
        raise CliError(f"unknown benchmark {args.what!r} (available: sim, ppo)")
    from ..tasks import get_task

    _task(args.task, get_task)
    if args.what == "ppo":
        return _bench_ppo(args)
    if args.batch < 1 or args.steps < 1:
        raise CliError("--batch and --steps must be positive")
    from ..bench import bench_sim

    out = bench_sim(args.task, args.batch, args.steps, seed=args.seed, arch=args.arch, threads=args.threads,
                    layout=args.layout)
    if args.json:
        print_json(out)
    else:
        print(f"{out['task']} batch {out['batch']} ({out['layout']}): {out['env_steps_per_s']:.0f} env-steps/s "
              f"(wall {out['wall_s']:.2f} s, cpu {out['cpu_s']:.2f} s, first step {out['compile_s']:.2f} s, "
              f"load {out['loadavg'][0]:.2f})")
    return 0


def _bench_ppo(args) -> int:
    if args.envs < 1 or args.updates < 1:
        raise CliError("--envs and --updates must be positive")
    if args.bodies is not None:
        return _bench_ppo_batched(args)
    from ..bench import bench_ppo

    out = bench_ppo(args.task, envs=args.envs, updates=args.updates, fast=not args.stock, seed=args.seed)
    if args.json:
        print_json(out)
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
    from ..bench import bench_ppo_batched

    if args.threads is not None:  # Taichi's thread count is fixed by the first simulator of the process
        from ..sim import kernels as K

        K.init(args.arch, args.threads)
    out = bench_ppo_batched(args.task, bodies=args.bodies, updates=args.updates, seed=args.seed, envs=args.envs,
                            rollout=args.rollout)
    if args.json:
        print_json(out)
    else:
        ms = out["split_ms_per_env_step"]
        print(f"{out['task']} PPO (batched, {out['rollout']} rollout), {out['bodies']} bodies x {out['envs']} env(s), {out['updates']} updates: "
              f"{out['env_steps_per_s']:.0f} body-steps/s including learning (wall {out['wall_s']:.2f} s, "
              f"cpu {out['cpu_s']:.2f} s, load {out['loadavg'][0]:.2f})")
        print(f"  ms per body-step: simulator {ms['simulator']:.3f}, policy {ms['policy']:.3f}, "
              f"other {ms['other']:.3f}, learner {ms['learner']:.3f} ({out['learner_ms_per_update']:.1f} ms/update)")
    return 0

