"""GAC and AIEAC use the paper's operator: crossover with probability 0.9 (each voxel swapped
with probability 0.3), then EvoGym's mutation at rate 0.1 of each child (issue 11, item 2).

Parents all-horizontal (3) and all-vertical (4) make every mask valid, so the statistics can be
read off the children: a cell of code 0-2 can only come from mutation, a cell of the other
parent's code from the swap (or, rarely, a mutation redraw).
"""

import numpy as np
import pytest

from aiea_service.evolution import aiea, ga
from aiea_service.evolution.state import RealDesign
from aiea_service.evolution.structures import DesignIndex

from .helpers import FakeRollout

A3 = np.full((5, 5), 3, dtype=np.int8)
B4 = np.full((5, 5), 4, dtype=np.int8)
P_CROSS, P_SWAP, RATE = 0.9, 0.3, 0.1
P_KEEP_CODE = 1 / 7  # a mutation redraw gives a given material with probability 1/7


def two_parents() -> dict:
    designs = tuple(RealDesign(i, i, 0, body, "init", "ok", fit, np.full((4, 25), 1.0, np.float32))
                    for i, (body, fit) in enumerate(((A3, 2.0), (B4, 1.0))))
    return dict(designs=designs, next_candidate_id=2, generation=1)


def children_of(algorithm: str, seeds=range(6), n: int = 60):
    out = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        if algorithm == "gac":
            plan, _ = ga.ask(ga.State(**two_parents(), population=(0, 1)), ga.Params(n + 2, 10_000, use_crossover=True),
                             rng)
            out += plan.candidates
        else:
            params = aiea.Params("Walker-v0", n, 10_000, 0, FakeRollout(lambda b, a: float(a.sum())),
                                 use_crossover=True)
            plan, _ = aiea.ask(aiea.State(**two_parents()), params, rng)
            out += [c for c in plan.candidates if c.origin != "local_search"]
    return out


@pytest.mark.parametrize("algorithm", ["gac", "aieac"])
def test_crossover_children_share_swap_rate_and_mutation(algorithm):
    kids = children_of(algorithm)
    n = len(kids)
    crossed = [c for c in kids if c.origin == "crossover"]
    share = len(crossed) / n
    sd = np.sqrt(P_CROSS * (1 - P_CROSS) / n)
    assert abs(share - P_CROSS) < 4 * sd, share  # crossover applied with probability 0.9
    assert all(c.parent2_eval_id is not None and c.parent2_eval_id != c.parent_eval_id for c in crossed)
    # swap rate: share of a crossed child's cells holding the OTHER parent's code
    other = {0: 4, 1: 3}
    swapped = np.mean([np.mean(c.body == other[c.parent_eval_id]) for c in crossed])
    expected = (1 - RATE) * P_SWAP + RATE * P_KEEP_CODE
    assert abs(swapped - expected) < 0.03, swapped
    # mutation applied to every child, crossed or not: cells of codes 0-2 appear at rate 0.1 * 5/7
    mutated_cells = np.mean([np.mean(c.body <= 2) for c in kids])
    assert abs(mutated_cells - RATE * 5 / 7) < 0.015, mutated_cells
    assert np.mean([(c.body <= 2).any() for c in kids]) > 0.5  # today's unmutated children would be ~0


def test_new_offspring_statistics():
    reg, rng = DesignIndex([A3, B4]), np.random.default_rng(0)
    offs = [reg.new_offspring(A3, B4, rng) for _ in range(1500)]
    applied = np.mean([o.crossover.applied for o in offs])
    assert abs(applied - P_CROSS) < 4 * np.sqrt(P_CROSS * (1 - P_CROSS) / len(offs))
    masks = [o.crossover.children[0] == 4 for o in offs if o.crossover.applied]
    assert abs(np.mean(masks) - P_SWAP) < 0.01  # before mutation: the swap mask itself
    for o in offs[:200]:
        for after in o.children:
            assert not np.array_equal(after, A3) and not np.array_equal(after, B4)  # never a copy of a parent
    changed = np.mean([np.mean(a != b) for o in offs for a, b in zip(o.crossover.children, o.children)])
    assert 0.05 < changed < 0.15  # mutation redraws ~10 % of cells (6/7 of them change code)
