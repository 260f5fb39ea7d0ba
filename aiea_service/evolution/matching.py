"""Structure matching (paper Eq. 4, Alg. 2 lines 1-7): the really evaluated design nearest to a body.

Distance is the Hamming distance of the material matrices: the number of cells whose voxel codes
differ, every mismatch counting 1 whatever the two materials (as in the paper and the authors'
code). Ties go to the lowest ``eval_id``, i.e. the design evaluated first: the authors' argmax over
their archive list picks the oldest member too, and an id-based rule does not depend on the order
in which a caller happens to list the designs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..body import as_grid
from .designs import EvaluatedDesign


@dataclass(frozen=True)
class Match:
    """The matched design m of a candidate and its Hamming distance to it."""

    design: EvaluatedDesign
    distance: int

    @property
    def eval_id(self) -> int:
        return self.design.eval_id


def hamming(a: object, b: object) -> int:
    """Number of cells where two bodies of the same shape differ (h(s_a - s_b) in Eq. 4)."""
    ga, gb = as_grid(a, "body a"), as_grid(b, "body b")
    if ga.shape != gb.shape:
        raise ValueError(f"bodies must have the same shape to be compared, got {ga.shape} and {gb.shape}")
    return int(np.count_nonzero(ga != gb))


def match_all(bodies: Sequence[object], designs: Sequence[EvaluatedDesign]) -> list[Match]:
    """The matched design of every body (vectorised over the archive; tie-break: lowest eval_id)."""
    if len(designs) == 0:
        raise ValueError("no really evaluated designs to match against (the archive is empty)")
    ids = [d.eval_id for d in designs]
    if len(set(ids)) != len(ids):
        raise ValueError("designs must have distinct eval_ids")
    shape = designs[0].body.shape
    if any(d.body.shape != shape for d in designs):
        raise ValueError("all designs must have bodies of the same shape")
    order = np.argsort(np.array(ids), kind="stable")  # ascending eval_id: argmin then picks the lowest id
    stack = np.stack([designs[i].body.reshape(-1) for i in order])
    out = []
    for n, body in enumerate(bodies):
        g = as_grid(body, f"body {n}")
        if g.shape != shape:
            raise ValueError(f"body {n} has shape {g.shape}, the evaluated designs have {shape}")
        dist = np.count_nonzero(stack != g.reshape(-1), axis=1)
        k = int(np.argmin(dist))  # first minimum = lowest eval_id
        out.append(Match(designs[int(order[k])], int(dist[k])))
    return out


def match(body: object, designs: Sequence[EvaluatedDesign]) -> Match:
    """The really evaluated design nearest to ``body`` (Eq. 4)."""
    return match_all([body], designs)[0]
