"""EvoGym's GA, one generation (evogym-spec.md §10), and GAC (uniform crossover variant).

Survivors keep their fitness and controller; the rest of the population is replaced by
children of uniformly drawn survivors, each trained for real. No surrogate.
"""

from __future__ import annotations

import math

import numpy as np

from .state import GenerationPlan, SearchState
from .structures import crossover, is_valid


def survivors(pop_size: int, n_evals: int, max_evals: int) -> int:
    """max(2, ceil(pop_size * 0.6 (max_evals - n_evals - 1) / (max_evals - 1))), and at most
    pop_size - 1 so every generation has a child to train (EvoGym's rule keeps a population of 2
    whole for ever)."""
    s = 0.6 * (max_evals - n_evals - 1) / max(max_evals - 1, 1)
    return max(1, min(pop_size - 1, max(2, math.ceil(pop_size * s))))


def ga_generation(state: SearchState, generation: int, rng: np.random.Generator, *, pop_size: int, max_evals: int,
                  use_crossover: bool = False, **_) -> GenerationPlan:
    reg = state.registry()
    reg.start_generation()
    pop = sorted((d for d in state.designs if d.eval_id in state.population and d.status == "ok"),
                 key=lambda d: (-d.fitness, d.eval_id))
    keep = pop[: survivors(pop_size, state.n_evals, max_evals)]  # ALGO LOGIC: survivors keep their place
    state.population = [d.eval_id for d in keep]  # children join once they are trained
    n_children = min(pop_size - len(keep), max_evals - state.n_evals)
    out = []
    while len(out) < n_children:
        parent = keep[int(rng.integers(len(keep)))]  # ALGO LOGIC: uniformly drawn survivor
        if use_crossover and len(keep) >= 2:
            other = keep[int(rng.integers(len(keep)))]
            child = crossover(parent.body, other.body, rng).children[0]
            body = child if (is_valid(child) and reg.claim(child)) else reg.new_mutant(child, rng)
            origin = "crossover"
        else:
            body, origin = reg.new_mutant(parent.body, rng), "mutation"
        c = state.new_candidate(generation, body, origin, parent.eval_id)
        c.selected = True  # every child is trained
        out.append(c)
    return GenerationPlan(out, {})
