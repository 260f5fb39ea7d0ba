"""The ``aiea`` argument parser: every command, its flags and its help (docs/contracts.md).

Building it imports no heavy library: the commands import what they need when they run.
"""

from __future__ import annotations

import argparse

from . import export, study
from .run_commands import cmd_accuracy, cmd_report, cmd_resume, cmd_run, cmd_runs, cmd_verify
from .serve import cmd_serve
from .task_tools import cmd_bench, cmd_demo, cmd_render, cmd_replay, cmd_task_info, cmd_tasks


def _run_flags(s) -> None:
    """RunConfig's fields as flags (cli/config_flags.py derives them from the model), and the few
    spelled here: the preset, the algorithm in any case, the audit list."""
    from ..config import RunConfig
    from ..evolution.registry import names  # the algorithm registry (no Taichi), read as the parser is built
    from .config_flags import add_config_flags

    s.add_argument("--algorithm", default="aiea", help=f"{' | '.join(names())} (any case; default aiea)")
    s.add_argument("--preset", default=None, choices=["quick", "paper"],
                   help="quick: population 8, 16 evaluations of 20 updates, generation 1 audited (minutes); "
                        "paper (the default): the paper's settings (about an hour of CPU on Walker-v0); "
                        "flags given override it")
    s.add_argument("--audit", default=None, help="e.g. 2,5: also train every candidate of these generations, "
                                                 "off budget, to measure the surrogate")
    add_config_flags(s, RunConfig)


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


def _run_reader(sub, name: str, help: str, fn) -> None:
    """A command that reads one stored run: RUN_ID [--archive DIR] [--json]."""
    s = sub.add_parser(name, help=help)
    s.add_argument("run_id")
    s.add_argument("--archive", default="aiea-runs")
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=fn)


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

    _run_reader(sub, "verify", "replay every stored a* of a run and check its reward", cmd_verify)
    _run_reader(sub, "accuracy", "surrogate accuracy (Kendall tau, survivors' ranks) of audited generations",
                cmd_accuracy)
    _run_reader(sub, "report", "a run's best-so-far and its CPU time by phase", cmd_report)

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
    s.add_argument("--rollout", choices=["kernel", "numpy"], default="kernel",
                   help="ppo --bodies: rollout collection (default kernel, new runs' default; numpy: the Python "
                        "step loop)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--threads", type=int, default=None)
    s.add_argument("--arch", default="cpu", choices=["cpu", "cuda", "auto"])
    s.add_argument("--json", action="store_true")
    s.set_defaults(fn=cmd_bench)

    export.add_parser(sub)
    study.add_parser(sub)

    s = sub.add_parser("serve", help="the coordinator: REST API, live event streams and the dashboard")
    try:
        from api.settings import add_arguments  # the flags of api.settings.Settings, shared with python -m api.serve
    except ImportError:  # the coordinator's extras are missing: cmd_serve says so
        pass
    else:
        add_arguments(s)
    s.set_defaults(fn=cmd_serve)
    return p

