"""RFEA baseline: EvoGym's GA loop, but each generation makes twice the offspring it needs and
a random forest (300 trees on one-hot bodies, refit on every real evaluation) picks which are
trained for real (the paper's surrogate-assisted baseline). Its state and ``tell`` are the GA's
(survivors plus trained children)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .encoding import one_hot
from .ga import State, n_children, survivors_of
from .ga import plan as ga_plan
from .ga import tell as ga_tell
from .state import Candidate, Generation, GenerationPlan, History, Proposal, Proposer

TREES = 300


@dataclass(frozen=True)
class Params:
    pop_size: int
    max_evals: int
    trees: int = TREES


def forest_predictions(designs: list, bodies: list, random_state: int, trees: int = TREES) -> np.ndarray:
    """RFEA's model: a forest of ``trees`` trees on one-hot bodies fitted on ``designs`` (every
    successful real evaluation so far: body -> fitness), and its predictions for ``bodies``."""
    from sklearn.ensemble import RandomForestRegressor

    forest = RandomForestRegressor(n_estimators=trees, random_state=random_state, n_jobs=1)
    forest.fit(one_hot([d.body for d in designs]), np.array([d.fitness for d in designs]))
    return forest.predict(one_hot(bodies)) if len(bodies) else np.zeros(0)


def rf_audit_scores(state: History, candidates: tuple[Candidate, ...], seed: int, generation: int,
                    trees: int = TREES) -> tuple[Candidate, ...]:
    """Fig. 13's comparison: the candidates of an audited AIEA generation with the RFEA forest's
    prediction of each (``Candidate.rf_score``), same features and settings as RFEA, fitted on the
    run's real evaluations so far. Its own stream, so the AIEA run draws exactly what it would unaudited."""
    random_state = int(np.random.default_rng([seed, generation, 0xF0857]).integers(2**31 - 1))
    pred = forest_predictions(state.ok(), [c.body for c in candidates], random_state, trees)
    return tuple(dataclasses.replace(c, rf_score=float(p)) for c, p in zip(candidates, pred))


def plan(pop_size: int, n_evals: int, max_evals: int, variant: str = "paper") -> GenerationPlan:
    """The GA's trainings (``ga.plan``), proposed twice over for the forest to pick from."""
    k = ga_plan(pop_size, n_evals, max_evals).trainings
    return GenerationPlan(k, 2 * k)


def ask(state: State, params: Params, rng: np.random.Generator) -> tuple[Proposal, State]:
    """Twice the children the GA would train, the forest's best half selected."""
    new = Proposer(state)
    keep = survivors_of(state, params.pop_size, params.max_evals)
    need = n_children(params.pop_size, len(keep), state.n_evals, params.max_evals)
    out = []
    for _ in range(2 * need):  # ALGO LOGIC: twice the offspring the GA needs
        parent = keep[int(rng.integers(len(keep)))]
        out.append(new.mutant(parent, rng))
    pred = forest_predictions(state.ok(), [c.body for c in out], int(rng.integers(2**31 - 1)), params.trees)
    chosen = set(sorted(range(len(out)), key=lambda i: (-pred[i], i))[:need])  # ALGO LOGIC: the forest picks
    return Proposal(tuple(dataclasses.replace(c, selected=i in chosen, predicted=float(p))
                          for i, (c, p) in enumerate(zip(out, pred)))), new.state(state)


def tell(state: State, params: Params, generation: Generation) -> State:
    """The GA's rule (``ga.tell``): survivors plus the trained children."""
    return ga_tell(state, params, generation)
