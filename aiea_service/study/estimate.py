"""What a study costs: every member's trainings, grouped as its evaluator groups them, priced per update.

Under the batched PPO engine a generation's trainings are one group (on a machine whose PPO
slots hold one training at a time; ``slots`` > 1 splits it evenly, as the evaluator does), and
the cost of one update per body falls with the group's size: part of an update is per body
(simulating it, its gradient), part is per group (the Python step loop, kernel launches, the
optimizer's call overhead). The model is ``seconds per body per update = a + b / G``, fitted to
short ``aiea bench ppo --bodies G`` runs (:meth:`UpdateCost.fit`). Under ``sb3`` every body
trains alone: one flat cost per update.

Group sizes follow the algorithms' own rules, replayed without training: generation 0 trains
the population; AIEA and AIEA-noE train k = min(N_max - N_cur, max(1, ceil(lambda N))) per
generation, lambda = 0.6 (1 - N_cur / N_max), shrinking as the budget is used; GA, GAC and
RFEA train the children that replace all but the survivors; BO a batch of N. An audited
generation also trains all its candidates off budget (2N for the AIEA family, twice the
children for RFEA), in one more group.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..evolution.aiea import n_selected
from ..evolution.ga import survivors
from ..evolution.registry import names
from .spec import SURROGATE_ALGORITHMS, StudySpec

INHERITANCE = names("scored_by_inheritance")  # aiea, aiea-noe, aieac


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


def generation_groups(algorithm: str, pop_size: int, budget: int, audit: tuple[int, ...] = ()) -> list[tuple[int, bool]]:
    """``(trainings, audit?)`` of each evaluate call of one run, in order, by the algorithm's rules."""
    out = [(min(pop_size, budget), False)]  # generation 0: the random initial population
    used, gen = out[0][0], 0
    while used < budget:
        gen += 1
        if algorithm in INHERITANCE:
            k, candidates = n_selected(pop_size, used, budget), 2 * pop_size
        elif algorithm == "bo":
            k = min(pop_size, budget - used)
            candidates = k
        else:  # ga, gac, rfea: children replace all but the survivors
            k = min(pop_size - survivors(pop_size, used, budget), budget - used)
            candidates = 2 * k if algorithm == "rfea" else k
        out.append((k, False))
        if gen in audit and algorithm in SURROGATE_ALGORITHMS:
            out.append((candidates, True))
        used += k
    return out


def split(n: int, slots: int) -> list[int]:
    """The evaluator's split of n trainings over ``slots``: ceil(n / slots) groups, sizes even."""
    g = max(1, math.ceil(n / max(1, slots)))
    parts = math.ceil(n / g)
    return [n // parts + (1 if i < n % parts else 0) for i in range(parts)]


def estimate_study(spec: StudySpec, cost: UpdateCost | float, overhead_s: float = 2.0, cores: int = 1,
                   slots: int = 1) -> dict:
    """CPU-hours and wall-clock of a study's trainings.

    ``cost``: an :class:`UpdateCost` (batched) or flat seconds per update (sb3: every group is one
    body). A training also runs its evaluation episodes (every ``eval_every`` updates and at the
    last, one episode of at most the task's length), priced per body-step like its updates (an
    upper bound: they do not learn), plus ``overhead_s``. Wall-clock: ``concurrent`` members at
    once over ``cores`` (each member's groups one after the other), never less than the longest
    member. Surrogate rollouts and the forest come on top (a few % of AIEA's PPO time).
    """
    from ..config import RunConfig
    from ..tasks import get_task

    engine = spec.ppo_engine or RunConfig.model_fields["ppo_engine"].default
    if not isinstance(cost, UpdateCost):
        cost = UpdateCost(float(cost))
    if engine == "sb3":
        cost = UpdateCost(cost.per_body(1))  # one body per group: the single-body cost
    per_task, per_algorithm = {}, {}
    total_s, trainings, longest_s = 0.0, 0, 0.0
    for t in spec.tasks:
        task = get_task(t)
        budget = spec.max_evals or task.budget
        updates = spec.ppo_updates or task.max_steps
        every = min(spec.eval_every, updates)
        eval_steps = (updates // every + (1 if updates % every else 0)) * task.max_steps
        per_update_steps = spec.ppo_steps * spec.ppo_envs
        n_task, s_task = 0, 0.0
        for a in spec.algorithms:
            member_s, n = 0.0, 0
            for size, _ in generation_groups(a, spec.pop_size, budget, spec.audit):
                for g in ([1] * size if engine == "sb3" else split(size, slots)):
                    s_body = cost.per_body(g) * (spec.ppo_envs * updates + eval_steps / per_update_steps)
                    member_s += g * (s_body + overhead_s)
                    n += g
            longest_s = max(longest_s, member_s)
            n_task += n * len(spec.seeds)
            s_task += member_s * len(spec.seeds)
            pa = per_algorithm.setdefault(a, {"trainings": 0, "cpu_h": 0.0})
            pa["trainings"] += n * len(spec.seeds)
            pa["cpu_h"] += member_s * len(spec.seeds) / 3600
        per_task[t] = {"trainings": n_task, "updates": updates, "cpu_h": s_task / 3600}
        total_s += s_task
        trainings += n_task
    parallel = max(1, min(cores, spec.concurrent))
    wall_s = max(total_s / parallel, longest_s)
    return {"trainings": trainings, "cpu_hours": total_s / 3600, "wall_hours": wall_s / 3600, "cores": cores,
            "parallel": parallel, "engine": engine, "update_cost": cost.to_json(),
            "seconds_per_update": cost.per_body(1), "overhead_s": overhead_s, "longest_member_h": longest_s / 3600,
            "per_task": per_task, "per_algorithm": per_algorithm}
