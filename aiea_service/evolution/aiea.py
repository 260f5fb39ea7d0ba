"""AIEA, one generation (the paper's Algorithm 1, lines 10-32), readable top to bottom.

ALGO LOGIC lines are the research-significant ones; the rest is bookkeeping.
Variants: ``aiea`` (paper), ``aiea-noe`` (no error estimation, Fig. 5-6 ablation),
``aieac`` (O1 by uniform crossover of two parents, then mutation). ``variant="code"``
follows the authors' released code where it differs cheaply: binary-tournament parents and
their clipped fill/perturbation noise with the F_j > f_m/3 filter.
"""

from __future__ import annotations

import numpy as np

from .state import GenerationPlan, SearchState, n_selected
from .structures import crossover, is_valid
from .surrogate import score_generation


def pick_parent(pop: list, rng: np.random.Generator, variant: str):
    """A parent from P: uniformly (paper), or a binary tournament on real fitness (code)."""
    if variant == "code" and len(pop) >= 2:
        a, b = rng.choice(len(pop), size=2, replace=False)
        return pop[a] if pop[a].fitness >= pop[b].fitness else pop[b]
    return pop[int(rng.integers(len(pop)))]


def aiea_generation(state: SearchState, generation: int, rng: np.random.Generator, *, task: str, pop_size: int,
                    max_evals: int, evaluator, variant: str = "paper", with_error: bool = True,
                    use_crossover: bool = False, error_rng=None, **_) -> GenerationPlan:
    """Propose 2N candidates, score them with action inheritance, mark the top k selected."""
    reg = state.registry()
    reg.start_generation()
    ranked = state.ranked()
    population = ranked[:pop_size]  # ALGO LOGIC: P = the top N real-evaluated designs
    out = []

    # ALGO LOGIC: O1, N children by variation of parents drawn from P (lines 11-15)
    while len(out) < pop_size:
        parent = pick_parent(population, rng, variant)
        if use_crossover:
            other = pick_parent(population, rng, variant)
            child = crossover(parent.body, other.body, rng).children[0]
            body = child if (is_valid(child) and reg.claim(child)) else reg.new_mutant(child, rng)
            out.append(state.new_candidate(generation, body, "crossover", parent.eval_id))
        else:
            out.append(state.new_candidate(generation, reg.new_mutant(parent.body, rng), "mutation", parent.eval_id))

    # ALGO LOGIC: O2, N children by local search around the best design not yet used (lines 16-20)
    fresh = [d for d in ranked if d.eval_id not in state.local_search_used]
    p_best = fresh[0] if fresh else ranked[0]
    state.local_search_used.add(p_best.eval_id)
    for _ in range(pop_size):
        out.append(state.new_candidate(generation, reg.new_mutant(p_best.body, rng), "local_search", p_best.eval_id))

    # ALGO LOGIC: cheap evaluation of all 2N by action inheritance + error estimation (lines 22-27)
    scored = score_generation(task, [c.body for c in out], state.surrogate_designs(), rng, state.error_cache,
                              variant=variant, with_error=with_error, rollout_fn=evaluator.rollout,
                              error_rng=error_rng)
    for c, s in zip(out, scored.scores):
        c.score = s

    # ALGO LOGIC: environmental selection, the top k = min(N_max - N_cur, max(1, ceil(lambda N))) (lines 28-29)
    k = n_selected(pop_size, state.n_evals, max_evals)
    order = sorted(range(len(out)), key=lambda i: (-out[i].score.score, i))
    for i in order[:k]:
        out[i].selected = True
    return GenerationPlan(out, {"surrogate_env_steps": scored.candidate_env_steps,
                                "surrogate_cpu_s": scored.candidate_cpu_s, "surrogate_wall_s": scored.candidate_wall_s,
                                "error_env_steps": scored.error_env_steps, "error_cpu_s": scored.error_cpu_s,
                                "error_wall_s": scored.error_wall_s})
