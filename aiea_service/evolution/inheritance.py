"""Action inheritance (paper Alg. 2 lines 8-20): a candidate's action matrix from its matched design's a*.

The child gets one column per child actuator, in env actuator order (row-major over the body).
Extract: a column is copied from a*_m when that cell is an actuator of the same type in both
bodies (the column of a*_m being that cell's rank among m's actuators). Fill: every other child
actuator column gets i.i.d. random actions (``noise.random_actions``, per variant). The matrix has
a*_m's T_m rows, so the replay lasts at most T_m steps (the authors' behaviour).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..body import ACTUATORS, actuator_count, as_grid
from .noise import PAPER, check_noise_variant, random_actions


@dataclass(frozen=True)
class Inheritance:
    """Inherited actions of a candidate.

    ``source[k]`` is the column of a*_m copied into child column k, or -1 where the column was
    filled; ``inherited`` and ``filled`` list the child columns of each kind (ascending).
    """

    actions: np.ndarray  # (T_m, l_c)
    source: np.ndarray  # (l_c,) int
    inherited: np.ndarray  # child column indices copied from a*_m
    filled: np.ndarray  # child column indices filled with random actions


def column_sources(child_body: object, matched_body: object) -> np.ndarray:
    """For each child actuator column, the matched design's column at the same cell with the same
    actuator type, or -1 (the extract rule of Alg. 2)."""
    c, m = as_grid(child_body, "child body"), as_grid(matched_body, "matched body")
    if c.shape != m.shape:
        raise ValueError(f"child and matched bodies must have the same shape, got {c.shape} and {m.shape}")
    cf, mf = c.reshape(-1), m.reshape(-1)
    m_is_act = np.isin(mf, ACTUATORS)
    m_col = np.cumsum(m_is_act) - 1  # column of a*_m of every matched actuator cell
    pos = np.flatnonzero(np.isin(cf, ACTUATORS))  # child actuator cells, row-major = child column order
    same = mf[pos] == cf[pos]  # same actuator type at the same cell (so m's cell is an actuator too)
    return np.where(same, m_col[pos], -1).astype(np.int64)


def inherit_actions(child_body: object, matched_body: object, matched_actions: np.ndarray,
                    rng: np.random.Generator, variant: str = PAPER) -> Inheritance:
    """The inherited action matrix of a candidate (extract and fill).

    The fill draws are one ``random_actions(rng, (T_m, n_filled), variant)`` call, assigned to the
    filled columns in ascending order; nothing is drawn when every column is inherited.
    """
    check_noise_variant(variant)
    source = column_sources(child_body, matched_body)
    a = np.asarray(matched_actions, dtype=np.float64)
    n_m = actuator_count(matched_body)
    if a.ndim != 2 or a.shape[1] != n_m or len(a) == 0:
        raise ValueError(f"matched a* has shape {a.shape}, the matched body needs (T >= 1, {n_m})")
    if len(source) == 0:
        raise ValueError("child body has no actuator")
    inherited = np.flatnonzero(source >= 0)
    filled = np.flatnonzero(source < 0)
    out = np.empty((len(a), len(source)))
    out[:, inherited] = a[:, source[inherited]]
    if len(filled):
        out[:, filled] = random_actions(rng, (len(a), len(filled)), variant)
    return Inheritance(out, source, inherited, filled)
