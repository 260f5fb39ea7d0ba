"""The report's tables from a read study (:mod:`.members`) and the pure statistics
(:mod:`.stats`): final mean/std and ranks, Wilcoxon counts, evaluations-to-target, cost,
surrogate accuracy, and everything as one JSON-ready dict (what ``report.json`` holds,
:func:`study_stats`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..evolution.accuracy import accuracy_from_rows
from .claim import claim_table
from .members import COST_FIELDS, Curves, Key, Member, StudyData, member_cost, read_study, study_budget, study_curves
from .spec import StudySpec
from .stats import (
    ALPHA,
    SIGNS,
    SignedRank,
    average_ranks,
    confidence_band,
    evaluations_to_reach,
    final_values,
    mean_curve,
    min_max_normalise,
    sample_std,
    signed_rank_test,
    task_ranks,
)


@dataclass
class FinalCell:
    mean: float | None
    std: float | None
    n: int
    seeds: list[int]
    finals: list[float | None]
    incomplete_seeds: list[int]

    @property
    def incomplete(self) -> bool:
        return bool(self.incomplete_seeds)


def _num(x: float) -> float | None:
    return float(x) if x is not None and np.isfinite(x) else None


def final_cells(curves: Curves) -> dict[Key, FinalCell]:
    """Mean and sample std of the members' finals per (task, algorithm) (Tables I-III cells)."""
    out = {}
    for key, arr in curves.items():
        f = final_values(arr) if len(arr) else np.zeros(0)
        ok = f[np.isfinite(f)]
        out[key] = FinalCell(_num(ok.mean()) if len(ok) else None, sample_std(ok) if len(ok) else None, len(ok),
                             list(curves.seeds[key]), [_num(v) for v in f], list(curves.incomplete[key]))
    return out


def final_table(spec: StudySpec, curves: Curves) -> dict:
    """Final mean/std per task x algorithm, per-task ranks, average ranks and each task's best."""
    cells = final_cells(curves)
    means = {t: {a: cells[(t, a)].mean for a in spec.algorithms} for t in spec.tasks}
    ranks = {t: task_ranks(means[t]) for t in spec.tasks}
    best = {t: sorted(a for a, r in ranks[t].items() if r == min(ranks[t].values())) for t in spec.tasks}
    return {"cells": cells, "ranks": ranks, "average_rank": average_ranks(means), "best": best}


def _finals_by_seed(curves: Curves, key: Key) -> dict[int, float]:
    arr = curves.get(key)
    if arr is None or not len(arr):
        return {}
    return dict(zip(curves.seeds[key], final_values(arr).tolist()))


def _paired(curves: Curves, task: str, a: str, b: str) -> tuple[list[int], np.ndarray, np.ndarray]:
    fa, fb = _finals_by_seed(curves, (task, a)), _finals_by_seed(curves, (task, b))
    seeds = [s for s in fa if s in fb]
    return seeds, np.array([fa[s] for s in seeds]), np.array([fb[s] for s in seeds])


def wilcoxon_table(spec: StudySpec, curves: Curves, alpha: float = ALPHA) -> dict:
    """Baseline vs every other algorithm: per task (paired by seed), +/≈/− counts, and a pooled test.

    The pooled test pairs every (task, seed) on rewards min-max normalised per task over all of
    that task's members, so tasks with large rewards do not dominate.
    """
    base = spec.baseline
    others = [a for a in spec.algorithms if a != base]
    per_task: dict[Key, SignedRank] = {}
    counts = {a: dict.fromkeys(SIGNS, 0) for a in others}
    norm = _normalised_finals(spec, curves)
    pooled: dict[str, SignedRank] = {}
    if base not in spec.algorithms:
        return {"baseline": base, "alpha": alpha, "per_task": per_task, "counts": counts, "pooled": pooled}
    for a in others:
        pb, po = [], []
        for t in spec.tasks:
            seeds, b, o = _paired(curves, t, base, a)
            if not seeds:
                continue
            res = signed_rank_test(b, o, alpha)
            per_task[(t, a)] = res
            counts[a][res.sign] += 1
            pb += [norm[(t, base)][s] for s in seeds]
            po += [norm[(t, a)][s] for s in seeds]
        if pb:
            pooled[a] = signed_rank_test(pb, po, alpha)
    return {"baseline": base, "alpha": alpha, "per_task": per_task, "counts": counts, "pooled": pooled}


def _normalised_finals(spec: StudySpec, curves: Curves) -> dict[Key, dict[int, float]]:
    out = {}
    for t in spec.tasks:
        finals = {a: _finals_by_seed(curves, (t, a)) for a in spec.algorithms}
        flat = [(a, s, v) for a, fs in finals.items() for s, v in fs.items()]
        scaled = min_max_normalise(np.array([v for _, _, v in flat])) if flat else []
        for a in spec.algorithms:
            out[(t, a)] = {}
        for (a, s, _), v in zip(flat, scaled):
            out[(t, a)][s] = float(v)
    return out


def evaluations_to_target(spec: StudySpec, curves: Curves) -> dict[str, dict]:
    """Per task: the target algorithm's final mean, and per algorithm the evaluations its mean curve
    needs to reach it and the ratio to the target algorithm's own (the paper's "saves about half")."""
    cells = final_cells(curves)
    out = {}
    for t in spec.tasks:
        tcell = cells.get((t, spec.target))
        target = tcell.mean if tcell else None
        n = {a: evaluations_to_reach(mean_curve(curves[(t, a)]), target) if len(curves[(t, a)]) else None
             for a in spec.algorithms}
        own = n.get(spec.target)
        ratio = {a: (n[a] / own if n[a] is not None and own else None) for a in spec.algorithms}
        out[t] = {"target_algorithm": spec.target, "target": target, "budget": study_budget(spec, t),
                  "evaluations": n, "ratio": ratio}
    return out


# --------------------------------------------------------------------------- cost


def _mean_cost(members: list[Member], costs: Mapping[str, dict[str, float]]) -> dict:
    done = [costs[m.run_id] for m in members if m.complete]
    mean = {f: float(np.mean([c[f] for c in done])) for f in COST_FIELDS} if done else None
    evals = sum(m.evals_used for m in members)
    per_eval = float(sum(costs[m.run_id]["cpu_s"] for m in members) / evals) if evals else None
    return {"runs": len(done), "incomplete_runs": len(members) - len(done), "mean_per_run": mean,
            "cpu_s_per_evaluation": per_eval}


def cost_table(data: StudyData) -> dict:
    """Mean cost per completed run, per algorithm and per (task, algorithm); CPU per evaluation over all.

    Unfinished runs are left out of the per-run means (they would look cheap) but counted in the
    CPU per real evaluation. Wall-clock is :func:`run_wall_seconds` of the manifest history.
    """
    spec = data.spec
    by_key = data.by_key()
    members = {m.run_id: member_cost(m) for m in data.members}
    per_alg = {a: _mean_cost([m for t in spec.tasks for m in by_key[(t, a)]], members) for a in spec.algorithms}
    per_task = {t: {a: _mean_cost(by_key[(t, a)], members) for a in spec.algorithms} for t in spec.tasks}
    return {"per_algorithm": per_alg, "per_task": per_task, "members": members}


# --------------------------------------------------------------------------- surrogate accuracy


def _mean_or_none(values: list[float]) -> float | None:
    ok = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.mean(ok)) if ok else None


EQ7_TAUS = ("tau_r_hat", "tau_error_column", "tau_error_additive")  # Eq. 7's readings on the same candidates


def surrogate_accuracy(data: StudyData) -> dict:
    """Per task, algorithm and audited generation: Kendall tau of the surrogate's score against the
    audited real reward, and the survivors' mean true rank (1 = best), each averaged over seeds.

    ``tau`` / ``survivor_rank_mean``: the member's own surrogate. ``tau_inheritance`` /
    ``tau_rf`` (and ``rank_inheritance`` / ``rank_rf``): action inheritance and the RFEA forest on
    the SAME candidates (AIEA members audited with the forest's score stored); an RFEA member's
    ``tau_rf`` is over its own offspring, a different candidate set.

    Only members with surrogate scores joined to audit rows contribute (aiea, aiea-noe, aieac, rfea).
    """
    out: dict[str, dict[str, list[dict]]] = {}
    audited_members = 0
    keys = ("tau", "rank", "tau_inheritance", "tau_rf", "rank_inheritance", "rank_rf", *EQ7_TAUS)

    def mean_rank(ranks):
        return float(np.mean(ranks)) if ranks else None

    for (t, a), ms in data.by_key().items():
        gens: dict[int, dict[str, list]] = {}
        for m in ms:
            if any(r["kind"] == "audit" for r in m.rows):
                audited_members += 1
            for g in accuracy_from_rows(m.rows, a):
                e = gens.setdefault(g.generation, {k: [] for k in (*keys, "candidates", "seeds")})
                e["tau"].append(g.tau)
                e["rank"].append(mean_rank(g.survivor_true_ranks))
                e["tau_inheritance"].append(g.tau_inheritance)
                e["tau_rf"].append(g.tau_rf)
                e["rank_inheritance"].append(mean_rank(g.survivor_rank_inheritance))
                e["rank_rf"].append(mean_rank(g.survivor_rank_rf))
                for k in EQ7_TAUS:
                    e[k].append(getattr(g, k))
                e["candidates"].append(g.candidates)
                e["seeds"].append(m.seed)
        if gens:
            out.setdefault(t, {})[a] = [
                {"generation": g, "seeds": e["seeds"], "candidates": e["candidates"], "tau": e["tau"],
                 "tau_mean": _mean_or_none(e["tau"]), "survivor_rank_mean": _mean_or_none(e["rank"]),
                 "survivor_ranks": e["rank"],
                 "tau_inheritance": e["tau_inheritance"], "tau_rf": e["tau_rf"],
                 "tau_inheritance_mean": _mean_or_none(e["tau_inheritance"]),
                 "tau_rf_mean": _mean_or_none(e["tau_rf"]),
                 "rank_inheritance_mean": _mean_or_none(e["rank_inheritance"]),
                 "rank_rf_mean": _mean_or_none(e["rank_rf"]),
                 **{k: e[k] for k in EQ7_TAUS}, **{f"{k}_mean": _mean_or_none(e[k]) for k in EQ7_TAUS}}
                for g, e in sorted(gens.items())]
    return {"audited_members": audited_members, "per_task": out}


# --------------------------------------------------------------------------- everything, as JSON


def _clean(x: Any) -> Any:
    """JSON-ready: NaN/inf -> None, numpy -> Python, tuple keys -> "task|algorithm"."""
    if isinstance(x, dict):
        return {("|".join(k) if isinstance(k, tuple) else str(k)): _clean(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, SignedRank):
        return _clean(asdict(x))
    if isinstance(x, FinalCell):
        return _clean(asdict(x) | {"incomplete": x.incomplete})
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def settings(spec: StudySpec) -> dict:
    """The study's shared settings, with each task's budget and PPO updates resolved."""
    per_task = {}
    for t in spec.tasks:
        cfg = spec.config(t, spec.algorithms[0], spec.seeds[0])
        per_task[t] = {"budget": cfg.budget(), "ppo_updates": cfg.updates()}
    return {"name": spec.name, "tasks": list(spec.tasks), "algorithms": list(spec.algorithms),
            "seeds": list(spec.seeds), "baseline": spec.baseline, "target": spec.target,
            "pop_size": spec.pop_size, "max_evals": spec.max_evals, "ppo_updates": spec.ppo_updates,
            "ppo_envs": spec.ppo_envs, "ppo_steps": spec.ppo_steps, "audit": list(spec.audit),
            "ppo_engine": spec.ppo_engine, "ppo_flavor": spec.ppo_flavor, "error_reading": spec.error_reading,
            "algorithm_seeds": {a: list(spec.seeds_of(a)) for a in spec.algorithms},
            "audit_seeds": None if spec.audit_seeds is None else {a: list(v) for a, v in spec.audit_seeds.items()},
            "notes": spec.notes, "per_task": per_task}


def members_summary(data: StudyData) -> dict:
    """Which members are completed, running, interrupted, failed, missing or skipped."""
    rows = [{"run_id": m.run_id, "task": m.task, "algorithm": m.algorithm, "seed": m.seed, "status": m.state,
             "evals_used": m.evals_used, "budget": m.budget, "final": _num(m.final),
             "code_version": m.manifest.code_version} for m in data.members]
    total = len(data.spec.members())
    completed = [r["run_id"] for r in rows if r["status"] == "completed"]
    return {"total": total, "completed": completed, "not_completed": [r for r in rows if r["run_id"] not in completed],
            "missing": list(data.missing), "skipped": dict(data.skipped), "members": rows,
            "code_versions": sorted({m.manifest.code_version for m in data.members})}


def curve_bands(spec: StudySpec, curves: Curves) -> dict[str, dict[str, dict]]:
    """Per task and algorithm: mean curve and its 95 % band (what the curve figures draw)."""
    out: dict[str, dict[str, dict]] = {}
    for t in spec.tasks:
        out[t] = {}
        for a in spec.algorithms:
            arr = curves[(t, a)]
            if not len(arr):
                continue
            m, lo, hi = confidence_band(arr)
            out[t][a] = {"seeds": curves.seeds[(t, a)], "incomplete_seeds": curves.incomplete[(t, a)], "mean": m,
                         "low": lo, "high": hi}
    return out


def study_stats(spec: StudySpec, root: str | Path, alpha: float = ALPHA, data: StudyData | None = None) -> dict:
    """Every number of the report as one JSON-ready dict (``report.json``)."""
    data = data or read_study(spec, root)
    curves = study_curves(spec, data=data)
    finals = final_table(spec, curves)
    return _clean({
        "settings": settings(spec),
        "members": members_summary(data),
        "curves": curve_bands(spec, curves),
        "finals": {"cells": finals["cells"], "ranks": finals["ranks"], "average_rank": finals["average_rank"],
                   "best": finals["best"]},
        "wilcoxon": wilcoxon_table(spec, curves, alpha),
        "evaluations_to_target": evaluations_to_target(spec, curves),
        "cost": cost_table(data),
        "accuracy": surrogate_accuracy(data),
        "claim": claim_table(spec, data, alpha),
    })
