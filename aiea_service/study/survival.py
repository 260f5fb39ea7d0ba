"""Statistics the paper's claim needs (issue 28, item 5), over plain arrays, each checkable
against known answers (tests/study/test_survival.py):

- the Wilcoxon rank-sum test of two algorithms' finals (the paper's Table IV; scipy's
  Mann-Whitney U, exact for small untied samples) and a paired effect size with a bootstrap
  interval;
- "half the computing cost" as **time to target** per seed, treated as censored data: a seed
  that never reaches the target within its budget is censored at the budget (right-censored),
  not dropped. Kaplan-Meier curves (product-limit estimator) and the log-rank test (Mantel-Cox,
  chi-square with 1 degree of freedom) are written here, so nothing is a black box; time is
  evaluations, or CPU seconds actually paid.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats as sps

# --------------------------------------------------------------------------- two samples of finals


@dataclass
class RankSum:
    """Wilcoxon rank-sum (Mann-Whitney U) of ``a`` against ``b``, two-sided."""

    n_a: int
    n_b: int
    u: float | None  # U of a (pairs (i, j) with a_i > b_j, ties counting 1/2)
    p: float
    method: str  # exact | asymptotic | none
    prob_superiority: float | None  # U / (n_a n_b): P(a > b) + P(a = b) / 2, the common-language effect size

    def to_json(self) -> dict:
        return asdict(self)


def rank_sum_test(a: Sequence[float], b: Sequence[float]) -> RankSum:
    a, b = _finite(a), _finite(b)
    if not len(a) or not len(b):
        return RankSum(len(a), len(b), None, 1.0, "none", None)
    ties = len(np.unique(np.concatenate([a, b]))) < len(a) + len(b)
    method = "asymptotic" if ties or max(len(a), len(b)) > 50 else "exact"
    res = sps.mannwhitneyu(a, b, alternative="two-sided", method=method)
    u = float(res.statistic)
    return RankSum(len(a), len(b), u, float(res.pvalue), method, u / (len(a) * len(b)))


def _finite(x: Sequence[float]) -> np.ndarray:
    x = np.asarray(x, float)
    return x[np.isfinite(x)]


@dataclass
class Effect:
    """A point estimate and its bootstrap percentile interval."""

    estimate: float | None
    low: float | None
    high: float | None
    level: float
    resamples: int
    what: str

    def to_json(self) -> dict:
        return asdict(self)


def bootstrap_interval(samples: Sequence[np.ndarray], statistic: Callable[..., float], level: float = 0.95,
                       resamples: int = 10_000, seed: int = 0, paired: bool = False) -> tuple[float, float]:
    """Percentile bootstrap interval of ``statistic(*samples)``: each sample resampled with
    replacement (``paired``: one index draw for all, the samples being aligned by seed).
    A fixed ``seed``, so a report rebuilt from the same data prints the same interval."""
    rng = np.random.default_rng(seed)
    samples = [np.asarray(s, float) for s in samples]
    stats = np.empty(resamples)
    for k in range(resamples):
        if paired:
            idx = rng.integers(len(samples[0]), size=len(samples[0]))
            stats[k] = statistic(*(s[idx] for s in samples))
        else:
            stats[k] = statistic(*(s[rng.integers(len(s), size=len(s))] for s in samples))
    alpha = (1 - level) / 2
    return float(np.quantile(stats, alpha)), float(np.quantile(stats, 1 - alpha))


def paired_effect(a: Sequence[float], b: Sequence[float], level: float = 0.95, resamples: int = 10_000,
                  seed: int = 0) -> Effect:
    """Mean of the per-seed differences a - b, with a paired bootstrap interval (seeds resampled)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    keep = np.isfinite(a) & np.isfinite(b)
    d = a[keep] - b[keep]
    if not len(d):
        return Effect(None, None, None, level, resamples, "mean paired difference")
    lo, hi = bootstrap_interval([d], np.mean, level, resamples, seed)
    return Effect(float(d.mean()), lo, hi, level, resamples, "mean paired difference")


def cliffs_delta(a: Sequence[float], b: Sequence[float]) -> float:
    """P(a > b) - P(a < b) over all pairs: 2 U / (n_a n_b) - 1, in [-1, 1]."""
    a, b = _finite(a), _finite(b)
    diff = a[:, None] - b[None, :]
    return float((np.sign(diff)).mean())


def delta_effect(a: Sequence[float], b: Sequence[float], level: float = 0.95, resamples: int = 10_000,
                 seed: int = 0) -> Effect:
    """Cliff's delta of two independent samples with a bootstrap interval (each resampled)."""
    a, b = _finite(a), _finite(b)
    if not len(a) or not len(b):
        return Effect(None, None, None, level, resamples, "Cliff's delta")
    lo, hi = bootstrap_interval([a, b], cliffs_delta, level, resamples, seed)
    return Effect(cliffs_delta(a, b), lo, hi, level, resamples, "Cliff's delta")


# --------------------------------------------------------------------------- time to target, censored


def time_to_target(curve: Sequence[float], target: float, n_done: int | None = None,
                   cost: Sequence[float] | None = None, rtol: float = 1e-12) -> tuple[float, bool]:
    """(time, reached) of one best-so-far curve: the evaluations until it first reaches
    ``target`` (``cost``: the cumulative cost after each evaluation, so the time is what was paid
    by then). Not reached within the ``n_done`` evaluations done (default: the whole curve):
    censored at the last of them, its time a lower bound."""
    c = np.asarray(curve, float)
    n = len(c) if n_done is None else min(int(n_done), len(c))
    if n == 0:
        return 0.0, False
    tol = rtol * max(1.0, abs(target))
    hit = np.flatnonzero(np.isfinite(c[:n]) & (c[:n] >= target - tol))
    at = int(hit[0]) if len(hit) else n - 1
    t = float(at + 1) if cost is None else float(np.asarray(cost, float)[at])
    return t, bool(len(hit))


@dataclass
class KaplanMeier:
    """The product-limit estimate S(t) = prod over event times t_i <= t of (1 - d_i / n_i)."""

    times: list[float]  # distinct event times, ascending
    at_risk: list[int]  # n_i: subjects with time >= t_i
    events: list[int]  # d_i: events (target reached) at t_i
    survival: list[float]  # S(t_i): fraction not yet at the target just after t_i
    n: int
    censored: int

    def median(self) -> float | None:
        """The first time S(t) <= 0.5 (None while more than half never reach the target)."""
        for t, s in zip(self.times, self.survival):
            if s <= 0.5 + 1e-12:
                return t
        return None

    def at(self, t: float) -> float:
        s = 1.0
        for ti, si in zip(self.times, self.survival):
            if ti <= t:
                s = si
        return s

    def to_json(self) -> dict:
        return {**asdict(self), "median": self.median()}


def kaplan_meier(times: Sequence[float], events: Sequence[bool]) -> KaplanMeier:
    """Kaplan-Meier estimate of right-censored data (``events[i]`` False: censored at ``times[i]``).
    A censoring at an event time counts as at risk at that time (the usual convention)."""
    t, e = np.asarray(times, float), np.asarray(events, bool)
    out_t, out_n, out_d, out_s, s = [], [], [], [], 1.0
    for u in np.unique(t[e]):
        n_i = int((t >= u).sum())
        d_i = int(((t == u) & e).sum())
        s *= 1 - d_i / n_i
        out_t.append(float(u))
        out_n.append(n_i)
        out_d.append(d_i)
        out_s.append(s)
    return KaplanMeier(out_t, out_n, out_d, out_s, len(t), int((~e).sum()))


@dataclass
class LogRank:
    """Mantel-Cox log-rank test of two groups' time-to-event curves."""

    observed: tuple[int, int]  # events per group
    expected: tuple[float, float]  # expected events per group under equal hazards
    variance: float
    chi2: float | None
    p: float

    def to_json(self) -> dict:
        return asdict(self)


def log_rank(times_a: Sequence[float], events_a: Sequence[bool], times_b: Sequence[float],
             events_b: Sequence[bool]) -> LogRank:
    """Two-sided log-rank test: at every distinct event time, the hypergeometric expectation
    and variance of group a's events given the pooled numbers at risk; chi2 = (O_a - E_a)^2 / V."""
    ta, ea = np.asarray(times_a, float), np.asarray(events_a, bool)
    tb, eb = np.asarray(times_b, float), np.asarray(events_b, bool)
    o_a = e_a = var = 0.0
    for u in np.unique(np.concatenate([ta[ea], tb[eb]])):
        n_a, n_b = (ta >= u).sum(), (tb >= u).sum()
        d_a, d_b = ((ta == u) & ea).sum(), ((tb == u) & eb).sum()
        n, d = n_a + n_b, d_a + d_b
        o_a += d_a
        e_a += d * n_a / n
        if n > 1:
            var += d * (n_a / n) * (n_b / n) * (n - d) / (n - 1)
    o_b = float(ea.sum() + eb.sum()) - o_a
    e_b = float(ea.sum() + eb.sum()) - e_a
    if var <= 0:
        return LogRank((int(o_a), int(o_b)), (e_a, e_b), var, None, 1.0)
    chi2 = (o_a - e_a) ** 2 / var
    return LogRank((int(o_a), int(o_b)), (float(e_a), float(e_b)), float(var), float(chi2),
                   float(sps.chi2.sf(chi2, 1)))


def cumulative(values: Sequence[float]) -> list[float]:
    out, s = [], 0.0
    for v in values:
        s += 0.0 if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)
        out.append(s)
    return out
