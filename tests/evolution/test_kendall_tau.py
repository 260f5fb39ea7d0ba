"""kendall_tau is scipy's tau-b (to 12 places): checked on ties against the pairwise definition and by hand."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from scipy.stats import kendalltau

from aiea_service.evolution.accuracy import kendall_tau


def _tau_b_by_pairs(x, y) -> float:
    """The definition: (concordant - discordant) / sqrt((n0 - ties in x) (n0 - ties in y))."""
    s = tx = ty = 0
    for i in range(len(x)):
        for j in range(i + 1, len(x)):
            a, b = np.sign(x[i] - x[j]), np.sign(y[i] - y[j])
            s += a * b
            tx += a != 0
            ty += b != 0
    return s / math.sqrt(tx * ty)


def test_tau_b_on_ties_equals_scipy_and_the_definition():
    # pairs: 4 concordant, 1 tied in x only, 1 tied in y only -> 4 / sqrt(5 * 5)
    assert kendall_tau([1, 2, 2, 3], [1, 1, 2, 3]) == 0.8
    assert kendall_tau(range(5), range(5)) == 1.0 and kendall_tau(range(5), range(5, 0, -1)) == -1.0  # no 0.99..9
    rng = np.random.default_rng(0)
    for _ in range(20):
        x, y = rng.integers(0, 4, 12).astype(float), rng.integers(0, 3, 12).astype(float)  # many ties
        tau = kendall_tau(x, y)
        assert tau == pytest.approx(float(kendalltau(x, y, variant="b").statistic), abs=1e-12)
        assert math.isclose(tau, _tau_b_by_pairs(x, y), rel_tol=0, abs_tol=1e-12)
    x, y = [1, 1, 2, 3, 4], [1, 2, 3, 3, 3]
    assert kendall_tau(x, y) != float(kendalltau(x, y, variant="c").statistic)  # it is tau-b, not tau-c


def test_undefined_tau_is_nan_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert math.isnan(kendall_tau([], []))
        assert math.isnan(kendall_tau([1.0], [2.0]))
        assert math.isnan(kendall_tau([1, 1, 1], [1, 2, 3]))  # a constant side
    assert kendall_tau([1, 2, 3], [30, 20, 10]) == -1.0
