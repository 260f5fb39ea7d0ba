"""A study's numbers: best-so-far curves, final mean/std and ranks, Wilcoxon tests, evaluations-to-target,
cost and surrogate accuracy (the paper's Tables I-IV and Figs. 6-9, 13).

Two layers. Pure functions over plain arrays (:func:`best_so_far`, :func:`task_ranks`,
:func:`signed_rank_test`, :func:`evaluations_to_reach`, :func:`run_wall_seconds`, ...) hold the
arithmetic, so it can be checked against known answers. Study functions read every member once
(:func:`read_study`) and apply them; :func:`study_stats` gathers everything as one JSON-ready dict
(what ``report.json`` holds).

Conventions, chosen once here:

- A member's curve has one entry per budgeted evaluation: entry ``n-1`` is the best real reward
  after its first ``n`` real evaluations in eval-id order. Failed trainings use budget but never
  improve it; before the first success, and after the last evaluation of an unfinished run, it is NaN.
- A member's *final* is its best after the budget, or after the evaluations done so far if it is
  unfinished (then it is marked incomplete).
- The mean curve of several seeds is NaN wherever one of them is (it stops where a run stops), so
  a mean is always over the same seeds.
- Audit rows (off-budget trainings) never enter curves or finals; their CPU is reported apart.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats as sps

from ..archive import RunReader
from ..archive.errors import ArchiveError
from ..archive.manifest import TERMINAL, Manifest
from ..archive.schema import columns
from ..evolution.accuracy import accuracy_from_rows
from .spec import StudySpec, config_differences

ALPHA = 0.05
SIGNS = ("+", "≈", "−")  # baseline significantly better / no significant difference / significantly worse
CPU_PHASES = ("ppo_cpu_s", "record_cpu_s", "surrogate_cpu_s", "error_cpu_s")
_COLUMNS = columns("kind", "eval_id", "candidate_id", "generation", "status", "real_reward", "surrogate_reward",
                   "score", "selected", "matched_eval_id", "rf_score", *CPU_PHASES, "wall_s", "created_at")

Key = tuple[str, str]  # (task, algorithm)


# --------------------------------------------------------------------------- pure functions: curves


def best_so_far(rewards_in_eval_order: Sequence[float | None], budget: int) -> np.ndarray:
    """Running best of real rewards in eval-id order, ``budget`` long.

    ``None``/NaN is a failed evaluation: it spends budget without improving. Entries before the
    first success, and past the evaluations given, are NaN; rewards past the budget are ignored.
    """
    r = np.array([np.nan if v is None else v for v in list(rewards_in_eval_order)[:budget]], dtype=float)
    out = np.full(budget, np.nan)
    if len(r):
        out[:len(r)] = np.fmax.accumulate(r)
    return out


def final_values(curves: np.ndarray) -> np.ndarray:
    """Each row's last known best (the running best is monotone, so its max); NaN for a row without one."""
    curves = np.atleast_2d(np.asarray(curves, float))
    out = np.full(curves.shape[0], np.nan)
    for i, row in enumerate(curves):
        ok = row[np.isfinite(row)]
        if len(ok):
            out[i] = ok.max()
    return out


def mean_curve(curves: np.ndarray) -> np.ndarray:
    """Mean over seeds (rows) per evaluation; NaN wherever any seed has no value yet (or any more)."""
    curves = np.atleast_2d(np.asarray(curves, float))
    if curves.shape[0] == 0:
        return np.full(curves.shape[1], np.nan)
    return curves.mean(axis=0)


def confidence_band(curves: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean and a two-sided t-interval over seeds per evaluation: (mean, low, high).

    One seed has no spread to estimate: its band is the line itself (low = high = mean).
    """
    curves = np.atleast_2d(np.asarray(curves, float))
    m = mean_curve(curves)
    n = curves.shape[0]
    if n < 2:
        return m, m.copy(), m.copy()
    half = sps.t.ppf(0.5 + level / 2, n - 1) * curves.std(axis=0, ddof=1) / math.sqrt(n)
    return m, m - half, m + half


def evaluations_to_reach(mean: Sequence[float], target: float | None, rtol: float = 1e-12) -> int | None:
    """Smallest n (1-based evaluations) with ``mean[n-1] >= target``; None if it never gets there.

    A relative tolerance of 1e-12 lets the target algorithm reach its own final mean despite rounding.
    """
    if target is None or not np.isfinite(target):
        return None
    m = np.asarray(mean, float)
    hit = np.flatnonzero(np.isfinite(m) & (m >= target - rtol * max(1.0, abs(target))))
    return int(hit[0]) + 1 if len(hit) else None


# --------------------------------------------------------------------------- pure functions: ranks, tests


def _std(x: np.ndarray) -> float:
    return float(x.std(ddof=1)) if len(x) > 1 else 0.0


def task_ranks(means: Mapping[str, float | None]) -> dict[str, float]:
    """Rank algorithms on one task by mean final (1 = highest, ties share the average rank).

    Algorithms without a mean (no member yet) are left out of the ranking.
    """
    have = {a: float(v) for a, v in means.items() if v is not None and np.isfinite(v)}
    if not have:
        return {}
    ranks = sps.rankdata([-v for v in have.values()], method="average")
    return {a: float(r) for a, r in zip(have, ranks)}


def average_ranks(means_by_task: Mapping[str, Mapping[str, float | None]]) -> dict[str, float]:
    """Mean of each algorithm's per-task ranks over the tasks where it was ranked (the tables' last row)."""
    acc: dict[str, list[float]] = {}
    for means in means_by_task.values():
        for a, r in task_ranks(means).items():
            acc.setdefault(a, []).append(r)
    return {a: float(np.mean(r)) for a, r in acc.items()}


def min_attainable_p(n: int, alternative: str = "two-sided") -> float:
    """Smallest p the exact signed-rank test can give with ``n`` non-zero paired differences.

    All signs equal is the most extreme outcome, probability 2^-n per tail: 3 pairs can never go
    below 0.25 two-sided, and 0.05 needs at least 6.
    """
    if n <= 0:
        return 1.0
    return min(1.0, (2.0 if alternative == "two-sided" else 1.0) * 0.5 ** n)


@dataclass
class SignedRank:
    """One Wilcoxon signed-rank comparison of the baseline against another algorithm."""

    n: int  # pairs compared
    n_nonzero: int  # pairs with a non-zero difference (zeros are dropped, scipy's "wilcox")
    statistic: float | None
    p: float
    sign: str  # + baseline significantly higher, − significantly lower, ≈ otherwise
    method: str  # exact | permutation | asymptotic | none
    min_p: float  # smallest p attainable with n_nonzero pairs (exact two-sided)
    median_baseline: float | None
    median_other: float | None

    def to_json(self) -> dict:
        return asdict(self)


WILCOXON_METHODS = {
    "exact": "exact null distribution",
    "permutation": "all sign flips enumerated (tied |differences|)",
    "asymptotic": "normal approximation",
    "none": "no non-zero difference (p = 1)",
}
"""The null distribution a test's p comes from, as :func:`signed_rank_test` records it and the report names it."""


def wilcoxon_method(d: np.ndarray) -> str:
    """The null distribution for these non-zero differences, chosen here and passed to scipy.

    Exact when the absolute differences have no ties (the exact distribution assumes distinct
    ranks) and n <= 50; with ties, all 2^n sign flips when n <= 13 (as exact, for tied ranks);
    else the normal approximation. The label is what was run, not a guess at scipy's ``auto``.
    """
    if len(d) == 0:
        return "none"
    if len(np.unique(np.abs(d))) == len(d):
        return "exact" if len(d) <= 50 else "asymptotic"
    return "permutation" if len(d) <= 13 else "asymptotic"


def _scipy_method(method: str) -> str | sps.PermutationMethod:
    # n_resamples=inf: every one of the 2^n sign assignments, so the p is deterministic
    return sps.PermutationMethod(n_resamples=np.inf) if method == "permutation" else method


def signed_rank_test(baseline: Sequence[float], other: Sequence[float], alpha: float = ALPHA) -> SignedRank:
    """Two-sided Wilcoxon signed-rank test of paired values (same seed, or same task and seed).

    Pairs with a NaN are dropped; zero differences are dropped (scipy's ``zero_method="wilcox"``);
    no non-zero difference left means p = 1 and "≈". The sign is "+"/"−" only when p < alpha,
    by the baseline's median against the other's (the median difference if the medians tie).
    """
    b, o = np.asarray(baseline, float), np.asarray(other, float)
    keep = np.isfinite(b) & np.isfinite(o)
    b, o = b[keep], o[keep]
    d = b - o
    nz = d[d != 0]
    med_b = float(np.median(b)) if len(b) else None
    med_o = float(np.median(o)) if len(o) else None
    method = wilcoxon_method(nz)
    if method == "none":
        return SignedRank(len(d), 0, None, 1.0, "≈", method, 1.0, med_b, med_o)
    res = sps.wilcoxon(nz, zero_method="wilcox", alternative="two-sided", method=_scipy_method(method))
    p = float(res.pvalue)
    direction = np.sign(med_b - med_o) or np.sign(np.median(d))
    sign = "≈" if not p < alpha or direction == 0 else ("+" if direction > 0 else "−")
    return SignedRank(len(d), len(nz), float(res.statistic), p, sign, method, min_attainable_p(len(nz)),
                      med_b, med_o)


def min_max_normalise(values: np.ndarray) -> np.ndarray:
    """Scale to [0, 1] by the finite min and max (all equal: zeros), so tasks of any reward scale pool."""
    v = np.asarray(values, float)
    ok = v[np.isfinite(v)]
    if not len(ok) or ok.max() == ok.min():
        return np.where(np.isfinite(v), 0.0, np.nan)
    return (v - ok.min()) / (ok.max() - ok.min())


# --------------------------------------------------------------------------- pure functions: wall-clock


def _ts(value: Any) -> float:
    if isinstance(value, datetime):
        return (value if value.tzinfo else value.replace(tzinfo=UTC)).timestamp()
    return datetime.fromisoformat(str(value)).timestamp()


def run_wall_seconds(history: Sequence[Mapping[str, Any]], activity: Iterable[Any] = ()) -> float:
    """Seconds a run spent ``running``, summed over its attempts (resumes), from the manifest history.

    An attempt ends at the next terminal entry (completed/failed/cancelled). One that ended in a
    crash (the next entry is another ``running``, or none) ends at its last sign of life: the
    latest ``activity`` time (row ``created_at``, generation log) before the next attempt; the
    time the run lay dead is not counted.
    """
    times = sorted(_ts(t) for t in activity)
    events = [(e.get("status"), _ts(e["at"])) for e in history if "at" in e]
    total = 0.0
    for i, (status, start) in enumerate(events):
        if status != "running":
            continue
        nxt = events[i + 1] if i + 1 < len(events) else None
        if nxt is not None and nxt[0] in TERMINAL:
            end = nxt[1]
        else:
            stop = nxt[1] if nxt is not None else math.inf
            inside = [t for t in times if start <= t < stop]
            end = inside[-1] if inside else start
        total += max(0.0, end - start)
    return total


# --------------------------------------------------------------------------- reading a study


@dataclass
class Member:
    """One member run as the statistics need it (rows without bodies and a*)."""

    task: str
    algorithm: str
    seed: int
    run_id: str
    status: str
    writer_live: bool
    budget: int
    rows: list[dict]
    manifest: Manifest
    curve: np.ndarray = field(init=False)
    evals_used: int = field(init=False)

    def __post_init__(self) -> None:
        real = sorted((r for r in self.rows if r["kind"] == "real"), key=lambda r: r["eval_id"])
        self.evals_used = len(real)
        self.curve = best_so_far([r["real_reward"] if r["status"] == "ok" else None for r in real], self.budget)

    @property
    def complete(self) -> bool:
        return self.evals_used >= self.budget

    @property
    def final(self) -> float:
        return float(final_values(self.curve)[0])

    @property
    def state(self) -> str:
        """Archive status, with ``running`` split into running (live writer) and interrupted (none)."""
        if self.status == "running" and not self.writer_live:
            return "interrupted"
        return self.status


@dataclass
class StudyData:
    """Every member found in the archive, and what was not usable."""

    spec: StudySpec
    root: Path
    members: list[Member]
    missing: list[str]  # run ids never started
    skipped: dict[str, str]  # run id -> why it was left out (config changed, unreadable)

    def by_key(self) -> dict[Key, list[Member]]:
        """Members per (task, algorithm) in the spec's seed order."""
        out: dict[Key, list[Member]] = {(t, a): [] for t in self.spec.tasks for a in self.spec.algorithms}
        for m in self.members:
            out[(m.task, m.algorithm)].append(m)
        for ms in out.values():
            ms.sort(key=lambda m: self.spec.seeds.index(m.seed))
        return out


def _read_member(spec: StudySpec, root: Path, task: str, algorithm: str, seed: int) -> Member | str:
    cfg = spec.config(task, algorithm, seed)
    reader = RunReader(cfg.run_id, root)
    manifest = reader.manifest()
    differs = config_differences(manifest.config, cfg)
    if differs:
        return f"its stored config differs from the study's ({', '.join(differs)})"
    rows = reader.table(_COLUMNS).to_pylist() if reader.files() else []
    lease = reader.lease()
    live = lease is not None and lease.stale_reason() is None
    return Member(task, algorithm, seed, cfg.run_id, manifest.status, live, cfg.budget(), rows, manifest)


def read_study(spec: StudySpec, root: str | Path) -> StudyData:
    """Read every member of ``spec`` present under ``root`` once (partial studies are fine)."""
    root = Path(root)
    members, missing, skipped = [], [], {}
    for cfg in spec.members():
        if not (root / cfg.run_id / "manifest.json").is_file():
            missing.append(cfg.run_id)
            continue
        try:
            got = _read_member(spec, root, cfg.task, cfg.algorithm, cfg.seed)
        except (ArchiveError, OSError, ValueError) as exc:
            got = f"unreadable: {exc}"
        if isinstance(got, str):
            skipped[cfg.run_id] = got
        else:
            members.append(got)
    return StudyData(spec, root, members, missing, skipped)


class Curves(dict):
    """``{(task, algorithm): (seeds present, budget) array}`` plus which seeds rows are and what is missing."""

    def __init__(self, data: Mapping[Key, np.ndarray], seeds: Mapping[Key, list[int]],
                 incomplete: Mapping[Key, list[int]], missing: Sequence[str]):
        super().__init__(data)
        self.seeds = dict(seeds)
        self.incomplete = dict(incomplete)  # seeds whose run has not used its budget (yet)
        self.missing = list(missing)  # run ids of members not in the archive (or skipped)


def _budget(spec: StudySpec, task: str) -> int:
    return spec.config(task, spec.algorithms[0], spec.seeds[0]).budget()


def study_curves(spec: StudySpec, root: str | Path | None = None, data: StudyData | None = None) -> Curves:
    """Best-so-far curves of every (task, algorithm), one row per seed present; missing members noted."""
    data = data or read_study(spec, root)
    arrays, seeds, incomplete = {}, {}, {}
    for key, ms in data.by_key().items():
        arrays[key] = np.array([m.curve for m in ms]).reshape(len(ms), _budget(spec, key[0]))
        seeds[key] = [m.seed for m in ms]
        incomplete[key] = [m.seed for m in ms if not m.complete]
    return Curves(arrays, seeds, incomplete, [*data.missing, *data.skipped])


# --------------------------------------------------------------------------- tables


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
        out[key] = FinalCell(_num(ok.mean()) if len(ok) else None, _std(ok) if len(ok) else None, len(ok),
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
        out[t] = {"target_algorithm": spec.target, "target": target, "budget": _budget(spec, t),
                  "evaluations": n, "ratio": ratio}
    return out


# --------------------------------------------------------------------------- cost


def member_cost(member: Member) -> dict[str, float]:
    """CPU seconds by phase (budgeted rows), audit CPU (off budget), run and evaluation wall-clock."""
    on = [r for r in member.rows if r["kind"] != "audit"]
    audit = [r for r in member.rows if r["kind"] == "audit"]
    out = {p: float(sum(r[p] or 0.0 for r in on)) for p in CPU_PHASES}
    out["cpu_s"] = sum(out[p] for p in CPU_PHASES)
    out["audit_cpu_s"] = float(sum((r[p] or 0.0) for r in audit for p in CPU_PHASES))
    out["eval_wall_s"] = float(sum(r["wall_s"] or 0.0 for r in on))
    activity = [r["created_at"] for r in member.rows if r["created_at"] is not None]
    activity += [g["at"] for g in member.manifest.generations if "at" in g]
    out["wall_s"] = run_wall_seconds(member.manifest.history, activity)
    return out


COST_FIELDS = (*CPU_PHASES, "cpu_s", "audit_cpu_s", "eval_wall_s", "wall_s")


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
    keys = ("tau", "rank", "tau_inheritance", "tau_rf", "rank_inheritance", "rank_rf")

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
                 "rank_rf_mean": _mean_or_none(e["rank_rf"])}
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
    })
