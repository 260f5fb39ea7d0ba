"""The body vocabulary: one parser (as_grid), one validator (as_body), used by every layer."""

import numpy as np
import pytest

from aiea_service.body import BodyError, actuator_count, as_body, as_grid, is_valid
from aiea_service.evolution.inheritance import column_sources
from aiea_service.evolution.matching import hamming
from aiea_service.evolution.structures import body_hash, mutate

GOOD = [[3, 3], [1, 0]]


@pytest.mark.parametrize("data,reason", [
    ([[1, 2], [3]], "not a rectangular 2-D array"),
    ([1, 2, 3], "rectangular 2-D array of voxel codes, got shape (3,)"),
    (np.zeros((0, 3)), "empty (shape has a zero side)"),
    (np.full((17, 1), 3), "exceeds the maximum side 16"),
    ([["a", "b"]], "entries must be integers 0-4"),
    ([[1.5, 3]], "entries must be integers 0-4"),
    ([[3, 7]], "invalid voxel code 7 at row 0, column 1"),
    ([[0, 0]], "no voxels"),
    ([[1, 2]], "no actuator"),
    ([[3, 0, 3]], "not 4-connected: its voxels form 2 separate pieces"),
])
def test_as_body_says_why_in_one_line(data, reason):
    with pytest.raises(BodyError) as err:
        as_body(data)
    assert reason in str(err.value) and "\n" not in str(err.value)
    assert not is_valid(data)


def test_as_grid_parses_without_requiring_validity():
    grid = as_grid([[3, 0, 3]])  # disconnected: a grid the search may make and then refuse
    assert grid.dtype == np.int8 and grid.tolist() == [[3, 0, 3]] and not is_valid(grid)
    src = np.array(GOOD)
    out = as_grid(src)
    out[0, 0] = 0
    assert src[0, 0] == 3  # a fresh array
    assert as_grid(np.full((20, 20), 1)).shape == (20, 20)  # no side limit unless asked
    with pytest.raises(BodyError, match="^parent has invalid voxel code 9"):
        as_grid([[9]], "parent")


def test_every_layer_refuses_a_malformed_body_the_same_way():
    bad = [[3, 9]]
    for check in (as_body, as_grid, body_hash, lambda b: hamming(b, b), lambda b: column_sources(b, b),
                  lambda b: mutate(b, np.random.default_rng(0))):
        with pytest.raises(BodyError, match="invalid voxel code 9 at row 0, column 1"):
            check(bad)
    assert as_body(GOOD).tolist() == GOOD and actuator_count(GOOD) == 2
