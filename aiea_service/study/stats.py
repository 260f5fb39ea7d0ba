"""Pure statistics of a study, over plain arrays: best-so-far curves, finals, mean curves and
their confidence bands, evaluations-to-target, ranks, the Wilcoxon signed-rank test and min-max
normalisation (the arithmetic behind the paper's Tables I-IV and Figs. 6-9), each checkable
against known answers (tests/study/test_stats.py).

Reading a study's archive into members and curves is :mod:`.members`; the report's tables and
``report.json`` are :mod:`.tables`.

Conventions, chosen once here:

- A member's curve has one entry per budgeted evaluation: entry ``n-1`` is the best real reward
  after its first ``n`` real evaluations in eval-id order. Failed trainings use budget but never
  improve it; before the first success, and after the last evaluation of an unfinished run, it is NaN.
- A member's *final* is its best after the budget, or after the evaluations done so far if it is
  unfinished (then it is marked incomplete).
- The mean curve of several seeds is NaN wherever one of them is (it stops where a run stops), so
  a mean is always over the same seeds.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats as sps

ALPHA = 0.05
SIGNS = ("+", "≈", "−")  # baseline significantly better / no significant difference / significantly worse


# --------------------------------------------------------------------------- curves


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


# --------------------------------------------------------------------------- ranks, tests


def sample_std(x: np.ndarray) -> float:
    """Sample standard deviation (ddof 1); 0 for fewer than two values."""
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
