"""A toy algorithm, written as a new one is (docs/algorithms.md, "Adding an algorithm"): random
search, a module with its frozen ``Params``/``State``, ``plan``, ``ask`` and ``tell``, and one
registry entry (:data:`ENTRY`, given to ``registry.register`` by the tests that use it)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aiea_service.evolution.registry import Algorithm
from aiea_service.evolution.state import Generation, GenerationPlan, History, Proposal, Proposer


@dataclass(frozen=True)
class Params:
    pop_size: int
    max_evals: int


State = History  # nothing to keep but the real evaluations


def plan(pop_size: int, n_evals: int, max_evals: int, variant: str = "paper") -> GenerationPlan:
    """N new random bodies (capped by the evaluations left), all trained."""
    k = min(pop_size, max_evals - n_evals)
    return GenerationPlan(k, k)


def ask(state: State, params: Params, rng: np.random.Generator) -> tuple[Proposal, State]:
    new = Proposer(state)
    k = plan(params.pop_size, state.n_evals, params.max_evals).trainings
    out = tuple(new.candidate(new.index.new_random(rng), "init", None, selected=True) for _ in range(k))
    return Proposal(out), new.state(state)


def tell(state: State, params: Params, generation: Generation) -> State:
    return state.advanced(generation)


ENTRY = Algorithm("random", "Random search", ask, tell, State,
                  lambda config, rollout: Params(config.pop_size, config.budget()), plan, audit_scores=None,
                  variants=("paper",), summary="uniformly random valid bodies, every one trained", colour="#4b5563")
