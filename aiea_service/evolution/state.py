"""The records every algorithm shares: candidates, real evaluations, one generation's outcome,
the history part of a search state, and the run's random streams.

Each algorithm (``aiea``, ``ga``, ``bo``, ``rfea``) has its own frozen ``State`` built on
:class:`History` and its own ``Params``; ``ask(state, params, rng) -> (Proposal, state)``
proposes a generation and ``tell(state, params, Generation) -> state`` folds its outcome in (as
in evosax, ``tell`` sees the params: GA's survivor count depends on N and N_max). The run loop
(``run.py``) tells live results and, on resume, the stored generations: one rule for both.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from .designs import EvaluatedDesign
from .structures import DesignIndex
from .surrogate import SurrogateScore


@dataclass(frozen=True)
class Candidate:
    """A body proposed in a generation (scored by the surrogate and/or evaluated for real)."""

    candidate_id: int
    generation: int
    body: np.ndarray
    origin: str  # init | mutation | local_search | crossover
    parent_eval_id: int | None = None
    score: SurrogateScore | None = None  # action inheritance (the AIEA family)
    predicted: float | None = None  # model prediction (BO posterior mean, RFEA forest)
    selected: bool = False
    eval_id: int | None = None  # set by the run loop when selected for a real evaluation
    parent2_eval_id: int | None = None  # the other parent of a crossover child
    rf_score: float | None = None  # audited AIEA generations: the RFEA forest's prediction (Fig. 13)
    error_column: float | None = None  # audited AIEA generations: e_m under Eq. 7's column reading
    error_additive: float | None = None  # ... and under its additive reading (evolution/readings.py)


@dataclass(frozen=True)
class RealDesign:
    eval_id: int
    candidate_id: int
    generation: int
    body: np.ndarray
    origin: str
    status: str  # ok | failed
    fitness: float | None
    actions: np.ndarray | None
    reset_seed: int | None = None  # reset seed of the a* episode (None: an old archive without it)


@dataclass(frozen=True)
class Proposal:
    """What ``ask`` proposes: the generation's candidates (``selected`` marks the ones to train)
    and the cost of proposing them (surrogate / error phase env steps and seconds, BO's GP)."""

    candidates: tuple[Candidate, ...]
    costs: Mapping[str, float] = field(default_factory=dict)


class GenerationPlan(NamedTuple):
    """The sizes of one generation after the first, as the algorithm's ``ask`` makes it when every
    training succeeds (each module's ``plan``; the cost estimate replays them without training)."""

    trainings: int  # candidates selected for real training: the budget this generation spends
    candidates: int  # candidates proposed: what an audited generation trains off budget


@dataclass(frozen=True)
class Generation:
    """What ``tell`` learns: a generation's candidates and the real evaluations of the selected
    ones (eval_id order), live from the evaluator or read back from the store on resume."""

    number: int
    candidates: tuple[Candidate, ...]
    trained: tuple[RealDesign, ...]


@dataclass(frozen=True)
class History:
    """The part of every algorithm's state: real evaluations so far (eval_id order), the next
    candidate id and the next generation's number."""

    designs: tuple[RealDesign, ...] = ()
    next_candidate_id: int = 0
    generation: int = 0

    @property
    def n_evals(self) -> int:
        return len(self.designs)

    def ok(self) -> list[RealDesign]:
        return [d for d in self.designs if d.status == "ok"]

    def ranked(self) -> list[RealDesign]:
        """Successful designs, best first (ties: earlier evaluation first)."""
        return sorted(self.ok(), key=lambda d: (-d.fitness, d.eval_id))

    def best(self) -> RealDesign | None:
        r = self.ranked()
        return r[0] if r else None

    def surrogate_designs(self) -> list[EvaluatedDesign]:
        return [EvaluatedDesign(d.eval_id, d.body, d.actions, d.fitness, d.reset_seed) for d in self.ok()]

    def advanced(self, generation: Generation, **own):
        """This state after ``generation`` (plus the algorithm's ``own`` fields): its trainings
        join the designs, candidate ids continue after its last, the next generation follows."""
        ids = [c.candidate_id for c in generation.candidates]
        return dataclasses.replace(
            self, designs=self.designs + tuple(sorted(generation.trained, key=lambda d: d.eval_id)),
            next_candidate_id=max([self.next_candidate_id, *(i + 1 for i in ids)]),
            generation=generation.number + 1, **own)


class Proposer:
    """Numbers one generation's new candidates and keeps their bodies new (never evaluated in the
    run, never twice in the generation: ``structures.DesignIndex``)."""

    def __init__(self, state: History):
        self.index = DesignIndex(d.body for d in state.designs)
        self.index.start_generation()
        self.generation = state.generation
        self.next_id = state.next_candidate_id

    def candidate(self, body: np.ndarray, origin: str, parent: int | None, parent2: int | None = None,
                  **fields) -> Candidate:
        c = Candidate(self.next_id, self.generation, np.asarray(body, dtype=np.int8), origin, parent,
                      parent2_eval_id=parent2, **fields)
        self.next_id += 1
        return c

    def mutant(self, parent: RealDesign, rng: np.random.Generator, origin: str = "mutation") -> Candidate:
        return self.candidate(self.index.new_mutant(parent.body, rng), origin, parent.eval_id)

    def crossover_children(self, parent: RealDesign, other: RealDesign, rng: np.random.Generator,
                           room: int) -> list[Candidate]:
        """Candidates from one pair (``DesignIndex.new_offspring``), at most ``room`` of them: child i of
        parent i, origin ``crossover`` when the crossover draw applied it (else a mutant of its parent)."""
        off = self.index.new_offspring(parent.body, other.body, rng, n_children=min(2, room))
        pairs = ((parent, other), (other, parent))
        return [self.candidate(body, "crossover", own.eval_id, second.eval_id)
                if off.crossover.applied else self.candidate(body, "mutation", own.eval_id)
                for body, (own, second) in zip(off.children, pairs)]

    def state(self, state: History):
        """``state`` with candidate ids continuing after the ones handed out here."""
        return dataclasses.replace(state, next_candidate_id=self.next_id)


def generation_rng(seed: int, generation: int) -> np.random.Generator:
    """Each generation's own stream: a resumed run redraws exactly what the lost one drew."""
    return np.random.default_rng([seed, generation, 0xA1EA])


def error_rng(seed: int, eval_id: int) -> np.random.Generator:
    """The stream of e_m's perturbations of design ``eval_id``: e_m is a pure function of the design."""
    return np.random.default_rng([seed, eval_id, 0xE77])
