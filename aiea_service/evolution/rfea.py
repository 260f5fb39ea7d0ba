"""RFEA baseline: EvoGym's GA loop, but each generation makes twice the offspring it needs and
a random forest (300 trees on one-hot bodies, refit on every real evaluation) picks which are
trained for real (the paper's surrogate-assisted baseline)."""

from __future__ import annotations

import numpy as np

from .encoding import one_hot
from .ga import survivors
from .state import GenerationPlan, SearchState

TREES = 300


def forest_predictions(designs: list, bodies: list, random_state: int, trees: int = TREES) -> np.ndarray:
    """RFEA's model: a forest of ``trees`` trees on one-hot bodies fitted on ``designs`` (every
    successful real evaluation so far: body -> fitness), and its predictions for ``bodies``."""
    from sklearn.ensemble import RandomForestRegressor

    forest = RandomForestRegressor(n_estimators=trees, random_state=random_state, n_jobs=1)
    forest.fit(one_hot([d.body for d in designs]), np.array([d.fitness for d in designs]))
    return forest.predict(one_hot(bodies)) if len(bodies) else np.zeros(0)


def rf_audit_scores(state: SearchState, candidates: list, seed: int, generation: int, trees: int = TREES) -> None:
    """Fig. 13's comparison: the RFEA forest's prediction of each candidate of an audited AIEA
    generation (``Candidate.rf_score``), same features and settings as RFEA, fitted on the run's
    real evaluations so far. Its own stream, so the AIEA run draws exactly what it would unaudited."""
    random_state = int(np.random.default_rng([seed, generation, 0xF0857]).integers(2**31 - 1))
    pred = forest_predictions(state.ok(), [c.body for c in candidates], random_state, trees)
    for c, p in zip(candidates, pred):
        c.rf_score = float(p)


def rfea_generation(state: SearchState, generation: int, rng: np.random.Generator, *, pop_size: int, max_evals: int,
                    trees: int = TREES, **_) -> GenerationPlan:
    reg = state.registry()
    reg.start_generation()
    pop = sorted((d for d in state.designs if d.eval_id in state.population and d.status == "ok"),
                 key=lambda d: (-d.fitness, d.eval_id))
    keep = pop[: survivors(pop_size, state.n_evals, max_evals)]
    state.population = [d.eval_id for d in keep]
    need = min(pop_size - len(keep), max_evals - state.n_evals)
    out = []
    for _ in range(2 * need):  # ALGO LOGIC: twice the offspring the GA needs
        parent = keep[int(rng.integers(len(keep)))]
        out.append(state.new_candidate(generation, reg.new_mutant(parent.body, rng), "mutation", parent.eval_id))
    pred = forest_predictions(state.ok(), [c.body for c in out], int(rng.integers(2**31 - 1)), trees)
    for i in sorted(range(len(out)), key=lambda i: (-pred[i], i))[:need]:  # ALGO LOGIC: the forest picks
        out[i].selected = True
    for c, p in zip(out, pred):
        c.predicted = float(p)
    return GenerationPlan(out, {})
