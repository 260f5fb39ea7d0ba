"""What a run knows between generations, rebuilt from the archive on resume."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .designs import EvaluatedDesign
from .structures import Registry


@dataclass
class Candidate:
    """A body proposed in a generation (scored by the surrogate and/or evaluated for real)."""

    candidate_id: int
    generation: int
    body: np.ndarray
    origin: str  # init | mutation | local_search | crossover
    parent_eval_id: int | None = None
    score: object | None = None  # surrogate.SurrogateScore (AIEA)
    predicted: float | None = None  # model prediction (BO posterior mean, RFEA forest)
    selected: bool = False
    eval_id: int | None = None  # set when selected for a real evaluation
    parent2_eval_id: int | None = None  # the other parent of a crossover child
    rf_score: float | None = None  # audited AIEA generations: the RFEA forest's prediction (Fig. 13)


@dataclass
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


@dataclass
class GenerationPlan:
    candidates: list[Candidate]
    costs: dict[str, float] = field(default_factory=dict)  # surrogate / error phase env steps and seconds


@dataclass
class SearchState:
    """Real evaluations so far (in eval_id order) plus the bookkeeping the algorithms need."""

    designs: list[RealDesign] = field(default_factory=list)
    local_search_used: set[int] = field(default_factory=set)  # eval_ids already used as O2 parents
    error_cache: dict = field(default_factory=dict)  # eval_id -> ErrorEstimate
    next_candidate_id: int = 0
    generation: int = 0
    population: list[int] = field(default_factory=list)  # GA's current population (eval_ids)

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

    def registry(self) -> Registry:
        return Registry(d.body for d in self.designs)

    def new_candidate(self, generation: int, body: np.ndarray, origin: str, parent: int | None,
                      parent2: int | None = None) -> Candidate:
        c = Candidate(self.next_candidate_id, generation, np.asarray(body, dtype=np.int8), origin, parent,
                      parent2_eval_id=parent2)
        self.next_candidate_id += 1
        return c


def survival_rate(n_cur: int, n_max: int) -> float:
    """The paper's lambda = 0.6 (1 - N_cur / N_max)."""
    return 0.6 * (1 - n_cur / n_max)


def n_selected(pop_size: int, n_cur: int, n_max: int) -> int:
    """k = min(N_max - N_cur, max(1, ceil(lambda N))): the budget is never exceeded."""
    return min(n_max - n_cur, max(1, math.ceil(survival_rate(n_cur, n_max) * pop_size)))


def generation_rng(seed: int, generation: int) -> np.random.Generator:
    """Each generation's own stream: a resumed run redraws exactly what the lost one drew."""
    return np.random.default_rng([seed, generation, 0xA1EA])
