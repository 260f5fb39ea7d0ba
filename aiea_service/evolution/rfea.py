"""RFEA baseline: EvoGym's GA loop, but each generation makes twice the offspring it needs and
a random forest (300 trees on one-hot bodies, refit on every real evaluation) picks which are
trained for real (the paper's surrogate-assisted baseline)."""

from __future__ import annotations

import numpy as np

from .encoding import one_hot
from .ga import survivors
from .state import GenerationPlan, SearchState

TREES = 300


def rfea_generation(state: SearchState, generation: int, rng: np.random.Generator, *, pop_size: int, max_evals: int,
                    trees: int = TREES, **_) -> GenerationPlan:
    from sklearn.ensemble import RandomForestRegressor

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
    ok = state.ok()
    forest = RandomForestRegressor(n_estimators=trees, random_state=int(rng.integers(2**31 - 1)), n_jobs=1)
    forest.fit(one_hot([d.body for d in ok]), np.array([d.fitness for d in ok]))
    pred = forest.predict(one_hot([c.body for c in out])) if out else np.zeros(0)
    for i in sorted(range(len(out)), key=lambda i: (-pred[i], i))[:need]:  # ALGO LOGIC: the forest picks
        out[i].selected = True
    for c, p in zip(out, pred):
        c.predicted = float(p)
    return GenerationPlan(out, {})
