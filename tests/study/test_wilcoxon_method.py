"""The Wilcoxon test's method is chosen before scipy runs, passed to it, and is what the report names."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy import stats as sps

from aiea_service.study import stats
from aiea_service.study.report import _methods_sentence
from aiea_service.study.stats import WILCOXON_METHODS, signed_rank_test, wilcoxon_method

wilcoxon = sps.wilcoxon  # the real one, for reference values while the spy is in place


def _sign_flip_p(d: list[float]) -> float:
    """Two-sided p over all 2^n sign assignments of |d| (tied ranks averaged): the definition."""
    ranks = sps.rankdata(np.abs(d))
    observed = ranks[np.asarray(d) > 0].sum()
    null = [ranks[np.array(s, bool)].sum() for s in itertools.product((0, 1), repeat=len(d))]
    lo, hi = np.mean([w <= observed for w in null]), np.mean([w >= observed for w in null])
    return min(1.0, 2 * min(lo, hi))


@pytest.fixture
def told(monkeypatch):
    """Every method scipy's wilcoxon is called with."""
    seen = []
    def spy(*args, **kwargs):
        seen.append(kwargs["method"])
        return wilcoxon(*args, **kwargs)

    monkeypatch.setattr(stats.sps, "wilcoxon", spy)
    return seen


def test_distinct_small_differences_are_exact(told):
    r = signed_rank_test([2, 3, 4, 5, 6, 7], [1, 1, 1, 1, 1, 1])
    assert r.method == "exact" and told == ["exact"]
    assert r.p == pytest.approx(2 / 64) and r.p == wilcoxon([1, 2, 3, 4, 5, 6], method="exact").pvalue


def test_tied_small_differences_enumerate_every_sign_flip(told):
    d = [1.0, 1.0, 2.0, 3.0, -4.0, 5.0, 5.0]
    r = signed_rank_test(d, [0.0] * len(d))
    assert r.method == "permutation" and isinstance(told[0], sps.PermutationMethod)
    assert r.p == pytest.approx(_sign_flip_p(d), rel=1e-12)
    exact_despite_ties = wilcoxon(d, method="exact").pvalue
    assert r.p != pytest.approx(exact_despite_ties)  # the exact (untied) distribution would give another p


def test_large_or_tied_large_samples_use_the_normal_approximation(told):
    tied = [1.0, 2.0] * 10  # 20 differences with ties: 2^20 flips is too many
    distinct = np.arange(1.0, 61.0)  # 60 distinct: past the exact table's 50
    for d in (tied, distinct):
        r = signed_rank_test(d, np.zeros(len(d)))
        assert r.method == "asymptotic"
        assert r.p == pytest.approx(wilcoxon(d, method="asymptotic").pvalue, rel=1e-12)
    assert told == ["asymptotic", "asymptotic"]


def test_no_nonzero_difference_runs_no_test(told):
    r = signed_rank_test([1.0, 2.0], [1.0, 2.0])
    assert r.method == "none" and r.p == 1.0 and told == []
    assert wilcoxon_method(np.zeros(0)) == "none"


def test_the_report_names_the_methods_that_ran():
    tests = [signed_rank_test([2, 3, 4, 5, 6, 7], [1] * 6), signed_rank_test([3, 4, 5, 6, 7, 8], [1] * 6),
             signed_rank_test([1, 1, 2], [0, 0, 0]), signed_rank_test(np.arange(1.0, 61.0), np.zeros(60))]
    (line, blank) = _methods_sentence([t.to_json() for t in tests])
    assert line == (f"p-values from: {WILCOXON_METHODS['asymptotic']} (1 test); {WILCOXON_METHODS['exact']} "
                    f"(2 tests); {WILCOXON_METHODS['permutation']} (1 test).") and blank == ""
    assert _methods_sentence([]) == []
