"""The report's statistics of the paper's claim (issue 28, item 5), per task: the baseline (AIEA)
against every other algorithm on per-seed finals, and "half the computing cost" as time to a
stated target treated as censored data (:mod:`.survival` has the arithmetic).

- **Finals**: every seed's final of every algorithm; Wilcoxon rank-sum (the paper's Table IV),
  signed-rank paired by seed (the same seed gives both algorithms the same initial population),
  the mean paired difference and Cliff's delta, each with a 95 % bootstrap interval.
- **Target**: the target algorithm's (GA's) *median* final over its seeds, stated in the report.
- **Evaluations to target** per seed: the first real evaluation whose best-so-far reaches the
  target; a seed that never does is censored at its last evaluation. Kaplan-Meier per
  algorithm, its median, the log-rank test against the baseline.
- **CPU to target** per seed: the CPU seconds the run had actually paid when it got there, the
  cost rows summed in order (each training's group share, the a* recording, and the surrogate
  and error-estimation CPU of every generation up to that evaluation's), never an average per
  evaluation times a count. Censored as above; Kaplan-Meier and log-rank likewise.
"""

from __future__ import annotations

import numpy as np

from .members import Member, StudyData
from .spec import StudySpec
from .stats import ALPHA, signed_rank_test
from .survival import cumulative, delta_effect, kaplan_meier, log_rank, paired_effect, rank_sum_test, time_to_target

TRAINING_CPU = ("ppo_cpu_s", "record_cpu_s")
SCORING_CPU = ("surrogate_cpu_s", "error_cpu_s")


def cpu_paid(member: Member) -> list[float]:
    """Cumulative CPU seconds after each budgeted real evaluation (eval-id order): trainings so
    far plus the scoring (surrogate, error estimation) of every generation up to this one's."""
    real = sorted((r for r in member.rows if r["kind"] == "real"), key=lambda r: r["eval_id"])
    scoring: dict[int, float] = {}
    for r in member.rows:
        if r["kind"] == "surrogate":
            scoring[r["generation"]] = scoring.get(r["generation"], 0.0) + sum(r.get(k) or 0.0 for k in SCORING_CPU)
    train = cumulative([sum(r.get(k) or 0.0 for k in TRAINING_CPU) for r in real])
    return [t + sum(v for g, v in scoring.items() if g <= r["generation"]) for t, r in zip(train, real)]


def _survival(members: list[Member], target: float, cpu: bool) -> dict:
    per_seed = {}
    for m in members:
        cost = cpu_paid(m) if cpu else None
        t, hit = time_to_target(m.curve, target, n_done=m.evals_used, cost=cost)
        per_seed[m.seed] = {"time": t, "reached": hit}
    times = [v["time"] for v in per_seed.values()]
    events = [v["reached"] for v in per_seed.values()]
    km = kaplan_meier(times, events)
    return {"per_seed": per_seed, "kaplan_meier": km.to_json(), "reached": int(sum(events)), "n": len(events)}


def claim_table(spec: StudySpec, data: StudyData, alpha: float = ALPHA) -> dict:
    by_key = data.by_key()
    out = {}
    for t in spec.tasks:
        finals = {a: {m.seed: m.final for m in by_key[(t, a)]} for a in spec.algorithms}
        tgt = [v for v in finals.get(spec.target, {}).values() if np.isfinite(v)]
        target = float(np.median(tgt)) if tgt else None
        task: dict = {"target_algorithm": spec.target, "target": target,
                      "target_rule": f"the median final of {spec.target} over its {len(tgt)} seed(s)",
                      "finals": finals, "versus": {}, "evaluations": {}, "cpu_s": {}}
        if target is not None:
            for a in spec.algorithms:
                if by_key[(t, a)]:
                    task["evaluations"][a] = _survival(by_key[(t, a)], target, cpu=False)
                    task["cpu_s"][a] = _survival(by_key[(t, a)], target, cpu=True)
        base = spec.baseline
        for a in spec.algorithms:
            if a == base or not finals.get(base) or not finals.get(a):
                continue
            seeds = [s for s in finals[base] if s in finals[a]]
            b_all, o_all = list(finals[base].values()), list(finals[a].values())
            b, o = [finals[base][s] for s in seeds], [finals[a][s] for s in seeds]
            vs = {"seeds_paired": seeds, "rank_sum": rank_sum_test(b_all, o_all).to_json(),
                  "signed_rank": signed_rank_test(b, o, alpha).to_json(),
                  "mean_paired_difference": paired_effect(b, o).to_json(),
                  "cliffs_delta": delta_effect(b_all, o_all).to_json()}
            for what in ("evaluations", "cpu_s"):
                sb, so = task[what].get(base), task[what].get(a)
                if sb and so:
                    tb = [v["time"] for v in sb["per_seed"].values()]
                    eb = [v["reached"] for v in sb["per_seed"].values()]
                    to = [v["time"] for v in so["per_seed"].values()]
                    eo = [v["reached"] for v in so["per_seed"].values()]
                    vs[f"log_rank_{what}"] = log_rank(tb, eb, to, eo).to_json()
            task["versus"][a] = vs
        out[t] = task
    return out
