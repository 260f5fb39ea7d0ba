import numpy as np
import pytest

from aiea_service.evolution.matching import hamming, match, match_all

from .helpers import BODY_C, BODY_M, design


def with_cells(base, *changes):
    b = np.array(base, dtype=np.int8)
    for (r, c), v in changes:
        b[r, c] = v
    return b


def test_hamming_counts_every_mismatch_once():
    assert hamming(BODY_M, BODY_M) == 0
    assert hamming(BODY_M, BODY_C) == 4  # cells (0,2), (1,2), (1,4), (4,0)
    soft_vs_rigid = with_cells(BODY_M, ((2, 1), 1))
    empty_vs_actuator = with_cells(BODY_M, ((1, 0), 0))
    assert hamming(BODY_M, soft_vs_rigid) == hamming(BODY_M, empty_vs_actuator) == 1
    with pytest.raises(ValueError, match="same shape"):
        hamming(BODY_M, BODY_M[:4])


def test_match_picks_nearest_design():
    near = with_cells(BODY_C, ((2, 2), 1))  # 1 away from BODY_C
    designs = [design(0, BODY_M), design(1, near), design(2, with_cells(near, ((2, 1), 1)))]
    m = match(BODY_C, designs)
    assert (m.eval_id, m.distance) == (1, 1)
    assert m.design is designs[1]
    m = match(BODY_M, designs)
    assert (m.eval_id, m.distance) == (0, 0)


def test_tie_break_is_lowest_eval_id_whatever_the_order():
    a = with_cells(BODY_C, ((2, 1), 1))
    b = with_cells(BODY_C, ((2, 3), 1))
    assert hamming(a, BODY_C) == hamming(b, BODY_C) == 1
    for designs in ([design(7, a), design(3, b)], [design(3, b), design(7, a)]):
        assert match(BODY_C, designs).eval_id == 3
    many = match_all([BODY_C, BODY_M], [design(9, a), design(4, b), design(5, BODY_M)])
    assert [(m.eval_id, m.distance) for m in many] == [(4, 1), (5, 0)]


def test_match_bad_input():
    with pytest.raises(ValueError, match="archive is empty"):
        match(BODY_C, [])
    with pytest.raises(ValueError, match="distinct"):
        match(BODY_C, [design(1, BODY_M), design(1, BODY_C)])
    with pytest.raises(ValueError, match="shape"):
        match(np.full((4, 4), 3), [design(1, BODY_M)])
