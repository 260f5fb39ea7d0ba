"""AIEA, one generation (the paper's Algorithm 1, lines 10-32), readable top to bottom.

ALGO LOGIC lines are the research-significant ones; the rest is bookkeeping.
Variants: ``aiea`` (paper), ``aiea-noe`` (no error estimation, Fig. 5-6 ablation),
``aieac`` (O1 by the paper's crossover of two parents, probability 0.9 with voxel swap 0.3,
then EvoGym's mutation at 0.1 of each child). ``variant="code"`` follows the authors'
released code (docs/authors-code.md §1, §3, §4): binary-tournament parents; P = the top N excluding
this generation's local-search parent (from generation 2 on); their clipped fill/perturbation
noise with the F_j > f_m/3 filter; and their selection: only children that beat their matched
design (r-hat >= f_m or r-hat + e > f_m) are candidates, the top k of them by r-hat + e with
k = max(4, ceil(0.6 N (N_max - N_cur - 1) / (N_max - 1))). Two deliberate departures from their
code, both so the budget holds: k is capped by the evaluations left, and when fewer than 4
children pass the filter the rest of the top k by score fill it (their fallback, a buggy
per-operator top k, can train up to 2k + 3).
"""

from __future__ import annotations

import math

import numpy as np

from .ga import crossover_children
from .state import GenerationPlan, SearchState, n_selected
from .surrogate import score_generation

CODE_MIN_SELECTED = 4  # the authors' floor on the selected count (and their fallback threshold)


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
    # ALGO LOGIC: O2's parent p_best, the best design not yet used for local search (lines 16-20)
    fresh = [d for d in ranked if d.eval_id not in state.local_search_used]
    p_best = fresh[0] if fresh else ranked[0]
    state.local_search_used.add(p_best.eval_id)
    if variant == "code" and generation > 1:  # the authors' maintain_pop: P leaves out the next p_best
        population = [d for d in ranked if d.eval_id != p_best.eval_id][:pop_size] or ranked[:pop_size]
    else:
        population = ranked[:pop_size]  # ALGO LOGIC: P = the top N real-evaluated designs
    out = []

    # ALGO LOGIC: O1, N children by variation of parents drawn from P (lines 11-15)
    while len(out) < pop_size:
        parent = pick_parent(population, rng, variant)
        if use_crossover and len(population) >= 2:  # AIEAC: crossover (p 0.9, swap 0.3), then mutation (0.1)
            other = pick_parent([d for d in population if d.eval_id != parent.eval_id], rng, variant)
            out += crossover_children(state, reg, generation, parent, other, rng, pop_size - len(out))
        else:
            out.append(state.new_candidate(generation, reg.new_mutant(parent.body, rng), "mutation", parent.eval_id))

    # ALGO LOGIC: O2, N children by local search around p_best (lines 16-20)
    for _ in range(pop_size):
        out.append(state.new_candidate(generation, reg.new_mutant(p_best.body, rng), "local_search", p_best.eval_id))

    # ALGO LOGIC: cheap evaluation of all 2N by action inheritance + error estimation (lines 22-27)
    scored = score_generation(task, [c.body for c in out], state.surrogate_designs(), rng, state.error_cache,
                              variant=variant, with_error=with_error, rollout_fn=evaluator.rollout,
                              error_rng=error_rng)
    for c, s in zip(out, scored.scores):
        c.score = s

    # ALGO LOGIC: environmental selection, the top k = min(N_max - N_cur, max(1, ceil(lambda N))) (lines 28-29)
    order = sorted(range(len(out)), key=lambda i: (-out[i].score.score, i))
    if variant == "code":
        order = code_selection(out, order, code_k(pop_size, state.n_evals, max_evals))
    else:
        order = order[:n_selected(pop_size, state.n_evals, max_evals)]
    for i in order:
        out[i].selected = True
    return GenerationPlan(out, {"surrogate_env_steps": scored.candidate_env_steps,
                                "surrogate_cpu_s": scored.candidate_cpu_s, "surrogate_wall_s": scored.candidate_wall_s,
                                "error_env_steps": scored.error_env_steps, "error_cpu_s": scored.error_cpu_s,
                                "error_wall_s": scored.error_wall_s})


def code_k(pop_size: int, n_cur: int, n_max: int) -> int:
    """The authors' selected count, k = max(4, ceil(N * 0.6 (N_max - N_cur - 1) / (N_max - 1))),
    capped by the evaluations left (their code overshoots the budget instead)."""
    p = 0.6 * (n_max - n_cur - 1) / max(n_max - 1, 1)
    return min(n_max - n_cur, max(CODE_MIN_SELECTED, math.ceil(pop_size * p)))


def beats_matched(score) -> bool:
    """The authors' filter: a child is a candidate only if it beats its matched design m,
    r-hat >= f_m or r-hat + e > f_m."""
    return score.r_hat >= score.matched_fitness or score.score > score.matched_fitness


def code_selection(candidates: list, order: list[int], k: int) -> list[int]:
    """Indices selected by the authors' rule, from ``order`` (best score first): the top k of
    the children passing ``beats_matched``; if fewer than 4 pass, the best of the others fill to k."""
    passed = [i for i in order if beats_matched(candidates[i].score)]
    if len(passed) >= CODE_MIN_SELECTED:
        return passed[:k]
    return (passed + [i for i in order if i not in passed])[:k]
