"""AIEA as ask/tell (the paper's Algorithm 1), readable top to bottom.

``ask`` is one generation's lines 10-29 (variation, approximated evaluation, environmental
selection); the run loop (``run.py``) does lines 1-9 (the random initial population, the budget)
and line 30 (the real evaluation of the survivors); ``tell`` is lines 31-34 (the pool update).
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

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from .error_estimation import ErrorEstimate
from .readings import reading_audit_errors
from .replay import RolloutFn
from .rfea import rf_audit_scores
from .state import Candidate, Generation, GenerationPlan, History, Proposal, Proposer, error_rng
from .surrogate import score_generation

CODE_MIN_SELECTED = 4  # the authors' floor on the selected count (and their fallback threshold)


@dataclass(frozen=True)
class Params:
    """One AIEA run's settings: the variant switches of the registry's three AIEA entries."""

    task: str
    pop_size: int  # N
    max_evals: int  # N_max, the budget of real evaluations
    seed: int  # the run seed (e_m's streams, ``state.error_rng``)
    rollout: RolloutFn  # the evaluator's batched rollout (the surrogate's replays)
    variant: str = "paper"  # paper | code (docs/authors-code.md)
    with_error: bool = True  # False: AIEA-noE
    use_crossover: bool = False  # True: AIEAC
    error_reading: str = "column"  # Eq. 7's a*_m + r_j: column replaced (authors' code) | additive (paper)


@dataclass(frozen=True)
class State(History):
    """AIEA's state: the history plus the designs already used as O2's parent and a cache of e_m
    (a pure function of its design: on resume the cache starts empty and refills identically)."""

    local_search_used: frozenset[int] = frozenset()  # eval_ids already used as O2 parents
    errors: Mapping[int, ErrorEstimate] = field(default_factory=lambda: MappingProxyType({}))


def ask(state: State, params: Params, rng: np.random.Generator) -> tuple[Proposal, State]:
    """Propose 2N candidates, score them with action inheritance, mark the top k selected."""
    new = Proposer(state)
    ranked = state.ranked()
    # ALGO LOGIC: O2's parent p_best, the best design not yet used for local search (lines 16-20)
    fresh = [d for d in ranked if d.eval_id not in state.local_search_used]
    p_best = fresh[0] if fresh else ranked[0]
    if params.variant == "code" and state.generation > 1:  # the authors' maintain_pop: P leaves out the next p_best
        population = [d for d in ranked if d.eval_id != p_best.eval_id][:params.pop_size] or ranked[:params.pop_size]
    else:
        population = ranked[:params.pop_size]  # ALGO LOGIC: P = the top N real-evaluated designs
    out = []

    # ALGO LOGIC: O1, N children by variation of parents drawn from P (lines 11-15)
    while len(out) < params.pop_size:
        parent = pick_parent(population, rng, params.variant)
        if params.use_crossover and len(population) >= 2:  # AIEAC: crossover (p 0.9, swap 0.3), then mutation (0.1)
            other = pick_parent([d for d in population if d.eval_id != parent.eval_id], rng, params.variant)
            out += new.crossover_children(parent, other, rng, params.pop_size - len(out))
        else:
            out.append(new.mutant(parent, rng))

    # ALGO LOGIC: O2, N children by local search around p_best (lines 16-20)
    for _ in range(params.pop_size):
        out.append(new.mutant(p_best, rng, "local_search"))

    # ALGO LOGIC: cheap evaluation of all 2N by action inheritance + error estimation (lines 22-27)
    errors = dict(state.errors)
    scored = score_generation(params.task, [c.body for c in out], state.surrogate_designs(), rng, errors,
                              variant=params.variant, with_error=params.with_error, rollout_fn=params.rollout,
                              error_rng=lambda eval_id: error_rng(params.seed, eval_id),
                              error_reading=params.error_reading)
    scores = scored.scores

    # ALGO LOGIC: environmental selection, the top k = min(N_max - N_cur, max(1, ceil(lambda N))) (lines 28-29)
    order = sorted(range(len(out)), key=lambda i: (-scores[i].score, i))
    k = plan(params.pop_size, state.n_evals, params.max_evals, params.variant).trainings
    order = code_selection(scores, order, k) if params.variant == "code" else order[:k]
    chosen = set(order)
    candidates = tuple(dataclasses.replace(c, score=s, selected=i in chosen) for i, (c, s) in enumerate(zip(out, scores)))
    costs = {"surrogate_env_steps": scored.candidate_env_steps, "surrogate_cpu_s": scored.candidate_cpu_s,
             "surrogate_wall_s": scored.candidate_wall_s, "error_env_steps": scored.error_env_steps,
             "error_cpu_s": scored.error_cpu_s, "error_wall_s": scored.error_wall_s}
    return Proposal(candidates, costs), dataclasses.replace(new.state(state), errors=MappingProxyType(errors))


def plan(pop_size: int, n_evals: int, max_evals: int, variant: str = "paper") -> GenerationPlan:
    """A generation's sizes: 2N candidates (N by variation, N by local search), the top k trained,
    k = ``n_selected`` (``code_k`` for the code variant). ``ask`` selects exactly this k."""
    k = code_k(pop_size, n_evals, max_evals) if variant == "code" else n_selected(pop_size, n_evals, max_evals)
    return GenerationPlan(k, 2 * pop_size)


def tell(state: State, params: Params, generation: Generation) -> State:
    """Pool updating (lines 31-34): N_cur grows, S and A gain the re-evaluated designs (P, the top N,
    is read off them by the next ``ask``); this generation's local-search parent is used up."""
    used = {c.parent_eval_id for c in generation.candidates if c.origin == "local_search"}
    return state.advanced(generation, local_search_used=state.local_search_used | used)


def audit_extras(state: State, params: Params, candidates: tuple[Candidate, ...], generation: int
                 ) -> tuple[Candidate, ...]:
    """An audited generation's other scores of the same candidates: the RFEA forest's (Fig. 13) and
    e_m under both of Eq. 7's readings, each from its own stream, so the run draws what it would unaudited."""
    candidates = rf_audit_scores(state, candidates, params.seed, generation)
    return reading_audit_errors(params.task, state, candidates, params.seed, params.variant, params.rollout)


def pick_parent(pop: list, rng: np.random.Generator, variant: str):
    """A parent from P: uniformly (paper), or a binary tournament on real fitness (code)."""
    if variant == "code" and len(pop) >= 2:
        a, b = rng.choice(len(pop), size=2, replace=False)
        return pop[a] if pop[a].fitness >= pop[b].fitness else pop[b]
    return pop[int(rng.integers(len(pop)))]


def survival_rate(n_cur: int, n_max: int) -> float:
    """The paper's lambda = 0.6 (1 - N_cur / N_max)."""
    return 0.6 * (1 - n_cur / n_max)


def n_selected(pop_size: int, n_cur: int, n_max: int) -> int:
    """k = min(N_max - N_cur, max(1, ceil(lambda N))): the budget is never exceeded."""
    return min(n_max - n_cur, max(1, math.ceil(survival_rate(n_cur, n_max) * pop_size)))


def code_k(pop_size: int, n_cur: int, n_max: int) -> int:
    """The authors' selected count, k = max(4, ceil(N * 0.6 (N_max - N_cur - 1) / (N_max - 1))),
    capped by the evaluations left (their code overshoots the budget instead)."""
    p = 0.6 * (n_max - n_cur - 1) / max(n_max - 1, 1)
    return min(n_max - n_cur, max(CODE_MIN_SELECTED, math.ceil(pop_size * p)))


def beats_matched(score) -> bool:
    """The authors' filter: a child is a candidate only if it beats its matched design m,
    r-hat >= f_m or r-hat + e > f_m."""
    return score.r_hat >= score.matched_fitness or score.score > score.matched_fitness


def code_selection(scores: list, order: list[int], k: int) -> list[int]:
    """Indices selected by the authors' rule, from ``order`` (best score first): the top k of
    the children passing ``beats_matched``; if fewer than 4 pass, the best of the others fill to k."""
    passed = [i for i in order if beats_matched(scores[i])]
    if len(passed) >= CODE_MIN_SELECTED:
        return passed[:k]
    return (passed + [i for i in order if i not in passed])[:k]
