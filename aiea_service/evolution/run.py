"""One evolutionary run, generation by generation, persisted as it goes and resumable.

The loop (for every algorithm):
  generation 0: N unique random bodies, all trained for real;
  then until the budget of real evaluations is used: the algorithm proposes candidates
  (AIEA scores them with the surrogate and selects the top k), the selected ones are trained,
  and every candidate and training is written to the run's store.

Resume: the store's rows rebuild the search state; a generation's proposals come from its
own random stream (seed, generation), so the interrupted generation is proposed again exactly,
and trainings already stored are not repeated.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .aiea import aiea_generation
from .bo import bo_generation
from .evaluator import Evaluator, RealRequest, eval_seed
from .ga import ga_generation
from .rfea import rf_audit_scores, rfea_generation
from .state import Candidate, GenerationPlan, RealDesign, SearchState, generation_rng

ALGORITHMS: dict[str, tuple[Callable, dict]] = {
    "aiea": (aiea_generation, {}),
    "aiea-noe": (aiea_generation, {"with_error": False}),
    "aieac": (aiea_generation, {"use_crossover": True}),
    "ga": (ga_generation, {}),
    "gac": (ga_generation, {"use_crossover": True}),
    "bo": (bo_generation, {}),
    "rfea": (rfea_generation, {}),
}
POPULATION_ALGORITHMS = ("ga", "gac", "rfea")  # keep an explicit population (survivors + children)
INHERITANCE = ("aiea", "aiea-noe", "aieac")  # scored by action inheritance
#: RunConfig.variant values each algorithm has (GA and RFEA take "code" and ignore it, as before)
VARIANTS_OF = {a: ("paper", "code") for a in ALGORITHMS} | {"bo": ("paper", "mutants")}


def check_variant_for(algorithm: str, variant: str) -> None:
    """Refuse a variant the algorithm does not have (e.g. ``mutants`` for AIEA) before anything runs."""
    if variant not in VARIANTS_OF[algorithm]:
        raise ValueError(f"algorithm {algorithm!r} has no variant {variant!r} (it has "
                         f"{' | '.join(VARIANTS_OF[algorithm])})")


@dataclass
class RunSummary:
    run_id: str
    status: str
    evals_used: int
    budget: int
    generations: int
    best_reward: float | None
    best_eval_id: int | None


class Store:
    """Where a run's rows go (the Parquet archive in production, memory in unit tests)."""

    def candidates_written(self, generation: int) -> bool: ...
    def write_candidates(self, generation: int, candidates: list[Candidate], costs: dict) -> None: ...
    def write_real(self, candidate: Candidate, result, seconds: dict) -> None: ...
    def load(self) -> tuple[list[Candidate], list[RealDesign]]: ...
    def write_audit(self, candidate: Candidate, result) -> None: ...
    def audited(self) -> set[int]: ...


def initial_population(state: SearchState, n: int, rng: np.random.Generator) -> GenerationPlan:
    reg = state.registry()
    out = []
    for _ in range(n):
        c = state.new_candidate(0, reg.new_random(rng), "init", None)
        c.selected = True
        out.append(c)
    return GenerationPlan(out, {})


def rebuild_state(candidates: list[Candidate], reals: list[RealDesign], config) -> SearchState:
    """The search state after the stored generations (replayed in order)."""
    from .ga import survivors

    state = SearchState()
    by_gen: dict[int, list[Candidate]] = {}
    for c in candidates:
        by_gen.setdefault(c.generation, []).append(c)
    real_by_gen: dict[int, list[RealDesign]] = {}
    for d in reals:
        real_by_gen.setdefault(d.generation, []).append(d)
    for g in sorted(by_gen):
        if config.algorithm in POPULATION_ALGORITHMS and g > 0:  # survivors of the previous population stay
            pop = sorted((d for d in state.designs if d.eval_id in state.population), key=lambda d: (-d.fitness, d.eval_id))
            state.population = [d.eval_id for d in pop[: survivors(config.pop_size, state.n_evals, config.budget())]]
        state.local_search_used |= {c.parent_eval_id for c in by_gen[g] if c.origin == "local_search"}
        new = sorted(real_by_gen.get(g, []), key=lambda d: d.eval_id)
        state.designs += new
        state.population += [d.eval_id for d in new if d.status == "ok"]
    state.next_candidate_id = 1 + max([c.candidate_id for c in candidates] + [-1])
    state.generation = max(by_gen) + 1 if by_gen else 0
    return state


def run_search(config, store: Store, evaluator: Evaluator, run_id: str,
               on_progress: Callable[[dict], None] | None = None, should_stop: Callable[[], bool] | None = None,
               ) -> RunSummary:
    """Run (or resume) ``config`` (a RunConfig) to its budget of real evaluations."""
    generate, options = ALGORITHMS[config.algorithm]
    check_variant_for(config.algorithm, config.variant)
    budget, n = config.budget(), config.pop_size
    settings = config.ppo_settings()
    candidates, reals = store.load()
    # Resume from the start of the last stored generation: its proposals are redrawn
    # identically from its own stream, and its stored trainings are reused, not repeated.
    last = max([c.generation for c in candidates], default=0)
    state = rebuild_state([c for c in candidates if c.generation < last],
                          [d for d in reals if d.generation < last], config)
    stored = {d.eval_id: d for d in reals if d.generation == last}
    generation = last

    def error_rng(eval_id: int) -> np.random.Generator:  # e_m: a pure function of the design
        return np.random.default_rng([config.seed, eval_id, 0xE77])

    while generation == 0 or state.n_evals < budget:
        rng = generation_rng(config.seed, generation)
        if generation == 0:
            plan = initial_population(state, n, rng)
        else:
            plan = generate(state, generation, rng, task=config.task, pop_size=n, max_evals=budget,
                            evaluator=evaluator, variant=config.variant, error_rng=error_rng, **options)
        if generation in getattr(config, "audit", ()) and generation > 0 and config.algorithm in INHERITANCE:
            rf_audit_scores(state, plan.candidates, config.seed, generation)  # Fig. 13: RF on the same candidates
        if not store.candidates_written(generation):
            store.write_candidates(generation, plan.candidates, plan.costs)
        selected = [c for c in plan.candidates if c.selected]
        if not selected and state.n_evals < budget:  # would loop for ever without spending budget
            raise RuntimeError(f"{config.algorithm} proposed no candidate to train in generation {generation} "
                               f"({state.n_evals}/{budget} evaluations used)")
        for i, c in enumerate(selected):
            c.eval_id = state.n_evals + i
        by_eval = {c.eval_id: c for c in selected}
        requests = [RealRequest(c.eval_id, config.task, c.body, eval_seed(config.seed, c.eval_id), settings)
                    for c in selected if c.eval_id not in stored]

        def keep(result, generation=generation, by_eval=by_eval) -> None:  # stored as each training ends
            with_reset_seed(result, config.seed)
            store.write_real(by_eval[result.eval_id], result, {})
            if on_progress:
                on_progress({"event": "evaluation", "generation": generation, "eval_id": result.eval_id,
                             "status": result.status, "fitness": result.fitness})

        results = {r.eval_id: r for r in evaluator.evaluate(requests, progress=keep)}
        if generation in getattr(config, "audit", ()) and generation > 0:
            audit_generation(config, store, evaluator, plan.candidates, settings, generation)
        new = []
        for c in selected:
            if c.eval_id in stored:
                new.append(stored[c.eval_id])
            else:
                r = results[c.eval_id]
                new.append(RealDesign(r.eval_id, c.candidate_id, generation, c.body, c.origin, r.status,
                                      r.fitness, r.actions, with_reset_seed(r, config.seed).reset_seed))
        stored = {}
        state.designs += new
        state.population += [d.eval_id for d in new if d.status == "ok"]
        best = state.best()
        if on_progress:
            on_progress({"event": "generation", "generation": generation, "evals_used": state.n_evals,
                         "budget": budget, "best_reward": best.fitness if best else None})
        generation += 1
        if should_stop is not None and should_stop() and state.n_evals < budget:
            return RunSummary(run_id, "cancelled", state.n_evals, budget, generation, *_best(state))
    return RunSummary(run_id, "completed", state.n_evals, budget, generation, *_best(state))


AUDIT_IDS = 1_000_000_000  # audit evaluations: eval_id = AUDIT_IDS + candidate_id, off the budget's ids


def audit_generation(config, store: Store, evaluator: Evaluator, candidates: list[Candidate], settings,
                     generation: int) -> None:
    """Train every candidate of the generation off budget (rows kind ``audit``, never parents),
    so the surrogate's ranking can be judged against the truth (Kendall tau, survivors' rank)."""
    done = store.audited() if hasattr(store, "audited") else set()
    by_id = {AUDIT_IDS + c.candidate_id: c for c in candidates}
    reqs = [RealRequest(i, config.task, c.body, eval_seed(config.seed, i), settings)
            for i, c in by_id.items() if i not in done]
    evaluator.evaluate(reqs, progress=lambda r: store.write_audit(by_id[r.eval_id], with_reset_seed(r, config.seed)))


def with_reset_seed(result, run_seed: int):
    """``result`` with the reset seed of its a* episode filled in when the evaluator left it out:
    ``train_body`` resets its evaluation episodes with the training seed, ``eval_seed(run, eval_id)``."""
    if result.status == "ok" and getattr(result, "reset_seed", None) is None:
        result.reset_seed = eval_seed(run_seed, result.eval_id)
    return result


def _best(state: SearchState) -> tuple[float | None, int | None]:
    b = state.best()
    return (b.fitness, b.eval_id) if b else (None, None)
