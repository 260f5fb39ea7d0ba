"""EvoGym's GA as ask/tell (docs/evogym-physics.md §10), and GAC (uniform crossover variant:
the paper's crossover with probability 0.9, each voxel swapped with probability 0.3, then
EvoGym's mutation at rate 0.1 of each child; both children of a pair are kept).

Survivors keep their fitness and controller; the rest of the population is replaced by
children of uniformly drawn survivors, each trained for real. No surrogate. The survivor rule
(:func:`survivors_of`) is written once: ``ask`` draws parents from it, ``tell`` keeps it as the
population (RFEA shares both).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from .state import Candidate, Generation, GenerationPlan, History, Proposal, Proposer, RealDesign


@dataclass(frozen=True)
class Params:
    pop_size: int
    max_evals: int
    use_crossover: bool = False  # True: GAC


@dataclass(frozen=True)
class State(History):
    """The history plus the current population (eval_ids: survivors and trained children)."""

    population: tuple[int, ...] = ()


def survivors(pop_size: int, n_evals: int, max_evals: int) -> int:
    """max(2, ceil(pop_size * 0.6 (max_evals - n_evals - 1) / (max_evals - 1))), and at most
    pop_size - 1 so every generation has a child to train (EvoGym's rule keeps a population of 2
    whole for ever)."""
    s = 0.6 * (max_evals - n_evals - 1) / max(max_evals - 1, 1)
    return max(1, min(pop_size - 1, max(2, math.ceil(pop_size * s))))


def n_children(pop_size: int, kept: int, n_evals: int, max_evals: int) -> int:
    """The children that replace all but the ``kept`` survivors, capped by the evaluations left."""
    return min(pop_size - kept, max_evals - n_evals)


def plan(pop_size: int, n_evals: int, max_evals: int, variant: str = "paper") -> GenerationPlan:
    """A generation's sizes when every survivor is a success: ``n_children`` proposed, all trained."""
    k = n_children(pop_size, survivors(pop_size, n_evals, max_evals), n_evals, max_evals)
    return GenerationPlan(k, k)


def survivors_of(state: State, pop_size: int, max_evals: int) -> list[RealDesign]:
    """The population's best ``survivors(...)`` designs, best first (ties: earlier evaluation)."""
    pop = sorted((d for d in state.designs if d.eval_id in state.population and d.status == "ok"),
                 key=lambda d: (-d.fitness, d.eval_id))
    return pop[: survivors(pop_size, state.n_evals, max_evals)]  # ALGO LOGIC: survivors keep their place


def ask(state: State, params: Params, rng: np.random.Generator) -> tuple[Proposal, State]:
    """The children that replace the non-survivors, every one selected for training."""
    new = Proposer(state)
    keep = survivors_of(state, params.pop_size, params.max_evals)
    need = n_children(params.pop_size, len(keep), state.n_evals, params.max_evals)
    out = []
    while len(out) < need:
        parent = keep[int(rng.integers(len(keep)))]  # ALGO LOGIC: uniformly drawn survivor
        if params.use_crossover and len(keep) >= 2:
            others = [d for d in keep if d.eval_id != parent.eval_id]  # two different parents
            other = others[int(rng.integers(len(others)))]
            # ALGO LOGIC: GAC, crossover (p 0.9, swap 0.3) then mutation (0.1) of both children
            out += new.crossover_children(parent, other, rng, need - len(out))
        else:
            out.append(new.mutant(parent, rng))
    return Proposal(tuple(_selected(c) for c in out)), new.state(state)  # every child is trained


def tell(state: State, params: Params, generation: Generation) -> State:
    """The population becomes the survivors (the same rule ``ask`` drew parents from, at the same
    N_cur) plus the generation's successfully trained children."""
    keep = survivors_of(state, params.pop_size, params.max_evals)
    children = [d.eval_id for d in sorted(generation.trained, key=lambda d: d.eval_id) if d.status == "ok"]
    return state.advanced(generation, population=tuple(d.eval_id for d in keep) + tuple(children))


def _selected(c: Candidate) -> Candidate:
    return dataclasses.replace(c, selected=True)
