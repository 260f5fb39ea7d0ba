"""The claim's statistics against known answers: Kaplan-Meier and the log-rank test on the
textbook leukaemia remission data (Freireich et al. 1963, as in Gehan 1965 and Kleinbaum & Klein,
"Survival Analysis", ch. 2: 6-MP vs placebo, R's survival::survdiff gives chi-square 16.8, p 4.2e-5),
the rank-sum test and Cliff's delta against scipy's Mann-Whitney U, the bootstrap interval."""

import numpy as np
import pytest
from scipy import stats

from aiea_service.study.survival import (
    bootstrap_interval,
    cliffs_delta,
    delta_effect,
    kaplan_meier,
    log_rank,
    paired_effect,
    rank_sum_test,
    time_to_target,
)

# weeks in remission; False = censored (still in remission when last seen)
MP6_T = [6, 6, 6, 6, 7, 9, 10, 10, 11, 13, 16, 17, 19, 20, 22, 23, 25, 32, 32, 34, 35]
MP6_E = [1, 1, 1, 0, 1, 0, 1, 0, 0, 1, 1, 0, 0, 0, 1, 1, 0, 0, 0, 0, 0]
PLACEBO_T = [1, 1, 2, 2, 3, 4, 4, 5, 5, 8, 8, 8, 8, 11, 11, 12, 12, 15, 17, 22, 23]
PLACEBO_E = [1] * 21


def test_kaplan_meier_of_the_6mp_group():
    km = kaplan_meier(MP6_T, np.array(MP6_E, bool))
    assert km.times == [6, 7, 10, 13, 16, 22, 23]
    assert km.at_risk == [21, 17, 15, 12, 11, 7, 6] and km.events == [3, 1, 1, 1, 1, 1, 1]
    # the textbook table: 0.857, 0.807, 0.753, 0.690, 0.627, 0.538, 0.448
    assert np.round(km.survival, 3).tolist() == [0.857, 0.807, 0.753, 0.690, 0.627, 0.538, 0.448]
    assert km.median() == 23 and km.censored == 12 and km.at(12) == pytest.approx(0.753, abs=5e-4)
    placebo = kaplan_meier(PLACEBO_T, np.ones(21, bool))
    assert placebo.median() == 8 and placebo.survival[-1] == 0.0


def test_log_rank_of_6mp_against_placebo():
    lr = log_rank(MP6_T, np.array(MP6_E, bool), PLACEBO_T, np.ones(21, bool))
    assert lr.observed == (9, 21)
    assert lr.expected[0] == pytest.approx(19.25, abs=0.01) and lr.expected[1] == pytest.approx(10.75, abs=0.01)
    assert lr.chi2 == pytest.approx(16.79, abs=0.01) and lr.p == pytest.approx(4.17e-5, rel=0.01)
    same = log_rank(MP6_T, np.array(MP6_E, bool), MP6_T, np.array(MP6_E, bool))
    assert same.chi2 == 0.0 and same.p == 1.0


def test_time_to_target_censors_seeds_that_never_reach_it():
    curve = [np.nan, 1.0, 1.0, 2.5, 3.0]
    assert time_to_target(curve, 2.5) == (4.0, True)
    assert time_to_target(curve, 9.0) == (5.0, False)  # censored at the budget
    assert time_to_target(curve, 9.0, n_done=3) == (3.0, False)  # an unfinished run: at what it did
    assert time_to_target(curve, 0.5, cost=[10, 20, 35, 50, 70]) == (20.0, True)  # CPU paid by then


def test_rank_sum_is_scipys_mann_whitney_and_cliffs_delta_its_rescaling():
    rng = np.random.default_rng(1)
    a, b = rng.normal(1, 1, 9), rng.normal(0, 1, 11)
    res = rank_sum_test(a, b)
    ref = stats.mannwhitneyu(a, b, alternative="two-sided", method="exact")
    assert res.u == ref.statistic and res.p == ref.pvalue and res.method == "exact"
    assert cliffs_delta(a, b) == pytest.approx(2 * res.u / (9 * 11) - 1)
    assert cliffs_delta([3, 4], [1, 2]) == 1.0 and cliffs_delta([1, 2], [1, 2]) == 0.0
    # the classic small example: U = 3 of 4 x 5 with the exact two-sided p = 0.111
    small = rank_sum_test([1.1, 2.2, 3.3, 7.7], [4.4, 5.5, 6.6, 8.8, 9.9])
    assert small.u == 3.0 and small.p == pytest.approx(0.1111, abs=1e-4)


def test_bootstrap_intervals():
    d = np.arange(10.0)
    lo, hi = bootstrap_interval([d], np.mean, resamples=4000, seed=3)
    assert lo < d.mean() < hi and hi - lo < 6
    # the percentile interval of the mean is close to the normal-theory one for this sample
    se = d.std(ddof=0) / np.sqrt(len(d))
    assert lo == pytest.approx(d.mean() - 1.96 * se, abs=0.4) and hi == pytest.approx(d.mean() + 1.96 * se, abs=0.4)
    e = paired_effect([5, 6, 7, 8], [4, 5, 6, 7])  # every seed +1: no spread at all
    assert (e.estimate, e.low, e.high) == (1.0, 1.0, 1.0)
    sep = delta_effect([10, 11, 12, 13], [1, 2, 3])
    assert sep.estimate == 1.0 and sep.low == 1.0
    assert paired_effect([1, 2], [1, 2]).estimate == 0.0
    assert paired_effect([], []).estimate is None
