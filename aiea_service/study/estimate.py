"""What a study costs: every member's trainings, grouped as its evaluator groups them, priced per update.

Under the batched PPO engine a generation's trainings are one group (on a machine whose PPO
slots hold one training at a time; ``slots`` > 1 splits it evenly, as the evaluator does), and
the cost of one update per body falls with the group's size: part of an update is per body
(simulating it, its gradient), part is per group (the Python step loop, kernel launches, the
optimizer's call overhead). The model is ``seconds per body per update = a + b / G``, fitted to
short ``aiea bench ppo --bodies G`` runs (:meth:`UpdateCost.fit`). Under ``sb3`` every body
trains alone: one flat cost per update.

Group sizes are the algorithms' own, replayed without training: generation 0 trains the
population; every later generation trains what the registry entry's ``plan`` says its ``ask``
selects (AIEA: k = min(N_max - N_cur, max(1, ceil(lambda N))), lambda = 0.6 (1 - N_cur / N_max),
shrinking as the budget is used; GA, GAC and RFEA: the children that replace all but the
survivors; BO: a batch of N). An audited generation of an algorithm with a model also trains
all its candidates off budget (``plan``'s candidates: 2N for the AIEA family, twice the children
for RFEA), in one more group.
"""

from __future__ import annotations

import json
import math
import os
import platform
import time
from dataclasses import dataclass
from pathlib import Path

from ..evolution import registry
from .spec import StudySpec


@dataclass(frozen=True)
class UpdateCost:
    """Seconds of one PPO update (``ppo_steps`` steps at one env) per body in a group of G:
    ``per_body_s + per_group_s / G``."""

    per_body_s: float
    per_group_s: float = 0.0

    def per_body(self, group: int) -> float:
        return self.per_body_s + self.per_group_s / max(1, group)

    @classmethod
    def fit(cls, points: dict[int, float]) -> UpdateCost:
        """Least squares of ``s = a + b / G`` over measured ``{G: seconds per body per update}``
        (one point: a flat cost). Clamped at zero so a noisy fit never prices a group negatively."""
        if not points:
            raise ValueError("no measurements to fit")
        if len(points) == 1:
            return cls(float(next(iter(points.values()))))
        xs = [1.0 / g for g in points]
        ys = list(points.values())
        mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
        sxx = sum((x - mx) ** 2 for x in xs)
        b = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx if sxx else 0.0
        b = max(0.0, b)
        a = max(0.0, my - b * mx)
        return cls(a, b)

    def to_json(self) -> dict:
        return {"per_body_s": self.per_body_s, "per_group_s": self.per_group_s,
                "model": "seconds per body per update = per_body_s + per_group_s / G"}


def cost_from_rows(rows: list[dict], update_equivalents: dict[str, float]) -> tuple[UpdateCost, int]:
    """The cost model fitted to trainings that ran: ``(UpdateCost, trainings used)``.

    ``rows``: real rows with ``ppo_cpu_s``, ``record_cpu_s`` (a training's CPU and its a*
    recording), ``run_id`` and ``task_id`` (one Ray task = one training group, so G = the rows
    sharing both; rows without a task id, an in-process run's, group by generation).
    ``update_equivalents``: per run id, a training's updates plus its evaluation episodes' steps
    in updates, as :func:`estimate_study` prices them (rows of other runs are left out). Each G's
    mean per body per update, then :meth:`UpdateCost.fit`."""
    def group(r: dict) -> tuple:
        return r["run_id"], r.get("task_id") or f"generation {r.get('generation')}"

    ok = [r for r in rows if r.get("kind") == "real" and r.get("status") == "ok" and r.get("ppo_cpu_s")
          and r.get("run_id") in update_equivalents]
    sizes: dict[tuple, int] = {}
    for r in ok:
        sizes[group(r)] = sizes.get(group(r), 0) + 1
    by_g: dict[int, list[float]] = {}
    for r in ok:
        cpu = float(r["ppo_cpu_s"]) + float(r.get("record_cpu_s") or 0.0)
        by_g.setdefault(sizes[group(r)], []).append(cpu / update_equivalents[r["run_id"]])
    if not by_g:
        raise ValueError("no finished real training of the study's members among the rows")
    return UpdateCost.fit({g: sum(v) / len(v) for g, v in sorted(by_g.items())}), len(ok)


def generation_groups(algorithm: str, pop_size: int, budget: int, audit: tuple[int, ...] = (),
                      variant: str = "paper") -> list[tuple[int, bool]]:
    """``(trainings, audit?)`` of each evaluate call of one run, in order: generation 0 (the run
    loop's random population), then the registry entry's ``plan`` of each generation."""
    entry = registry.get(algorithm)
    out = [(min(pop_size, budget), False)]  # generation 0: the random initial population
    used, gen = out[0][0], 0
    while used < budget:
        gen += 1
        k, candidates = entry.plan(pop_size, used, budget, variant)
        if k < 1:  # the run loop refuses such a generation too: it would never end
            raise ValueError(f"{algorithm}'s plan trains nothing in generation {gen} ({used}/{budget} used)")
        out.append((k, False))
        if gen in audit and entry.uses_surrogate:
            out.append((candidates, True))
        used += k
    return out


def split(n: int, slots: int) -> list[int]:
    """The evaluator's split of n trainings over ``slots``: ceil(n / slots) groups, sizes even."""
    g = max(1, math.ceil(n / max(1, slots)))
    parts = math.ceil(n / g)
    return [n // parts + (1 if i < n % parts else 0) for i in range(parts)]


def rollout_steps(algorithm: str, pop_size: int, budget: int, max_steps: int, audit: tuple[int, ...] = (),
                  variant: str = "paper") -> int:
    """Body-steps of a run's open-loop rollouts (the AIEA family's surrogate): each generation after
    the first replays 2N candidates' inherited a* (up to an episode each), and each really evaluated
    design matched once gets its error estimate (Eq. 7: one replay per actuator column and one
    reference; ~8 for a random 5x5 body). Other algorithms' surrogates do not simulate."""
    if not registry.get(algorithm).scored_by_inheritance:
        return 0
    groups = generation_groups(algorithm, pop_size, budget, audit, variant)
    generations = sum(1 for _, audited in groups if not audited) - 1
    return generations * 2 * pop_size * max_steps + budget * ERROR_REPLAYS * max_steps


ERROR_REPLAYS = 8  # error-estimation replays per real design (measured: 4,400 body-steps per eval on Walker-v0)


def estimate_study(spec: StudySpec, cost: UpdateCost | float, overhead_s: float = 2.0, cores: int = 1,
                   slots: int = 1, rollout_s_per_step: float = 0.0, startup_s: float = 0.0,
                   seeds: tuple[int, ...] | None = None, variant: str = "paper") -> dict:
    """CPU-hours and wall-clock of a study's trainings.

    ``cost``: an :class:`UpdateCost` (batched) or flat seconds per update (sb3: every group is one
    body). A training also runs its evaluation episodes (every ``eval_every`` updates and at the
    last, one episode of at most the task's length), priced per body-step like its updates (an
    upper bound: they do not learn), plus ``overhead_s``. Wall-clock: ``concurrent`` members at
    once over ``cores`` (each member's groups one after the other), never less than the longest
    member. Surrogate rollouts and the forest come on top (a few % of AIEA's PPO time). Members
    are the study's own (``StudySpec.seeds_of``, ``audited``); ``seeds``: only those (a shard);
    ``variant``: the members' RunConfig.variant (a study's members run the default, ``paper``;
    :func:`estimate_run` passes its run's).
    """
    from ..config import RunConfig
    from ..tasks import get_task

    engine = spec.ppo_engine or RunConfig.model_fields["ppo_engine"].default
    if not isinstance(cost, UpdateCost):
        cost = UpdateCost(float(cost))
    if engine == "sb3":
        cost = UpdateCost(cost.per_body(1))  # one body per group: the single-body cost
    per_task, per_algorithm = {}, {}
    total_s, trainings, longest_s, extra_total_s = 0.0, 0, 0.0, 0.0
    for t in spec.tasks:
        task = get_task(t)
        budget = spec.max_evals or task.budget
        updates = spec.ppo_updates or task.max_steps
        every = min(spec.eval_every, updates)
        eval_steps = (updates // every + (1 if updates % every else 0)) * task.max_steps
        per_update_steps = spec.ppo_steps * spec.ppo_envs
        n_task, s_task, extra_task = 0, 0.0, 0.0
        for a in spec.algorithms:
            pa = per_algorithm.setdefault(a, {"trainings": 0, "cpu_h": 0.0})
            for seed in spec.seeds_of(a):  # each member: its algorithm's seeds, audits where it is audited
                if seeds is not None and seed not in seeds:
                    continue
                audit = spec.audit if spec.audited(a, seed) else ()
                member_s, n = 0.0, 0
                extra_s = startup_s + rollout_s_per_step * rollout_steps(a, spec.pop_size, budget, task.max_steps,
                                                                         audit, variant)
                for size, _ in generation_groups(a, spec.pop_size, budget, audit, variant):
                    for g in ([1] * size if engine == "sb3" else split(size, slots)):
                        s_body = cost.per_body(g) * (spec.ppo_envs * updates + eval_steps / per_update_steps)
                        member_s += g * (s_body + overhead_s)
                        n += g
                longest_s = max(longest_s, member_s + extra_s)
                extra_task += extra_s
                n_task += n
                s_task += member_s
                pa["trainings"] += n
                pa["cpu_h"] += (member_s + extra_s) / 3600
        # cpu_h: the trainings (what "seconds per training" divides); rollouts_cpu_h: rollouts and starts
        per_task[t] = {"trainings": n_task, "updates": updates, "cpu_h": s_task / 3600,
                       "rollouts_cpu_h": extra_task / 3600}
        total_s += s_task + extra_task
        extra_total_s += extra_task
        trainings += n_task
    parallel = max(1, min(cores, spec.concurrent))
    wall_s = max(total_s / parallel, longest_s)
    return {"trainings": trainings, "cpu_hours": total_s / 3600, "rollouts_cpu_hours": extra_total_s / 3600,
            "wall_hours": wall_s / 3600, "cores": cores, "parallel": parallel, "engine": engine, "update_cost": cost.to_json(),
            "seconds_per_update": cost.per_body(1), "overhead_s": overhead_s, "longest_member_h": longest_s / 3600,
            "per_task": per_task, "per_algorithm": per_algorithm}


# --------------------------------------------------------------------------- the cost model's figures

# Reference figures: ``aiea study estimate --measure`` on a 2-vCPU x86 VM (CPU seconds, other
# processes running beside it), 3 timed updates per point. The batched engine's fit over
# G = 1 and 12; sb3: one body at one env. A machine that measured itself uses its own
# (:func:`default_cost`); the estimate says which it used.
# "batched" is the batched engine with its default kernel rollout (``RunConfig.ppo_rollout``),
# "batched-numpy" the same learner with the Python step loop (cost_key).
REFERENCE_COST = {"batched": UpdateCost(0.0160, 0.049), "batched-numpy": UpdateCost(0.0128, 0.176),
                  "sb3": UpdateCost(0.19)}
REFERENCE_OVERHEAD_S = {"batched": 0.25, "batched-numpy": 0.25, "sb3": 2.0}  # per training: setup, the best policy's zip


def cost_key(engine: str, rollout: str | None = None) -> str:
    """The cost model's name for an engine and rollout collection (None: RunConfig's default)."""
    return "batched-numpy" if engine == "batched" and rollout == "numpy" else engine
REFERENCE_ROLLOUT_S = 1.4e-4  # CPU s per body-step of batched open-loop replays (Walker-v0, batches of 8-16)
REFERENCE_STARTUP_S = 5.0  # a run's start: imports, Taichi kernels (loaded from the offline cache, or compiled)


def cost_cache_path() -> Path:
    """Where ``--measure`` keeps this machine's figures (``$XDG_CACHE_HOME/aiea-service``, else ~/.cache)."""
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "aiea-service" / "update-cost.json"


def _machine() -> str:
    return f"{platform.node()}/{os.cpu_count()}cpu/{platform.machine()}"


def store_cost(engine: str, cost: UpdateCost) -> Path:
    """Keep a measured cost model for this machine and engine (read back by :func:`default_cost`)."""
    path = cost_cache_path()
    try:
        known = json.loads(path.read_text())
    except (OSError, ValueError):
        known = {}
    known[f"{_machine()}/{engine}"] = {"per_body_s": cost.per_body_s, "per_group_s": cost.per_group_s,
                                       "measured_at": time.strftime("%Y-%m-%dT%H:%M:%S")}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(known, indent=2))
    tmp.replace(path)
    return path


def default_cost(engine: str) -> tuple[UpdateCost, str]:
    """(cost model, where it came from): this machine's measurement if it made one, else the reference."""
    try:
        mine = json.loads(cost_cache_path().read_text()).get(f"{_machine()}/{engine}")
    except (OSError, ValueError, AttributeError):
        mine = None
    if isinstance(mine, dict) and isinstance(mine.get("per_body_s"), int | float):
        return (UpdateCost(float(mine["per_body_s"]), float(mine.get("per_group_s") or 0.0)),
                f"this machine's measurement of {mine.get('measured_at', '?')}")
    return REFERENCE_COST[engine], "reference figures of a 2-vCPU machine (`aiea study estimate --measure` times this one)"


def minutes(hours: float) -> str:
    """A duration for people: '0.4 min', '12 min', '2 h 05 min' (never '0.0 h')."""
    m = hours * 60
    if m < 0.05:
        return "<0.1 min"
    if m < 10:
        return f"{m:.1f} min"
    if m < 90:
        return f"{m:.0f} min"
    return f"{int(m // 60)} h {int(round(m % 60)):02d} min"


def run_as_study(config) -> StudySpec:
    """One run (a RunConfig) as a one-member study, so that one cost model prices both."""
    return StudySpec(name="run", tasks=(config.task,), algorithms=(config.algorithm,), seeds=(config.seed,),
                     pop_size=config.pop_size, max_evals=config.max_evals, ppo_updates=config.ppo_updates,
                     ppo_envs=config.ppo_envs, ppo_steps=config.ppo_steps, eval_every=config.eval_every,
                     ppo_engine=config.ppo_engine, ppo_rollout=config.ppo_rollout, audit=config.audit, concurrent=1)


def estimate_run(config, cost: UpdateCost | None = None, cores: int | None = None) -> dict:
    """What one run costs: the study estimate of a one-member study, with minutes and a line to print.

    ``cost``: default :func:`default_cost` of the run's engine (no measurement: instant)."""
    spec = run_as_study(config)
    engine = cost_key(spec.ppo_engine or "batched", spec.ppo_rollout)
    source = "given"
    if cost is None:
        cost, source = default_cost(engine)
    est = estimate_study(spec, cost, overhead_s=REFERENCE_OVERHEAD_S[engine], cores=cores or os.cpu_count() or 1,
                         rollout_s_per_step=REFERENCE_ROLLOUT_S, startup_s=REFERENCE_STARTUP_S, variant=config.variant)
    updates = est["per_task"][config.task]["updates"]
    out = {"task": config.task, "algorithm": config.algorithm, "trainings": est["trainings"], "ppo_updates": updates,
           "budget": config.budget(), "cpu_minutes": est["cpu_hours"] * 60, "wall_minutes": est["wall_hours"] * 60,
           "engine": engine, "cost_source": source, "update_cost": est["update_cost"]}
    rollouts = " and the surrogate's rollouts" if registry.get(config.algorithm).scored_by_inheritance else ""
    out["text"] = (f"~{minutes(est['cpu_hours'])} CPU, ~{minutes(est['wall_hours'])} wall: {est['trainings']} PPO "
                   f"trainings of {updates} updates{rollouts} ({engine} engine)")
    return out
