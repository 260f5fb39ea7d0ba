"""EvoGym's GA, one generation (docs/evogym-physics.md §10), and GAC (uniform crossover variant:
the paper's crossover with probability 0.9, each voxel swapped with probability 0.3, then
EvoGym's mutation at rate 0.1 of each child; both children of a pair are kept).

Survivors keep their fitness and controller; the rest of the population is replaced by
children of uniformly drawn survivors, each trained for real. No surrogate.
"""

from __future__ import annotations

import math

import numpy as np

from .state import GenerationPlan, SearchState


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
            others = [d for d in keep if d.eval_id != parent.eval_id]  # two different parents
            other = others[int(rng.integers(len(others)))]
            # ALGO LOGIC: GAC, crossover (p 0.9, swap 0.3) then mutation (0.1) of both children
            out += crossover_children(state, reg, generation, parent, other, rng, n_children - len(out))
        else:
            out.append(state.new_candidate(generation, reg.new_mutant(parent.body, rng), "mutation", parent.eval_id))
    for c in out:
        c.selected = True  # every child is trained
    return GenerationPlan(out, {})


def crossover_children(state: SearchState, reg, generation: int, parent, other, rng: np.random.Generator,
                       room: int) -> list:
    """Candidates from one pair (``Registry.new_offspring``), at most ``room`` of them: child i of
    parent i, origin ``crossover`` when the crossover draw applied it (else a mutant of its parent)."""
    off = reg.new_offspring(parent.body, other.body, rng, n_children=min(2, room))
    pairs = ((parent, other), (other, parent))
    return [state.new_candidate(generation, body, "crossover", own.eval_id, second.eval_id)
            if off.crossover.applied else state.new_candidate(generation, body, "mutation", own.eval_id)
            for body, (own, second) in zip(off.children, pairs)]
