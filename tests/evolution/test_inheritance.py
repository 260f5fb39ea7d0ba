import numpy as np
import pytest

from aiea_service.evolution.inheritance import column_sources, inherit_actions
from aiea_service.evolution.noise import random_actions

from .helpers import BODY_C, BODY_M, SOURCE_C_FROM_M


def a_star(T=6, l=7):
    return 0.6 + 0.01 * np.arange(T)[:, None] + 0.1 * np.arange(l)[None, :]  # every entry distinct


def test_column_sources_hand_made_pair():
    assert column_sources(BODY_C, BODY_M).tolist() == SOURCE_C_FROM_M
    assert column_sources(BODY_M, BODY_M).tolist() == list(range(7))


def test_extract_and_fill_hand_made_pair():
    a = a_star()
    h = inherit_actions(BODY_C, BODY_M, a, np.random.default_rng(0))
    assert h.inherited.tolist() == [1, 3, 4, 6]  # child columns copied ...
    assert h.source[h.inherited].tolist() == [0, 3, 4, 6]  # ... from these columns of a*_m
    assert h.filled.tolist() == [0, 2, 5]  # new actuator, type changed (4 -> 3) twice
    assert h.actions.shape == (6, 7)  # T_m rows, one column per child actuator
    assert np.array_equal(h.actions[:, [1, 3, 4, 6]], a[:, [0, 3, 4, 6]])
    # the fill is one U(0.6, 1.6) draw of (T_m, n_filled), columns in ascending order
    assert np.array_equal(h.actions[:, [0, 2, 5]], np.random.default_rng(0).uniform(0.6, 1.6, (6, 3)))
    # the reverse direction: c has no actuator at (1,4), and (1,2), (4,0) differ in type
    back = inherit_actions(BODY_M, BODY_C, np.ones((3, 7)), np.random.default_rng(1))
    assert back.inherited.tolist() == [0, 3, 4, 6] and back.filled.tolist() == [1, 2, 5]
    assert back.source[back.inherited].tolist() == [1, 3, 4, 6]


def test_identical_body_inherits_everything_without_drawing():
    rng = np.random.default_rng(2)
    state = rng.bit_generator.state
    h = inherit_actions(BODY_M, BODY_M, a_star(), rng)
    assert h.filled.size == 0 and np.array_equal(h.actions, a_star())
    assert rng.bit_generator.state == state


def test_fill_distributions_per_variant():
    rng = np.random.default_rng(3)
    paper = random_actions(rng, (200_000,), "paper")
    assert paper.min() >= 0.6 and paper.max() <= 1.6 and abs(paper.mean() - 1.1) < 0.005
    code = random_actions(rng, (200_000,), "code")
    assert code.min() == 0.6 and code.max() <= 1.6
    p = 2.2 / 3.2  # U(-1.6, 1.6) below 0.6, clipped: 68.75 %
    assert abs((code == 0.6).mean() - p) < 5 * np.sqrt(p * (1 - p) / code.size)
    h = inherit_actions(BODY_C, BODY_M, a_star(T=500), np.random.default_rng(4), variant="code")
    filled = h.actions[:, h.filled]
    assert 0.6 <= filled.min() and filled.max() <= 1.6 and (filled == 0.6).mean() > 0.6


def test_inherit_bad_input():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="variant"):
        inherit_actions(BODY_C, BODY_M, a_star(), rng, variant="other")
    with pytest.raises(ValueError, match="needs"):
        inherit_actions(BODY_C, BODY_M, a_star(l=6), rng)
    with pytest.raises(ValueError, match="same shape"):
        inherit_actions(BODY_C[:4], BODY_M, a_star(), rng)
