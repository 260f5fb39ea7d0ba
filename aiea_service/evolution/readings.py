"""Eq. 7's two readings side by side on an audited generation's candidates (replays only).

The paper writes the perturbed matrix a*_m + r_j with r_j random in column j and zero elsewhere
(``additive``); the authors' code replaces column j with random actions (``column``). A run
selects with one of them (``RunConfig.error_reading``); an audited generation of the AIEA family
also gets every candidate's e_m under both, each from its matched design's own error stream
(``state.error_rng``: the run's own reading gives back exactly the run's e_m, and the run's draws
are untouched), so ``aiea accuracy`` can rank r-hat, r-hat + e (column) and r-hat + e (additive)
against the audited rewards of the same candidates. No training: l_m + 1 replays per matched
design and reading.
"""

from __future__ import annotations

import dataclasses

from .error_estimation import estimate_errors
from .noise import ADDITIVE, COLUMN, READINGS
from .replay import RolloutFn
from .state import Candidate, History, error_rng


def reading_audit_errors(task: str, state: History, candidates: tuple[Candidate, ...], seed: int, variant: str,
                         rollout: RolloutFn | None) -> tuple[Candidate, ...]:
    """``candidates`` with ``error_column`` and ``error_additive`` set (those with an inheritance score)."""
    matched = sorted({c.score.matched_eval_id for c in candidates if c.score is not None})
    if not matched:
        return candidates
    designs = {d.eval_id: d for d in state.surrogate_designs()}
    todo = [designs[m] for m in matched]
    errors = {reading: estimate_errors(task, todo, lambda eval_id: error_rng(seed, eval_id), variant, rollout,
                                       reading=reading).estimates for reading in READINGS}
    return tuple(c if c.score is None else dataclasses.replace(
        c, error_column=errors[COLUMN][c.score.matched_eval_id].error,
        error_additive=errors[ADDITIVE][c.score.matched_eval_id].error) for c in candidates)
