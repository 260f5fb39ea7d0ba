"""The ``aiea`` command line (contract in design.md).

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
    if args.what != "sim":
        raise CliError(f"unknown benchmark {args.what!r} (available: sim)")
    from .tasks import get_task

    _task(args.task, get_task)
    if args.batch < 1 or args.steps < 1:
        raise CliError("--batch and --steps must be positive")
    from .bench import bench_sim

    out = bench_sim(args.task, args.batch, args.steps, seed=args.seed, arch=args.arch, threads=args.threads)
    if args.json:
        _print_json(out)
    else:
        print(f"{out['task']} batch {out['batch']}: {out['env_steps_per_s']:.0f} env-steps/s "
              f"(wall {out['wall_s']:.2f} s, cpu {out['cpu_s']:.2f} s, first step {out['compile_s']:.2f} s, "
              f"load {out['loadavg'][0]:.2f})")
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

    s = sub.add_parser("demo", help="replay a demo robot with a sinusoid gait and write a picture")
    s.add_argument("--task", default="Walker-v0")
    s.add_argument("--robot", default="speed_bot", choices=["speed_bot", "carry_bot"])
    s.add_argument("--steps", type=int, default=500)
    s.add_argument("--out", default="demo.gif")
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_demo)

    s = sub.add_parser("bench", help="throughput benchmarks")
    s.add_argument("what", choices=["sim"])
    s.add_argument("--task", default="Walker-v0")
    s.add_argument("--batch", type=int, default=64)
    s.add_argument("--steps", type=int, default=200)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--threads", type=int, default=None)
    s.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "auto"])
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_bench)
    return p


def main(argv: list[str] | None = None) -> int:
    from .tasks.replay import InputError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.fn(args)
    except (CliError, InputError) as exc:
        print(f"aiea: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("aiea: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
